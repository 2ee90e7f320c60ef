"""Benchmark of the skeleton filter and the pose descriptors (``stadnet_keras.pose``), CPU.

For one 40-frame sequence (BODY_25 body + both 21-point hands, random misses), compares
the vectorised code with a plain per-frame, per-joint Python reference written here that
computes the same numbers (checked with ``np.allclose`` before timing). Median
milliseconds over ``repeats``:

- ``filter``: :func:`~stadnet_keras.pose.filter.filter_pose` (body + hands, 67 keypoints);
- ``filter_stream_frame``: one :meth:`PoseStreamFilter.push` (the per-frame latency of
  the streaming form; the reference is the per-joint loop for one frame);
- ``descriptors``: ``upper_body`` + ``body_pose_vector`` + both ``hand_pose_vector`` +
  ``dynamic_features`` on the 40 filtered frames;
- ``total``: filter + descriptors.

Run:
    .venv/bin/python benchmarks/bench_pose.py [--repeats 20] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

from stadnet_keras.pose.descriptors import (  # noqa: E402
    BODY_ANATOMICAL_PAIRS,
    BODY_NON_ANATOMICAL_PAIRS,
    BODY_PAIRS,
    BODY_TRIPLETS,
    HAND_EDGES,
    HAND_JOINTS,
    HAND_PAIRS,
    HAND_TRIPLETS,
    body_pose_vector,
    dynamic_features,
    hand_pose_vector,
    upper_body,
)
from stadnet_keras.pose.filter import PoseStreamFilter, filter_pose  # noqa: E402
from stadnet_keras.pose.keypoints import UPPER_BODY, PoseSequence  # noqa: E402

FRAMES = 40
FPS = 10.0
FILTER_KWARGS = dict(window=7, max_replacements=7, sigma=1.0, threshold=0.0)


# --------------------------------------------------------------------------- data
def make_sequence(frames: int = FRAMES, seed: int = 0) -> tuple[PoseSequence, np.ndarray]:
    """A moving upper body with jitter and misses (reference-frame pixels) and neck depths."""
    rng = np.random.default_rng(seed)
    base = {1: (960, 400), 0: (960, 280), 2: (830, 410), 3: (800, 560), 4: (820, 700),
            5: (1090, 410), 6: (1120, 560), 7: (1100, 700)}
    body = np.zeros((frames, 25, 3), np.float32)
    time_axis = np.arange(frames)[:, None]
    for index, (x, y) in base.items():
        body[:, index, 0] = x + 40 * np.sin(time_axis[:, 0] / 5 + index)
        body[:, index, 1] = y + 30 * np.cos(time_axis[:, 0] / 7 + index)
        body[:, index, 2] = rng.uniform(0.3, 1.0, frames)
    body[:, 8:, :2] = rng.uniform(0, 1000, (frames, 17, 2))
    body[:, 8:, 2] = rng.uniform(0.3, 1.0, (frames, 17))
    hands = []
    for wrist in (7, 4):
        hand = np.zeros((frames, 21, 3), np.float32)
        hand[..., :2] = body[:, wrist, None, :2] + rng.normal(0, 30, (frames, 21, 2))
        hand[..., 2] = rng.uniform(0.2, 1.0, (frames, 21))
        hands.append(hand)
    for points in (body, *hands):
        missing = rng.random(points.shape[:2]) < 0.12
        for joint in range(points.shape[1]):
            if rng.random() < 0.3:  # a longer burst now and then (exercises the wipe)
                start = rng.integers(0, frames)
                missing[start : start + rng.integers(2, 12), joint] = True
        points[missing] = 0.0
    depth = (1.8 + 0.3 * np.sin(np.arange(frames) / 9)).astype(np.float32)
    return PoseSequence(body, hands[0], hands[1], fps=FPS, width=1920, height=1080, source="bench"), depth


# --------------------------------------------------------------------------- plain-Python reference
def _reference_step(slots, counter, sample, max_replacements):
    """Eqs. 1-2 for one keypoint: enter ``sample`` (tuple or None) into ``slots``."""
    window = len(slots)
    slots = slots[1:] + [sample]
    earlier = slots[:-1]
    if sample is None:
        if counter >= max_replacements and counter > 0:
            return [None] * window, 0
        if all(s is not None for s in earlier) and counter < max_replacements:
            slots[-1] = slots[-2]
            return slots, counter + 1
        return slots, 0
    if all(s is None for s in earlier):
        slots = [sample] * window
    return slots, 0


def _reference_smooth(slots, weights):
    half = (len(slots) - 1) // 2
    if slots[half] is None:
        return (0.0, 0.0, 0.0)
    sx = sy = sc = total = 0.0
    for weight, slot in zip(weights, slots):
        if slot is not None:
            sx += weight * slot[0]
            sy += weight * slot[1]
            sc += weight * slot[2]
            total += weight
    return (sx / total, sy / total, sc / total)


def _sample(raw, threshold):
    return (float(raw[0]), float(raw[1]), float(raw[2])) if raw[2] > threshold else None


def reference_filter(points: np.ndarray, window=7, max_replacements=7, sigma=1.0, threshold=0.0) -> np.ndarray:
    """The skeleton filter (offline, edges replicated), one keypoint and one frame at a time."""
    frames, joints, _ = points.shape
    half = (window - 1) // 2
    weights = [math.exp(-((k - half) ** 2) / (2 * sigma * sigma)) for k in range(window)]
    output = np.zeros((frames, joints, 3), np.float32)
    padded = [0] * half + list(range(frames)) + [frames - 1] * half
    for joint in range(joints):
        slots, counter = [None] * window, 0
        for step, frame_index in enumerate(padded):
            slots, counter = _reference_step(slots, counter, _sample(points[frame_index, joint], threshold),
                                             max_replacements)
            if step >= 2 * half:
                output[step - 2 * half, joint] = _reference_smooth(slots, weights)
    return output


class ReferenceStream:
    """Streaming reference for one part: each push loops over the keypoints (steady state only)."""

    def __init__(self, num_joints, window=7, max_replacements=7, sigma=1.0, threshold=0.0):
        half = (window - 1) // 2
        self.weights = [math.exp(-((k - half) ** 2) / (2 * sigma * sigma)) for k in range(window)]
        self.slots = [[None] * window for _ in range(num_joints)]
        self.counters = [0] * num_joints
        self.max_replacements, self.threshold = max_replacements, threshold

    def push(self, frame):
        output = np.zeros((len(self.slots), 3), np.float32)
        for joint in range(len(self.slots)):
            self.slots[joint], self.counters[joint] = _reference_step(
                self.slots[joint], self.counters[joint], _sample(frame[joint], self.threshold), self.max_replacements)
            output[joint] = _reference_smooth(self.slots[joint], self.weights)
        return output


def _angle(ax, ay, bx, by) -> float:
    return math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by)


def _reference_quantities(points, present, pairs, triplets, nose, neck):
    """Pair vectors, lengths, triplet angles, line angles of one frame, plain Python."""
    count = sum(present)
    if count:
        mx = sum(p[0] for p, m in zip(points, present) if m) / count
        my = sum(p[1] for p, m in zip(points, present) if m) / count
    else:
        mx = my = 0.0
    sxx = sum((p[0] - mx) ** 2 for p, m in zip(points, present) if m)
    syy = sum((p[1] - my) ** 2 for p, m in zip(points, present) if m)
    sxy = sum((p[0] - mx) * (p[1] - my) for p, m in zip(points, present) if m)
    theta = 0.5 * math.atan2(2 * sxy, sxx - syy)
    ux, uy = math.cos(theta), math.sin(theta)
    if present[nose] and present[neck]:
        rx, ry = points[nose][0] - points[neck][0], points[nose][1] - points[neck][1]
    else:
        rx, ry = 0.0, -1.0
    sign = ux * rx + uy * ry
    if sign == 0.0:
        sign = -uy
    if sign == 0.0:
        sign = ux
    if sign < 0:
        ux, uy = -ux, -uy
    vectors, lengths, line = [], [], []
    for a, b in pairs:
        if present[a] and present[b]:
            vx, vy = points[b][0] - points[a][0], points[b][1] - points[a][1]
            vectors.append((vx, vy))
            lengths.append(math.hypot(vx, vy))
            line.append(_angle(vx, vy, ux, uy) if count >= 2 else 0.0)
        else:
            vectors.append((0.0, 0.0))
            lengths.append(0.0)
            line.append(0.0)
    angles = []
    for end1, centre, end2 in triplets:
        if present[end1] and present[centre] and present[end2]:
            c = points[centre]
            angles.append(_angle(points[end1][0] - c[0], points[end1][1] - c[1],
                                 points[end2][0] - c[0], points[end2][1] - c[1]))
        else:
            angles.append(0.0)
    return vectors, lengths, angles, line


def reference_body_vector(xy, present, layout="paper") -> np.ndarray:
    rows = []
    for frame in range(xy.shape[0]):
        points = [(float(x), float(y)) for x, y in xy[frame]]
        mask = [bool(m) for m in present[frame]]
        vectors, lengths, angles, line = _reference_quantities(points, mask, BODY_PAIRS, BODY_TRIPLETS, 1, 0)
        if layout == "paper":
            chosen = [BODY_PAIRS.index(p) for p in BODY_NON_ANATOMICAL_PAIRS]
            line_chosen = list(range(len(BODY_PAIRS)))
        else:
            chosen = list(range(len(BODY_PAIRS)))
            line_chosen = [BODY_PAIRS.index(p) for p in BODY_ANATOMICAL_PAIRS]
        row = []
        for index in chosen:
            row += list(vectors[index])
        row += [lengths[index] for index in chosen] + angles + [line[index] for index in line_chosen]
        rows.append(row)
    return np.asarray(rows, np.float32).reshape(xy.shape[0], 97)


def reference_hand_vector(xy, present, side="right") -> np.ndarray:
    rows = []
    for frame in range(xy.shape[0]):
        points = [(float(xy[frame, j, 0]), float(xy[frame, j, 1])) for j in HAND_JOINTS[side]]
        mask = [bool(present[frame, j]) for j in HAND_JOINTS[side]]
        vectors, lengths, angles, line = _reference_quantities(points, mask, HAND_PAIRS, HAND_TRIPLETS, 0, 1)
        row = []
        for vector in vectors:
            row += list(vector)
        row += lengths + angles + [line[HAND_PAIRS.index(edge)] for edge in HAND_EDGES]
        rows.append(row)
    return np.asarray(rows, np.float32).reshape(xy.shape[0], 54)


def reference_upper_body(body, threshold=0.0):
    frames = body.shape[0]
    xy = np.zeros((frames, 8, 2), np.float32)
    present = np.zeros((frames, 8), bool)
    for frame in range(frames):
        for position, index in enumerate(UPPER_BODY):
            if body[frame, index, 2] > threshold:
                xy[frame, position] = body[frame, index, :2]
                present[frame, position] = True
    return xy, present


def reference_dynamic(xy, present, depth, fps, layout="paper", reference_depth=1.5) -> np.ndarray:
    frames = xy.shape[0]
    normal = np.zeros((frames, 8, 2), np.float64)
    valid = np.zeros((frames, 8), bool)
    for frame in range(frames):
        if not present[frame, 0]:
            continue
        scale = float(depth[frame]) / reference_depth
        for joint in range(8):
            if present[frame, joint]:
                valid[frame, joint] = True
                normal[frame, joint, 0] = (float(xy[frame, joint, 0]) - float(xy[frame, 0, 0])) * scale
                normal[frame, joint, 1] = (float(xy[frame, joint, 1]) - float(xy[frame, 0, 1])) * scale
    pose = reference_body_vector(normal, valid, layout)
    clip = lambda k: min(max(k, 0), frames - 1)  # noqa: E731
    motion = np.zeros((frames, 32), np.float64)
    for k in range(frames):
        for joint in range(8):
            if valid[k, joint] and valid[clip(k + 1), joint] and valid[clip(k - 1), joint]:
                for axis in range(2):
                    motion[k, 2 * joint + axis] = (
                        normal[clip(k + 1), joint, axis] - normal[clip(k - 1), joint, axis]) * fps
            if valid[k, joint] and valid[clip(k + 2), joint] and valid[clip(k - 2), joint]:
                for axis in range(2):
                    motion[k, 16 + 2 * joint + axis] = (
                        normal[clip(k + 2), joint, axis] + normal[clip(k - 2), joint, axis]
                        - 2 * normal[k, joint, axis]) * fps
    return np.concatenate([pose, motion.astype(np.float32)], axis=1)


# --------------------------------------------------------------------------- pipelines
def vectorised_filter(sequence):
    # the paper's rules for every keypoint, as the per-joint reference (hands not moved with the wrist)
    return filter_pose(sequence, hands_follow_wrist=False, **FILTER_KWARGS)


def reference_filter_pose(sequence):
    return tuple(reference_filter(getattr(sequence, name), **FILTER_KWARGS)
                 for name in ("body", "hand_left", "hand_right"))


def vectorised_descriptors(body, depth):
    xy, present = upper_body(body)
    return (
        body_pose_vector(xy, present, "paper"),
        hand_pose_vector(xy, present, "left"),
        hand_pose_vector(xy, present, "right"),
        dynamic_features(xy, present, depth, FPS, "paper"),
    )


def reference_descriptors(body, depth):
    xy, present = reference_upper_body(body)
    return (
        reference_body_vector(xy, present, "paper"),
        reference_hand_vector(xy, present, "left"),
        reference_hand_vector(xy, present, "right"),
        reference_dynamic(xy, present, depth, FPS, "paper"),
    )


def _median_ms(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)


def _check_same(name, vectorised, reference) -> None:
    for got, want in zip(vectorised, reference):
        if not np.allclose(got, want, rtol=1e-5, atol=1e-3):
            worst = float(np.max(np.abs(np.asarray(got, np.float64) - want)))
            raise AssertionError(f"{name}: vectorised and reference differ (max abs difference {worst})")


def run(repeats: int = 20, frames: int = FRAMES, seed: int = 0) -> dict:
    """Time vectorised vs reference; returns ``{"frames", "repeats", "results": {name: {...}}}``.

    Each result holds ``vectorised_ms``, ``reference_ms`` (medians) and ``speedup``
    (reference / vectorised). Raises ``AssertionError`` if the two disagree.
    """
    sequence, depth = make_sequence(frames, seed)
    filtered = vectorised_filter(sequence)
    _check_same("filter", (filtered.body, filtered.hand_left, filtered.hand_right), reference_filter_pose(sequence))
    _check_same("descriptors", vectorised_descriptors(filtered.body, depth),
                reference_descriptors(filtered.body, depth))
    # Streaming: after the same warm-up, one steady-state push of each form must agree.
    stream = PoseStreamFilter(hands_follow_wrist=False, **FILTER_KWARGS)
    parts = ("body", "hand_left", "hand_right")
    references = [ReferenceStream(getattr(sequence, name).shape[1], **FILTER_KWARGS) for name in parts]
    stream.push(*(getattr(sequence, name)[0] for name in parts))
    for reference in references:  # the reference has no edge replication: enter the first frame 4 times
        for _ in range(stream.delay + 1):
            reference.push(getattr(sequence, parts[references.index(reference)])[0])
    for index in range(1, frames):
        got = stream.push(*(getattr(sequence, name)[index] for name in parts))
        want = [reference.push(getattr(sequence, name)[index]) for reference, name in zip(references, parts)]
        if index >= stream.delay:
            _check_same("stream", got, want)
    last = [getattr(sequence, name)[frames - 1] for name in parts]

    def stream_push():
        stream.push(*last)

    def reference_push():
        for reference, frame in zip(references, last):
            reference.push(frame)

    timings = {
        "filter": (lambda: vectorised_filter(sequence), lambda: reference_filter_pose(sequence)),
        "filter_stream_frame": (stream_push, reference_push),
        "descriptors": (lambda: vectorised_descriptors(filtered.body, depth),
                        lambda: reference_descriptors(filtered.body, depth)),
        "total": (lambda: vectorised_descriptors(vectorised_filter(sequence).body, depth),
                  lambda: reference_descriptors(reference_filter_pose(sequence)[0], depth)),
    }
    results = {}
    for name, (fast, slow) in timings.items():
        fast_ms, slow_ms = _median_ms(fast, repeats), _median_ms(slow, repeats)
        results[name] = {"vectorised_ms": fast_ms, "reference_ms": slow_ms, "speedup": slow_ms / fast_ms}
    return {"frames": frames, "repeats": repeats, "joints": 25 + 21 + 21, "results": results}


def format_table(figures: dict) -> str:
    lines = [
        f"pose benchmark: {figures['frames']} frames, {figures['joints']} keypoints, "
        f"median of {figures['repeats']} repeats (ms)",
        f"{'stage':<22}{'vectorised':>12}{'reference':>12}{'speedup':>10}",
    ]
    for name, row in figures["results"].items():
        lines.append(f"{name:<22}{row['vectorised_ms']:>12.3f}{row['reference_ms']:>12.3f}{row['speedup']:>9.1f}x")
    lines.append("filter_stream_frame: one steady-state PoseStreamFilter.push (67 keypoints) vs a per-joint loop")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--frames", type=int, default=FRAMES)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON too")
    args = parser.parse_args(argv)
    figures = run(repeats=args.repeats, frames=args.frames)
    print(format_table(figures))
    if args.json:
        print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
