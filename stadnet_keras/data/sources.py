"""The data sources of ``stadnet prepare``: IsoGD, a manifest or a folder -> records, class names, description.

:func:`load_video_source` reads one source, relabels to the known classes, draws or
keeps the splits and selects classes and splits; the description it returns is stored
in the features file (``config`` attribute, ``source``) and gives its provenance
(:func:`stadnet_keras.data.provenance.source_provenance`). ``stadnet prepare`` maps its
options onto the parameters (:mod:`stadnet_keras.commands.prepare`).

Example:
>>> records, names, description = load_video_source("isogd", "/data/IsoGD", split="paper")  # doctest: +SKIP
>>> records, names, description = load_video_source("folder", "clips/", manifest_out="f.manifest.csv",
...                                                 top_classes=5)                           # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from stadnet_keras.data.isogd import SPLITS
from stadnet_keras.data.records import DEFAULT_HOLDOUT, VideoRecord, top_classes as most_frequent_classes

#: the kinds of source :func:`load_video_source` reads
SOURCE_KINDS = ("isogd", "manifest", "folder")


def load_video_source(kind: str, path, *, lists: Sequence[str] | None = None, manifest_out=None,
                      split: str = "official", classes=None, split_by: str = "auto", holdout=DEFAULT_HOLDOUT,
                      seed: int = 7, subject_pattern: str | None = None, top_classes: int | None = None,
                      only_splits: Sequence[str] | None = None) -> tuple[list[VideoRecord], list[str], dict]:
    """Records, class names and a description of one data source.

    Args:
        kind: ``"isogd"`` (an IsoGD root), ``"manifest"`` (a manifest CSV) or ``"folder"``
            (a folder-per-class layout ``ROOT/<label>/<clip>``).
        path: the root, the manifest or the folder.
        lists: IsoGD list files relative to the root (``None``: the three standard ones).
        manifest_out: ``folder``: where the folder's manifest is written.
        split: ``official`` (the splits as the source lists them) or ``paper`` (the paper's
            random re-split, seed 7; :data:`stadnet_keras.data.isogd.SPLITS`).
        classes: the known classes in label order (a sequence, ``"a,b,c"`` or ``"@file"``;
            IsoGD: labels 1..249); a record of another class gets ``label = -1`` (it then
            fails with ``unknown_label``). ``None``: the source's classes.
        split_by, holdout, seed, subject_pattern: how the splits of a manifest or a folder
            that gives none are drawn (:func:`stadnet_keras.data.manifest.load_custom_records`).
        top_classes: keep only the ``k`` classes with most training videos, renumbered.
        only_splits: keep only these splits.

    Returns:
        ``(records, class names, description of the source)``.

    Raises:
        ValueError: an unknown kind or split scheme, or IsoGD classes that are not its labels.
    """
    from stadnet_keras.data.manifest import load_custom_records, parse_class_names

    if kind not in SOURCE_KINDS:
        raise ValueError(f"a data source must be one of {', '.join(SOURCE_KINDS)}. Received: {kind!r}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}. Received: {split!r}")
    classes = parse_class_names(classes)
    if kind == "isogd":
        from stadnet_keras.data import isogd

        lists = list(lists) if lists else None
        records = isogd.load_isogd(path, split=split, lists=lists)
        names = list(isogd.CLASS_NAMES)
        description = {"kind": "isogd", "root": str(Path(path).absolute()), "lists": lists, "split": split}
        if classes is not None:
            unknown = [name for name in classes if name not in names]
            if unknown:
                raise ValueError(f"classes for IsoGD must be its labels 1..249. Received: {unknown[:5]}")
            lookup = {name: index for index, name in enumerate(classes)}
            records = [r.replace(label=lookup.get(r.label_name, -1)) if r.label >= 0 else r for r in records]
            names = list(classes)
    else:  # own gestures: splits drawn when the source gives none (manifest.py)
        folder = path if kind == "folder" else None
        records, names, splits = load_custom_records(
            folder=folder, manifest=None if folder else path, class_names=classes,
            manifest_out=manifest_out if folder else None, split_by="none" if split == "paper" else split_by,
            holdout=holdout, seed=seed, subject_pattern=subject_pattern)
        if folder:
            description = {"kind": "folder", "root": str(Path(folder).absolute()),
                           "manifest": str(Path(manifest_out).absolute())}
        else:
            description = {"kind": "manifest", "path": str(Path(path).absolute())}
        description["splits"] = splits
    if split == "paper" and kind != "isogd":
        from stadnet_keras.data.isogd import paper_split

        records = paper_split(records)
    if top_classes:
        labelled = [record.label for record in records if record.split == "train" and record.label >= 0]
        chosen = most_frequent_classes(labelled, int(top_classes))
        lookup = {label: index for index, label in enumerate(chosen)}
        before = len(records)
        records = [record.replace(label=lookup[record.label]) for record in records if record.label in lookup]
        names = [names[label] for label in chosen]
        description["top_classes"] = {"k": int(top_classes), "selected_videos": len(records), "of": before}
    if only_splits:
        wanted = [split_name for split_name in only_splits if split_name]
        records = [record for record in records if record.split in wanted]
        description["only_splits"] = wanted
    description["split"] = split
    if classes is not None:
        description["classes"] = list(names)
    return records, names, description


__all__ = ["SOURCE_KINDS", "load_video_source"]
