"""The synthetic gesture set (``stadnet synth``): IsoGD-format videos, lists and OpenPose JSON.

A cartoon person (head, hair, neck, shirt, two arms, two hands with fingers) is drawn
with OpenCV on a varied background, 320×240 at 10 fps. The right arm (the person's
own right, image left) performs an **arm trajectory** while its hand holds a **hand
shape**; the left arm rests with a relaxed hand. A class is one (trajectory, shape)
pair, so with a full grid (every trajectory with every shape) neither the pose alone
nor the hand crops alone separate the classes: the default ``--classes 2x2`` gives

====  ==========  ================  =========
label  trajectory  right-hand shape  name
====  ==========  ================  =========
1      circle      5 (open palm)     circle-5
2      circle      A (fist)          circle-A
3      swipe       5 (open palm)     swipe-5
4      swipe       A (fist)          swipe-A
====  ==========  ================  =========

Trajectories: ``circle`` (a loop beside the head), ``swipe`` (across the chest and
back), ``raise`` (up over the head and down), ``wave`` (small side-to-side at head
height), ``diagonal`` (down-out to up-in and back). Shapes (named after the static
classes :data:`~stadnet_keras.data.records.STATIC_CLASS_NAMES`): ``5`` open palm, ``A``
fist (thumb alongside), ``V`` index + middle, ``L`` index + thumb at a right angle,
``D`` index up, ``Y`` thumb + little finger, ``W`` three fingers; the resting hand is
``none`` (fingers together).

Output layout (``DIR``)::

    train_list.txt valid_list.txt test_list.txt   IsoGD format, labels 1..C
    train/001/M_00001.avi …                      MJPG videos (no K_ depth files)
    pose/train/001/M_00001/M_00001_<12-digit frame>_keypoints.json
                                                 OpenPose 1.3 JSON (BODY_25 + hands)
    static_labels/train/001/M_00001.csv          per frame: frame,left,right (shape names)
    classes.txt                                  class names, line i = label i (1-based)
    manifest.csv                                 video,label,split,subject,pose_dir
    synth.json                                   the generation parameters

The JSON holds the drawn keypoints with realistic defects: Gaussian pixel noise, a
per-frame jitter of each hand, rare large jumps, dropped keypoints (single frames and
bursts of 2-4 frames on the elbows / wrists), whole hands missed in some frames, and
nothing for points outside the image. Subjects (body size, position, skin, shirt and
hair colours) come from a pool split disjointly between train / valid / test; each
video also draws its background, offset, speed and length (``--min-frames`` …
``--max-frames``, 20-50 by default). Every video has its own seed, so a set is
reproducible from ``--seed``. Never a reproduction of the paper: for smoke tests,
demos and the ablation notebook.

Example:
    ``stadnet synth --out /tmp/synth --classes 2x2 --videos-per-class 6``
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from stadnet_keras.data.records import STATIC_CLASS_NAMES, VideoRecord
from stadnet_keras.pose.keypoints import L_ELBOW, L_SHOULDER, L_WRIST, NECK, NOSE, NUM_BODY_JOINTS, NUM_HAND_JOINTS, R_ELBOW, R_SHOULDER, R_WRIST, PoseSequence
from stadnet_keras.io import atomic_write_text
from stadnet_keras.progress import progress_bar
from stadnet_keras.pose.openpose import write_openpose_dir

TRAJECTORIES = ("circle", "swipe", "raise", "wave", "diagonal")
SHAPES = ("5", "A", "V", "L", "D", "Y", "W")
SHAPE_TITLES = {"5": "open palm", "A": "fist", "V": "V", "L": "L", "D": "point", "Y": "Y", "W": "W", "none": "relaxed"}
REST_SHAPE = "none"
MID_HIP, R_HIP, L_HIP, R_EYE, L_EYE, R_EAR, L_EAR = 8, 9, 12, 15, 16, 17, 18

SKIN_TONES = ((255, 224, 189), (241, 194, 125), (224, 172, 105), (198, 134, 66), (161, 102, 49), (110, 66, 35))
HAIR_COLOURS = ((30, 25, 20), (70, 45, 25), (120, 80, 40), (200, 170, 110), (90, 90, 90), (15, 15, 15))

# ------------------------------------------------------------------ hand geometry
# Hand-local coordinates in units of the hand length H (wrist -> middle fingertip):
# a = along the forearm direction, b = towards the thumb side.
_MCP = {"index": (0.45, 0.17), "middle": (0.47, 0.055), "ring": (0.45, -0.06), "little": (0.41, -0.165)}
_PHALANGES = {"index": (0.22, 0.15, 0.12), "middle": (0.25, 0.17, 0.13), "ring": (0.23, 0.16, 0.12), "little": (0.18, 0.12, 0.10)}
_FINGERS = ("index", "middle", "ring", "little")  # OpenPose order after the thumb: 5-8, 9-12, 13-16, 17-20
_THUMBS = {
    "out": ((0.10, 0.12), (0.21, 0.30), (0.30, 0.45), (0.39, 0.58)),
    "right_angle": ((0.10, 0.12), (0.18, 0.30), (0.21, 0.47), (0.24, 0.64)),
    "side": ((0.10, 0.12), (0.22, 0.22), (0.36, 0.25), (0.48, 0.23)),
    "across": ((0.10, 0.12), (0.21, 0.19), (0.31, 0.08), (0.37, -0.04)),
    "together": ((0.10, 0.12), (0.22, 0.20), (0.33, 0.22), (0.43, 0.22)),
}
# shape -> (extended fingers with spread angle in degrees, thumb pose, finger length factor)
_SHAPES = {
    "5": ({"index": 9, "middle": 0, "ring": -9, "little": -19}, "out", 1.0),
    "A": ({}, "side", 1.0),
    "V": ({"index": 11, "middle": -7}, "across", 1.0),
    "L": ({"index": 2}, "right_angle", 1.0),
    "D": ({"index": 0}, "across", 1.0),
    "Y": ({"little": -28}, "out", 1.0),
    "W": ({"index": 12, "middle": 0, "ring": -12}, "across", 1.0),
    "none": ({"index": 2, "middle": 0, "ring": -2, "little": -4}, "together", 0.9),
}


def hand_shape_points(shape: str) -> np.ndarray:
    """``(21, 2)`` hand keypoints ``(a, b)`` of a shape in hand-local units (OpenPose order)."""
    if shape not in _SHAPES:
        raise ValueError(f"unknown hand shape; expected one of {SHAPES + (REST_SHAPE,)}. Received: {shape!r}")
    extended, thumb, factor = _SHAPES[shape]
    points = np.zeros((NUM_HAND_JOINTS, 2), np.float64)
    points[1:5] = _THUMBS[thumb]
    for finger_index, finger in enumerate(_FINGERS):
        base = np.array(_MCP[finger])
        first = 5 + 4 * finger_index
        points[first] = base
        if finger in extended:
            angle = math.radians(extended[finger])
            direction = np.array([math.cos(angle), math.sin(angle)])
            position = base.copy()
            for offset, length in enumerate(_PHALANGES[finger], start=1):
                position = position + direction * length * factor
                points[first + offset] = position
        else:  # curled towards the palm (palm facing the camera): short, folds back down
            points[first + 1] = base + (0.11, 0.0)
            points[first + 2] = base + (0.03, 0.0)
            points[first + 3] = base + (-0.06, 0.0)
    return points


def place_hand(local: np.ndarray, wrist, forearm, length: float, side: str) -> np.ndarray:
    """Hand-local points -> image pixels; ``forearm`` = elbow->wrist direction, ``side`` the person's hand."""
    forearm = np.asarray(forearm, np.float64)
    along = forearm / max(np.linalg.norm(forearm), 1e-9)
    # Palm facing the camera: the right hand's thumb is on the image-right side of an upward hand.
    across = np.array([-along[1], along[0]]) if side == "right" else np.array([along[1], -along[0]])
    return np.asarray(wrist, np.float64) + length * (local[:, :1] * along + local[:, 1:2] * across)


