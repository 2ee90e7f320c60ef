"""Prediction time per video, measured two ways, each labelled with its device.

The paper reports "57.17 ms per video excluding pre-processing"; the authors' released
code times one ``predict`` of the head on precomputed embeddings (``docs/architecture.md#prediction-time``). We
measure both:

- :func:`time_head_per_video` — the paper's way: the head model on precomputed
  embeddings + pose of one video (batch 1), median over repeats after warm-up; called
  as Keras does (``predict``, ``predict_on_batch``, ``call``) or through
  :class:`~stadnet_keras.models.fast_head.FastHead` (``fast``: the hoisted recurrent
  maths near the weight-traffic bound);
- :func:`time_end_to_end` — a caller-supplied callable doing everything for one video
  (pose, depth, crops, CNN, head), so :mod:`stadnet_keras.inference` can plug in.

Every result says which device it ran on (:func:`device_description`), so numbers from
different machines are never compared blindly.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import platform
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from stadnet_keras.meters import timing_stats

#: The paper's reported time and its hardware (Section "Training" and "Results").
PAPER_TIMING_MS = 57.17
PAPER_DEVICE = "2x NVIDIA GeForce GTX 1080, Intel Core i7-6800K"
#: Ways of calling the head in :func:`time_head_per_video`.
HEAD_TIMING_MODES = ("predict", "predict_on_batch", "call", "fast")
logger = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class TimingResult:
    """Summary of repeated timings of one measurement.

    Attributes:
        method: what was timed (``"head"`` or ``"end_to_end"``) and how.
        median_ms: median time per video in milliseconds (the reported number).
        mean_ms, p10_ms, p90_ms, min_ms: other statistics of the same samples.
        repeats: number of timed calls; warmup: untimed calls before them.
        num_videos: distinct videos cycled through.
        device: device label (see :func:`device_description`).
        times_ms: every timed call, in order.
    """

    method: str
    median_ms: float
    mean_ms: float
    p10_ms: float
    p90_ms: float
    min_ms: float
    repeats: int
    warmup: int
    num_videos: int
    device: str
    times_ms: tuple = ()

    @classmethod
    def from_times(cls, method, times_seconds, warmup, num_videos, device) -> "TimingResult":
        times_ms = np.asarray(times_seconds, dtype=np.float64).reshape(-1) * 1000.0
        stats = timing_stats(times_ms, percentiles=(10, 90))
        if not stats["count"]:
            raise ValueError(f"TimingResult: {method} needs at least one timed call. Received: no times")
        return cls(
            method=method,
            median_ms=stats["median"],
            mean_ms=stats["mean"],
            p10_ms=stats["p10"],
            p90_ms=stats["p90"],
            min_ms=stats["min"],
            repeats=stats["count"],
            warmup=int(warmup),
            num_videos=int(num_videos),
            device=str(device),
            times_ms=tuple(float(t) for t in times_ms),
        )

    def to_dict(self, include_times: bool = False) -> dict:
        """JSON-ready dict (``times_ms`` only when asked)."""
        result = dataclasses.asdict(self)
        result["times_ms"] = list(self.times_ms)
        if not include_times:
            result.pop("times_ms")
        return result

    def label(self) -> str:
        """One line, e.g. ``"12.30 ms/video (median of 50 after 5 warm-up; CPU: ...)"``."""
        return (
            f"{self.median_ms:.2f} ms/video (median of {self.repeats} after {self.warmup} warm-up; "
            f"{self.device})"
        )


def cpu_model() -> str:
    """CPU model name from ``/proc/cpuinfo`` (Linux), else :mod:`platform`."""
    cpuinfo = Path("/proc/cpuinfo")
    try:
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def accelerator_names() -> list[str]:
    """Names of the GPUs TensorFlow sees (``tf.config.list_physical_devices("GPU")``)."""
    try:
        import tensorflow as tf
    except ImportError:
        return []
    names = []
    for device in tf.config.list_physical_devices("GPU"):
        details = {}
        try:
            details = tf.config.experimental.get_device_details(device) or {}
        except Exception:  # details are optional; the device name still identifies it
            details = {}
        names.append(str(details.get("device_name") or device.name))
    return names


def device_description() -> str:
    """Where TensorFlow runs by default: ``"GPU: <name>[, ...] (host CPU: <model>)"`` or ``"CPU: <model>"``.

    Example:
        >>> device_description()  # doctest: +SKIP
        'CPU: Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz (2 cores)'
    """
    cores = os.cpu_count() or 0
    cpu = f"{cpu_model()} ({cores} cores)" if cores else cpu_model()
    gpus = accelerator_names()
    if gpus:
        return f"GPU: {', '.join(gpus)} (host CPU: {cpu})"
    return f"CPU: {cpu}"


def _check_counts(repeats, warmup) -> tuple[int, int]:
    if isinstance(repeats, bool) or not isinstance(repeats, (int, np.integer)) or repeats < 1:
        raise ValueError(f"`repeats` must be a positive integer. Received: repeats={repeats!r}")
    if isinstance(warmup, bool) or not isinstance(warmup, (int, np.integer)) or warmup < 0:
        raise ValueError(f"`warmup` must be a non-negative integer. Received: warmup={warmup!r}")
    return int(repeats), int(warmup)


def _batch_size_of(inputs: dict) -> int:
    sizes = {name: int(np.shape(value)[0]) for name, value in inputs.items()}
    if not sizes or len(set(sizes.values())) != 1 or min(sizes.values()) < 1:
        raise ValueError(
            "`inputs` must map input names to arrays with the same, non-zero number of videos "
            f"on axis 0. Received: {sizes}"
        )
    return next(iter(sizes.values()))


def time_head_per_video(
    model,
    inputs: dict,
    repeats: int = 50,
    warmup: int = 5,
    mode: str = "predict",
    device: str | None = None,
) -> TimingResult:
    """Time the head on precomputed embeddings, one video per call (batch 1).

    Videos are taken in turn from ``inputs`` (cycling when ``repeats`` exceeds their
    number), so caches do not flatter the result. The first ``warmup`` calls (graph
    tracing, memory allocation) are not timed.

    Args:
        model: a Keras model whose inputs are the keys of ``inputs``
            (``left_embedding``, ``right_embedding``, ``pose``).
        inputs: dict of arrays with the videos on axis 0.
        repeats: timed calls.
        warmup: untimed calls before them.
        mode: ``"predict"`` times ``model.predict(x, verbose=0)`` as the authors' code
            does (in Keras 3 this includes building a data pipeline on every call, tens
            of ms on a CPU); ``"predict_on_batch"`` times the compiled prediction step
            alone; ``"call"`` times eager ``model(x, training=False)``; ``"fast"`` times
            :meth:`FastHead.predict <stadnet_keras.models.fast_head.FastHead.predict>` built
            from the model's weights (a model it does not support falls back to
            ``predict_on_batch``, logged at debug level and named in ``method``).
        device: label to record (default: :func:`device_description`).

    Returns:
        A :class:`TimingResult` with ``method``
        ``"head (precomputed embeddings, batch 1, <mode>)"``.
    """
    repeats, warmup = _check_counts(repeats, warmup)
    if mode not in HEAD_TIMING_MODES:
        raise ValueError(f"`mode` must be one of {', '.join(HEAD_TIMING_MODES)}. Received: mode={mode!r}")
    num_videos = _batch_size_of(inputs)
    arrays = {name: np.asarray(value) for name, value in inputs.items()}
    label = mode
    if mode == "fast":
        from stadnet_keras.models.fast_head import FastHead

        fast = FastHead.from_head(model)
        if fast is None:
            logger.debug("time_head_per_video: FastHead does not support %r; timing predict_on_batch", model)
            mode, label = "predict_on_batch", "fast unavailable: predict_on_batch"
        else:
            model = fast

    def one(index):
        sample = model_input({name: value[index : index + 1] for name, value in arrays.items()}, model)
        if mode == "predict":
            return model.predict(sample, verbose=0)
        if mode == "predict_on_batch":
            return model.predict_on_batch(sample)
        if mode == "fast":
            return model.predict(sample)
        return model(sample, training=False)

    for step in range(warmup):
        one(step % num_videos)
    times = []
    for step in range(repeats):
        index = step % num_videos
        sample_start = time.perf_counter()
        result = one(index)
        _materialise(result)
        times.append(time.perf_counter() - sample_start)
    return TimingResult.from_times(
        f"head (precomputed embeddings, batch 1, {label})",
        times,
        warmup,
        num_videos,
        device or device_description(),
    )


def model_input(batch: dict, model):
    """``batch`` as a Keras model wants it: the bare array for a one-input model
    (Keras warns about a dict there), else the dict keyed by input name."""
    inputs = getattr(model, "inputs", None)
    if isinstance(inputs, (list, tuple)) and len(inputs) == 1 and len(batch) == 1:
        return next(iter(batch.values()))
    return batch


def _materialise(result) -> None:
    """Force asynchronous results (tensors on a GPU) to be computed before the clock stops."""
    values = result.values() if isinstance(result, dict) else result if isinstance(result, (list, tuple)) else [result]
    for value in values:
        if hasattr(value, "numpy"):
            value.numpy()


def time_end_to_end(
    predict_video: Callable[[Any], Any],
    videos: Sequence,
    repeats: int = 3,
    warmup: int = 1,
    device: str | None = None,
) -> TimingResult:
    """Time a whole-pipeline callable (pose, depth, crops, CNN, head) on each video.

    ``predict_video(video)`` is called ``warmup`` times on the first video untimed,
    then ``repeats`` times on every video; the median is over all timed calls.

    Args:
        predict_video: callable taking one element of ``videos`` (a path or frames).
        videos: the videos (at least one).
        repeats: timed calls per video.
        warmup: untimed calls before timing.
        device: label to record (default: :func:`device_description`).

    Returns:
        A :class:`TimingResult` with ``method`` ``"end to end (pose, crops, CNN, head)"``.

    Example:
        >>> result = time_end_to_end(lambda video: sum(video), [[1, 2], [3]], repeats=2)
        >>> result.repeats
        4
    """
    repeats, warmup = _check_counts(repeats, warmup)
    if not callable(predict_video):
        raise ValueError(f"`predict_video` must be callable. Received: {type(predict_video).__name__}")
    videos = list(videos)
    if not videos:
        raise ValueError("`videos` must hold at least one video. Received: an empty sequence")
    for _ in range(warmup):
        predict_video(videos[0])
    times = []
    for video in videos:
        for _ in range(repeats):
            start = time.perf_counter()
            _materialise(predict_video(video))
            times.append(time.perf_counter() - start)
    return TimingResult.from_times(
        "end to end (pose, crops, CNN, head)", times, warmup, len(videos), device or device_description()
    )
