"""The writer of features and embeddings files: atomic, chunked, optionally resumable.

:class:`SampleFileWriter` writes a schema (:mod:`stadnet_keras.data.hdf5_schema`) of
per-sample datasets into a temporary file beside the destination and renames it when
closed without error (:mod:`stadnet_keras.io`); a *resumable* writer writes
``OUT.partial`` instead, records the samples done, keeps the partial file when
interrupted and continues it when opened again. :func:`features_writer` and
:func:`embeddings_writer` give it each kind's schema and attributes. Files are opened
through :func:`stadnet_keras.data.hdf5.open_hdf5`; every name is importable from
:mod:`stadnet_keras.data.hdf5`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from stadnet_keras.data.crops_codec import create_crop_dataset, dataset_shape, encode_crops, parse_crop_dtype
from stadnet_keras.data.hdf5 import open_hdf5
from stadnet_keras.data.hdf5_schema import (
    EMBEDDING_DIM, PoseStatistics, base_attributes, embeddings_layout, encode_attribute, features_schema,
)
from stadnet_keras.data.records import STATIC_CLASS_NAMES
from stadnet_keras.data.sequences import valid_mask
from stadnet_keras.io import partial_path, publish, temporary_beside
from stadnet_keras.parameters import SEQUENCE_LENGTH

#: Per-frame arrays get one chunk per sample; those of at least this many bytes are also compressed.
_BIG = 4096
#: Integer label datasets start at -1 (unknown) instead of 0.
_LABEL_DATASETS = ("label", "static_left", "static_right", "static_left_label", "static_right_label")


def _same_attribute(stored, value) -> bool:
    if isinstance(stored, bytes):
        stored = stored.decode("utf-8")
    if isinstance(stored, np.ndarray) or isinstance(value, np.ndarray):
        return np.array_equal(np.asarray(stored), np.asarray(value))
    return stored == value


class SampleFileWriter:
    """Write a schema of per-sample datasets into an HDF5 file, atomically.

    Args:
        path: destination; written as a temporary file in the same folder, renamed on
            :meth:`close` (or leaving the ``with`` block) without error, deleted otherwise.
        schema: ``{name: (per-sample shape, dtype)}`` (see :func:`features_schema`).
        num_samples: ``N``.
        attrs: file attributes; lists / dicts are stored as JSON strings, arrays as is.
        compression: ``"lzf"`` (default), ``"gzip"`` or ``None`` for the large arrays.
        resumable: write ``OUT.partial`` (:func:`~stadnet_keras.io.partial_path`) and record in its ``done``
            attribute how many leading samples are written (after every
            :meth:`write_block`); an error or :meth:`suspend` keeps the partial file, and
            a new writer on the same path continues it (:attr:`done`).
        identity: with ``resumable``, the attributes that must equal the partial file's
            for it to be continued (e.g. the source file and the model that computed it).

    Example:
    >>> schema = features_schema(40, 75)
    >>> with SampleFileWriter("features.h5", schema, 2, attrs={"kind": "features"}) as writer:  # doctest: +SKIP
    ...     writer.write(0, pose=..., left=..., ...)
    """

    def __init__(self, path, schema: Mapping, num_samples: int, attrs: Mapping | None = None, compression="lzf",
                 resumable: bool = False, identity: Sequence[str] = ()):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.schema = dict(schema)
        self.num_samples = int(num_samples)
        self.resumable = bool(resumable)
        self.written = np.zeros(self.num_samples, bool)
        attrs = dict(attrs or {})
        if self.resumable:
            self.temporary = partial_path(self.path)
            if self.temporary.exists():
                self.file = open_hdf5(self.temporary, "r+", what="unfinished file")
                self._check_partial(attrs, identity)
                self.written[: int(self.file.attrs["done"])] = True
                return
        else:
            self.temporary = temporary_beside(self.path)
        self.file = open_hdf5(self.temporary, "w")
        self._create_datasets(compression)
        for key, value in attrs.items():
            self.set_attr(key, value)
        if self.resumable:
            self.file.attrs["done"] = 0
            self.file.attrs["complete"] = False
            self.file.flush()

    def _create_datasets(self, compression) -> None:
        """Create every dataset of the schema: the one place the datasets of these files are made.

        Per-frame arrays get one chunk per sample (those of at least 4 KiB compressed),
        small per-video columns chunks of up to 64 KiB, label datasets the fill value -1.
        """
        import h5py

        for name, (shape, dtype) in self.schema.items():
            full = (self.num_samples,) + tuple(shape)
            if dtype == "str":
                self.file.create_dataset(name, shape=full, dtype=h5py.string_dtype("utf-8"))
                continue
            if parse_crop_dtype(dtype) is not None:  # one JPEG / PNG per crop (crops_codec)
                create_crop_dataset(self.file, name, self.num_samples, shape, dtype)
                continue
            nbytes = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
            per_chunk = 1 if len(shape) else max(1, min(self.num_samples, 65536 // max(nbytes, 1)))
            chunks = (max(1, min(per_chunk, self.num_samples)),) + tuple(shape) if self.num_samples else None
            self.file.create_dataset(
                name,
                shape=full,
                dtype=dtype,
                chunks=chunks,
                compression=compression if nbytes >= _BIG and self.num_samples else None,
                fillvalue=-1 if name in _LABEL_DATASETS and dtype.startswith("i") else 0,
            )

    def _check_partial(self, attrs: Mapping, identity: Sequence[str]) -> None:
        """A partial file continues only with the same schema, size and identity attributes."""
        problem = None
        for name, (shape, _dtype) in self.schema.items():
            expected = (self.num_samples,) + tuple(shape)
            found = dataset_shape(self.file[name]) if name in self.file else None
            if found != expected:
                problem = f"dataset {name!r} of shape {found}, expected {expected}"
                break
        if problem is None and "done" not in self.file.attrs:
            problem = "no 'done' attribute"
        for key in identity if problem is None else ():
            stored = self.file.attrs.get(key)
            if not _same_attribute(stored, encode_attribute(key, attrs.get(key))):
                problem = f"{key}={stored!r}, not {attrs.get(key)!r}"
                break
        if problem is not None:
            self.file.close()
            raise ValueError(
                f"{self.temporary}: this unfinished file was started with other inputs; delete it (or rerun with "
                f"--overwrite) to start again. Received: {problem}"
            )

    @property
    def done(self) -> int:
        """Leading samples written (where a resumed writer continues)."""
        missing = np.flatnonzero(~self.written)
        return int(missing[0]) if missing.size else self.num_samples

    def set_attr(self, key: str, value) -> None:
        """Set a file attribute: ``pose_mean`` / ``pose_std`` as float32 arrays, lists and dicts as JSON."""
        if value is None:
            return
        self.file.attrs[key] = encode_attribute(key, value)

    def write(self, index: int, **sample) -> None:
        """Write sample ``index``; every schema field must be given (extra keys are an error)."""
        self.write_block(index, **{name: [value] if self.schema.get(name, ((), ""))[1] == "str" else np.asarray(value)[None]
                                   for name, value in sample.items()})

    def write_block(self, start: int, **samples) -> None:
        """Write the samples ``start, start + 1, …`` at once (``(n, …)`` per schema field)."""
        start = int(start)
        missing = sorted(set(self.schema) - set(samples))
        extra = sorted(set(samples) - set(self.schema))
        if missing or extra:
            raise ValueError(f"{self.path}: sample {start} must give exactly {sorted(self.schema)}. Received: missing {missing}, extra {extra}")
        count = len(next(iter(samples.values())))
        stop = start + count
        if not 0 <= start < stop <= self.num_samples:
            raise ValueError(f"{self.path}: sample indices must be in 0..{self.num_samples - 1}. Received: {start}..{stop - 1}")
        for name, value in samples.items():
            shape, dtype = self.schema[name]
            if dtype == "str":
                values = [str(item) for item in value]
                if len(values) != count:
                    raise ValueError(f"{self.path}: samples {start}..{stop - 1} field {name!r} must give {count} strings. Received: {len(values)}")
                self.file[name][start:stop] = np.array(values, dtype=object)
                continue
            array = np.asarray(value)
            if array.shape != (count,) + tuple(shape):
                raise ValueError(
                    f"{self.path}: sample {start} field {name!r} must have shape {tuple(shape)} per sample "
                    f"({count} samples). Received: {array.shape}"
                )
            encoded = parse_crop_dtype(dtype)
            if encoded is not None:
                self.file[name][start:stop] = encode_crops(array.astype(np.uint8, copy=False), *encoded)
            else:
                self.file[name][start:stop] = array.astype(dtype, copy=False)
        self.written[start:stop] = True
        if self.resumable:
            self.file.attrs["done"] = self.done
            self.file.flush()

    def compute_pose_statistics(self, train_split: str = "train") -> tuple[np.ndarray, np.ndarray, str]:
        """``(pose_mean, pose_std, split used)`` over the valid frames of ``train_split`` (else all)."""
        sequence_length = self.file["pose"].shape[1]
        splits = self.file["split"].asstr()[...] if self.num_samples else np.zeros(0, str)
        lengths = self.file["length"][...]
        chosen = np.flatnonzero(splits == train_split)
        used = train_split
        if chosen.size == 0:
            chosen, used = np.arange(self.num_samples), "all"
        statistics = PoseStatistics(self.file["pose"].shape[2])
        masks = valid_mask(lengths, sequence_length) if self.num_samples else np.zeros((0, sequence_length), bool)
        for index in chosen:
            statistics.add(self.file["pose"][index], masks[index])
        mean, std = statistics.result()
        return mean, std, used

    def close(self, pose_statistics: bool | tuple = True) -> Path:
        """Finish the file: check every sample was written, set ``pose_mean`` / ``pose_std``, rename.

        Args:
            pose_statistics: ``True`` computes them from the written ``pose`` (train
                split, valid frames); a ``(mean, std)`` pair stores those; ``False``
                leaves the attributes as set by the caller.
        """
        try:
            if not self.written.all():
                missing = np.flatnonzero(~self.written)
                raise ValueError(f"{self.path}: samples {missing[:10].tolist()} were never written. Received: {int(self.written.sum())} of {self.num_samples}")
            if pose_statistics is True and "pose" in self.file:
                mean, std, used = self.compute_pose_statistics()
                self.file.attrs["pose_mean"] = mean
                self.file.attrs["pose_std"] = std
                self.file.attrs["pose_stats_split"] = used
            elif isinstance(pose_statistics, tuple):
                self.file.attrs["pose_mean"] = np.asarray(pose_statistics[0], np.float32)
                self.file.attrs["pose_std"] = np.asarray(pose_statistics[1], np.float32)
            if self.resumable:
                self.file.attrs["complete"] = True
            self.file.close()
            publish(self.temporary, self.path)
        except BaseException:
            self.abort()
            raise
        return self.path

    def suspend(self) -> Path:
        """Close a resumable writer before the end, keeping ``OUT.partial``; returns its path."""
        try:
            self.file.close()
        except Exception:
            pass
        return self.temporary

    def abort(self) -> None:
        """Close after an error: a resumable writer keeps its partial file, others delete theirs."""
        if self.resumable:
            self.suspend()
        else:
            self.discard()

    def discard(self) -> None:
        """Close and delete the temporary (or partial) file."""
        self.suspend()
        if os.path.exists(self.temporary):
            os.unlink(self.temporary)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        if kind is None:
            self.close()
        else:
            self.abort()
        return False


def features_writer(
    path,
    num_samples: int,
    size: int,
    class_names: Sequence[str],
    layout: str = "paper",
    sequence_length: int = SEQUENCE_LENGTH,
    config: Mapping | None = None,
    fps: float = 0.0,
    static_labels: bool = False,
    compression="lzf",
    dataset: str = "custom",
    synthetic: bool = False,
    split_scheme: str = "official",
    static_class_names: Sequence[str] = STATIC_CLASS_NAMES,
) -> SampleFileWriter:
    """A :class:`SampleFileWriter` for a features file (schema and attributes of the module docstring).

    ``dataset``, ``synthetic`` and ``split_scheme`` are the provenance attributes (see
    :func:`provenance_attributes`); ``stadnet prepare`` sets them from its data source.
    ``static_class_names`` name the values of the optional per-frame static labels.
    """
    attrs = base_attributes("features", sequence_length, size, layout, class_names, config, fps, static_class_names,
                            dataset=dataset, synthetic=synthetic, split_scheme=split_scheme)
    return SampleFileWriter(path, features_schema(sequence_length, size, static_labels=static_labels), num_samples, attrs, compression)


#: Attributes a partial embeddings file must share with the new run to be continued.
_EMBEDDINGS_IDENTITY = ("format_version", "source_features", "detector", "T", "S", "embedding_dim", "num_static")


def embeddings_writer(
    path,
    num_samples: int,
    features_attrs: Mapping,
    embedding_dim: int = EMBEDDING_DIM,
    num_static: int | None = None,
    config: Mapping | None = None,
    compression=None,
    *,
    static_class_names: Sequence[str] | None = None,
    detector: str = "",
    source_features: str = "",
    static_labels: bool = False,
    resumable: bool = False,
) -> SampleFileWriter:
    """The writer of embeddings files (``stadnet embed`` writes through it): attributes follow a features file's.

    Args:
        path: destination.
        num_samples: ``N``.
        features_attrs: :func:`read_attributes` of the features file (``T``, ``S``,
            ``layout``, ``fps``, ``class_names``, ``pose_mean``, ``pose_std`` and the
            provenance are copied; a file without provenance is rejected).
        embedding_dim: width of the embeddings (1024).
        num_static: number of static classes (default: ``len(static_class_names)``).
        config: extra configuration recorded under ``config["embed"]``.
        compression: compression of the large arrays (default none: float16 embeddings
            hardly compress).
        static_class_names: names of the ``static_left`` / ``static_right`` probability
            columns (the detector's classes; default: the features file's names).
        detector: the static detector file (provenance; ``""`` when there is none).
        source_features: the features file (provenance; ``""`` when there is none).
        static_labels: also store the features file's per-frame static labels
            (``static_left_label`` / ``static_right_label``, names in
            ``static_label_class_names``).
        resumable: write ``OUT.partial`` and continue an earlier one (same
            ``source_features``, ``detector`` and shapes), see :class:`SampleFileWriter`.

    Close it with ``close(pose_statistics=False)`` to keep the copied ``pose_mean`` / ``pose_std``.

    Example:
    >>> attrs = read_attributes("features.h5")  # doctest: +SKIP
    >>> writer = embeddings_writer("embeddings.h5", 10, attrs, embedding_dim=1024, detector="static.keras")  # doctest: +SKIP
    """
    schema, attrs = embeddings_layout(path, features_attrs, embedding_dim, num_static, config,
                                      static_class_names=static_class_names, detector=detector,
                                      source_features=source_features, static_labels=static_labels)
    return SampleFileWriter(path, schema, num_samples, attrs=attrs, compression=compression, resumable=resumable,
                            identity=_EMBEDDINGS_IDENTITY)