# ------------------------------------------------------------------ drawing helpers
_SHIFT = 4
_SCALE = 1 << _SHIFT


def _point(p) -> tuple[int, int]:
    return (int(round(float(p[0]) * _SCALE)), int(round(float(p[1]) * _SCALE)))


def _line(cv2, image, a, b, colour, thickness):
    cv2.line(image, _point(a), _point(b), tuple(int(c) for c in colour), max(1, int(round(thickness))), cv2.LINE_AA, _SHIFT)


def _circle(cv2, image, centre, radius, colour):
    cv2.circle(image, _point(centre), max(1, int(round(radius * _SCALE))), tuple(int(c) for c in colour), -1, cv2.LINE_AA, _SHIFT)


def _polygon(cv2, image, points, colour):
    points = np.array([_point(p) for p in points], np.int32)
    cv2.fillPoly(image, [points], tuple(int(c) for c in colour), cv2.LINE_AA, _SHIFT)


def _darker(colour, factor=0.68):
    return tuple(int(c * factor) for c in colour)


def draw_hand(cv2, image, points: np.ndarray, shape: str, skin, length: float) -> None:
    """Draw a hand from its 21 image keypoints: palm, then fingers with a darker outline."""
    outline = _darker(skin)
    width = max(2.0, 0.12 * length)
    wrist = points[0]
    index_base, little_base = points[5], points[17]
    along = (points[9] - wrist) / max(np.linalg.norm(points[9] - wrist), 1e-9)
    across = points[5] - points[17]
    across = across / max(np.linalg.norm(across), 1e-9)
    palm = [
        wrist + across * 0.16 * length,
        points[1] + across * 0.04 * length,
        index_base + across * 0.05 * length + along * 0.03 * length,
        points[9] + along * 0.03 * length,
        little_base - across * 0.05 * length + along * 0.02 * length,
        wrist - across * 0.16 * length,
    ]
    grown = [p + (p - np.mean(palm, axis=0)) * 0.08 for p in palm]
    _polygon(cv2, image, grown, outline)
    _polygon(cv2, image, palm, skin)
    extended = _SHAPES[shape][0]
    order = [3, 2, 1, 0]  # little, ring, middle, index; the thumb last (on top)
    for finger_index in order:
        first = 5 + 4 * finger_index
        chain = points[first : first + 4]
        finger_width = width * (0.85 if finger_index == 3 else 1.0)
        if _FINGERS[finger_index] in extended:
            for a, b in zip(chain[:-1], chain[1:]):
                _line(cv2, image, a, b, outline, finger_width + 2)
            for a, b in zip(chain[:-1], chain[1:]):
                _line(cv2, image, a, b, skin, finger_width)
        else:  # a folded finger: a knuckle bump over the palm
            _line(cv2, image, chain[0] - along * 0.02 * length, chain[1], outline, finger_width + 2.5)
            _line(cv2, image, chain[0] - along * 0.02 * length, chain[1], skin, finger_width + 0.5)
    thumb = points[1:5]
    for a, b in zip(thumb[:-1], thumb[1:]):
        _line(cv2, image, a, b, outline, width * 1.15 + 2)
    for a, b in zip(thumb[:-1], thumb[1:]):
        _line(cv2, image, a, b, skin, width * 1.15)


