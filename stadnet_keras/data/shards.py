"""``stadnet prepare --shard i/n``: the i-th of n contiguous slices of the records, and its file name.

Each shard is an ordinary run on its slice, writing ``OUT`` with ``.shard-i-of-n``
before the suffix (a ``shard = "i/n"`` attribute); ``stadnet merge``
(:mod:`stadnet_keras.data.merge`) joins the n shards into a file equal to an unsharded run.

Example:
>>> shard_path("features.h5", (2, 4))
PosixPath('features.shard-2-of-4.h5')
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def shard_records(records: Sequence, shard: str | tuple | None) -> tuple[list, tuple | None]:
    """The ``i``-th (1-based) of ``n`` contiguous slices of ``records`` for ``shard="i/n"``.

    Returns:
        ``(the slice, (i, n))``, or ``(all records, None)`` without a shard.

    Raises:
        ValueError: not ``i/n`` with ``1 <= i <= n``.
    """
    if shard is None:
        return list(records), None
    if isinstance(shard, str):
        try:
            index, count = (int(part) for part in shard.split("/"))
        except ValueError:
            raise ValueError(f"--shard must be 'i/n' with 1 <= i <= n. Received: {shard!r}")
    else:
        index, count = shard
    if not 1 <= index <= count:
        raise ValueError(f"--shard must be 'i/n' with 1 <= i <= n (1-based). Received: {index}/{count}")
    bounds = np.linspace(0, len(records), count + 1).round().astype(int)
    return list(records[bounds[index - 1] : bounds[index]]), (index, count)


def shard_path(out, shard: tuple | None) -> Path:
    """``features.h5`` -> ``features.shard-2-of-4.h5``."""
    out = Path(out)
    if shard is None:
        return out
    return out.with_name(f"{out.stem}.shard-{shard[0]}-of-{shard[1]}{out.suffix}")


__all__ = ["shard_path", "shard_records"]
