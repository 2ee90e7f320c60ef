"""Features and embeddings HDF5 files: schema, atomic chunked writers, lazy readers.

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

Embeddings file (``stadnet embed``): ``left_embedding``, ``right_embedding``
``(N, T, 1024)`` f2, ``static_left``, ``static_right`` ``(N, T, n_static)`` f2 (class
probabilities), plus ``pose``, ``label``, ``length``, ``video``, ``split``,
``hand_present``, ``fps`` as above.

Attributes of both: ``kind`` (``"features"`` / ``"embeddings"``), ``format_version``,
``version`` (package), ``fps`` (median over videos), ``T``, ``S``, ``layout``, ``config``
(JSON), ``class_names`` (JSON list, index = label), ``static_class_names`` (JSON list),
``pose_mean``, ``pose_std`` (``(129,)`` f4: statistics of the valid — non-padding —
frames of the ``train`` split; every split when there is no ``train`` sample, as named by
``pose_stats_split``; a constant feature gets ``std = 1``).

Per-sample arrays are chunked one sample per chunk (``lzf`` compressed by default), so
reading one video touches one chunk per dataset. Writers write to a temporary file in
the destination folder and rename it when closed without error.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from stadnet_keras.data.records import STATIC_CLASS_NAMES
from stadnet_keras.data.sequences import SEQUENCE_LENGTH, valid_mask
from stadnet_keras.io import publish

FORMAT_VERSION = 1
POSE_DIM = 129
EMBEDDING_DIM = 1024


def _h5py():
    import h5py

    return h5py


def features_schema(sequence_length: int, size: int, pose_dim: int = POSE_DIM, static_labels: bool = False) -> dict:
    """``{name: (per-sample shape, dtype)}`` of a features file (``"str"`` for strings)."""
    T, S = int(sequence_length), int(size)
    schema = {
        "pose": ((T, pose_dim), "f4"),
        "left": ((T, S, S, 3), "u1"),
        "right": ((T, S, S, 3), "u1"),
        "hand_present": ((T, 2), "u1"),
        "label": ((), "i4"),
        "length": ((), "i2"),
        "video": ((), "str"),
        "split": ((), "str"),
        "fps": ((), "f4"),
    }
    if static_labels:
        schema["static_left"] = ((T,), "i2")
        schema["static_right"] = ((T,), "i2")
    return schema


def embeddings_schema(
    sequence_length: int, embedding_dim: int = EMBEDDING_DIM, num_static: int = len(STATIC_CLASS_NAMES), pose_dim: int = POSE_DIM
) -> dict:
    """``{name: (per-sample shape, dtype)}`` of an embeddings file."""
    T = int(sequence_length)
    return {
        "left_embedding": ((T, embedding_dim), "f2"),
        "right_embedding": ((T, embedding_dim), "f2"),
        "static_left": ((T, num_static), "f2"),
        "static_right": ((T, num_static), "f2"),
        "pose": ((T, pose_dim), "f4"),
        "hand_present": ((T, 2), "u1"),
        "label": ((), "i4"),
        "length": ((), "i2"),
        "video": ((), "str"),
        "split": ((), "str"),
        "fps": ((), "f4"),
    }


#: Per-frame arrays get one chunk per sample; those of at least this many bytes are also compressed.
_BIG = 4096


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


class SampleFileWriter:
    """Write a schema of per-sample datasets into an HDF5 file, atomically.

    Args:
        path: destination; written as a temporary file in the same folder, renamed on
            :meth:`close` (or leaving the ``with`` block) without error, deleted otherwise.
        schema: ``{name: (per-sample shape, dtype)}`` (see :func:`features_schema`).
        num_samples: ``N``.
        attrs: file attributes; lists / dicts are stored as JSON strings, arrays as is.
        compression: ``"lzf"`` (default), ``"gzip"`` or ``None`` for the large arrays.

    Example:
    >>> schema = features_schema(40, 75)
    >>> with SampleFileWriter("features.h5", schema, 2, attrs={"kind": "features"}) as writer:  # doctest: +SKIP
    ...     writer.write(0, pose=..., left=..., ...)
    """

    def __init__(self, path, schema: Mapping, num_samples: int, attrs: Mapping | None = None, compression="lzf"):
        h5py = _h5py()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.schema = dict(schema)
        self.num_samples = int(num_samples)
        handle, self.temporary = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".tmp")
        os.close(handle)
        self.file = h5py.File(self.temporary, "w")
        self.written = np.zeros(self.num_samples, bool)
        for name, (shape, dtype) in self.schema.items():
            full = (self.num_samples,) + tuple(shape)
            if dtype == "str":
                self.file.create_dataset(name, shape=full, dtype=h5py.string_dtype("utf-8"))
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
                fillvalue=-1 if name in ("label", "static_left", "static_right") and dtype.startswith("i") else 0,
            )
        for key, value in (attrs or {}).items():
            self.set_attr(key, value)

    def set_attr(self, key: str, value) -> None:
        """Set a file attribute: ``pose_mean`` / ``pose_std`` as float32 arrays, lists and dicts as JSON."""
        if value is None:
            return
        if key in ("pose_mean", "pose_std"):
            value = np.asarray(value, np.float32)
        elif isinstance(value, (dict, list, tuple)):
            value = json.dumps(value, sort_keys=isinstance(value, dict))
        self.file.attrs[key] = value

    def write(self, index: int, **sample) -> None:
        """Write sample ``index``; every schema field must be given (extra keys are an error)."""
        index = int(index)
        if not 0 <= index < self.num_samples:
            raise ValueError(f"{self.path}: sample index must be in 0..{self.num_samples - 1}. Received: {index}")
        missing = sorted(set(self.schema) - set(sample))
        extra = sorted(set(sample) - set(self.schema))
        if missing or extra:
            raise ValueError(f"{self.path}: sample {index} must give exactly {sorted(self.schema)}. Received: missing {missing}, extra {extra}")
        for name, value in sample.items():
            shape, dtype = self.schema[name]
            if dtype == "str":
                self.file[name][index] = str(value)
                continue
            array = np.asarray(value)
            if array.shape != tuple(shape):
                raise ValueError(f"{self.path}: sample {index} field {name!r} must have shape {tuple(shape)}. Received: {array.shape}")
            self.file[name][index] = array.astype(dtype, copy=False)
        self.written[index] = True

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
            self.file.close()
            publish(self.temporary, self.path)
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self) -> None:
        """Close and delete the temporary file."""
        try:
            self.file.close()
        except Exception:
            pass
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


def base_attributes(
    kind: str,
    sequence_length: int,
    size: int,
    layout: str,
    class_names: Sequence[str],
    config: Mapping | None = None,
    fps: float = 0.0,
    static_class_names: Sequence[str] = STATIC_CLASS_NAMES,
) -> dict:
    """The attribute set shared by features and embeddings files."""
    from stadnet_keras import __version__

    return {
        "kind": kind,
        "format_version": FORMAT_VERSION,
        "version": __version__,
        "fps": float(fps),
        "T": int(sequence_length),
        "S": int(size),
        "layout": str(layout),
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
) -> SampleFileWriter:
    """A :class:`SampleFileWriter` for a features file (schema and attributes of the module docstring)."""
    attrs = base_attributes("features", sequence_length, size, layout, class_names, config, fps)
    return SampleFileWriter(path, features_schema(sequence_length, size, static_labels=static_labels), num_samples, attrs, compression)


def embeddings_writer(
    path,
    num_samples: int,
    features_attrs: Mapping,
    embedding_dim: int = EMBEDDING_DIM,
    num_static: int | None = None,
    config: Mapping | None = None,
    compression=None,
) -> SampleFileWriter:
    """A writer for an embeddings file whose attributes follow a features file's.

    Args:
        path: destination.
        num_samples: ``N``.
        features_attrs: :func:`read_attributes` of the features file (``T``, ``S``,
            ``layout``, ``fps``, ``class_names``, ``pose_mean``, ``pose_std`` are copied).
        embedding_dim: width of the embeddings (1024).
        num_static: number of static classes (default: ``static_class_names`` of the features file).
        config: extra configuration recorded under ``config["embed"]``.

    Close it with ``close(pose_statistics=False)`` to keep the copied ``pose_mean`` / ``pose_std``.
    """
    static_names = list(features_attrs.get("static_class_names") or STATIC_CLASS_NAMES)
    num_static = len(static_names) if num_static is None else int(num_static)
    merged_config = dict(features_attrs.get("config") or {})
    if config:
        merged_config["embed"] = dict(config)
    attrs = base_attributes(
        "embeddings", features_attrs["T"], features_attrs["S"], features_attrs.get("layout", "paper"),
        features_attrs["class_names"], merged_config, features_attrs.get("fps", 0.0), static_names,
    )
    for key in ("pose_mean", "pose_std", "pose_stats_split"):
        if key in features_attrs:
            attrs[key] = features_attrs[key]
    schema = embeddings_schema(features_attrs["T"], embedding_dim, num_static)
    return SampleFileWriter(path, schema, num_samples, attrs=attrs, compression=compression)


# --------------------------------------------------------------------------- reading
_JSON_ATTRIBUTES = ("config", "class_names", "static_class_names")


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


def read_attributes(path) -> dict:
    """The decoded attributes of a features or embeddings file."""
    with _h5py().File(path, "r") as handle:
        return decode_attributes(handle.attrs)


REQUIRED_FEATURES = ("pose", "left", "right", "hand_present", "label", "length", "video", "split")
REQUIRED_EMBEDDINGS = ("left_embedding", "right_embedding", "pose", "hand_present", "label", "length", "video", "split")


def check_file(path, kind: str | None = None) -> dict:
    """Check a features / embeddings file against the schema; return its attributes.

    Raises ``ValueError`` naming the file and the first problem found.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: HDF5 file not found. Received: a path that does not exist")
    h5py = _h5py()
    try:
        handle = h5py.File(path, "r")
    except OSError as error:
        raise ValueError(f"{path}: not a readable HDF5 file. Received: {error}")
    with handle:
        attrs = decode_attributes(handle.attrs)
        file_kind = attrs.get("kind")
        if kind is not None and file_kind != kind:
            raise ValueError(f"{path}: expected a {kind} file. Received: kind={file_kind!r}")
        required = REQUIRED_EMBEDDINGS if file_kind == "embeddings" else REQUIRED_FEATURES
        missing = [name for name in required if name not in handle]
        if missing:
            raise ValueError(f"{path}: missing datasets {missing}. Received: {sorted(handle.keys())}")
        count = handle["label"].shape[0]
        T = int(attrs.get("T", handle["pose"].shape[1]))
        for name in required:
            shape = handle[name].shape
            if shape[0] != count or (name in ("pose", "left", "right", "hand_present", "left_embedding", "right_embedding") and shape[1] != T):
                raise ValueError(f"{path}: dataset {name!r} must have {count} samples of {T} frames. Received: shape {shape}")
        for key in ("pose_mean", "pose_std", "class_names", "T"):
            if key not in attrs:
                raise ValueError(f"{path}: missing attribute {key!r}. Received: {sorted(attrs)}")
        return attrs


