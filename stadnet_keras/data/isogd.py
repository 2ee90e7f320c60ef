"""ChaLearn LAP IsoGD: list files, video paths, the ``official`` and ``paper`` splits.

List format (one video per line, space separated, paths relative to the data-set root)::

    train/001/M_00001.avi train/001/K_00001.avi 10

``M_`` is the RGB video, ``K_`` the depth video (not used), the last column the label
``1..249``, stored 0-based (``label - 1``). The validation and test lists were first
released without labels (two columns); such lines give records with ``label = -1``. A
file must be all labelled or all unlabelled. Blank lines and lines starting with ``#``
are ignored; anything else malformed raises ``ValueError`` naming the file and line.

Splits:

- ``official``: the lists as released, split ``train`` / ``valid`` / ``test`` after the
  list each line comes from (35,878 / 5,784 / 6,271 videos for the full set).
- ``paper``: the paper's random re-split. All *labelled* videos of all lists are pooled
  in list order (train, valid, test, each in file order), permuted with
  ``numpy.random.default_rng(7).permutation``; the first ``valid_size`` become
  ``valid``, the next ``test_size`` ``test``, the rest ``train``. The full set has 47,933
  labelled videos and gets 6,000 / 6,000 / 35,933. **Smaller inputs** (samples, partial
  downloads) keep the same proportions: each held-out size is
  ``min(6000, round(N * 6000 / 47933))``, at least 1 when ``N >= 3``. Unlabelled videos
  are not part of the ``paper`` split.

The 47-class pre-training subset is :func:`stadnet_keras.data.records.top_classes_subset`
(re-exported here as :func:`isogd_top_classes`).

Reference:
    Wan et al., "ChaLearn Looking at People RGB-D Isolated and Continuous Datasets for
    Gesture Recognition", CVPR Workshops 2016.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from stadnet_keras.data.records import VideoRecord, check_unique, top_classes_subset
from stadnet_keras.io import read_text_file

NUM_CLASSES = 249
#: Class names of IsoGD: the official labels as strings, index = 0-based label.
CLASS_NAMES = tuple(str(label) for label in range(1, NUM_CLASSES + 1))
#: Sizes of the full data set (labelled versions of all three lists).
OFFICIAL_SIZES = {"train": 35878, "valid": 5784, "test": 6271}
PAPER_HELD_OUT = 6000
PAPER_TOTAL = sum(OFFICIAL_SIZES.values())  # 47,933
PAPER_SEED = 7
SPLITS = ("official", "paper")
LIST_NAMES = {"train": "train_list.txt", "valid": "valid_list.txt", "test": "test_list.txt"}


def read_isogd_list(
    path,
    root=None,
    split: str | None = None,
    num_classes: int = NUM_CLASSES,
) -> list[VideoRecord]:
    """Parse one IsoGD list file.

    Args:
        path: the list (``train_list.txt``, ``valid_list.txt``, ``test_list.txt``, or a
            labelled variant).
        root: data-set root the video paths are relative to (default: the list's folder).
        split: split name given to the records (default: the file name before ``_``,
            e.g. ``train`` for ``train_list.txt``).
        num_classes: labels must lie in ``1..num_classes``.

    Returns:
        One :class:`VideoRecord` per line, in file order; ``label`` is 0-based or ``-1``.

    Example:
    >>> records = read_isogd_list("IsoGD/train_list.txt")  # doctest: +SKIP
    >>> records[0].video, records[0].label                  # doctest: +SKIP
    ('train/001/M_00001.avi', 9)
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: IsoGD list file not found. Received: a path that does not exist")
    root = Path(root) if root is not None else path.parent
    split = split or path.name.split("_")[0].split(".")[0]
    records: list[VideoRecord] = []
    labelled: bool | None = None
    with io.StringIO(read_text_file(path, "IsoGD list file")) as handle:
        for number, line in enumerate(handle, start=1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            fields = text.split()
            where = f"{path}:{number}"
            if len(fields) not in (2, 3):
                raise ValueError(
                    f"{where}: expected 'M_video K_video [label]' (2 or 3 space-separated fields). "
                    f"Received: {len(fields)} fields in {text[:80]!r}"
                )
            video = fields[0]
            if Path(video).suffix.lower() not in (".avi", ".mp4", ".mkv", ".mov"):
                raise ValueError(
                    f"{where}: the first field must be a video path such as train/001/M_00001.avi. "
                    f"Received: {video!r}"
                )
            has_label = len(fields) == 3
            if labelled is None:
                labelled = has_label
            elif labelled != has_label:
                raise ValueError(
                    f"{where}: every line of a list must {'have' if labelled else 'lack'} the label column "
                    f"like the first one. Received: {text[:80]!r}"
                )
            label = -1
            if has_label:
                try:
                    value = int(fields[2])
                except ValueError:
                    raise ValueError(f"{where}: the label must be an integer 1..{num_classes}. Received: {fields[2]!r}")
                if not 1 <= value <= num_classes:
                    raise ValueError(f"{where}: the label must lie in 1..{num_classes}. Received: {value}")
                label = value - 1
            records.append(
                VideoRecord(
                    video=video, label=label, split=split, root=str(root),
                    label_name=fields[2] if has_label else None,
                )
            )
    return records


def _resolve_lists(root: Path, lists) -> dict[str, Path]:
    if lists is None:
        found = {split: root / name for split, name in LIST_NAMES.items() if (root / name).is_file()}
        if not found:
            raise ValueError(
                f"{root}: no IsoGD list found (expected train_list.txt, valid_list.txt, test_list.txt). "
                f"Received: {sorted(p.name for p in root.iterdir())[:8] if root.is_dir() else 'no such folder'}"
            )
        return found
    if isinstance(lists, (str, Path)):
        lists = [lists]
    if isinstance(lists, Mapping):
        return {str(split): Path(path) if Path(path).is_absolute() else root / path for split, path in lists.items()}
    resolved = {}
    for path in lists:
        path = Path(path)
        path = path if path.is_absolute() or path.exists() else root / path
        split = path.name.split("_")[0].split(".")[0]
        if split in resolved:
            raise ValueError(f"{path}: two lists for split {split!r}. Received: {resolved[split]} and {path}")
        resolved[split] = path
    return resolved


def paper_split_sizes(total: int, held_out: int = PAPER_HELD_OUT, full_total: int = PAPER_TOTAL) -> tuple[int, int]:
    """``(valid, test)`` sizes of the ``paper`` split for ``total`` labelled videos.

    Example:
    >>> paper_split_sizes(47933), paper_split_sizes(40), paper_split_sizes(2)
    ((6000, 6000), (5, 5), (0, 0))
    """
    if total < 3:
        return (0, 0)
    size = min(held_out, int(round(total * held_out / full_total)))
    size = max(size, 1)
    return (size, size)


def paper_split(records: Sequence[VideoRecord], seed: int = PAPER_SEED, valid_size: int | None = None,
                test_size: int | None = None) -> list[VideoRecord]:
    """The paper's re-split of the labelled records (see the module docstring).

    Args:
        records: records in list order (unlabelled ones are dropped).
        seed: seed of ``numpy.random.default_rng`` (the paper's run: 7).
        valid_size: number of validation videos (default: :func:`paper_split_sizes`).
        test_size: number of test videos (same default).

    Returns:
        The labelled records in permuted order with ``split`` set.
    """
    labelled = [record for record in records if record.label >= 0]
    default_valid, default_test = paper_split_sizes(len(labelled))
    valid_size = default_valid if valid_size is None else int(valid_size)
    test_size = default_test if test_size is None else int(test_size)
    if valid_size + test_size > len(labelled):
        raise ValueError(
            f"paper split: {valid_size} validation + {test_size} test videos exceed the {len(labelled)} "
            f"labelled videos. Received: valid_size={valid_size}, test_size={test_size}"
        )
    order = np.random.default_rng(seed).permutation(len(labelled))
    result = []
    for position, index in enumerate(order):
        split = "valid" if position < valid_size else ("test" if position < valid_size + test_size else "train")
        result.append(labelled[int(index)].replace(split=split))
    return result


def load_isogd(
    root,
    split: str = "official",
    lists=None,
    seed: int = PAPER_SEED,
    num_classes: int = NUM_CLASSES,
) -> list[VideoRecord]:
    """Records of an IsoGD copy on disk.

    Args:
        root: the folder holding ``train/``, ``valid/``, ``test/`` and the list files.
        split: ``"official"`` (lists as released) or ``"paper"`` (random re-split, seed 7).
        lists: ``None`` (``train_list.txt``, ``valid_list.txt``, ``test_list.txt`` found in
            ``root``), one path or a sequence of paths (split from the file name), or a
            mapping ``{split: path}``; relative paths are taken under ``root``.
        seed: seed of the ``paper`` split.
        num_classes: number of classes (249).

    Returns:
        ``list[VideoRecord]`` with 0-based labels (``-1`` for unlabelled lines); video
        paths are relative to ``root`` and ``record.path`` is absolute. Files are not
        opened: missing videos are reported by ``stadnet prepare``.

    Example:
    >>> records = load_isogd("/data/IsoGD", split="paper")  # doctest: +SKIP
    """
    if split not in SPLITS:
        raise ValueError(f"IsoGD split must be one of {SPLITS}. Received: {split!r}")
    root = Path(root)
    resolved = _resolve_lists(root, lists)
    records: list[VideoRecord] = []
    for name in sorted(resolved, key=lambda s: (list(LIST_NAMES).index(s) if s in LIST_NAMES else 99, s)):
        records.extend(read_isogd_list(resolved[name], root=root, split=name, num_classes=num_classes))
    check_unique(records, source=str(root))
    if split == "paper":
        records = paper_split(records, seed=seed)
    return records


def isogd_top_classes(records: Sequence[VideoRecord], k: int = 47, seed: int = 7, valid_fraction: float = 0.2):
    """The paper's pre-training subset: the ``k`` classes with most training videos.

    See :func:`stadnet_keras.data.records.top_classes_subset`; class names are the
    official IsoGD labels (``"1"`` … ``"249"``).
    """
    return top_classes_subset(records, k=k, seed=seed, valid_fraction=valid_fraction, class_names=CLASS_NAMES)
