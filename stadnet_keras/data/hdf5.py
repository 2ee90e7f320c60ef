"""Features and embeddings HDF5 files: schema, provenance, atomic chunked writers, lazy reader.

Features file (``stadnet prepare``), ``N`` videos, ``T`` frames (40), crop side ``S``:

=================  ====================  =====  ==========================================
dataset            shape                 dtype  meaning
=================  ====================  =====  ==========================================
``pose``           ``(N, T, 129)``       f4     ``x_dyn`` per frame (raw, not z-scored)
``left``           ``(N, T, S, S, 3)``   u1     left-hand crops (zeros when absent / padding)
``right``          ``(N, T, S, S, 3)``   u1     right-hand crops
``hand_present``   ``(N, T, 2)``         u1     ``[left, right]`` hand found in the frame
``label``          ``(N,)``              i4     0-based class, ``-1`` unknown
``length``         ``(N,)``              i2     original number of frames (before pad / trim)
``video``          ``(N,)``              str    video path relative to the data-set root
``split``          ``(N,)``              str    ``train`` / ``valid`` / ``test`` / …
``fps``            ``(N,)``              f4     frame rate of each video
``static_left``,   ``(N, T)``            i2     optional per-frame static labels (index in
``static_right``                                ``static_class_names``; ``-1`` unknown / padding)
=================  ====================  =====  ==========================================

Embeddings file (``stadnet embed``, written by :func:`embeddings_writer` only):
``left_embedding``, ``right_embedding`` ``(N, T, E)`` f2, ``static_left``,
``static_right`` ``(N, T, n_static)`` f2 (the detector's class probabilities), plus
``pose``, ``label``, ``length``, ``video``, ``split``, ``hand_present``, ``fps`` as
above, and ``static_left_label``, ``static_right_label`` ``(N, T)`` i2 when the features
file has per-frame static labels (indices in ``static_label_class_names``).

Attributes of both: ``kind`` (``"features"`` / ``"embeddings"``), ``format_version``
(:data:`FORMAT_VERSION`), ``fps`` (median over videos), ``T``, ``S``, ``config``
(JSON: how the file was made), ``class_names`` (JSON list, index = label),
``static_class_names`` (JSON list), ``pose_mean``, ``pose_std`` (``(129,)`` f4:
statistics of the valid — non-padding — frames of the ``train`` split; every split when
there is no ``train`` sample, as named by ``pose_stats_split``; a constant feature gets
``std = 1``). Embeddings files add ``embedding_dim``, ``num_static`` and, while
``stadnet embed`` runs, ``done`` / ``complete``.

**Provenance** (:data:`PROVENANCE`): every file states how it was made, so no reader
guesses it from names or folders:

- ``dataset``: ``chalearn`` / ``praxis`` / ``custom`` (which paper table applies);
- ``synthetic``: the videos are the synthetic set of ``stadnet synth``;
- ``split_scheme``: how the ``split`` column was made (``official``: as the source
  lists it; ``paper``: the paper's random re-split);
- ``crop_size``: the hand crop side ``S``; ``layout``: the 97-d layout of ``pose``;
- ``version``: the package version that wrote the file;
- embeddings files also: ``detector`` (the static detector file) and
  ``source_features`` (the features file they were computed from).

A file of an older ``format_version`` (no provenance) is rejected by :func:`check_file`
and :func:`provenance` with a one-line error naming the command that rewrites it.

Per-sample arrays are chunked one sample per chunk (``lzf`` compressed by default), so
reading one video touches one chunk per dataset. Writers write to a temporary file in
the destination folder and rename it when closed without error; a *resumable* writer
(``stadnet embed``) writes ``OUT.partial`` instead, records the samples done, keeps the
partial file when interrupted and continues it when opened again.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from stadnet_keras.data.crops_codec import (
    DEFAULT_JPEG_QUALITY, create_crop_dataset, crop_dataset, crop_dtype, dataset_shape, encode_crops, parse_crop_dtype,
)
from stadnet_keras.data.records import STATIC_CLASS_NAMES
from stadnet_keras.data.sequences import SEQUENCE_LENGTH, valid_mask
from stadnet_keras.io import partial_path, publish, temporary_beside

#: 2: provenance attributes (``dataset``, ``synthetic``, ``split_scheme``, ``crop_size``, ...).
FORMAT_VERSION = 2
POSE_DIM = 129
EMBEDDING_DIM = 1024
#: Values of the ``dataset`` attribute (the paper tables of ``stadnet evaluate``).
DATASETS = ("chalearn", "praxis", "custom")
#: Provenance attributes of every file (embeddings files add :data:`EMBEDDINGS_PROVENANCE`).
PROVENANCE = ("dataset", "synthetic", "split_scheme", "crop_size", "layout", "version")
EMBEDDINGS_PROVENANCE = ("detector", "source_features")
#: The command that writes each kind of file (named in the errors about old files).
WRITTEN_BY = {"features": "stadnet prepare", "embeddings": "stadnet embed"}


def _h5py():
    import h5py

    return h5py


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


#: Per-frame arrays get one chunk per sample; those of at least this many bytes are also compressed.
_BIG = 4096
#: Integer label datasets start at -1 (unknown) instead of 0.
_LABEL_DATASETS = ("label", "static_left", "static_right", "static_left_label", "static_right_label")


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


def encode_attribute(key: str, value):
    """An attribute as it is stored: ``pose_mean`` / ``pose_std`` float32 arrays, lists and dicts as JSON."""
    if key in ("pose_mean", "pose_std"):
        return np.asarray(value, np.float32)
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=isinstance(value, dict))
    return value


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
        resumable: write ``OUT.partial`` (:func:`partial_path`) and record in its ``done``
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
        h5py = _h5py()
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
                self.file = h5py.File(self.temporary, "r+")
                self._check_partial(attrs, identity)
                self.written[: int(self.file.attrs["done"])] = True
                return
        else:
            self.temporary = temporary_beside(self.path)
        self.file = h5py.File(self.temporary, "w")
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
        for key, value in attrs.items():
            self.set_attr(key, value)
        if self.resumable:
            self.file.attrs["done"] = 0
            self.file.attrs["complete"] = False
            self.file.flush()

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


# --------------------------------------------------------------------------- reading
_JSON_ATTRIBUTES = ("config", "class_names", "static_class_names", "static_label_class_names")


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


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def open_hdf5(path, mode: str = "r", required: Sequence[str] | str = (), what: str = "HDF5 file"):
    """Open an HDF5 file for reading; every reader of features / embeddings files goes through it.

    A missing path, a file that is not HDF5, a truncated or corrupt one, and (with
    ``required``) one that lacks a dataset become one-line ``ValueError`` naming the file,
    instead of h5py's ``OSError`` / ``KeyError`` tracebacks.

    Args:
        path: the file.
        mode: h5py mode (``"r"`` or ``"r+"``).
        required: dataset names the file must hold, or ``"schema"``: those of its
            ``kind`` (:data:`REQUIRED_FEATURES` / :data:`REQUIRED_EMBEDDINGS`).
        what: what the file should be, for the messages (``"features file"``).

    Returns:
        The open ``h5py.File`` (close it, or use it in a ``with`` block).

    Raises:
        ValueError: ``{path}: ... is not a readable HDF5 file (truncated or corrupt?) ...
            Received: {h5py's reason}``, ``HDF5 file not found`` or ``missing datasets``.

    Example:
    >>> with open_hdf5("features.h5", required="schema", what="features file") as handle:  # doctest: +SKIP
    ...     labels = handle["label"][...]
    """
    path = Path(path)
    if not path.is_file():
        kind = "a folder" if path.is_dir() else "a path that does not exist"
        raise ValueError(f"{path}: {what} not found (expected an HDF5 file written by stadnet-keras). Received: {kind}")
    try:
        handle = _h5py().File(path, mode)
    except OSError as error:
        raise ValueError(
            f"{path}: this {what} is not a readable HDF5 file (truncated or corrupt? {path.stat().st_size} bytes); "
            f"write it again with the command that made it. Received: {_first_line(error)}"
        ) from None
    if required:
        if isinstance(required, str):
            kind = handle.attrs.get("kind")
            kind = kind.decode("utf-8") if isinstance(kind, bytes) else kind
            required = REQUIRED_EMBEDDINGS if kind == "embeddings" else REQUIRED_FEATURES
        missing = [name for name in required if name not in handle]
        if missing:
            present = sorted(handle.keys())
            handle.close()
            raise ValueError(f"{path}: this {what} lacks the datasets {missing} (truncated or written by another "
                             f"program?). Received: datasets {present}")
    return handle


def read_attributes(path) -> dict:
    """The decoded attributes of a features or embeddings file."""
    with open_hdf5(path) as handle:
        return decode_attributes(handle.attrs)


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


REQUIRED_FEATURES = ("pose", "left", "right", "hand_present", "label", "length", "video", "split")
REQUIRED_EMBEDDINGS = ("left_embedding", "right_embedding", "pose", "hand_present", "label", "length", "video", "split")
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
        with _readable(path, "label", "every sample"):
            labels = handle["label"][...]
        check_labels(labels, len(attrs["class_names"] or []), path)
        return attrs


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


@contextlib.contextmanager
def _readable(path, name: str, where: str):
    """Turn h5py's ``OSError`` while reading dataset ``name`` into one line naming the file and the rows."""
    try:
        yield
    except OSError as error:
        raise ValueError(f"{path}: dataset {name!r} ({where}) is not readable (truncated or corrupt file?); write it "
                         f"again with the command that made it. Received: {_first_line(error)}") from None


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
            with _readable(self.path, name, "every sample"):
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
            with _readable(self.path, name, f"sample {int(index)}"):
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
            with _readable(self.path, name, f"samples {start}..{stop - 1}"):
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


def read_all(path) -> dict:
    """Every dataset and the attributes of a (small) file, for tests and inspection."""
    with open_hdf5(path) as handle:
        data = {}
        for name in handle:
            dataset = crop_dataset(handle, name)  # encoded crops decoded
            data[name] = dataset.asstr()[...] if dataset.dtype.kind == "O" else dataset[...]
        data["attrs"] = decode_attributes(handle.attrs)
    return data
