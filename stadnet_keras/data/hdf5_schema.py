"""The schema of features and embeddings files: datasets, attributes and provenance.

What the files hold is described in :mod:`stadnet_keras.data.hdf5`; this module states
it as code, without opening a file: the per-sample datasets of each kind
(:func:`features_schema`, :func:`embeddings_schema`), the attribute set
(:func:`base_attributes`, :func:`embeddings_layout`), how attributes are stored
(:func:`encode_attribute`, :func:`decode_attributes`), the provenance checks
(:func:`provenance`), the label check and the pose statistics. Every name is importable
from :mod:`stadnet_keras.data.hdf5`.
"""

from __future__ import annotations

import json
from typing import Mapping, Sequence

import numpy as np

from stadnet_keras.data.crops_codec import DEFAULT_JPEG_QUALITY, crop_dtype
from stadnet_keras.data.records import STATIC_CLASS_NAMES
from stadnet_keras.parameters import EMBEDDING_DIM, POSE_DIM  # also importable from here

#: 2: provenance attributes (``dataset``, ``synthetic``, ``split_scheme``, ``crop_size``, ...).
FORMAT_VERSION = 2
#: Values of the ``dataset`` attribute (the paper tables of ``stadnet evaluate``).
DATASETS = ("chalearn", "praxis", "custom")
#: Provenance attributes of every file (embeddings files add :data:`EMBEDDINGS_PROVENANCE`).
PROVENANCE = ("dataset", "synthetic", "split_scheme", "crop_size", "layout", "version")
EMBEDDINGS_PROVENANCE = ("detector", "source_features")
#: The command that writes each kind of file (named in the errors about old files).
WRITTEN_BY = {"features": "stadnet prepare", "embeddings": "stadnet embed"}
#: Datasets every file of each kind holds.
REQUIRED_FEATURES = ("pose", "left", "right", "hand_present", "label", "length", "video", "split")
REQUIRED_EMBEDDINGS = ("left_embedding", "right_embedding", "pose", "hand_present", "label", "length", "video", "split")


def _shared_fields(sequence_length: int, pose_dim: int) -> dict:
    """The fields of both files: ``x_dyn``, the hands found and the per-video columns."""
    T = int(sequence_length)
    return {
        "pose": ((T, pose_dim), "f4"),
        "hand_present": ((T, 2), "u1"),
        "label": ((), "i4"),
        "length": ((), "i2"),
        "video": ((), "str"),
        "split": ((), "str"),
        "fps": ((), "f4"),
    }


def features_schema(sequence_length: int, size: int, pose_dim: int = POSE_DIM, static_labels: bool = False,
                    crop_encoding: str = "lzf", jpeg_quality: int = DEFAULT_JPEG_QUALITY) -> dict:
    """``{name: (per-sample shape, dtype)}`` of a features file (``"str"`` for strings).

    ``crop_encoding`` ``"jpeg"`` / ``"png"`` stores each crop as an image
    (:mod:`stadnet_keras.data.crops_codec`; dtype ``"jpeg:<quality>"`` / ``"png"``).
    """
    T, S = int(sequence_length), int(size)
    crops = crop_dtype(crop_encoding, jpeg_quality)
    schema = {"left": ((T, S, S, 3), crops), "right": ((T, S, S, 3), crops), **_shared_fields(T, pose_dim)}
    if static_labels:
        schema["static_left"] = ((T,), "i2")
        schema["static_right"] = ((T,), "i2")
    return schema


def embeddings_schema(
    sequence_length: int, embedding_dim: int = EMBEDDING_DIM, num_static: int = len(STATIC_CLASS_NAMES),
    pose_dim: int = POSE_DIM, static_labels: bool = False,
) -> dict:
    """``{name: (per-sample shape, dtype)}`` of an embeddings file.

    ``static_labels=True`` adds the per-frame static labels copied from the features file
    as ``static_left_label`` / ``static_right_label`` (``static_left`` / ``static_right``
    hold the detector's probabilities here).
    """
    T = int(sequence_length)
    schema = {
        "left_embedding": ((T, embedding_dim), "f2"),
        "right_embedding": ((T, embedding_dim), "f2"),
        "static_left": ((T, num_static), "f2"),
        "static_right": ((T, num_static), "f2"),
        **_shared_fields(T, pose_dim),
    }
    if static_labels:
        schema["static_left_label"] = ((T,), "i2")
        schema["static_right_label"] = ((T,), "i2")
    return schema