# ------------------------------------------------------------------ subjects and motion
@dataclasses.dataclass
class Subject:
    """Appearance of one synthetic person (pixels for a 320×240 frame)."""

    identifier: str
    unit: float  # shoulder half-width in pixels
    skin: tuple
    shirt: tuple
    hair: tuple
    centre_x: float
    neck_y: float


def make_subjects(count: int, seed: int, width: int = 320, height: int = 240) -> list[Subject]:
    """``count`` subjects with varied size, position and colours."""
    import colorsys

    rng = np.random.default_rng([seed, 1_000_003])
    subjects = []
    for index in range(count):
        unit = float(rng.uniform(0.125, 0.17) * height)
        hue, saturation, value = rng.uniform(), rng.uniform(0.35, 0.9), rng.uniform(0.35, 0.9)
        shirt = tuple(int(255 * c) for c in colorsys.hsv_to_rgb(hue, saturation, value))
        skin = tuple(int(np.clip(c + rng.normal(0, 6), 0, 255)) for c in SKIN_TONES[rng.integers(len(SKIN_TONES))])
        subjects.append(
            Subject(
                identifier=f"s{index + 1:02d}",
                unit=unit,
                skin=skin,
                shirt=shirt,
                hair=HAIR_COLOURS[rng.integers(len(HAIR_COLOURS))],
                centre_x=float(width / 2 + rng.uniform(-0.09, 0.09) * width),
                neck_y=float(min(rng.uniform(0.37, 0.47) * height, height - 3.35 * unit)),
            )
        )
    return subjects


def _trajectory(name: str, phase: np.ndarray) -> np.ndarray:
    """Wrist positions ``(n, 2)`` = (outward, down) in shoulder-half-width units, relative to the shoulder."""
    tau = 2 * np.pi
    if name == "circle":
        angle = tau * phase * 1.25 + np.pi / 2
        return np.stack([0.35 + 0.7 * np.cos(angle), -0.95 + 0.7 * np.sin(angle)], axis=-1)
    if name == "swipe":
        outward = -0.3 + 1.2 * np.cos(tau * phase * 1.0)
        return np.stack([outward, -0.45 + 0.1 * np.sin(tau * phase)], axis=-1)
    if name == "raise":
        lift = np.sin(np.pi * phase)
        return np.stack([0.55 - 0.25 * lift, 0.55 - 2.1 * lift], axis=-1)
    if name == "wave":
        return np.stack([0.75 + 0.45 * np.sin(tau * 2.5 * phase), -1.05 + 0.08 * np.cos(tau * 5 * phase)], axis=-1)
    if name == "diagonal":
        travel = 0.5 - 0.5 * np.cos(tau * phase)
        return np.stack([1.0 - 1.9 * travel, 0.35 - 1.75 * travel], axis=-1)
    raise ValueError(f"unknown trajectory; expected one of {TRAJECTORIES}. Received: {name!r}")


