"""Join sharded features (or embeddings) files into one: the work of ``stadnet merge``.

Shards written by ``stadnet prepare --shard i/n`` carry a ``shard = "i/n"`` attribute.
:func:`merge_files` checks that the inputs are all ``n`` shards exactly once (or, for
files without a ``shard`` attribute, takes them in the order given), that they agree on
kind, schema, ``T``, ``S``, ``layout``, class names and configuration, then copies their
samples in shard order into a new file (atomically), as stored chunks where the layouts
agree (:mod:`stadnet_keras.data.chunks`: nothing decoded), and recomputes ``pose_mean`` /
``pose_std`` over the merged ``train`` split — so the result equals an unsharded run.
Failure lists next to the shards (``<shard>.failures.csv``) are concatenated into
``<out>.failures.csv``.

A video may be in the inputs once: one that two inputs (or one input twice) hold is
refused with a line naming both files. The run holds ``OUT.lock``
(:class:`~stadnet_keras.locks.OutputLock`) and removes the temporaries killed merges of
``OUT`` left.

Example:
    ``stadnet merge --out features.h5 features.shard-*-of-4.h5``
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from stadnet_keras.data.chunks import copy_rows
from stadnet_keras.data.crops_codec import parse_crop_dtype, schema_entry
from stadnet_keras.data.hdf5 import SampleFileWriter, decode_attributes, open_hdf5

_SAME = ("kind", "format_version", "T", "S", "layout", "config", "class_names", "static_class_names")


def _schema(handle) -> dict:
    schema = {}
    for name, dataset in handle.items():
        encoded = schema_entry(dataset)  # JPEG / PNG crops: copied as their stored bytes
        if encoded is not None:
            schema[name] = encoded
            continue
        dtype = "str" if dataset.dtype.kind == "O" else dataset.dtype.str.lstrip("<>|=")
        schema[name] = (tuple(dataset.shape[1:]), dtype)
    return schema


def check_no_duplicates(handles, paths) -> None:
    """Raise when a video is in two inputs (or twice in one): every sample is merged once.

    Raises:
        ValueError: one line naming the video and both files.
    """
    seen: dict[str, int] = {}
    for index, handle in enumerate(handles):
        if "video" not in handle:
            continue
        for video in handle["video"].asstr()[...].tolist():
            if video in seen:
                where = (f"twice in {paths[index]}" if seen[video] == index
                         else f"in {paths[index]}, given twice" if Path(paths[seen[video]]) == Path(paths[index])
                         else f"in both {paths[seen[video]]} and {paths[index]}")
                raise ValueError(f"merge: video {video} is {where}; each sample may be merged once (a shard given "
                                 f"twice, or overlapping runs?). Received: a duplicate sample")
            seen[video] = index


def merge_files(inputs: Sequence, out, compression="inputs", wait: bool = False) -> Path:
    """Merge shard files into ``out`` (see the module docstring); returns ``out``.

    Args:
        inputs: the shard files (any order when they carry ``shard`` attributes).
        out: the merged file (written atomically).
        compression: of the large arrays: ``"inputs"`` (default: as the first input's
            largest per-sample array, so samples are copied as their stored chunks),
            ``"lzf"``, ``"gzip"`` or ``None``.
        wait: when another run holds ``out``'s lock, wait for it (else
            :class:`~stadnet_keras.locks.LockedError`).

    Returns:
        ``out``.

    Example:
    >>> merge_files(["features.shard-1-of-2.h5", "features.shard-2-of-2.h5"], "features.h5")  # doctest: +SKIP
    """
    from stadnet_keras.locks import OutputLock

    paths = [Path(path) for path in inputs]
    if not paths:
        raise ValueError("merge needs at least one input file. Received: none")
    with OutputLock(out, command="merge", wait=wait):
        return _merge_locked(paths, Path(out), compression)


def _merge_locked(paths: list[Path], out: Path, compression) -> Path:
    """:func:`merge_files` once ``out``'s lock is held."""
    from stadnet_keras.failures import default_failures_path, read_failures, write_failures
    from stadnet_keras.io import remove_leftover_temporaries

    for leftover in (out, default_failures_path(out)):  # what killed merges of this output left
        remove_leftover_temporaries(leftover)
    handles = []
    try:
        for path in paths:
            if not path.is_file():
                raise ValueError(f"{path}: shard file not found. Received: a path that does not exist")
            handles.append(open_hdf5(path, required="schema", what="shard file"))
        attributes = [decode_attributes(handle.attrs) for handle in handles]
        shards = [attrs.get("shard") for attrs in attributes]
        if any(shard is not None for shard in shards):
            if any(shard is None for shard in shards):
                raise ValueError(f"merge: either every input is a shard or none. Received: shard attributes {shards}")
            parsed = [tuple(int(part) for part in shard.split("/")) for shard in shards]
            counts = {count for _, count in parsed}
            indices = sorted(index for index, _ in parsed)
            if len(counts) != 1 or indices != list(range(1, next(iter(counts)) + 1)):
                raise ValueError(
                    f"merge: expected shards 1..n of one run, each once. Received: {sorted(shards)}"
                )
            order = sorted(range(len(paths)), key=lambda i: parsed[i][0])
        else:
            order = list(range(len(paths)))
        check_no_duplicates([handles[i] for i in order], [paths[i] for i in order])
        first = order[0]
        schema = _schema(handles[first])
        for i in order[1:]:
            for key in _SAME:
                if attributes[i].get(key) != attributes[first].get(key):
                    raise ValueError(
                        f"merge: {paths[i]} differs from {paths[first]} in attribute {key!r}. "
                        f"Received: {str(attributes[i].get(key))[:80]} vs {str(attributes[first].get(key))[:80]}"
                    )
            if _schema(handles[i]) != schema:
                raise ValueError(f"merge: {paths[i]} has other datasets than {paths[first]}. Received: {_schema(handles[i])}")
        total = sum(handles[i]["label"].shape[0] for i in order)
        attrs = {key: value for key, value in attributes[first].items() if key not in ("shard", "pose_mean", "pose_std", "pose_stats_split")}
        fps_values = np.concatenate([handles[i]["fps"][...] for i in order]) if "fps" in schema else np.zeros(0)
        if fps_values.size:
            attrs["fps"] = float(np.median(fps_values.astype(np.float64)))
        if compression == "inputs":  # as the first input's largest per-sample array (the others follow its rule)
            largest = max((name for name in schema if schema[name][1] != "str" and not parse_crop_dtype(schema[name][1])),
                          key=lambda name: int(np.prod(schema[name][0], dtype=np.int64)) * np.dtype(schema[name][1]).itemsize)
            compression = handles[first][largest].compression
        writer = SampleFileWriter(out, schema, total, attrs=attrs, compression=compression)
        try:
            position = 0
            for i in order:
                count = handles[i]["label"].shape[0]
                copy_rows(handles[i], writer.file, np.arange(count), np.arange(position, position + count), names=schema)
                writer.written[position : position + count] = True
                position += count
        except BaseException:
            writer.abort()
            raise
        embedded_by_prepare = bool(((attributes[first].get("config") or {}).get("prepare") or {}).get("embed"))
        if attributes[first].get("kind") == "embeddings" and not embedded_by_prepare:  # prepare --embed: recomputed
            writer.close(pose_statistics=(attributes[first]["pose_mean"], attributes[first]["pose_std"]))
        else:
            writer.close()
    finally:
        for handle in handles:
            handle.close()
    failures = []
    for i in order:
        csv_path = default_failures_path(paths[i])
        if csv_path.is_file():
            failures.extend(read_failures(csv_path))
    merged_failures = default_failures_path(out)
    if failures:
        write_failures(merged_failures, failures)
    return Path(out)
