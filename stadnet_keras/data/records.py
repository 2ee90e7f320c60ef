"""Data-set records: one labelled video, and class-subset / split helpers shared by every source.

A :class:`VideoRecord` names one video relative to a data-set root, its 0-based label
(``-1`` when unknown), its split and, when known, the subject and the folder of its
OpenPose JSON. Sources build lists of records:

- :func:`stadnet_keras.data.isogd.load_isogd` (ChaLearn LAP IsoGD lists),
- :func:`stadnet_keras.data.manifest.load_manifest` (CSV manifest, Praxis and custom data),
- :func:`stadnet_keras.data.manifest.load_folder_dataset` (``root/<label>/<clip>.mp4``).

These three are also importable from this module (``from stadnet_keras.data.records
import load_isogd``). No Keras / TensorFlow import here.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import re
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

#: Static hand-gesture classes (OpenSign's 9 ASL signs + "none"); the index of a name is
#: the integer stored in ``static_left`` / ``static_right``. Equal to
#: ``stadnet_keras.models.static_detector.STATIC_CLASSES`` (``data`` sits below ``models``
#: and does not import it).
STATIC_CLASS_NAMES = ("A", "F", "D", "L", "7", "5", "V", "W", "Y", "none")

VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv")

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclasses.dataclass
class VideoRecord:
    """One video of a data set.

    Args:
        video: path of the video relative to ``root`` (``/`` separated), e.g.
            ``"train/001/M_00001.avi"``; an absolute path is kept as is.
        label: 0-based class index, ``-1`` when unknown (unlabelled lists, or a label
            name outside the known classes: then ``label_name`` holds that name).
        split: ``"train"``, ``"valid"``, ``"test"`` or any other split name.
        subject: subject / performer identifier, when known.
        pose_dir: folder of the video's OpenPose JSON frames, relative to ``root`` (or
            absolute), when the source names one.
        root: the data-set root the relative paths start from.
        label_name: the label as written in the source (class name), when known.

    Example:
    >>> record = VideoRecord("train/001/M_00001.avi", 25, "train", root="/data/IsoGD")
    >>> record.path.as_posix(), record.video_id
    ('/data/IsoGD/train/001/M_00001.avi', 'train__001__M_00001')
    """

    video: str
    label: int = -1
    split: str = "train"
    subject: str | None = None
    pose_dir: str | None = None
    root: str = "."
    label_name: str | None = None

    @property
    def path(self) -> Path:
        """Absolute path of the video file."""
        path = Path(self.video)
        if not path.is_absolute():
            path = Path(self.root) / path
        return Path(os.path.abspath(path))

    @property
    def stem(self) -> str:
        """The video path without its suffix (``train/001/M_00001``), used to find pose folders."""
        return Path(self.video).with_suffix("").as_posix().lstrip("/")

    @property
    def video_id(self) -> str:
        """A file-name-safe identifier unique within a data set (``train__001__M_00001``)."""
        return _UNSAFE.sub("_", self.stem.replace("/", "__"))

    def pose_path(self, pose_root=None) -> Path | None:
        """The OpenPose JSON folder of this video.

        ``pose_root / <video path without suffix>`` when ``pose_root`` is given (the
        layout ``stadnet extract-pose`` and ``stadnet synth`` write); else ``pose_dir``
        resolved against ``root``; ``None`` when neither is known.
        """
        if pose_root is not None:
            return Path(os.path.abspath(Path(pose_root) / self.stem))
        if self.pose_dir:
            path = Path(self.pose_dir)
            return Path(os.path.abspath(path if path.is_absolute() else Path(self.root) / path))
        return None

    def replace(self, **changes) -> "VideoRecord":
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- label helpers
def class_counts(labels, num_classes: int | None = None) -> np.ndarray:
    """Number of samples of each class (labels ``< 0`` ignored)."""
    labels = np.asarray(labels, dtype=np.int64)
    labels = labels[labels >= 0]
    size = int(num_classes) if num_classes is not None else (int(labels.max()) + 1 if labels.size else 0)
    return np.bincount(labels, minlength=size)[:size] if size else np.zeros(0, np.int64)


def top_classes(labels, k: int) -> list[int]:
    """The ``k`` classes with most samples, ties broken by the lower class index.

    Args:
        labels: 0-based labels (``< 0`` ignored), typically those of the training split.
        k: how many classes to keep.

    Returns:
        The chosen class indices in ascending order (this order defines the subset's
        new 0-based labels).

    Example:
    >>> top_classes([0, 1, 1, 2, 2, 3, 3, 3], 2)  # 1 and 2 tie: the lower index wins
    [1, 3]
    """
    counts = class_counts(labels)
    if k <= 0:
        raise ValueError(f"top_classes needs k >= 1. Received: k={k}")
    present = np.flatnonzero(counts > 0)
    if len(present) < k:
        raise ValueError(
            f"top_classes: asked for the {k} most frequent classes but only {len(present)} classes have "
            f"samples. Received: k={k}"
        )
    # Stable sort on -count keeps the ascending class index among equal counts.
    order = np.argsort(-counts, kind="stable")
    return sorted(int(index) for index in order[:k])


def stratified_holdout(labels, fraction: float, seed: int = 7) -> np.ndarray:
    """Boolean mask of a per-class random hold-out of about ``fraction`` of the samples.

    Every class with ``n`` samples holds out ``round(n * fraction)`` of them (at least 1
    when ``n >= 2`` and ``fraction > 0``, never all of them), drawn with
    ``numpy.random.default_rng(seed)`` over the classes in ascending order.

    Example:
    >>> mask = stratified_holdout([0] * 10 + [1] * 5, 0.2, seed=7)
    >>> int(mask[:10].sum()), int(mask[10:].sum())
    (2, 1)
    """
    labels = np.asarray(labels, dtype=np.int64)
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"the hold-out fraction must be in [0, 1). Received: {fraction}")
    rng = np.random.default_rng(seed)
    mask = np.zeros(labels.shape[0], bool)
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        count = int(round(len(members) * fraction))
        if fraction > 0 and len(members) >= 2:
            count = min(max(count, 1), len(members) - 1)
        else:
            count = 0
        if count:
            mask[rng.choice(members, size=count, replace=False)] = True
    return mask


@dataclasses.dataclass
class ClassSubset:
    """A class subset with its own splits (the paper's 47-class pre-training set).

    Attributes:
        classes: the original 0-based labels kept, ascending; ``classes[i]`` has the new label ``i``.
        records: the subset's records with new labels; ``split`` is ``"train"`` or
            ``"valid"`` (the hold-out drawn from the original training videos).
        class_names: names of the kept classes (new label order), when the caller gave names.
    """

    classes: list[int]
    records: list[VideoRecord]
    class_names: list[str] | None = None

    def remap(self, label: int) -> int:
        """New label of an original label (``-1`` when it is not in the subset)."""
        try:
            return self.classes.index(int(label))
        except ValueError:
            return -1


def top_classes_subset(
    records: Sequence[VideoRecord],
    k: int = 47,
    seed: int = 7,
    valid_fraction: float = 0.2,
    train_split: str = "train",
    class_names: Sequence[str] | None = None,
) -> ClassSubset:
    """The ``k`` classes with most TRAINING videos, with an own train / valid split.

    Classes are ranked by their number of records whose split is ``train_split``; ties go
    to the lower class index. Only those training records are kept; a stratified
    ``valid_fraction`` of each class (see :func:`stratified_holdout`, ``seed``) becomes
    ``"valid"``, the rest ``"train"``. Labels are renumbered ``0..k-1`` in ascending order
    of the original label. Records of other splits are not part of the subset.

    Args:
        records: the full data set.
        k: number of classes (the paper: 47).
        seed: seed of the hold-out draw.
        valid_fraction: share of each class's training videos held out (the paper: 0.2).
        train_split: the split whose videos are counted and used.
        class_names: names of the original classes (index = label), copied to the subset.

    Returns:
        A :class:`ClassSubset`.

    Example:
    >>> subset = top_classes_subset(records, k=47)  # doctest: +SKIP
    >>> len(subset.classes)                          # doctest: +SKIP
    47
    """
    training = [record for record in records if record.split == train_split and record.label >= 0]
    if not training:
        raise ValueError(
            f"top_classes_subset needs labelled records of split {train_split!r}. Received: "
            f"{len(records)} records, splits {sorted({r.split for r in records})}"
        )
    labels = np.array([record.label for record in training])
    classes = top_classes(labels, k)
    lookup = {label: index for index, label in enumerate(classes)}
    kept = [record for record in training if record.label in lookup]
    new_labels = np.array([lookup[record.label] for record in kept])
    holdout = stratified_holdout(new_labels, valid_fraction, seed=seed)
    subset_records = [
        record.replace(label=int(label), split="valid" if held else "train")
        for record, label, held in zip(kept, new_labels, holdout)
    ]
    names = [str(class_names[label]) for label in classes] if class_names is not None else None
    return ClassSubset(classes=classes, records=subset_records, class_names=names)


def check_unique(records: Iterable[VideoRecord], source: str = "records") -> None:
    """Raise when a video appears twice or two videos share a video id (their outputs would collide)."""
    seen: dict[str, str] = {}
    for record in records:
        previous = seen.get(record.video_id)
        if previous is not None:
            what = f"video {record.video!r} appears twice" if previous == record.video else (
                f"videos {previous!r} and {record.video!r} map to the same id {record.video_id!r}"
            )
            raise ValueError(f"{source}: {what}; every video must appear once. Received: a duplicate")
        seen[record.video_id] = record.video


#: how :func:`assign_splits` splits records that come without splits
SPLIT_METHODS = ("auto", "subject", "clip", "none")
#: default ``(valid, test)`` fractions of :func:`assign_splits`
DEFAULT_HOLDOUT = (0.2, 0.2)


def parse_holdout(text) -> tuple[float, float]:
    """``"0.2,0.2"`` (valid, test fractions) -> ``(0.2, 0.2)``, checked.

    Raises:
        ValueError: not two numbers in [0, 1) whose sum is below 1.

    Example:
    >>> parse_holdout("0.15,0.25")
    (0.15, 0.25)
    """
    if isinstance(text, str):
        parts = [part.strip() for part in text.split(",")]
    else:
        parts = list(text)
    try:
        valid, test = (float(part) for part in parts)
    except (TypeError, ValueError):
        raise ValueError(f"--holdout expects two fractions VALID,TEST such as 0.2,0.2. Received: {text!r}") from None
    if not (0.0 <= valid < 1.0 and 0.0 <= test < 1.0 and valid + test < 1.0):
        raise ValueError(f"--holdout fractions must be in [0, 1) with a sum below 1 (some clips must train). Received: {text!r}")
    return valid, test


def _holdout_counts(count: int, valid_fraction: float, test_fraction: float) -> tuple[int, int]:
    """``(valid, test)`` items out of ``count``: rounded fractions, at least one each while
    ``count`` allows it (test first), never all of them (one item always trains)."""
    test = int(round(count * test_fraction))
    valid = int(round(count * valid_fraction))
    if test_fraction > 0 and count >= 2:
        test = max(test, 1)
    if valid_fraction > 0 and count - test >= 2:
        valid = max(valid, 1)
    while valid + test > max(count - 1, 0):
        if valid:
            valid -= 1
        else:
            test -= 1
    return valid, test


def split_method(records: Sequence[VideoRecord], method: str = "auto", holdout=DEFAULT_HOLDOUT) -> str:
    """The method :func:`assign_splits` uses: ``subject`` when every labelled record names a
    subject and there are enough subjects for each non-empty split, else ``clip`` (``auto``).

    Raises:
        ValueError: an unknown method.
    """
    if method not in SPLIT_METHODS:
        raise ValueError(f"--split-by must be one of {', '.join(SPLIT_METHODS)}. Received: {method!r}")
    if method != "auto":
        return method
    labelled = [record for record in records if record.label >= 0]
    subjects = {record.subject for record in labelled}
    needed = 1 + sum(fraction > 0 for fraction in holdout)
    if labelled and None not in subjects and "" not in subjects and len(subjects) >= needed:
        return "subject"
    return "clip"


def assign_splits(records: Sequence[VideoRecord], method: str = "auto", holdout=DEFAULT_HOLDOUT,
                  seed: int = 7) -> tuple[list[VideoRecord], str]:
    """Train / valid / test splits for records that come without splits (own gestures).

    - ``subject``: whole subjects are held out, so no person is on both sides: the sorted
      subjects are shuffled with ``numpy.random.default_rng(seed)`` and
      ``round(S * fraction)`` of them (at least one) go to ``test``, then ``valid``;
    - ``clip``: within every class, ``round(n * fraction)`` of its clips (at least one each
      while the class has clips to spare, never all of them) go to ``test`` and ``valid``,
      drawn with the same generator over the classes in ascending order;
    - ``auto``: ``subject`` when :func:`split_method` finds subjects, else ``clip``;
    - ``none``: every record in ``train``.

    Records with label ``-1`` go to ``train`` (preparation lists them as failures).

    Args:
        records: the records (their ``split`` is replaced).
        method: one of :data:`SPLIT_METHODS`.
        holdout: ``(valid, test)`` fractions (:func:`parse_holdout`).
        seed: seed of the draw; the same records, method and seed give the same splits.

    Returns:
        ``(records with splits, one-line description of what was done)``.

    Raises:
        ValueError: ``subject`` asked for without a subject per clip or with too few subjects.

    Example:
    >>> clips = [VideoRecord(f"{label}/{index}.mp4", label=label) for label in (0, 1) for index in range(5)]
    >>> split, text = assign_splits(clips, "clip", (0.2, 0.2), seed=7)
    >>> sorted(split_summary(split).items())
    [('test', 2), ('train', 6), ('valid', 2)]
    """
    valid_fraction, test_fraction = parse_holdout(holdout)
    method = split_method(records, method, (valid_fraction, test_fraction))
    records = list(records)
    rng = np.random.default_rng(seed)
    split_of = ["train"] * len(records)
    if method == "none":
        return [record.replace(split="train") for record in records], "no hold-out: every clip in train (--split-by none)"
    if method == "subject":
        subjects = sorted({record.subject for record in records if record.label >= 0 and record.subject})
        if any(not record.subject for record in records if record.label >= 0):
            raise ValueError("--split-by subject needs a subject for every clip (a manifest's subject column, "
                             "ROOT/<label>/<subject>/<clip> folders or --subject-pattern). Received: clips without a subject")
        shuffled = [subjects[index] for index in rng.permutation(len(subjects))]
        valid_count, test_count = _holdout_counts(len(shuffled), valid_fraction, test_fraction)
        if (test_fraction > 0 and not test_count) or (valid_fraction > 0 and not valid_count):
            raise ValueError(f"--split-by subject: {len(subjects)} subject(s) cannot fill train, valid and test; use "
                             f"--split-by clip or --holdout with a zero. Received: subjects {subjects}")
        test_subjects, valid_subjects = set(shuffled[:test_count]), set(shuffled[test_count:test_count + valid_count])
        for index, record in enumerate(records):
            if record.subject in test_subjects:
                split_of[index] = "test"
            elif record.subject in valid_subjects:
                split_of[index] = "valid"
        train_subjects = sorted(set(subjects) - test_subjects - valid_subjects)
        text = (f"by subject (seed {seed}): train {', '.join(train_subjects)} / valid {', '.join(sorted(valid_subjects)) or '-'}"
                f" / test {', '.join(sorted(test_subjects)) or '-'}")
        return [record.replace(split=split) for record, split in zip(records, split_of)], text
    for label in sorted({record.label for record in records if record.label >= 0}):
        members = [index for index, record in enumerate(records) if record.label == label]
        order = [members[index] for index in rng.permutation(len(members))]
        valid_count, test_count = _holdout_counts(len(order), valid_fraction, test_fraction)
        for index in order[:test_count]:
            split_of[index] = "test"
        for index in order[test_count:test_count + valid_count]:
            split_of[index] = "valid"
    text = (f"per class, a seeded fraction of the clips (seed {seed}): valid {valid_fraction:g}, test {test_fraction:g} "
            "(no subjects known: one person's clips may fall on both sides)")
    return [record.replace(split=split) for record, split in zip(records, split_of)], text


def split_summary(records: Sequence[VideoRecord]) -> dict[str, int]:
    """``{split: number of records}``: ``train``, ``valid``, ``test`` first, then other splits in first-seen order.

    Example:
    >>> split_summary([VideoRecord("a", split="test"), VideoRecord("b"), VideoRecord("c", split="test")])
    {'train': 1, 'test': 2}
    """
    summary: dict[str, int] = {}
    for record in records:
        summary[record.split] = summary.get(record.split, 0) + 1
    known = [name for name in ("train", "valid", "test") if name in summary]
    return {name: summary[name] for name in known + [name for name in summary if name not in known]}


_LAZY = {
    "load_isogd": "stadnet_keras.data.isogd",
    "load_manifest": "stadnet_keras.data.manifest",
    "load_folder_dataset": "stadnet_keras.data.manifest",
}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
