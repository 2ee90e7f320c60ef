"""Rates and timing statistics: the one way the package computes an fps figure or a median / p95.

- :class:`RateMeter`: events per second over a window of timestamps (the stream's frame
  counter, its preview window, the pipelined stream's ``fps_in`` / ``fps_out``);
- :func:`timing_stats`: median, percentiles, mean, min, max and count of a list of timings
  (the live stream's latency summary, :class:`~stadnet_keras.evaluation.timing.TimingResult`,
  the benchmarks' summaries), and :func:`stats_line`, one printed line of such a summary.

NumPy and the standard library only (no Keras import).

Example:
>>> meter = RateMeter(window=3)
>>> for moment in (0.0, 0.1, 0.2, 0.4):
...     meter.tick(at=moment)
>>> round(meter.rate(), 3)   # the last 3 ticks: 2 intervals in 0.3 s
6.667
>>> timing_stats([1.0, 2.0, 3.0, 10.0])["median"]
2.5
"""

from __future__ import annotations

import collections
import time
from typing import Callable, Sequence

import numpy as np


class RateMeter:
    """Events per second from their timestamps, over the last ``window`` of them (or all).

    The rate of ``n`` timestamps ``t_1 <= ... <= t_n`` is ``(n - 1) / (t_n - t_1)``: the
    intervals between them over their span. Several events may share a timestamp (a batch
    of frames that came out together); the rate is unknown (``None``) before two
    timestamps or while they span no time.

    Args:
        window: timestamps the rate is measured over (at least 2); ``None``: every one
            since the start (only the first and the last are kept).
        clock: time source of :meth:`tick` without ``at`` (``time.perf_counter``).

    Example:
    >>> meter = RateMeter()
    >>> meter.tick(at=1.0); meter.tick(2, at=1.5); meter.tick(at=2.0)
    >>> meter.count, meter.rate()   # 4 events, 3 intervals in 1 s
    (4, 3.0)
    """

    def __init__(self, window: int | None = None, clock: Callable[[], float] | None = None):
        if window is not None and (isinstance(window, bool) or int(window) < 2):
            raise ValueError(f"RateMeter: `window` must be at least 2 timestamps or None. Received: {window!r}")
        self.window = None if window is None else int(window)
        self.clock = clock or time.perf_counter
        self.count = 0
        self._times = collections.deque(maxlen=self.window if self.window is not None else 2)
        self._first = None

    def tick(self, count: int = 1, at: float | None = None) -> None:
        """Record ``count`` events at time ``at`` (default: now, from ``clock``)."""
        count = int(count)
        if count < 1:
            return
        moment = float(self.clock() if at is None else at)
        if self._first is None:
            self._first = moment
        self._times.extend([moment] * min(count, self._times.maxlen))
        self.count += count

    def rate(self) -> float | None:
        """Events per second over the window (``None`` before two timestamps or over no time)."""
        if self.count < 2:
            return None
        if self.window is None:
            first, events = self._first, self.count
        else:
            first, events = self._times[0], len(self._times)
        span = self._times[-1] - first
        return (events - 1) / span if span > 0 else None


def timing_stats(values: Sequence[float], percentiles: Sequence[float] = (95,)) -> dict:
    """Summary statistics of a list of timings (or of any numbers).

    Args:
        values: the timings, in any unit (the summary keeps it).
        percentiles: the percentiles reported, each as ``"p<q>"`` (``95`` -> ``"p95"``).

    Returns:
        ``{"median", "p<q>" for each percentile, "mean", "min", "max", "count"}``; every
        statistic is ``None`` (and ``count`` 0) for an empty list.

    Example:
    >>> timing_stats([4.0, 1.0, 3.0, 2.0], percentiles=(10, 90))
    {'median': 2.5, 'p10': 1.3, 'p90': 3.7, 'mean': 2.5, 'min': 1.0, 'max': 4.0, 'count': 4}
    >>> timing_stats([])["p95"] is None
    True
    """
    array = np.asarray(values, np.float64).reshape(-1)
    names = [f"p{quantile:g}" for quantile in percentiles]
    if not array.size:
        return {"median": None, **dict.fromkeys(names), "mean": None, "min": None, "max": None, "count": 0}
    return {
        "median": float(np.median(array)),
        **{name: float(np.percentile(array, quantile)) for name, quantile in zip(names, percentiles)},
        "mean": float(array.mean()),
        "min": float(array.min()),
        "max": float(array.max()),
        "count": int(array.size),
    }


def stats_line(name: str, stats: dict, unit: str = "ms") -> str:
    """One line of a :func:`timing_stats` summary: ``name``, median, p95 and count (``-`` when empty).

    Example:
    >>> stats_line("per frame", timing_stats([10.0, 20.0, 30.0]))
    '  per frame                median     20.0 ms   p95     29.0 ms   (n=3)'
    """
    if not stats["count"]:
        return f"  {name:24s} -"
    return f"  {name:24s} median {stats['median']:8.1f} {unit}   p95 {stats['p95']:8.1f} {unit}   (n={stats['count']})"


__all__ = ["RateMeter", "stats_line", "timing_stats"]
