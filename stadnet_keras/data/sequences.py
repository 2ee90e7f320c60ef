"""Fixed-length sequences (§6.2): symmetric zero padding and symmetric trimming.

A sequence of ``n`` frames becomes ``T`` frames (``T = 40`` in the paper):

- ``n < T``: ``⌊(T − n) / 2⌋`` zero frames before, the other ``⌈(T − n) / 2⌉`` after;
- ``n > T``: ``⌊(n − T) / 2⌋`` frames dropped at the start, the rest at the end;
- ``n = T``: unchanged.

The original length ``n`` is kept with the data; :func:`valid_mask` gives the frames
that hold real data.
"""

from __future__ import annotations

import numpy as np

from stadnet_keras.parameters import SEQUENCE_LENGTH  # T; also importable from here


def sequence_window(length: int, sequence_length: int = SEQUENCE_LENGTH) -> tuple[int, int, int]:
    """Where ``length`` source frames go in a ``sequence_length`` sequence.

    Returns:
        ``(source_start, destination_start, count)``: source frames
        ``source_start … source_start + count − 1`` land at destination frames
        ``destination_start …``.

    Example:
    >>> sequence_window(35), sequence_window(45), sequence_window(40)
    ((0, 2, 35), (2, 0, 40), (0, 0, 40))
    """
    length, sequence_length = int(length), int(sequence_length)
    if length < 0 or sequence_length < 1:
        raise ValueError(f"sequence_window needs length >= 0 and sequence_length >= 1. Received: {length}, {sequence_length}")
    if length <= sequence_length:
        return 0, (sequence_length - length) // 2, length
    return (length - sequence_length) // 2, 0, sequence_length


def pad_or_trim(array, sequence_length: int = SEQUENCE_LENGTH, fill=0) -> np.ndarray:
    """Pad (with ``fill``) or trim the first axis of ``array`` symmetrically to ``sequence_length``.

    Example:
    >>> pad_or_trim(np.arange(1, 4), 6).tolist(), pad_or_trim(np.arange(7), 4).tolist()
    ([0, 1, 2, 3, 0, 0], [1, 2, 3, 4])
    """
    array = np.asarray(array)
    source, destination, count = sequence_window(array.shape[0], sequence_length)
    result = np.full((sequence_length,) + array.shape[1:], fill, dtype=array.dtype)
    result[destination : destination + count] = array[source : source + count]
    return result


def valid_mask(lengths, sequence_length: int = SEQUENCE_LENGTH) -> np.ndarray:
    """Boolean ``(N, T)`` (or ``(T,)`` for a scalar length) mask of the frames holding data.

    Example:
    >>> valid_mask(3, 6).astype(int).tolist()
    [0, 1, 1, 1, 0, 0]
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    scalar = lengths.ndim == 0
    lengths = np.atleast_1d(lengths)
    kept = np.minimum(lengths, sequence_length)
    start = np.where(lengths < sequence_length, (sequence_length - lengths) // 2, 0)
    frames = np.arange(sequence_length)[None, :]
    mask = (frames >= start[:, None]) & (frames < (start + kept)[:, None])
    return mask[0] if scalar else mask
