"""A synthetic *continuous* stream: synthetic gesture clips with rest periods between them.

For testing and benchmarking gesture spotting (:mod:`stadnet_keras.spotting`,
:class:`stadnet_keras.inference.live.StreamRecognizer`). One synthetic person (a subject of
:func:`stadnet_keras.data.synthetic.make_subjects`) stands in front of one background
and performs ``clips`` gestures of the synthetic classes, each drawn exactly like a clip
of ``stadnet synth`` (:func:`~stadnet_keras.data.synthetic.animate`: the right wrist
blends from its resting place into the class trajectory while the right hand holds the
class shape). Between two gestures the person is **still** in the resting pose (both
hands relaxed, shape ``none``); the arm first returns from where the clip ended to the
resting pose in ``return_frames`` frames (a smooth ease, part of the rest period, not of
the gesture). The keypoints of the whole stream then get the defects of the synthetic
generator (:func:`~stadnet_keras.data.synthetic.corrupt_keypoints` with the parameters
of :func:`~stadnet_keras.data.synthetic.make_video`): Gaussian noise, per-frame hand
jitter, jumps, dropped keypoints and bursts, also during the rest periods.

The true segments are the clips' frames (inclusive); the spotter is scored against
them with :func:`stadnet_keras.spotting.segment_scores` (temporal IoU >= 0.5).

NumPy + OpenCV only (no Keras import).

Example:
>>> stream = make_synthetic_stream(clips=4, seed=3, render=False)  # doctest: +SKIP
>>> [(s.start, s.end) for s in stream.segments], stream.labels    # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Iterator

import numpy as np

from stadnet_keras.data.synthetic import (
    REST_SHAPE,
    animate,
    class_name,
    corrupt_keypoints,
    hand_shape_points,
    make_subjects,
    parse_class_grid,
    place_hand,
    render_frames,
)
from stadnet_keras.pose.keypoints import L_ELBOW, L_WRIST, NUM_HAND_JOINTS, R_ELBOW, R_WRIST, PoseSequence
from stadnet_keras.io import atomic_write_text
from stadnet_keras.pose.openpose import write_openpose_dir
from stadnet_keras.spotting import Segment

_GEOMETRY_KEYS = ("head", "elbow_right", "wrist_right", "elbow_left", "wrist_left")


@dataclasses.dataclass
class SyntheticStream:
    """A synthetic stream and its ground truth.

    Attributes:
        frames: ``(T, H, W, 3)`` uint8 RGB frames, or ``None`` when made with ``render=False``.
        sequence: the observed (noisy, OpenPose-like) keypoints, original pixels.
        exact: the noise-free keypoints.
        segments: the true gestures, :class:`stadnet_keras.spotting.Segment` (inclusive frames).
        labels: 0-based class of each true segment.
        class_names: names of the classes (``trajectory-shape``).
        static: ``(T, 2)`` object array of per-frame static shape names ``[left, right]``.
        fps: frame rate.
    """

    frames: np.ndarray | None
    sequence: PoseSequence
    exact: PoseSequence
    segments: list
    labels: list
    class_names: list
    static: np.ndarray
    fps: float

    def __len__(self) -> int:
        return len(self.sequence)

    def keypoints(self) -> Iterator[dict]:
        """One person dict ``{"body", "hand_left", "hand_right"}`` per frame (observed keypoints)."""
        for index in range(len(self.sequence)):
            yield {
                "body": self.sequence.body[index],
                "hand_left": self.sequence.hand_left[index],
                "hand_right": self.sequence.hand_right[index],
            }

    def truth(self) -> list[dict]:
        """``[{"start", "end", "label", "name"}, ...]`` (JSON-serialisable)."""
        return [
            {"start": segment.start, "end": segment.end, "label": int(label), "name": self.class_names[label]}
            for segment, label in zip(self.segments, self.labels)
        ]

    def write(self, directory, name: str = "stream") -> dict:
        """Write ``NAME.avi`` (MJPG), OpenPose JSON in ``NAME_pose/`` and ``NAME_truth.json``.

        Returns:
            ``{"video": path, "pose_dir": path, "truth": path}``.
        """
        from stadnet_keras.video import write_video

        if self.frames is None:
            raise ValueError(f"{directory}: this stream was made with render=False; there are no frames to write. Received: frames=None")
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        video = write_video(directory / f"{name}.avi", self.frames, self.fps)
        pose_dir = directory / f"{name}_pose"
        write_openpose_dir(self.sequence, pose_dir, name)
        truth = directory / f"{name}_truth.json"
        atomic_write_text(truth, json.dumps({"fps": self.fps, "class_names": self.class_names,
                                             "segments": self.truth()}, indent=2) + "\n")
        return {"video": Path(video), "pose_dir": pose_dir, "truth": truth}


def _smooth_step(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _still(motion: dict, frame: int, count: int) -> dict:
    """``count`` frames frozen on frame ``frame`` of an animation."""
    return {
        "body": np.repeat(motion["body"][frame : frame + 1], count, axis=0),
        "geometry": {key: np.repeat(motion["geometry"][key][frame : frame + 1], count, axis=0) for key in _GEOMETRY_KEYS},
    }


def _ease(source: dict, target: dict, count: int) -> dict:
    """``count`` frames easing from frame ``source`` (last of a clip) to frame ``target`` (rest)."""
    weights = _smooth_step(np.arange(1, count + 1) / (count + 1.0))
    body = source["body"][-1][None] * (1 - weights[:, None, None]) + target["body"][0][None] * weights[:, None, None]
    body[..., 2] = source["body"][-1][None, :, 2]
    geometry = {
        key: source["geometry"][key][-1][None] * (1 - weights[:, None]) + target["geometry"][key][0][None] * weights[:, None]
        for key in _GEOMETRY_KEYS
    }
    return {"body": body.astype(np.float32), "geometry": geometry}


def _hand_points(motion: dict, shape_right: str, hand_length: float) -> dict[str, np.ndarray]:
    """Exact hand keypoints ``(n, 21, 2)`` per side, as :func:`render_frames` places them."""
    points = {}
    for side, shape in (("right", shape_right), ("left", REST_SHAPE)):
        local = hand_shape_points(shape)
        elbows, wrists = motion["geometry"][f"elbow_{side}"], motion["geometry"][f"wrist_{side}"]
        points[side] = np.stack([place_hand(local, wrist, wrist - elbow, hand_length, side)
                                 for elbow, wrist in zip(elbows, wrists)]) if len(wrists) else np.zeros((0, NUM_HAND_JOINTS, 2))
    return points


def make_synthetic_stream(
    clips: int = 12,
    classes="2x2",
    seed: int = 0,
    min_frames: int = 20,
    max_frames: int = 50,
    rest_frames=(15, 30),
    return_frames: int = 4,
    subject: int = 0,
    subjects: int = 10,
    noise: float = 1.0,
    width: int = 320,
    height: int = 240,
    fps: float = 10.0,
    render: bool = True,
    trajectories=None,
    shapes=None,
) -> SyntheticStream:
    """Concatenate synthetic gesture clips with rest periods between them.

    Args:
        clips: number of gestures.
        classes: class grid of :func:`stadnet_keras.data.synthetic.parse_class_grid`
            (``"2x2"`` = the 4 classes of ``stadnet synth``'s default); classes are drawn
            balanced (each as often as possible), in a random order.
        seed: seed of everything (subject pool, order, lengths, motion, noise).
        min_frames: shortest gesture clip, frames.
        max_frames: longest gesture clip.
        rest_frames: ``(low, high)`` frames of each rest period (before the first
            gesture, between two, after the last), inclusive; includes the
            ``return_frames`` of the arm's return.
        return_frames: frames the arm takes to return to rest after a gesture (0: it
            jumps back).
        subject: index into the subject pool ``make_subjects(subjects, seed)``; subjects
            ``0 … round(0.15 * subjects) - 1`` are the *test* subjects of ``stadnet synth
            --seed SEED --subjects SUBJECTS``.
        subjects: size of that pool.
        noise: scale of the keypoint defects (0 = exact keypoints).
        width: frame width.
        height: frame height.
        fps: frame rate.
        render: draw the frames (False: keypoints only, much faster).
        trajectories: explicit trajectory names for the class grid (as ``stadnet synth
            --trajectories``).
        shapes: explicit hand-shape names for the class grid.

    Returns:
        A :class:`SyntheticStream`.
    """
    low, high = (int(rest_frames), int(rest_frames)) if np.isscalar(rest_frames) else (int(rest_frames[0]), int(rest_frames[1]))
    if clips < 1 or not 2 <= min_frames <= max_frames or not 0 <= return_frames <= low <= high:
        raise ValueError(
            "make_synthetic_stream needs clips >= 1, 2 <= min_frames <= max_frames and "
            "0 <= return_frames <= rest_frames[0] <= rest_frames[1]. "
            f"Received: clips={clips}, frames=({min_frames}, {max_frames}), rest_frames={rest_frames}, return_frames={return_frames}"
        )
    grid = parse_class_grid(classes, trajectories, shapes)
    names = [class_name(trajectory, shape) for trajectory, shape in grid]
    rng = np.random.default_rng([seed, 20_211_004])
    pool = make_subjects(max(3, int(subjects)), seed, width, height)
    if not 0 <= subject < len(pool):
        raise ValueError(f"`subject` must index the pool of {len(pool)} subjects. Received: subject={subject}")
    person = dataclasses.replace(pool[subject], unit=pool[subject].unit * height / 240.0)
    offset = (rng.uniform(-0.05, 0.05) * width, rng.uniform(-0.03, 0.03) * height)
    labels = [int(label) for label in rng.permutation(np.resize(np.arange(len(grid)), clips))]

    # the resting pose: frame 0 of any animation (blend 0 = the arm at its resting place)
    base = animate(person, grid[0][0], 2, np.random.default_rng([seed, 1]), offset=offset)
    rest = _still(base, 0, 1)
    unit, hand_length = base["unit"], base["hand_length"]

    pieces, segments, cursor = [], [], 0  # pieces: (motion, right-hand shape, gesture?)

    def add_rest(previous, count):
        nonlocal cursor
        ease = min(return_frames, count) if previous is not None else 0
        if ease:
            pieces.append((_ease(previous, rest, ease), REST_SHAPE))
        if count - ease:
            pieces.append((_still(rest, 0, count - ease), REST_SHAPE))
        cursor += count

    add_rest(None, int(rng.integers(low, high + 1)))
    previous = None
    for label in labels:
        trajectory, shape = grid[label]
        frames = int(rng.integers(min_frames, max_frames + 1))
        motion = animate(person, trajectory, frames, rng, offset=offset)
        pieces.append(({"body": motion["body"], "geometry": motion["geometry"]}, shape))
        segments.append(Segment(cursor, cursor + frames - 1))
        cursor += frames
        previous = motion
        add_rest(previous, int(rng.integers(low, high + 1)))

    body = np.concatenate([motion["body"] for motion, _ in pieces]).astype(np.float32)
    hands = {"left": [], "right": []}
    images, static = [], []
    for motion, shape in pieces:
        points = _hand_points(motion, shape, hand_length)
        for side in hands:
            hands[side].append(points[side])
        count = motion["body"].shape[0]
        static += [[REST_SHAPE, shape]] * count
        if render:
            # one background for the whole stream: the same background seed for every piece
            frames, _, _ = render_frames(person, {**motion, "unit": unit, "hand_length": hand_length}, shape,
                                         np.random.default_rng([seed, 2]), width, height)
            images.append(frames)
    exact_hands = {}
    for side, parts in hands.items():
        array = np.zeros((body.shape[0], NUM_HAND_JOINTS, 3), np.float32)
        array[..., :2] = np.concatenate(parts)
        array[..., 2] = 1.0
        exact_hands[side] = array
    exact = PoseSequence(body, hand_left=exact_hands["left"], hand_right=exact_hands["right"], fps=float(fps),
                         width=width, height=height, source="synthetic-stream")
    # the defects of make_video, applied to the whole stream at once
    noisy_rng = np.random.default_rng([seed, 3])
    observed_body = corrupt_keypoints(body, noisy_rng, width, height, sigma=1.2 * noise, drop=0.03 * noise,
                                      jump=0.01 * noise, bursts=(R_ELBOW, R_WRIST, L_ELBOW, L_WRIST),
                                      burst_rate=0.02 * noise)
    observed_hands = {
        side: corrupt_keypoints(exact_hands[side], noisy_rng, width, height, sigma=0.7 * noise, drop=0.05 * noise,
                                jump=0.005 * noise, miss_all=0.08 * noise, confidence=(0.25, 0.9),
                                frame_jitter=0.8 * noise)
        for side in ("left", "right")
    }
    observed = exact.replace(body=observed_body, hand_left=observed_hands["left"], hand_right=observed_hands["right"])
    return SyntheticStream(
        frames=np.concatenate(images) if render else None,
        sequence=observed,
        exact=exact,
        segments=segments,
        labels=labels,
        class_names=names,
        static=np.array(static, dtype=object).reshape(-1, 2),
        fps=float(fps),
    )


__all__ = ["SyntheticStream", "make_synthetic_stream"]
