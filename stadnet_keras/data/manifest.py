"""Manifest CSV files and folder-per-class layouts (Praxis, users' own gestures).

Manifest format (UTF-8 CSV with a header row; column order free)::

    video,label,split,subject,pose_dir
    clips/wave_01.mp4,wave,train,s01,
    clips/stop_07.mp4,stop,valid,s04,pose/stop_07

- ``video`` (required): path of the clip, relative to the manifest's folder (or to
  ``root=``), or absolute.
- ``label`` (required): class *name*; empty for an unlabelled clip (label ``-1``).
- ``split`` (optional, default ``train``), ``subject`` (optional), ``pose_dir``
  (optional: folder of the clip's OpenPose JSON, relative like ``video``).

Class indices: with ``class_names=None`` the names found are sorted (numerically when
every name is an integer, else as strings) and a name's index is its position; with an
explicit ``class_names`` order that order is used. Other columns, missing required
columns, empty video fields, duplicates and (by default) labels outside an explicit
class list raise ``ValueError`` naming the file and line.

Folder layout: ``root/<label>/<clip>.<ext>``, ``root/<label>/<subject>/<clip>.<ext>``
(one folder per subject inside a label folder: the folder name is the clip's subject),
or ``root/<split>/<label>/...`` when every sub-folder of ``root`` is a split name
(``train``, ``valid``, ``test``; ``val`` / ``validation`` are read as ``valid``).
``subject_pattern`` (a regular expression searched in the clip's file name, its group
``subject`` or else its first group) gives subjects from file names such as
``s03_wave_2.mp4``. :func:`load_folder_dataset` turns the layout into records and, with
``manifest=``, writes the equivalent manifest.

**Splits of own gestures.** A folder without split folders, or a manifest whose rows give
no split, has no held-out data, so ``stadnet evaluate`` would have nothing to test on.
:func:`load_custom_records` (what ``stadnet prepare --folder`` / ``--manifest`` call) then
draws train / valid / test splits with :func:`stadnet_keras.data.records.assign_splits`:
by subject when every clip has one (no person on both sides), else a seeded fraction of
each class (``--split-by``, ``--holdout VALID,TEST``, ``--split-seed``), and writes them
into the folder's manifest so the split is visible and reproducible.
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path
from typing import Sequence

from stadnet_keras.data.records import (
    DEFAULT_HOLDOUT,
    VIDEO_SUFFIXES,
    VideoRecord,
    assign_splits,
    check_unique,
)
from stadnet_keras.io import atomic_write_text, read_text_file

COLUMNS = ("video", "label", "split", "subject", "pose_dir")
REQUIRED = ("video", "label")
SPLIT_FOLDERS = {"train": "train", "valid": "valid", "val": "valid", "validation": "valid", "test": "test"}


def sort_class_names(names) -> list[str]:
    """Sorted class names: numerically when all are integers, else as strings.

    Example:
    >>> sort_class_names(["10", "2", "1"]), sort_class_names(["wave", "stop"])
    (['1', '2', '10'], ['stop', 'wave'])
    """
    names = sorted(set(str(name) for name in names))
    try:
        return sorted(names, key=lambda name: (int(name), name))
    except ValueError:
        return names


def parse_class_names(value) -> list[str] | None:
    """Class names from ``None``, a sequence, ``"a,b,c"`` or ``"@file"`` (one name per line)."""
    if value is None:
        return None
    if isinstance(value, str):
        if value.startswith("@"):
            path = Path(value[1:])
            if not path.is_file():
                raise ValueError(f"{path}: class list file not found. Received: {value!r}")
            names = [line.strip() for line in read_text_file(path, "class list file").splitlines()]
            names = [name for name in names if name and not name.startswith("#")]
        else:
            names = [name.strip() for name in value.split(",") if name.strip()]
    else:
        names = [str(name) for name in value]
    if not names:
        raise ValueError(f"the class list is empty. Received: {value!r}")
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise ValueError(f"the class list names a class twice. Received: {duplicates}")
    return names


def load_manifest(
    path,
    class_names: Sequence[str] | None = None,
    root=None,
    default_split: str = "train",
    unknown_labels: str = "error",
) -> tuple[list[VideoRecord], list[str]]:
    """Read a manifest CSV.

    Args:
        path: the CSV file.
        class_names: explicit class order (index = label); ``None`` sorts the names found.
        root: folder the relative paths start from (default: the manifest's folder).
        default_split: split of rows with no (or an empty) ``split`` value (``""`` marks
            them unsplit, for :func:`load_custom_records`).
        unknown_labels: with an explicit ``class_names``, a label outside it is an error
            (``"error"``) or kept as ``label=-1`` with ``label_name`` set (``"keep"``;
            ``stadnet prepare`` then lists it in ``failures.csv``).

    Returns:
        ``(records, class_names)``.

    Example:
    >>> records, names = load_manifest("praxis/manifest.csv")  # doctest: +SKIP
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: manifest not found. Received: a path that does not exist")
    if unknown_labels not in ("error", "keep"):
        raise ValueError(f"unknown_labels must be 'error' or 'keep'. Received: {unknown_labels!r}")
    root = Path(root) if root is not None else path.parent
    text = read_text_file(path, "manifest")
    reader = csv.reader(io.StringIO(text))
    try:
        header = [cell.strip() for cell in next(reader)]
    except StopIteration:
        raise ValueError(f"{path}:1: the manifest is empty; expected a header 'video,label[,split][,subject][,pose_dir]'. Received: nothing")
    unknown = [name for name in header if name not in COLUMNS]
    missing = [name for name in REQUIRED if name not in header]
    if unknown or missing or len(set(header)) != len(header):
        raise ValueError(
            f"{path}:1: the header must hold 'video' and 'label' and optionally 'split', 'subject', 'pose_dir', "
            f"each once. Received: {header}"
        )
    column = {name: header.index(name) for name in header}
    rows = []
    for number, cells in enumerate(reader, start=2):
        if not cells or all(not cell.strip() for cell in cells):
            continue
        if len(cells) != len(header):
            raise ValueError(f"{path}:{number}: expected {len(header)} fields like the header. Received: {len(cells)} fields {cells}")
        values = {name: cells[index].strip() for name, index in column.items()}
        if not values["video"]:
            raise ValueError(f"{path}:{number}: the 'video' field is empty. Received: {cells}")
        rows.append((number, values))
    if not rows:
        raise ValueError(f"{path}: the manifest has a header but no rows. Received: 0 videos")
    names = [values["label"] for _, values in rows if values["label"]]
    if class_names is None:
        class_names = sort_class_names(names)
    else:
        class_names = parse_class_names(class_names)
    index = {name: position for position, name in enumerate(class_names)}
    records = []
    seen: dict[str, int] = {}
    for number, values in rows:
        name = values["label"]
        label = -1
        if name:
            if name in index:
                label = index[name]
            elif unknown_labels == "error":
                raise ValueError(
                    f"{path}:{number}: label {name!r} is not one of the {len(class_names)} known classes "
                    f"{class_names[:10]}{' ...' if len(class_names) > 10 else ''}. Received: {name!r}"
                )
        record = VideoRecord(
            video=values["video"],
            label=label,
            split=values.get("split") or default_split,
            subject=values.get("subject") or None,
            pose_dir=values.get("pose_dir") or None,
            root=str(root),
            label_name=name or None,
        )
        if record.video_id in seen:
            raise ValueError(
                f"{path}:{number}: video {record.video!r} already appears on line {seen[record.video_id]} "
                f"(same id {record.video_id!r}). Received: a duplicate"
            )
        seen[record.video_id] = number
        records.append(record)
    return records, list(class_names)


def write_manifest(records: Sequence[VideoRecord], class_names: Sequence[str], path) -> Path:
    """Write records as a manifest CSV (atomically); paths are made relative to its folder.

    Labels are written as class names (``label_name`` for records outside ``class_names``).
    Reading the file back with :func:`load_manifest` and the same ``class_names`` gives the
    same records (with ``root`` = the manifest's folder).
    """
    path = Path(path)
    folder = path.absolute().parent
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)

    def relative(value):
        if not value:
            return ""
        target = Path(value)
        return Path(os.path.relpath(target, folder)).as_posix()

    for record in records:
        name = class_names[record.label] if record.label >= 0 else (record.label_name or "")
        pose = relative(record.pose_path()) if record.pose_dir else ""
        writer.writerow([relative(record.path), name, record.split, record.subject or "", pose])
    atomic_write_text(path, buffer.getvalue())
    return path