class SampleFile:
    """Lazy read access to a features or embeddings file (opens the file on first use).

    Small per-video fields (``label``, ``split``, ``length``, ``video``) are read once;
    large ones are read one sample at a time with :meth:`read`. Each process (or
    reader) should use its own instance: h5py handles are not shared across processes.

    Example:
    >>> with SampleFile("features.h5") as data:  # doctest: +SKIP
    ...     sample = data.read(0, ("pose", "left"))
    """

    def __init__(self, path):
        self.path = Path(path)
        self._handle = None
        self._cache: dict[str, np.ndarray] = {}

    @property
    def handle(self):
        if self._handle is None:
            if not self.path.is_file():
                raise ValueError(f"{self.path}: HDF5 file not found. Received: a path that does not exist")
            self._handle = _h5py().File(self.path, "r")
        return self._handle

    @property
    def attrs(self) -> dict:
        if "attrs" not in self._cache:
            self._cache["attrs"] = decode_attributes(self.handle.attrs)
        return self._cache["attrs"]

    def column(self, name: str) -> np.ndarray:
        """A whole small per-video dataset (``label``, ``length``, ``split``, ``video``, ``fps``)."""
        if name not in self._cache:
            dataset = self.handle[name]
            self._cache[name] = dataset.asstr()[...] if dataset.dtype.kind == "O" else dataset[...]
        return self._cache[name]

    @property
    def labels(self) -> np.ndarray:
        return self.column("label")

    @property
    def splits(self) -> np.ndarray:
        return self.column("split")

    @property
    def lengths(self) -> np.ndarray:
        return self.column("length")

    @property
    def videos(self) -> np.ndarray:
        return self.column("video")

    def __len__(self) -> int:
        return int(self.handle["label"].shape[0])

    def __contains__(self, name) -> bool:
        return name in self.handle

    def read(self, index: int, fields: Iterable[str]) -> dict[str, np.ndarray]:
        """``{field: array}`` of sample ``index``."""
        result = {}
        for name in fields:
            dataset = self.handle[name]
            value = dataset[int(index)]
            if isinstance(value, bytes):
                value = value.decode("utf-8")
            result[name] = value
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
    with _h5py().File(path, "r") as handle:
        data = {}
        for name, dataset in handle.items():
            data[name] = dataset.asstr()[...] if dataset.dtype.kind == "O" else dataset[...]
        data["attrs"] = decode_attributes(handle.attrs)
    return data