class PoseStatistics:
    """Streaming mean / std (float64 sums) of pose frames.

    ``add(pose (T, D), mask (T,))`` accumulates the masked frames; ``result()`` returns
    ``(mean, std)`` float32 with ``std = 1`` where the variance is (numerically) zero.
    The sums run in sample order, so the same samples in the same order give the same
    bits whatever wrote the file.
    """

    def __init__(self, dim: int = POSE_DIM):
        self.count = 0
        self.total = np.zeros(dim, np.float64)
        self.squares = np.zeros(dim, np.float64)

    def add(self, pose, mask) -> None:
        frames = np.asarray(pose, np.float64)[np.asarray(mask, bool)]
        self.count += frames.shape[0]
        self.total += frames.sum(axis=0)
        self.squares += np.square(frames).sum(axis=0)

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        if self.count == 0:
            return np.zeros_like(self.total, np.float32), np.ones_like(self.total, np.float32)
        mean = self.total / self.count
        variance = np.maximum(self.squares / self.count - np.square(mean), 0.0)
        std = np.sqrt(variance)
        std = np.where(std > 1e-6 * np.maximum(1.0, np.abs(mean)), std, 1.0)
        return mean.astype(np.float32), std.astype(np.float32)


# --------------------------------------------------------------------------- attributes
_JSON_ATTRIBUTES = ("config", "class_names", "static_class_names", "static_label_class_names")


def encode_attribute(key: str, value):
    """An attribute as it is stored: ``pose_mean`` / ``pose_std`` float32 arrays, lists and dicts as JSON."""
    if key in ("pose_mean", "pose_std"):
        return np.asarray(value, np.float32)
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=isinstance(value, dict))
    return value


def decode_attributes(raw) -> dict:
    """File attributes as Python values (JSON attributes parsed, NumPy scalars unwrapped)."""
    result = {}
    for key, value in raw.items():
        if isinstance(value, bytes):
            value = value.decode("utf-8")
        if key in _JSON_ATTRIBUTES and isinstance(value, str):
            value = json.loads(value)
        elif isinstance(value, np.generic):
            value = value.item()
        elif isinstance(value, np.ndarray) and key not in ("pose_mean", "pose_std"):
            value = value.tolist()
        result[key] = value
    return result


def provenance_attributes(dataset: str = "custom", synthetic: bool = False, split_scheme: str = "official") -> dict:
    """The ``dataset`` / ``synthetic`` / ``split_scheme`` attributes, checked.

    Raises:
        ValueError: ``dataset`` is not one of :data:`DATASETS` or ``split_scheme`` is empty.
    """
    if dataset not in DATASETS:
        raise ValueError(f"`dataset` must be one of {', '.join(DATASETS)}. Received: dataset={dataset!r}")
    if not isinstance(split_scheme, str) or not split_scheme:
        raise ValueError(f"`split_scheme` must name how the splits were made (e.g. official, paper). Received: {split_scheme!r}")
    return {"dataset": str(dataset), "synthetic": bool(synthetic), "split_scheme": split_scheme}


def base_attributes(
    kind: str,
    sequence_length: int,
    size: int,
    layout: str,
    class_names: Sequence[str],
    config: Mapping | None = None,
    fps: float = 0.0,
    static_class_names: Sequence[str] = STATIC_CLASS_NAMES,
    dataset: str = "custom",
    synthetic: bool = False,
    split_scheme: str = "official",
) -> dict:
    """The attribute set shared by features and embeddings files (provenance included)."""
    from stadnet_keras import __version__

    return {
        "kind": kind,
        "format_version": FORMAT_VERSION,
        "version": __version__,
        "fps": float(fps),
        "T": int(sequence_length),
        "S": int(size),
        "crop_size": int(size),
        "layout": str(layout),
        **provenance_attributes(dataset, synthetic, split_scheme),
        "config": dict(config or {}),
        "class_names": [str(name) for name in class_names],
        "static_class_names": [str(name) for name in static_class_names],
    }