def _elbow(shoulder, wrist, upper, fore, outward_sign):
    """Two-link inverse kinematics: elbow position, bending outwards / downwards; wrist clamped to reach."""
    delta = wrist - shoulder
    distance = np.linalg.norm(delta)
    reach = np.clip(distance, abs(upper - fore) + 1e-3, upper + fore - 1e-3)
    direction = delta / max(distance, 1e-9)
    wrist = shoulder + direction * reach
    cos_angle = np.clip((upper**2 + reach**2 - fore**2) / (2 * upper * reach), -1.0, 1.0)
    angle = math.acos(cos_angle)
    candidates = []
    for sign in (1.0, -1.0):
        c, s = math.cos(sign * angle), math.sin(sign * angle)
        rotated = np.array([direction[0] * c - direction[1] * s, direction[0] * s + direction[1] * c])
        elbow = shoulder + upper * rotated
        score = (elbow[0] - shoulder[0]) * outward_sign + 0.6 * (elbow[1] - shoulder[1])
        candidates.append((score, elbow))
    return max(candidates, key=lambda item: item[0])[1], wrist


def _smooth_step(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def animate(subject: Subject, trajectory: str, frames: int, rng, offset=(0.0, 0.0)) -> dict:
    """Noise-free body keypoints and arm geometry of one performance.

    The right wrist blends from its resting place into the trajectory (smooth ramps at
    the start and the end, a random speed warp), the body sways slightly; elbows follow
    from two-link inverse kinematics.

    Returns:
        dict with ``body (T, 25, 3)`` (confidence 1), ``geometry`` (per-frame ``head``,
        ``elbow_right``, ``wrist_right``, ``elbow_left``, ``wrist_left``), ``unit`` and
        ``hand_length`` (pixels).
    """
    unit = subject.unit
    neck0 = np.array([subject.centre_x + offset[0], subject.neck_y + offset[1]])
    upper, fore, hand = 1.65 * unit, 1.45 * unit, 1.0 * unit
    start, stop = rng.uniform(0.1, 0.2), rng.uniform(0.8, 0.92)
    time = np.linspace(0.0, 1.0, frames)
    phase = np.clip((time - start) / (stop - start), 0.0, 1.0) ** rng.uniform(0.85, 1.15)
    blend = _smooth_step(time / start) * _smooth_step((1.0 - time) / (1.0 - stop) * 0.7 + 0.3)
    path = _trajectory(trajectory, phase)
    rest = np.array([0.3, 2.95])
    sway = rng.normal(0, 0.02, size=(frames, 2)).cumsum(axis=0) * unit * 0.3
    body = np.zeros((frames, NUM_BODY_JOINTS, 3), np.float32)
    geometry = {key: np.zeros((frames, 2)) for key in ("head", "elbow_right", "wrist_right", "elbow_left", "wrist_left")}
    for t in range(frames):
        neck = neck0 + sway[t]
        head = neck + (0.0, -1.3 * unit)
        shoulders = {"right": neck + (-unit, 0.12 * unit), "left": neck + (unit, 0.12 * unit)}
        geometry["head"][t] = head
        for side, outward_sign in (("right", -1.0), ("left", 1.0)):
            local = rest if side == "left" else (1 - blend[t]) * rest + blend[t] * path[t]
            target = shoulders[side] + unit * np.array([local[0] * outward_sign, local[1]])
            elbow, wrist = _elbow(shoulders[side], target, upper, fore, outward_sign)
            geometry[f"elbow_{side}"][t] = elbow
            geometry[f"wrist_{side}"][t] = wrist
        points = {
            NOSE: head + (0, 0.12 * unit), NECK: neck, R_SHOULDER: shoulders["right"], L_SHOULDER: shoulders["left"],
            R_ELBOW: geometry["elbow_right"][t], R_WRIST: geometry["wrist_right"][t],
            L_ELBOW: geometry["elbow_left"][t], L_WRIST: geometry["wrist_left"][t],
            MID_HIP: neck + (0, 3.2 * unit), R_HIP: neck + (-0.6 * unit, 3.2 * unit), L_HIP: neck + (0.6 * unit, 3.2 * unit),
            R_EYE: head + (-0.22 * unit, -0.08 * unit), L_EYE: head + (0.22 * unit, -0.08 * unit),
            R_EAR: head + (-0.55 * unit, 0.0), L_EAR: head + (0.55 * unit, 0.0),
        }
        for joint, position in points.items():
            body[t, joint, :2] = position
            body[t, joint, 2] = 1.0
    return {"body": body, "geometry": geometry, "unit": unit, "hand_length": hand}


def _background(rng, width, height) -> np.ndarray:
    import colorsys

    hue = rng.uniform()
    top = np.array(colorsys.hsv_to_rgb(hue, rng.uniform(0.05, 0.35), rng.uniform(0.55, 0.9))) * 255
    bottom = np.array(colorsys.hsv_to_rgb((hue + rng.uniform(-0.1, 0.1)) % 1, rng.uniform(0.05, 0.4), rng.uniform(0.3, 0.7))) * 255
    ramp = np.linspace(0, 1, height)[:, None, None]
    image = (top * (1 - ramp) + bottom * ramp) * np.ones((1, width, 1))
    for _ in range(rng.integers(1, 4)):  # wall panels, shelves, a door
        x0, y0 = rng.integers(0, width), rng.integers(0, height)
        x1, y1 = x0 + rng.integers(20, 140), y0 + rng.integers(10, 120)
        colour = np.array(colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.05, 0.5), rng.uniform(0.25, 0.95))) * 255
        image[y0:y1, x0:x1] = 0.55 * image[y0:y1, x0:x1] + 0.45 * colour
    return image.astype(np.float32)