def _clips(folder: Path, suffixes) -> list[tuple[Path, str | None]]:
    """``(clip, subject folder or None)`` of a label folder: its clips, then those of its sub-folders."""
    def visible(path):
        return not path.name.startswith(".")

    def files(where):
        return sorted(p for p in where.iterdir() if p.is_file() and p.suffix.lower() in suffixes and visible(p))

    found = [(clip, None) for clip in files(folder)]
    for subject in sorted(p for p in folder.iterdir() if p.is_dir() and visible(p)):
        found.extend((clip, subject.name) for clip in files(subject))
    return found


def _subject_of(clip: Path, folder_subject: str | None, pattern) -> str | None:
    if pattern is None:
        return folder_subject
    match = pattern.search(clip.name)
    if match is None:
        return folder_subject
    return match.group("subject") if "subject" in pattern.groupindex else (match.group(1) if pattern.groups else match.group(0))


def load_folder_dataset(
    root,
    class_names: Sequence[str] | None = None,
    manifest=None,
    suffixes: Sequence[str] = VIDEO_SUFFIXES,
    subject_pattern: str | None = None,
    default_split: str = "train",
) -> tuple[list[VideoRecord], list[str]]:
    """Records of a folder-per-class layout (see the module docstring).

    Args:
        root: ``root/<label>/<clip>``, ``root/<label>/<subject>/<clip>`` or
            ``root/<split>/<label>/...``.
        class_names: explicit class order; default: the label folders, sorted. A label
            folder outside an explicit list raises ``ValueError``.
        manifest: when given, the equivalent manifest CSV is written there.
        suffixes: video file suffixes taken (lower case).
        subject_pattern: regular expression giving a clip's subject from its file name
            (group ``subject``, else the first group); clips it does not match keep their
            subject folder's name, if any.
        default_split: split of the clips of a layout without split folders (``""``
            marks them unsplit, for :func:`load_custom_records`).

    Returns:
        ``(records, class_names)``; records in (split, class, file name) order.

    Example:
    >>> records, names = load_folder_dataset("my_gestures", manifest="my_gestures.csv")  # doctest: +SKIP
    """
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"{root}: expected a folder with one sub-folder per class. Received: no such folder")
    subfolders = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not subfolders:
        raise ValueError(f"{root}: expected one sub-folder per class holding video clips. Received: no sub-folders")
    suffixes = tuple(s.lower() for s in suffixes)
    try:
        pattern = re.compile(subject_pattern) if subject_pattern else None
    except re.error as error:
        raise ValueError(f"--subject-pattern is not a regular expression ({error}). Received: {subject_pattern!r}") from None
    if all(p.name.lower() in SPLIT_FOLDERS for p in subfolders):
        layout = [(SPLIT_FOLDERS[p.name.lower()], p) for p in subfolders]
    else:
        layout = [(default_split, root)]
    found: list[tuple[str, str, Path, str | None]] = []
    label_folders = set()
    for split, folder in layout:
        for label_folder in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
            label_folders.add(label_folder.name)
            for clip, subject in _clips(label_folder, suffixes):
                found.append((split, label_folder.name, clip, _subject_of(clip, subject, pattern)))
    if not found:
        raise ValueError(f"{root}: no video clips ({', '.join(suffixes)}) in the class folders. Received: 0 clips")
    if class_names is None:
        class_names = sort_class_names(label_folders)
    else:
        class_names = parse_class_names(class_names)
        outside = sorted(label_folders - set(class_names))
        if outside:
            raise ValueError(f"{root}: class folders {outside} are not in the given class list. Received: {list(class_names)[:10]}")
    index = {name: position for position, name in enumerate(class_names)}
    split_order = {"train": 0, "valid": 1, "test": 2}
    found.sort(key=lambda item: (split_order.get(item[0], 3), item[0], index[item[1]], item[2].relative_to(root).as_posix()))
    records = [
        VideoRecord(
            video=clip.relative_to(root).as_posix(), label=index[name], split=split, subject=subject, root=str(root),
            label_name=name,
        )
        for split, name, clip, subject in found
    ]
    check_unique(records, source=str(root))
    if manifest is not None:
        write_manifest(records, class_names, manifest)
    return records, list(class_names)