def provenance(attrs: Mapping, path="the file", kind: str | None = None) -> dict:
    """How a file was made: its :data:`PROVENANCE` attributes (plus ``detector`` and
    ``source_features`` for an embeddings file).

    Args:
        attrs: decoded attributes (:func:`read_attributes`).
        path: the file, for the error message.
        kind: the kind expected (default: the file's ``kind``).

    Returns:
        ``{"dataset": str, "synthetic": bool, "split_scheme": str, "crop_size": int,
        "layout": str, "version": str}`` (+ ``detector``, ``source_features``).

    Raises:
        ValueError: the file predates provenance (an older ``format_version``): one line
            naming the command that rewrites it.
    """
    kind = kind or attrs.get("kind") or "features"
    version = attrs.get("format_version")
    names = PROVENANCE + (EMBEDDINGS_PROVENANCE if kind == "embeddings" else ())
    missing = [name for name in names if name not in attrs]
    if version != FORMAT_VERSION or missing:
        raise ValueError(
            f"{path}: written by an older stadnet-keras (format_version {version}, no provenance attributes "
            f"{', '.join(missing) or 'of this version'}); re-run `{WRITTEN_BY.get(kind, 'the command that wrote it')}` "
            f"to rewrite it. Received: format_version={version}"
        )
    result = {name: attrs[name] for name in names}
    result["synthetic"] = bool(result["synthetic"])
    result["crop_size"] = int(result["crop_size"])
    return result


def embeddings_layout(
    path,
    features_attrs: Mapping,
    embedding_dim: int = EMBEDDING_DIM,
    num_static: int | None = None,
    config: Mapping | None = None,
    *,
    static_class_names: Sequence[str] | None = None,
    detector: str = "",
    source_features: str = "",
    static_labels: bool = False,
) -> tuple[dict, dict]:
    """``(schema, attributes)`` of an embeddings file, as :func:`embeddings_writer` writes it (same arguments).

    ``stadnet prepare --embed`` writes its store with them, so its output is the file
    ``stadnet embed`` would have written.
    """
    origin = provenance(features_attrs, features_attrs.get("source_features") or "the features file", kind="features")
    feature_names = list(features_attrs.get("static_class_names") or STATIC_CLASS_NAMES)
    if static_class_names is None:
        static_class_names = feature_names if num_static in (None, len(feature_names)) else [str(i) for i in range(int(num_static))]
    static_class_names = [str(name) for name in static_class_names]
    num_static = len(static_class_names) if num_static is None else int(num_static)
    if num_static != len(static_class_names):
        raise ValueError(f"{path}: {num_static} static classes but {len(static_class_names)} names. Received: {static_class_names}")
    merged_config = dict(features_attrs.get("config") or {})
    if config:
        merged_config["embed"] = dict(config)
    attrs = base_attributes(
        "embeddings", features_attrs["T"], features_attrs["S"], origin["layout"], features_attrs["class_names"],
        merged_config, features_attrs.get("fps", 0.0), static_class_names,
        dataset=origin["dataset"], synthetic=origin["synthetic"], split_scheme=origin["split_scheme"],
    )
    for key in ("pose_mean", "pose_std", "pose_stats_split"):
        if key in features_attrs:
            attrs[key] = features_attrs[key]
    attrs.update(embedding_dim=int(embedding_dim), num_static=num_static, detector=str(detector),
                 source_features=str(source_features))
    if static_labels:
        attrs["static_label_class_names"] = feature_names
    pose_dim = int(np.size(features_attrs["pose_mean"])) if "pose_mean" in features_attrs else POSE_DIM
    schema = embeddings_schema(features_attrs["T"], embedding_dim, num_static, pose_dim, static_labels=static_labels)
    return schema, attrs


def check_labels(labels, num_classes: int, path="the file") -> None:
    """Every label must be ``-1`` (unknown) or a class index ``0..num_classes - 1``.

    Args:
        labels: ``(N,)`` integer labels of a file.
        num_classes: the length of its ``class_names`` (0: no names, only ``>= -1`` is checked).
        path: the file, for the message.

    Raises:
        ValueError: one line naming the file, the first bad sample, its label and the class count.

    Example:
    >>> check_labels([0, 2, -1], 3)
    >>> check_labels([0, 3, 5], 3, "embeddings.h5")
    Traceback (most recent call last):
    ...
    ValueError: embeddings.h5: sample 1 has label 3, but labels must be -1 (unknown) or 0..2 (the 3 class_names); 2 of 3 samples are out of range. Received: label 3
    """
    labels = np.asarray(labels, np.int64).reshape(-1)
    bad = labels < -1
    if num_classes > 0:
        bad |= labels >= int(num_classes)
    if not bad.any():
        return
    first = int(np.flatnonzero(bad)[0])
    allowed = f"0..{int(num_classes) - 1} (the {int(num_classes)} class_names)" if num_classes > 0 else "0 or more"
    raise ValueError(
        f"{path}: sample {first} has label {int(labels[first])}, but labels must be -1 (unknown) or {allowed}; "
        f"{int(bad.sum())} of {labels.size} samples are out of range. Received: label {int(labels[first])}"
    )