def render_frames(subject: Subject, motion: dict, shape: str, rng, width: int = 320, height: int = 240):
    """Draw every frame; returns ``(frames (T, H, W, 3) uint8 RGB, hand_right (T,21,2), hand_left (T,21,2))``."""
    import cv2

    body = motion["body"]
    geometry = motion["geometry"]
    unit, hand_length = motion["unit"], motion["hand_length"]
    background = _background(rng, width, height)
    frames = np.empty((body.shape[0], height, width, 3), np.uint8)
    hand_points = {"right": np.zeros((body.shape[0], NUM_HAND_JOINTS, 2)), "left": np.zeros((body.shape[0], NUM_HAND_JOINTS, 2))}
    shapes = {"right": shape, "left": REST_SHAPE}
    skin, shirt, outline_shirt = subject.skin, subject.shirt, _darker(subject.shirt, 0.75)
    for t in range(body.shape[0]):
        image = background.copy()
        image += rng.normal(0, 2.0, size=image.shape).astype(np.float32)
        image = np.clip(image, 0, 255).astype(np.uint8)
        neck = body[t, NECK, :2].astype(np.float64)
        head = geometry["head"][t]
        right_shoulder, left_shoulder = body[t, R_SHOULDER, :2].astype(np.float64), body[t, L_SHOULDER, :2].astype(np.float64)
        # torso (shirt)
        torso = [
            right_shoulder + (-0.18 * unit, 0.05 * unit), neck + (0, -0.1 * unit), left_shoulder + (0.18 * unit, 0.05 * unit),
            left_shoulder + (0.0, 3.5 * unit), right_shoulder + (0.0, 3.5 * unit),
        ]
        _polygon(cv2, image, [p + (0, 0.03 * unit) for p in torso], outline_shirt)
        _polygon(cv2, image, torso, shirt)
        # neck and head
        _line(cv2, image, neck + (0, 0.1 * unit), head + (0, 0.45 * unit), _darker(skin, 0.85), 0.5 * unit)
        axes = (int(0.5 * unit * _SCALE), int(0.64 * unit * _SCALE))
        cv2.ellipse(image, _point(head + (0, 0.04 * unit)), (axes[0] + 6, axes[1] + 6), 0, 0, 360, subject.hair, -1, cv2.LINE_AA, _SHIFT)
        cv2.ellipse(image, _point(head + (0, 0.08 * unit)), axes, 0, 0, 360, skin, -1, cv2.LINE_AA, _SHIFT)
        cv2.ellipse(image, _point(head + (0, -0.38 * unit)), (axes[0], int(axes[1] * 0.45)), 0, 180, 360, subject.hair, -1, cv2.LINE_AA, _SHIFT)
        for eye in (R_EYE, L_EYE):
            _circle(cv2, image, body[t, eye, :2] + (0, 0.06 * unit), 0.06 * unit, (35, 30, 30))
        _line(cv2, image, body[t, NOSE, :2] + (-0.14 * unit, 0.2 * unit), body[t, NOSE, :2] + (0.14 * unit, 0.2 * unit), (150, 60, 60), 1.5)
        # arms: the resting (left) arm first, the gesturing (right) arm on top
        for side in ("left", "right"):
            shoulder = right_shoulder if side == "right" else left_shoulder
            elbow, wrist = geometry[f"elbow_{side}"][t], geometry[f"wrist_{side}"][t]
            _line(cv2, image, shoulder, elbow, outline_shirt, 0.5 * unit + 2)
            _line(cv2, image, shoulder, elbow, shirt, 0.5 * unit)
            _line(cv2, image, elbow, wrist, _darker(skin), 0.34 * unit + 2)
            _line(cv2, image, elbow, wrist, skin, 0.34 * unit)
            _line(cv2, image, elbow + (wrist - elbow) * 0.05, elbow + (wrist - elbow) * 0.35, shirt, 0.42 * unit)  # sleeve
            points = place_hand(hand_shape_points(shapes[side]), wrist, wrist - elbow, hand_length, side)
            hand_points[side][t] = points
            draw_hand(cv2, image, points, shapes[side], skin, hand_length)
        frames[t] = image
    return frames, hand_points["right"], hand_points["left"]


