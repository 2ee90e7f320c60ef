"""Padding rows to a fixed batch: the one rule every fixed-shape model call follows.

A Keras model traces its predict (and train) function again for every new batch size:
seconds for Inception V3 on a CPU, more than the call itself for the small depth MLPs.
Callers that meet a varying number of rows (the frames of a video, the videos of a last
batch, the crops of a hand) therefore send batches of one size: the rows are padded with
zero rows up to that size (:func:`pad_rows`) and the outputs cut back to the real rows.
Where any number of rows can come, :func:`bucket_rows` rounds it up to a power of two,
so a handful of sizes (traces) serve every length. NumPy only.

Example:
>>> batch = pad_rows(np.ones((3, 2), np.float32), bucket_rows(3))
>>> batch.shape, float(batch[3:].sum())
((8, 2), 0.0)
"""

from __future__ import annotations

import numpy as np


def pad_rows(array, rows: int) -> np.ndarray:
    """``array`` with zero rows appended on axis 0 up to ``rows`` (unchanged when it has as many).

    Args:
        array: ``(n, ...)`` rows.
        rows: the batch size to reach.

    Returns:
        ``(max(n, rows), ...)``, same dtype; the added rows are zeros.

    Example:
    >>> pad_rows(np.ones((2, 3)), 4).sum(axis=1).tolist()
    [3.0, 3.0, 0.0, 0.0]
    """
    array = np.asarray(array)
    missing = int(rows) - array.shape[0]
    if missing <= 0:
        return array
    return np.concatenate([array, np.zeros((missing,) + array.shape[1:], array.dtype)])


def bucket_rows(rows: int, minimum: int = 8) -> int:
    """The batch size ``rows`` rows are padded to: the next power of two, at least ``minimum``.

    Example:
    >>> [bucket_rows(rows) for rows in (1, 8, 9, 40, 64)]
    [8, 8, 16, 64, 64]
    """
    rows = int(rows)
    return max(int(minimum), 1 << max(rows - 1, 0).bit_length())
