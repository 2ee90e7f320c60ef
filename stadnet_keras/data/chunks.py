"""Copy samples between per-sample HDF5 files as stored chunks: no decoding, no re-compression.

Features and embeddings files (:mod:`stadnet_keras.data.hdf5`) keep every per-frame
array in one chunk per sample. Moving samples from one such file to another
(``stadnet prepare`` writing a finished video into its output, ``stadnet merge`` joining
shards) therefore needs neither decompression nor compression: the stored bytes of each
chunk are copied as they are (``read_direct_chunk`` / ``write_direct_chunk``). For the
two 224-px crop stacks of a video that is a few milliseconds instead of the ~75 ms it
takes to decode and re-encode them with ``lzf``, and the bytes read back are the bytes
written, whatever wrote them.

A dataset is copied chunk by chunk only when both sides store it the same way
(:func:`chunk_compatible`: one sample per chunk, same dtype, filters and fill value);
otherwise, and for the small per-video columns (``label``, ``length``, ``video``, ...),
values are read and written.

Example:
>>> from stadnet_keras.data.hdf5 import open_hdf5
>>> with open_hdf5("shard-1.h5") as source, open_hdf5("merged.h5", "r+") as target:  # doctest: +SKIP
...     copy_rows(source, target, [0, 1, 2], [10, 11, 12], names=["pose", "left", "right"])
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

#: Samples decoded at once when a dataset cannot be copied chunk by chunk (bounds the memory).
VALUE_BLOCK = 16


def _layout(dataset) -> tuple:
    fill = dataset.fillvalue
    return (dataset.dtype.str, tuple(dataset.shape[1:]), dataset.chunks, dataset.compression,
            dataset.compression_opts, dataset.shuffle, dataset.fletcher32, dataset.scaleoffset,
            None if fill is None else np.asarray(fill).tobytes())


def chunk_compatible(source, target) -> bool:
    """Whether ``target`` can take ``source``'s stored chunks as they are.

    Both must hold one sample per chunk (``chunks == (1, *per-sample shape)``) with the
    same dtype, compression, filters and fill value.

    Args:
        source: an h5py dataset.
        target: an h5py dataset.

    Returns:
        ``True`` when rows can be copied with :func:`copy_rows`'s chunk path.

    Example:
    >>> chunk_compatible(part["left"], store["left"])  # doctest: +SKIP
    True
    """
    if source.dtype.kind == "O" or source.chunks is None:
        return False
    if source.chunks != (1,) + tuple(source.shape[1:]):
        return False
    return _layout(source) == _layout(target)


def _rows(values) -> np.ndarray:
    return np.asarray(values if isinstance(values, np.ndarray) else list(values), np.int64).reshape(-1)


def _contiguous(rows: np.ndarray) -> bool:
    return rows.size > 0 and bool(np.all(np.diff(rows) == 1))


def _is_string(dataset) -> bool:
    """A string dataset (variable-length bytes of encoded crops are not: they are copied as they are)."""
    import h5py

    return dataset.dtype.kind == "O" and h5py.check_string_dtype(dataset.dtype) is not None


def _read_values(dataset, rows: np.ndarray) -> np.ndarray:
    """``dataset[rows]`` for any order of rows (strings decoded; encoded crops as their stored bytes)."""
    view = dataset.asstr() if _is_string(dataset) else dataset
    if _contiguous(rows):
        return np.asarray(view[int(rows[0]) : int(rows[-1]) + 1])
    if dataset.ndim == 1:  # a small per-video column: read it whole once
        return np.asarray(view[...])[rows]
    return np.stack([np.asarray(view[int(row)]) for row in rows])


def _write_values(dataset, rows: np.ndarray, values: np.ndarray) -> None:
    if _is_string(dataset):
        values = np.asarray([str(value) for value in values], dtype=object)
    if _contiguous(rows):
        dataset[int(rows[0]) : int(rows[-1]) + 1] = values
        return
    for row, value in zip(rows, values):
        dataset[int(row)] = value


def copy_rows(source, target, source_rows: Sequence[int], target_rows: Sequence[int],
              names: Iterable[str] | None = None) -> None:
    """Copy samples ``source_rows`` of ``source`` into rows ``target_rows`` of ``target``.

    Args:
        source: an open h5py file (or group) holding the datasets.
        target: an open, writable h5py file with the same datasets (all samples along axis 0).
        source_rows: sample indices to read, any order.
        target_rows: where each one goes (same length).
        names: datasets to copy (default: every dataset of ``source``).

    Raises:
        ValueError: the row lists differ in length, a dataset is missing from ``target``
            or has another per-sample shape.

    Example:
    >>> copy_rows(part, store, [0], [41], names=["pose", "left", "right", "hand_present"])  # doctest: +SKIP
    """
    source_rows, target_rows = _rows(source_rows), _rows(target_rows)
    if source_rows.shape != target_rows.shape:
        raise ValueError(f"copy_rows: {source_rows.size} source rows for {target_rows.size} target rows. "
                         f"Received: {source_rows[:5].tolist()}, {target_rows[:5].tolist()}")
    names = list(source.keys()) if names is None else list(names)
    if source_rows.size == 0:
        return
    for name in names:
        if name not in target:
            raise ValueError(f"copy_rows: {target.file.filename} has no dataset {name!r}. Received: {sorted(target.keys())}")
        origin, destination = source[name], target[name]
        if tuple(origin.shape[1:]) != tuple(destination.shape[1:]):
            raise ValueError(f"copy_rows: dataset {name!r} has samples of shape {origin.shape[1:]} in "
                             f"{source.file.filename} and {destination.shape[1:]} in {target.file.filename}. "
                             f"Received: {origin.shape} and {destination.shape}")
        if chunk_compatible(origin, destination):
            tail = (0,) * (origin.ndim - 1)
            for row, goal in zip(source_rows, target_rows):
                try:
                    mask, payload = origin.id.read_direct_chunk((int(row),) + tail)
                except (KeyError, OSError, RuntimeError, ValueError):  # never written: the fill value
                    destination[int(goal)] = np.full(origin.shape[1:], origin.fillvalue, origin.dtype)
                    continue
                destination.id.write_direct_chunk((int(goal),) + tail, payload, mask)
        elif origin.ndim == 1:
            _write_values(destination, target_rows, _read_values(origin, source_rows))
        else:  # decoded and re-encoded, VALUE_BLOCK samples at a time
            for start in range(0, source_rows.size, VALUE_BLOCK):
                block = slice(start, start + VALUE_BLOCK)
                _write_values(destination, target_rows[block], _read_values(origin, source_rows[block]))