def corrupt_keypoints(points: np.ndarray, rng, width: int, height: int, sigma: float, drop: float,
                      jump: float = 0.01, bursts: Sequence[int] = (), burst_rate: float = 0.0,
                      miss_all: float = 0.0, confidence=(0.45, 0.95), frame_jitter: float = 0.0) -> np.ndarray:
    """Noisy OpenPose-like keypoints ``(T, J, 3)`` from exact ones ``(T, J, 3)`` (confidence 0 = absent).

    Gaussian noise ``sigma`` px, a per-frame common offset ``frame_jitter`` px, rare jumps of
    6-12 px (rate ``jump``), independent drops (``drop``), bursts of 2-4 dropped frames on the
    ``bursts`` joints (rate ``burst_rate``), all joints missed in a frame (``miss_all``), and
    points outside the image removed.
    """
    frames, joints = points.shape[:2]
    out = points.astype(np.float64).copy()
    present = out[..., 2] > 0
    out[..., :2] += rng.normal(0, sigma, size=(frames, joints, 2))
    out[..., :2] += rng.normal(0, frame_jitter, size=(frames, 1, 2))
    jumps = rng.uniform(size=(frames, joints)) < jump
    out[..., :2] += jumps[..., None] * rng.normal(0, 1, size=(frames, joints, 2)) * rng.uniform(6, 12, size=(frames, joints, 1))
    out[..., 2] = rng.uniform(*confidence, size=(frames, joints))
    keep = present & (rng.uniform(size=(frames, joints)) >= drop)
    for joint in bursts:
        t = 0
        while t < frames:
            if rng.uniform() < burst_rate:
                length = int(rng.integers(2, 5))
                keep[t : t + length, joint] = False
                t += length
            t += 1
    keep &= ~(rng.uniform(size=(frames, 1)) < miss_all)
    inside = (out[..., 0] >= 0) & (out[..., 0] <= width - 1) & (out[..., 1] >= 0) & (out[..., 1] <= height - 1)
    keep &= inside
    out[~keep] = 0.0
    return out.astype(np.float32)


def make_video(subject: Subject, trajectory: str, shape: str, frames: int, rng, width: int = 320, height: int = 240,
               noise: float = 1.0):
    """One synthetic performance.

    Returns:
        ``(frames (T,H,W,3) uint8, observed PoseSequence (noisy, as OpenPose would give),
        exact PoseSequence, static labels (T, 2) as [left, right] shape names)``.
    """
    offset = (rng.uniform(-0.05, 0.05) * width, rng.uniform(-0.03, 0.03) * height)
    motion = animate(subject, trajectory, frames, rng, offset=offset)
    images, right, left = render_frames(subject, motion, shape, rng, width, height)
    body = motion["body"].copy()
    hands = {}
    for side, points in (("right", right), ("left", left)):
        array = np.zeros((frames, NUM_HAND_JOINTS, 3), np.float32)
        array[..., :2] = points
        array[..., 2] = 1.0
        hands[side] = array
    exact = PoseSequence(body, hand_left=hands["left"], hand_right=hands["right"], fps=10.0, width=width, height=height,
                         source="synthetic")
    observed_body = corrupt_keypoints(body, rng, width, height, sigma=1.2 * noise, drop=0.03 * noise, jump=0.01 * noise,
                                      bursts=(R_ELBOW, R_WRIST, L_ELBOW, L_WRIST), burst_rate=0.02 * noise)
    observed_hands = {
        side: corrupt_keypoints(hands[side], rng, width, height, sigma=0.7 * noise, drop=0.05 * noise, jump=0.005 * noise,
                                miss_all=0.08 * noise, confidence=(0.25, 0.9), frame_jitter=0.8 * noise)
        for side in hands
    }
    observed = exact.replace(body=observed_body, hand_left=observed_hands["left"], hand_right=observed_hands["right"])
    static = np.array([[REST_SHAPE, shape]] * frames, dtype=object)
    return images, observed, exact, static