def load_custom_records(
    folder=None,
    manifest=None,
    class_names: Sequence[str] | None = None,
    manifest_out=None,
    split_by: str = "auto",
    holdout=DEFAULT_HOLDOUT,
    seed: int = 7,
    subject_pattern: str | None = None,
) -> tuple[list[VideoRecord], list[str], str]:
    """Records of own gestures (a folder layout or a manifest), with train / valid / test splits.

    Splits the source gives (split folders, a manifest's ``split`` column) are kept. When it
    gives none, :func:`~stadnet_keras.data.records.assign_splits` draws them (module docs);
    a manifest where only some rows name a split puts the others in ``train``.

    Args:
        folder: a folder layout (:func:`load_folder_dataset`), or
        manifest: a manifest CSV (:func:`load_manifest`, unknown labels kept as ``-1``).
        class_names: explicit class order (``None``: sorted names).
        manifest_out: with ``folder``: where the equivalent manifest (splits included) is written.
        split_by: ``auto``, ``subject``, ``clip`` or ``none`` (see ``assign_splits``).
        holdout: ``(valid, test)`` fractions.
        seed: seed of the split draw.
        subject_pattern: with ``folder``: subjects from file names.

    Returns:
        ``(records, class_names, description of the splits)``.

    Example:
    >>> records, names, splits = load_custom_records(folder="my_gestures", manifest_out="f.manifest.csv")  # doctest: +SKIP
    """
    if (folder is None) == (manifest is None):
        raise ValueError("load_custom_records: give folder or manifest. Received: "
                         f"{'both' if folder is not None else 'neither'}")
    if folder is not None:
        records, names = load_folder_dataset(folder, class_names=class_names, subject_pattern=subject_pattern,
                                             default_split="")
    else:
        records, names = load_manifest(manifest, class_names=class_names, unknown_labels="keep", default_split="")
    unsplit = [record.split == "" for record in records]
    if all(unsplit):
        records, description = assign_splits(records, split_by, holdout, seed)
    else:
        records = [record.replace(split="train") if empty else record for record, empty in zip(records, unsplit)]
        description = "as given by " + ("the split folders" if folder is not None else "the manifest's split column")
        if any(unsplit):
            description += f" ({sum(unsplit)} clip(s) without a split: train)"
    if manifest_out is not None:
        write_manifest(records, names, manifest_out)
    return records, names, description
