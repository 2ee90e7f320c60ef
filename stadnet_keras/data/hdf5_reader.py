"""The reader of features and embeddings files: lazy, one sample or one batch at a time, checked.

:class:`SampleFile` reads a file written by :mod:`stadnet_keras.data.hdf5_writer`;
:func:`check_file` checks one against its schema and provenance
(:mod:`stadnet_keras.data.hdf5_schema`). Files are opened through
:func:`stadnet_keras.data.hdf5.open_hdf5`, and an unreadable dataset is a one-line error
naming the file and the samples (:func:`~stadnet_keras.data.hdf5.read_errors`); every
name is importable from :mod:`stadnet_keras.data.hdf5`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from stadnet_keras.data.crops_codec import crop_dataset
from stadnet_keras.data.hdf5 import open_hdf5, read_errors
from stadnet_keras.data.hdf5_schema import (
    REQUIRED_EMBEDDINGS, REQUIRED_FEATURES, check_labels, decode_attributes, provenance,
)

def read_attributes(path) -> dict:
    """The decoded attributes of a features or embeddings file."""
    with open_hdf5(path) as handle:
        return decode_attributes(handle.attrs)


def read_all(path) -> dict:
    """Every dataset and the attributes of a (small) file, for tests and inspection."""
    with open_hdf5(path) as handle:
        data = {}
        for name in handle:
            dataset = crop_dataset(handle, name)  # encoded crops decoded
            data[name] = dataset.asstr()[...] if dataset.dtype.kind == "O" else dataset[...]
        data["attrs"] = decode_attributes(handle.attrs)
    return data


_PER_FRAME = ("pose", "left", "right", "hand_present", "left_embedding", "right_embedding")


def check_file(path, kind: str | None = None) -> dict:
    """Check a features / embeddings file against the schema and its provenance; return its attributes.

    Raises ``ValueError`` naming the file and the first problem found (a file of an
    older format names the command that rewrites it).
    """
    path = Path(path)
    with open_hdf5(path, what=f"{kind} file" if kind else "HDF5 file") as handle:
        attrs = decode_attributes(handle.attrs)
        file_kind = attrs.get("kind")
        if kind is not None and file_kind != kind:
            raise ValueError(f"{path}: expected a {kind} file. Received: kind={file_kind!r}")
        required = REQUIRED_EMBEDDINGS if file_kind == "embeddings" else REQUIRED_FEATURES
        missing = [name for name in required if name not in handle]
        if missing:
            raise ValueError(f"{path}: missing datasets {missing}. Received: {sorted(handle.keys())}")
        provenance(attrs, path, kind=file_kind)
        count = handle["label"].shape[0]
        T = int(attrs.get("T", handle["pose"].shape[1]))
        for name in required:
            shape = handle[name].shape
            if shape[0] != count or (name in _PER_FRAME and shape[1] != T):
                raise ValueError(f"{path}: dataset {name!r} must have {count} samples of {T} frames. Received: shape {shape}")
        for key in ("pose_mean", "pose_std", "class_names", "T"):
            if key not in attrs:
                raise ValueError(f"{path}: missing attribute {key!r}. Received: {sorted(attrs)}")
        with read_errors(path, "label", "every sample"):
            labels = handle["label"][...]
        check_labels(labels, len(attrs["class_names"] or []), path)
        return attrs


def _column(name: str, doc: str) -> property:
    return property(lambda self: self.column(name), doc=doc)


class SampleFile:
    """The reader of features and embeddings files: lazy, one sample or one batch at a time.

    Small per-video fields (``label``, ``split``, ``length``, ``video``) are read once;
    large ones are read one sample at a time with :meth:`read`, or a batch of rows with
    :meth:`read_rows`. Each process (or reader) should use its own instance: h5py
    handles are not shared across processes.

    Args:
        path: the HDF5 file.
        kind: ``"features"`` / ``"embeddings"``: check the file with :func:`check_file`
            when it is opened (schema, provenance); ``None`` opens it as it is.

    Example:
    >>> with SampleFile("embeddings.h5", kind="embeddings") as data:  # doctest: +SKIP
    ...     rows = data.indices(split="test")
    ...     batch = data.read_rows(rows[:8], ("left_embedding", "pose"))
    """

    def __init__(self, path, kind: str | None = None):
        self.path = Path(path)
        self.kind = kind
        self._handle = None
        self._cache: dict[str, np.ndarray] = {}

    @property
    def handle(self):
        if self._handle is None:
            if self.kind is not None:
                self._cache["attrs"] = check_file(self.path, kind=self.kind)
            self._handle = open_hdf5(self.path, what=f"{self.kind} file" if self.kind else "HDF5 file")
        return self._handle

    @property
    def attrs(self) -> dict:
        if "attrs" not in self._cache:
            self._cache["attrs"] = decode_attributes(self.handle.attrs)
        return self._cache["attrs"]

    def provenance(self) -> dict:
        """:func:`provenance` of the file."""
        return provenance(self.attrs, self.path)

    def column(self, name: str) -> np.ndarray:
        """A whole small per-video dataset (``label``, ``length``, ``split``, ``video``, ``fps``)."""
        if name not in self._cache:
            dataset = self.handle[name]
            with read_errors(self.path, name, "every sample"):
                self._cache[name] = dataset.asstr()[...] if dataset.dtype.kind == "O" else dataset[...]
        return self._cache[name]

    labels = _column("label", "``(N,)`` 0-based labels, -1 unknown.")
    splits = _column("split", "``(N,)`` split names.")
    lengths = _column("length", "``(N,)`` original frame counts.")
    videos = _column("video", "``(N,)`` video paths.")

    def __len__(self) -> int:
        return int(self.handle["label"].shape[0])

    def __contains__(self, name) -> bool:
        return name in self.handle

    def sample_shape(self, name: str) -> tuple:
        """Per-sample shape of dataset ``name`` (e.g. ``(T, 1024)`` of ``left_embedding``)."""
        return tuple(self.handle[name].shape[1:])

    def indices(self, split=None, classes: Sequence[int] | None = None, labelled_only: bool = False) -> np.ndarray:
        """Sorted sample indices of ``split`` (a name, a list of names, or ``None`` for all)
        whose label is in ``classes`` (``None``: any), labelled ones only if asked."""
        labels = self.labels.astype(np.int64)
        keep = np.ones(len(labels), bool)
        if split is not None:
            keep &= np.isin(self.splits, [split] if isinstance(split, str) else [str(item) for item in split])
        if classes is not None:
            keep &= np.isin(labels, np.asarray(list(classes), np.int64))
        if labelled_only:
            keep &= labels >= 0
        return np.flatnonzero(keep)

    def read(self, index: int, fields: Iterable[str]) -> dict[str, np.ndarray]:
        """``{field: array}`` of sample ``index``."""
        result = {}
        for name in fields:
            dataset = crop_dataset(self.handle, name)  # encoded crops decoded
            with read_errors(self.path, name, f"sample {int(index)}"):
                value = dataset[int(index)]
            if isinstance(value, bytes):
                value = value.decode("utf-8")
            result[name] = value
        return result

    def read_rows(self, indices, fields: Iterable[str]) -> dict[str, np.ndarray]:
        """``{field: (len(indices), ...) array}`` of the samples ``indices`` (sorted, ascending).

        Contiguous or nearly contiguous rows are read as one slice; strings are decoded.

        Raises:
            ValueError: a field is not a dataset of the file.
        """
        indices = np.asarray(indices, np.int64)
        result = {}
        for name in fields:
            if name not in self.handle:
                raise ValueError(f"{self.path}: no dataset {name!r}. Received: datasets {sorted(self.handle.keys())}")
            dataset = crop_dataset(self.handle, name)  # encoded crops decoded, only the rows asked for
            if dataset.dtype.kind == "O":
                dataset = dataset.asstr()
            if indices.size == 0:
                result[name] = np.asarray(dataset[0:0])
                continue
            start, stop = int(indices[0]), int(indices[-1]) + 1
            with read_errors(self.path, name, f"samples {start}..{stop - 1}"):
                if stop - start == indices.size:
                    result[name] = np.asarray(dataset[start:stop])
                elif stop - start <= 4 * indices.size:
                    result[name] = np.asarray(dataset[start:stop])[indices - start]
                else:
                    result[name] = np.asarray(dataset[indices.tolist()])
        return result

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