# ------------------------------------------------------------------ the data set
def parse_class_grid(classes: str | int | None, trajectories: Sequence[str] | None = None,
                     shapes: Sequence[str] | None = None) -> list[tuple[str, str]]:
    """``[(trajectory, shape), ...]`` in label order (trajectory-major).

    ``classes`` is ``"TxS"`` (a full grid of the first T trajectories and S shapes), an
    integer ``N`` (the first N pairs of the smallest near-square grid holding N; only a
    full grid guarantees that neither stream alone separates every class), or ``None``
    (``2x2``). Explicit ``trajectories`` / ``shapes`` lists replace the defaults.
    """
    if classes is None:
        classes = "2x2"
    text = str(classes).lower().strip()
    if "x" in text:
        try:
            n_traj, n_shape = (int(part) for part in text.split("x"))
        except ValueError:
            raise ValueError(f"--classes must be 'TxS' (e.g. 2x2) or a number. Received: {classes!r}")
        count = n_traj * n_shape
    else:
        try:
            count = int(text)
        except ValueError:
            raise ValueError(f"--classes must be 'TxS' (e.g. 2x2) or a number. Received: {classes!r}")
        n_traj = max(1, math.ceil(math.sqrt(count)))
        n_shape = math.ceil(count / n_traj)
    trajectories = list(trajectories) if trajectories is not None else list(TRAJECTORIES)
    shapes = list(shapes) if shapes is not None else list(SHAPES)
    for name in trajectories:
        if name not in TRAJECTORIES:
            raise ValueError(f"unknown trajectory; expected names from {TRAJECTORIES}. Received: {name!r}")
    for name in shapes:
        if name not in SHAPES:
            raise ValueError(f"unknown hand shape; expected names from {SHAPES}. Received: {name!r}")
    if len(trajectories) < n_traj or len(shapes) < n_shape or count < 1:
        raise ValueError(
            f"--classes {classes} needs {n_traj} trajectories and {n_shape} shapes; there are {len(TRAJECTORIES)} and "
            f"{len(SHAPES)}. Received: {classes!r}"
        )
    grid = [(t, s) for t in trajectories[:n_traj] for s in shapes[:n_shape]]
    return grid[:count]


def class_name(trajectory: str, shape: str) -> str:
    return f"{trajectory}-{shape}"


@dataclasses.dataclass
class SynthResult:
    """What :func:`write_synthetic_dataset` wrote."""

    root: Path
    class_names: list[str]
    records: list[VideoRecord]
    frames: int
    seconds: float


def _static_csv(static: np.ndarray) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["frame", "left", "right"])
    for frame, (left, right) in enumerate(static):
        writer.writerow([frame, left, right])
    return buffer.getvalue()


def video_path(split: str, number: int) -> str:
    """Where the set keeps the ``number``-th (1-based) video of a split, relative to its root.

    Its OpenPose JSON is in ``pose/<the same path without suffix>/`` and its static labels
    in ``static_labels/<the same path without suffix>.csv``. The lists hold the videos of a
    split in this order, so ``video_path("test", 1)`` is the first line of ``test_list.txt``.

    Example:
    >>> video_path("test", 1)
    'test/001/M_00001.avi'
    """
    return f"{split}/{(int(number) - 1) // 200 + 1:03d}/M_{int(number):05d}.avi"


