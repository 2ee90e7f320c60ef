"""Continuous gesture spotting: a motion-energy detector with hysteresis (NumPy only).

The paper's future work (§10) asks for "a motion detector for gesture start and end".
Here the motion energy of frame ``t`` is the mean speed of the present upper-body joints
of the *scale-normalised* skeleton ``p̂`` (``docs/architecture.md#scale-normalisation``), so it does not depend on where the
person stands or how far from the camera:

    E_t = mean_i || p̂ⁱ_t − p̂ⁱ_{t−1} || · fps        (normalised pixels per second)

smoothed by an exponential moving average. A segment starts when the smoothed energy
stays above ``start_threshold`` for ``start_frames`` frames and ends when it stays below
``stop_threshold`` (``< start_threshold``: hysteresis) for ``stop_frames`` frames.
Segments shorter than ``min_length`` are dropped; a segment reaching ``max_length`` is
closed there (and a new one may start at once). Start and end frames include the frames
it took to confirm the transition, so a segment covers the motion, not the detection.

Both forms give the same segments: :class:`MotionSpotter` takes one frame at a time
(for a live stream), :func:`spot_segments` takes a whole energy curve.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class SpottingConfig:
    """Parameters of the motion-energy detector.

    Args:
        start_threshold: smoothed energy above which motion starts (normalised px/s).
        stop_threshold: smoothed energy below which motion stops; must be
            ``<= start_threshold``.
        start_frames: frames above ``start_threshold`` needed to open a segment.
        stop_frames: frames below ``stop_threshold`` needed to close it.
        min_length: shortest segment kept, in frames.
        max_length: longest segment; a longer motion is cut at this length.
        smoothing: EMA factor in ``(0, 1]`` (1 = no smoothing).

    Defaults (frame counts are for 10 fps, the rate of IsoGD and of the synthetic set;
    :func:`stadnet_keras.inference.live.scale_spotting` converts them to another frame rate)
    were measured on the energy of the filtered, scale-normalised skeleton:

    - real IsoGD clips through MediaPipe (6 clips of ``isogd_sample``): a still person
      gives 3-15 px/s, arm motion 100-300 px/s, pauses inside a gesture 10-50 px/s;
    - the synthetic stream (:func:`stadnet_keras.data.synthetic_stream.make_synthetic_stream`,
      keypoint noise of the synthetic generator): rest 17-35 px/s (median ~30, the 1.2 px
      keypoint noise), gestures 50-300 px/s (5th percentile ~50, median ~130).

    ``start_threshold = 60`` lies above both noise floors and below nearly all gesture
    frames; ``stop_threshold = 40`` just above the synthetic rest noise (30 closes
    segments late or merges them, 50 splits gestures at their slow parts) and far above real rest;
    ``stop_frames = 4`` (0.4 s) bridges the noise spikes of a rest period and the slow
    turning points of a gesture. On 8 synthetic streams of 16 gestures (seeds 10-17,
    depth estimators of ``stadnet train-depth --synthetic``) this gives precision 0.98 /
    recall 0.98 at temporal IoU >= 0.5, and precision 0.95 / recall 0.98 on 8 other
    streams (seeds 100-107); stop 30 / 3 frames gave 0.81 / 0.80 there
    (``benchmarks/stream_spotting.py`` runs the live form). Segments end ~8-10 frames
    after the true end (filter spread, smoothing lag, the arm's return to rest). A
    gesture holding still for longer than ``stop_frames`` (a held hand shape) is
    reported as two strokes (seen on real IsoGD clips).
    """

    start_threshold: float = 60.0
    stop_threshold: float = 40.0
    start_frames: int = 2
    stop_frames: int = 4
    min_length: int = 5
    max_length: int = 80
    smoothing: float = 0.5

    def __post_init__(self):
        if not self.stop_threshold <= self.start_threshold:
            raise ValueError(
                "stop_threshold must not exceed start_threshold (hysteresis). "
                f"Received: start={self.start_threshold}, stop={self.stop_threshold}"
            )
        if min(self.start_frames, self.stop_frames, self.min_length) < 1 or self.max_length < self.min_length:
            raise ValueError(
                "start_frames, stop_frames, min_length must be >= 1 and max_length >= min_length. "
                f"Received: {self.start_frames}, {self.stop_frames}, {self.min_length}, {self.max_length}"
            )
        if not 0.0 < self.smoothing <= 1.0:
            raise ValueError(f"smoothing must be in (0, 1]. Received: {self.smoothing}")


@dataclasses.dataclass(frozen=True)
class Segment:
    """A detected gesture: frames ``start`` … ``end`` inclusive."""

    start: int
    end: int

    @property
    def length(self) -> int:
        return self.end - self.start + 1


def motion_energy(normalised_joints: np.ndarray, present: np.ndarray, fps: float) -> np.ndarray:
    """Per-frame motion energy of a normalised skeleton.

    Args:
        normalised_joints: ``(T, J, 2)`` scale-normalised joint offsets ``p̂``.
        present: ``(T, J)`` presence mask.
        fps: frame rate.

    Returns:
        ``(T,)`` float32 energy; frame 0, and frames where no joint is present in both
        this frame and the previous one, have energy 0.
    """
    joints = np.asarray(normalised_joints, np.float32)
    present = np.asarray(present, bool)
    if joints.ndim != 3 or joints.shape[-1] != 2 or present.shape != joints.shape[:2]:
        raise ValueError(
            "motion_energy expects joints (T, J, 2) and present (T, J). "
            f"Received: {joints.shape} and {present.shape}"
        )
    energy = np.zeros(joints.shape[0], np.float32)
    if joints.shape[0] < 2:
        return energy
    both = present[1:] & present[:-1]
    speed = np.linalg.norm(joints[1:] - joints[:-1], axis=-1) * both
    count = both.sum(axis=1)
    energy[1:] = np.where(count > 0, speed.sum(axis=1) / np.maximum(count, 1), 0.0) * float(fps)
    return energy


class MotionSpotter:
    """Streaming gesture spotter: feed one energy value per frame, get closed segments.

    Example:
    >>> spotter = MotionSpotter(SpottingConfig(start_threshold=1, stop_threshold=0.5,
    ...                                        start_frames=1, stop_frames=1, min_length=2, smoothing=1))
    >>> [s for e in [0, 2, 2, 2, 0, 0] for s in spotter.push(e)]
    [Segment(start=1, end=3)]
    """

    def __init__(self, config: SpottingConfig | None = None):
        self.config = config or SpottingConfig()
        self.reset()

    def reset(self) -> None:
        self.frame = -1
        self.smoothed = None
        self.active = False
        self.start = 0
        self.run = 0  # consecutive frames confirming the pending transition

    @property
    def in_gesture(self) -> bool:
        return self.active

    def push(self, energy: float) -> list[Segment]:
        """Add the next frame's energy; returns the segments that closed at this frame."""
        config = self.config
        self.frame += 1
        value = float(energy)
        self.smoothed = value if self.smoothed is None else (
            config.smoothing * value + (1.0 - config.smoothing) * self.smoothed
        )
        closed: list[Segment] = []
        if not self.active:
            self.run = self.run + 1 if self.smoothed > config.start_threshold else 0
            if self.run >= config.start_frames:
                self.active, self.start, self.run = True, self.frame - config.start_frames + 1, 0
            return closed
        if self.smoothed < config.stop_threshold:
            self.run += 1
            if self.run >= config.stop_frames:
                end = self.frame - config.stop_frames
                closed += self._close(end)
                return closed
        else:
            self.run = 0
        if self.frame - self.start + 1 >= config.max_length:
            closed += self._close(self.frame)
        return closed

    def _close(self, end: int) -> list[Segment]:
        segment = Segment(self.start, end)
        self.active, self.run = False, 0
        return [segment] if segment.length >= self.config.min_length else []

    def flush(self) -> list[Segment]:
        """Close a segment still open at the end of the stream."""
        if not self.active:
            return []
        end = self.frame - self.run if self.run else self.frame
        return self._close(end)


def spot_segments(energy, config: SpottingConfig | None = None) -> list[Segment]:
    """Offline form of :class:`MotionSpotter` over a whole ``(T,)`` energy curve."""
    spotter = MotionSpotter(config)
    segments: list[Segment] = []
    for value in np.asarray(energy, np.float64).reshape(-1):
        segments += spotter.push(value)
    return segments + spotter.flush()


def temporal_iou(a: Segment, b: Segment) -> float:
    """Intersection over union of two inclusive frame intervals."""
    intersection = min(a.end, b.end) - max(a.start, b.start) + 1
    if intersection <= 0:
        return 0.0
    return intersection / float(a.length + b.length - intersection)


def match_segments(predicted, truth, min_iou: float = 0.5) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matching by temporal IoU (highest first).

    Returns:
        ``(predicted index, true index, iou)`` for every matched pair with
        ``iou >= min_iou``.
    """
    pairs = sorted(
        ((temporal_iou(p, t), i, j) for i, p in enumerate(predicted) for j, t in enumerate(truth)),
        reverse=True,
    )
    used_predicted, used_truth, matches = set(), set(), []
    for iou, i, j in pairs:
        if iou < min_iou:
            break
        if i in used_predicted or j in used_truth:
            continue
        used_predicted.add(i)
        used_truth.add(j)
        matches.append((i, j, iou))
    return sorted(matches, key=lambda match: match[1])


def segment_scores(predicted, truth, min_iou: float = 0.5) -> dict[str, float]:
    """Precision, recall and F1 of detected segments against true ones (IoU >= ``min_iou``)."""
    matches = match_segments(predicted, truth, min_iou)
    precision = len(matches) / len(predicted) if predicted else float(not truth)
    recall = len(matches) / len(truth) if truth else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": precision, "recall": recall, "f1": f1, "matched": len(matches),
            "predicted": len(predicted), "true": len(truth)}
