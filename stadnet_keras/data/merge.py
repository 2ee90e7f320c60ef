"""``stadnet merge``: join sharded features (or embeddings) files into one.

Shards written by ``stadnet prepare --shard i/n`` carry a ``shard = "i/n"`` attribute.
:func:`merge_files` checks that the inputs are all ``n`` shards exactly once (or, for
files without a ``shard`` attribute, takes them in the order given), that they agree on
kind, schema, ``T``, ``S``, ``layout``, class names and configuration, then copies their
samples in shard order into a new file (atomically), as stored chunks where the layouts
agree (:mod:`stadnet_keras.data.chunks`: nothing decoded), and recomputes ``pose_mean`` /
``pose_std`` over the merged ``train`` split — so the result equals an unsharded run.
Failure lists next to the shards (``<shard>.failures.csv``) are concatenated into
``<out>.failures.csv``.

Example:
    ``stadnet merge --out features.h5 features.shard-*-of-4.h5``
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from stadnet_keras.data.chunks import copy_rows
from stadnet_keras.data.hdf5 import SampleFileWriter, decode_attributes

_SAME = ("kind", "format_version", "T", "S", "layout", "config", "class_names", "static_class_names")


def _schema(handle) -> dict:
    schema = {}
    for name, dataset in handle.items():
        dtype = "str" if dataset.dtype.kind == "O" else dataset.dtype.str.lstrip("<>|=")
        schema[name] = (tuple(dataset.shape[1:]), dtype)
    return schema


def merge_files(inputs: Sequence, out, compression="inputs") -> Path:
    """Merge shard files into ``out`` (see the module docstring); returns ``out``.

    Args:
        inputs: the shard files (any order when they carry ``shard`` attributes).
        out: the merged file (written atomically).
        compression: of the large arrays: ``"inputs"`` (default: as the first input's
            largest per-sample array, so samples are copied as their stored chunks),
            ``"lzf"``, ``"gzip"`` or ``None``.

    Returns:
        ``out``.

    Example:
    >>> merge_files(["features.shard-1-of-2.h5", "features.shard-2-of-2.h5"], "features.h5")  # doctest: +SKIP
    """
    import h5py

    from stadnet_keras.data.prepare import default_failures_path, read_failures, write_failures

    paths = [Path(path) for path in inputs]
    if not paths:
        raise ValueError("merge needs at least one input file. Received: none")
    handles = []
    try:
        for path in paths:
            if not path.is_file():
                raise ValueError(f"{path}: shard file not found. Received: a path that does not exist")
            handles.append(h5py.File(path, "r"))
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
            largest = max((name for name in schema if schema[name][1] != "str"),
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
        if attributes[first].get("kind") == "embeddings":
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