def write_synthetic_dataset(
    out,
    classes: str | int | None = "2x2",
    videos_per_class: int = 6,
    valid_per_class: int = 2,
    test_per_class: int = 2,
    min_frames: int = 20,
    max_frames: int = 50,
    subjects: int = 10,
    seed: int = 0,
    noise: float = 1.0,
    width: int = 320,
    height: int = 240,
    fps: float = 10.0,
    trajectories: Sequence[str] | None = None,
    shapes: Sequence[str] | None = None,
    progress: bool = False,
) -> SynthResult:
    """Write the synthetic set (layout in the module docstring).

    Args:
        out: output folder (created; existing files of the same names are replaced).
        classes: class grid, see :func:`parse_class_grid`.
        videos_per_class: training videos per class.
        valid_per_class: validation videos per class.
        test_per_class: test videos per class.
        min_frames: shortest video (frames).
        max_frames: longest video.
        subjects: size of the subject pool (split disjointly: about 70 / 15 / 15 %).
        seed: master seed.
        noise: scale of every keypoint defect (0 = exact keypoints).
        width: frame width.
        height: frame height.
        fps: frame rate.
        trajectories: explicit trajectory names (default: the first ones of :data:`TRAJECTORIES`).
        shapes: explicit shape names (default: the first ones of :data:`SHAPES`).
        progress: show a progress bar on stderr.

    Returns:
        :class:`SynthResult` with the records (``pose_dir`` set) and class names.

    Example:
    >>> result = write_synthetic_dataset("/tmp/synth", videos_per_class=2)  # doctest: +SKIP
    """
    started = time.perf_counter()
    if not 2 <= min_frames <= max_frames:
        raise ValueError(f"need 2 <= min_frames <= max_frames. Received: {min_frames}, {max_frames}")
    grid = parse_class_grid(classes, trajectories, shapes)
    names = [class_name(t, s) for t, s in grid]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pool = make_subjects(max(3, int(subjects)), seed, width, height)
    n_valid = max(1, round(0.15 * len(pool)))
    split_subjects = {"test": pool[:n_valid], "valid": pool[n_valid : 2 * n_valid], "train": pool[2 * n_valid :]}
    counts = {"train": videos_per_class, "valid": valid_per_class, "test": test_per_class}
    plan = []
    for split_index, split in enumerate(("train", "valid", "test")):
        items = [(label, repetition) for label in range(len(grid)) for repetition in range(counts[split])]
        order = np.random.default_rng([seed, split_index, 7]).permutation(len(items))
        for number, position in enumerate(order, start=1):
            plan.append((split, split_index, number, items[position][0]))
    iterator = progress_bar(plan, unit="video", desc="synth", enabled=progress)
    records, list_lines = [], {"train": [], "valid": [], "test": []}
    total_frames = 0
    for split, split_index, number, label in iterator:
        rng = np.random.default_rng([seed, split_index, number])
        trajectory, shape = grid[label]
        subject = split_subjects[split][int(rng.integers(len(split_subjects[split])))]
        frames = int(rng.integers(min_frames, max_frames + 1))
        scaled = dataclasses.replace(subject, unit=subject.unit * height / 240.0)
        images, observed, _, static = make_video(scaled, trajectory, shape, frames, rng, width, height, noise)
        observed = observed.replace(fps=fps)
        video = video_path(split, number)
        folder, stem = video.rsplit("/", 1)[0], Path(video).stem
        from stadnet_keras.video import write_video

        write_video(out / video, images, fps)
        write_openpose_dir(observed, out / "pose" / folder / stem, stem)
        atomic_write_text(out / "static_labels" / folder / f"{stem}.csv", _static_csv(static))
        list_lines[split].append(f"{video} {folder}/K_{number:05d}.avi {label + 1}")
        records.append(VideoRecord(video=video, label=label, split=split, subject=subject.identifier,
                                   pose_dir=f"pose/{folder}/{stem}", root=str(out), label_name=names[label]))
        total_frames += frames
    for split, lines in list_lines.items():
        atomic_write_text(out / f"{split}_list.txt", "".join(line + "\n" for line in lines))
    atomic_write_text(out / "classes.txt", "".join(name + "\n" for name in names))
    from stadnet_keras.data.manifest import write_manifest

    write_manifest(records, names, out / "manifest.csv")
    parameters = {
        "classes": [{"label": i + 1, "name": n, "trajectory": t, "shape": s, "shape_title": SHAPE_TITLES[s]}
                    for i, (n, (t, s)) in enumerate(zip(names, grid))],
        "videos_per_class": counts, "min_frames": min_frames, "max_frames": max_frames, "subjects": len(pool),
        "seed": seed, "noise": noise, "width": width, "height": height, "fps": fps,
        "static_class_names": list(STATIC_CLASS_NAMES),
        "layout": {"videos": "<split>/<NNN>/M_<NNNNN>.avi", "pose": "pose/<video without suffix>/",
                   "static_labels": "static_labels/<video without suffix>.csv"},
    }
    atomic_write_text(out / "synth.json", json.dumps(parameters, indent=2))
    return SynthResult(root=out, class_names=names, records=records, frames=total_frames,
                       seconds=time.perf_counter() - started)


def read_static_labels(path, frames: int | None = None, class_names: Sequence[str] = STATIC_CLASS_NAMES) -> np.ndarray:
    """Per-frame static labels ``(T, 2)`` int16 ``[left, right]`` from a ``frame,left,right`` CSV.

    Names are mapped to their index in ``class_names``; an empty cell is ``-1``. With
    ``frames`` given, the file must hold exactly frames ``0 … frames-1``.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: static label file not found. Received: a path that does not exist")
    lookup = {name: index for index, name in enumerate(class_names)}
    rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))
    if not rows or [cell.strip() for cell in rows[0]] != ["frame", "left", "right"]:
        raise ValueError(f"{path}:1: expected the header 'frame,left,right'. Received: {rows[0] if rows else 'an empty file'}")
    labels = []
    for number, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != 3 or row[0].strip() != str(len(labels)):
            raise ValueError(f"{path}:{number}: expected 'frame,left,right' with frame {len(labels)}. Received: {row}")
        pair = []
        for cell in row[1:]:
            cell = cell.strip()
            if cell and cell not in lookup:
                raise ValueError(f"{path}:{number}: unknown static class; expected one of {list(class_names)}. Received: {cell!r}")
            pair.append(lookup[cell] if cell else -1)
        labels.append(pair)
    if frames is not None and len(labels) != frames:
        raise ValueError(f"{path}: expected {frames} frames of static labels. Received: {len(labels)}")
    return np.array(labels, np.int16).reshape(-1, 2)
