"""Focus on Hands (§5.2): hand localisation, box size from learned depth, oriented crops.

Every piece of geometry is computed in the *reference frame*: a virtual frame of
``reference_height = 1080`` rows into which keypoints are scaled by ``1080 / H``
(``docs/architecture.md#reference-frame``). Crops are then cut from the **original** frame with the boxes scaled back by
``H / 1080``, one ``cv2.warpAffine`` per crop that writes the ``S x S`` output directly,
so no frame is ever resized. The result equals cropping a frame resized to 1080 rows,
up to interpolation.

Definitions (``docs/architecture.md#hand-crops``):

- **Centre**, in this order of preference (:func:`hand_locations`, ``CENTRE_SOURCES``):

  1. ``hand``: the mean of the present (filtered) 21 hand keypoints, when the hand
     model saw the hand in this frame (paper Eq. 9);
  2. ``pose_hand``: the pose model's own hand points (MediaPipe pose landmarks 15-22,
     ``PoseSequence.pose_hand_*``), present in every frame the body is: the midpoint
     of its index and pinky knuckle points, ``wrist + r * (knuckles - wrist)`` with
     ``r = POSE_HAND_REACH = 1.0``;
  3. ``held``: the mean of hand keypoints the skeleton filter carried over from an
     earlier frame (moved with the wrist, :mod:`stadnet_keras.pose.filter`);
  4. ``forearm``: the wrist moved half a forearm length further along elbow -> wrist
     (``wrist + 0.5 * (wrist - elbow)``); ``wrist``: the wrist itself when the elbow
     is missing;
  5. with none of these the hand is *absent*.

  Measured on IsoGD sample clips 1-20 against the automatic hand detector's boxes
  (``benchmarks/check_hand_boxes.py``; clips 21-40 were kept for reporting), on the
  same 359 boxes whose hand the hand model did not see: with the pose-model points the
  box centre is inside our crop for 94.7 % of them (median distance 0.166 box
  diagonals, 84.7 % within half a box side), with held keypoints (moved with the
  wrist) then the forearm 93.0 % / 0.219 / 73.8 %, with the paper's held-in-place
  keypoints then the forearm 82.7 % / 0.264 / 64.9 %; hence the order. ``r = 1.0``
  (the knuckles' midpoint) was the best of 0.8-1.8 for the distance; 1.4 would match the
  mean of the 21 keypoints, which lies further towards the fingertips than the detected
  box centre. OpenPose input has no pose-model hand points, so for it the order is the
  paper's (hand keypoints, then the forearm) with held keypoints moved with the wrist.
- **Side** (reference-frame pixels): ``s = clip(fy * hand_extent / d_hand, s_min, s_max)``
  with ``fy = 1060`` (Kinect V2 colour camera, the camera the depth estimators model)
  and ``hand_extent = 0.26 m``. Defaults ``s_min = 48`` (a hand at 5.7 m, beyond the
  Kinect V2 range of 4.5 m, where ``s`` is 61 px) and ``s_max = 540`` (half the frame
  height, a hand at 0.51 m, the Kinect V2 near limit): the clip only catches depth
  estimator outliers. A depth that is not finite or not positive is replaced by
  ``default_depth = 1.5 m`` (the scale-normalisation reference depth).
- **Orientation**: the forearm inclination ``angle = atan2(-(w_y - e_y), w_x - e_x)``
  in degrees, counter-clockwise from the image x axis with image *up* positive
  (so ``90`` = forearm pointing up, ``0`` = pointing right); the crop is rotated by
  ``angle - 90`` so that elbow -> wrist points up in the crop. When the elbow or the
  wrist is missing (or they coincide), the pose model's hand axis (wrist -> knuckles)
  when it is known, else ``90``: no rotation. The hand axis is not used in place of the
  forearm for every ``pose_hand`` frame: on clips 1-20 that changed 3 of 996 boxes
  (+0.1 point inside), and the crops of one hand would then turn by the angle between
  hand and forearm whenever the hand model blinks.
- **Size** comes from the learned hand depth for every centre source (the paper's
  rule). The pose-model hand points were tried as a size cue and are a worse one: on
  clips 1-20 the wrist-to-knuckles length follows the detected box side with a median
  absolute log-ratio of 0.24 (correlation 0.33), the depth-based side with 0.13 (0.61).
- **Boxes** in original pixels: ``(centre_x, centre_y, side, angle)`` per hand.
- **A hand without a body** (a still photo of a hand, :func:`stadnet_keras.clip.image_features`):
  no skeleton for the depth estimators, so the box is the hand's own: its 21 keypoints
  give the pose model's hand points (:func:`pose_hand_from_hand`: wrist, little and
  index knuckles, thumb), hence the centre (the mean of the keypoints), the orientation
  (the hand axis wrist -> knuckles, the same fallback as above) and the side
  ``HAND_BOX_SCALE`` times the wrist -> knuckles length (:func:`hand_own_sides`).
  ``HAND_BOX_SCALE = 2.9`` is the median ratio of the depth-based side to that length
  over the hands the hand model saw with a body in the 40 shared gesture photos (43
  hands; quartiles 2.67 and 3.27), so the two kinds of crop frame a hand alike.

No Keras / TensorFlow import in this module.

Reference:
    Mazhar, Ramdani, Cherubini, *A Deep Learning Framework for Recognizing both Static
    and Dynamic Gestures*, Sensors 2021, §5.2 (Focus on Hands).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from stadnet_keras.parameters import CROP_SIZE, check_crop_side
from stadnet_keras.pose.keypoints import (
    L_ELBOW,
    L_WRIST,
    NUM_BODY_JOINTS,
    NUM_HAND_JOINTS,
    NUM_POSE_HAND_POINTS,
    POSE_HAND_INDEX,
    POSE_HAND_PINKY,
    POSE_HAND_WRIST,
    R_ELBOW,
    R_WRIST,
)

#: Focal length ``fy`` in pixels of the 1080-row reference camera (Kinect V2 colour).
FOCAL_LENGTH = 1060.0
#: Physical extent of the crop around a hand, metres.
HAND_EXTENT = 0.26
#: Default clip of the box side, reference-frame pixels (see the module docstring).
MIN_SIDE = 48.0
MAX_SIDE = 540.0
#: Depth used when an estimate is missing (not finite or not positive), metres.
DEFAULT_DEPTH = 1.5
#: Rows of the virtual reference frame.
REFERENCE_HEIGHT = 1080.0
#: Angle (degrees) meaning "forearm pointing up" = no rotation.
UPRIGHT = 90.0
#: Hand centre along the pose model's wrist -> knuckles axis, in units of that axis.
POSE_HAND_REACH = 1.0
#: Box side of a hand seen without a body, in units of its wrist -> knuckles length (module docstring).
HAND_BOX_SCALE = 2.9
#: The 21 hand keypoints that stand for the pose model's hand points (wrist, little and index
#: knuckles, thumb knuckle; the order of :data:`~stadnet_keras.pose.keypoints.POSE_HAND_NAMES`).
HAND_KEYPOINTS_AS_POSE_HAND = (0, 17, 5, 2)

#: Where a hand centre came from (``hand_locations(...)["source"]`` indexes this).
CENTRE_SOURCES = ("absent", "hand", "pose_hand", "held", "forearm", "wrist")
SOURCE_ABSENT, SOURCE_HAND, SOURCE_POSE_HAND, SOURCE_HELD, SOURCE_FOREARM, SOURCE_WRIST = range(len(CENTRE_SOURCES))

SIDES = ("left", "right")
_FOREARM = {"left": (L_ELBOW, L_WRIST), "right": (R_ELBOW, R_WRIST)}


# --------------------------------------------------------------------------- validation
def _check_side(side: str) -> tuple[int, int]:
    if side not in _FOREARM:
        raise ValueError(f"`side` must be 'left' or 'right'. Received: side={side!r}")
    return _FOREARM[side]


def _points(name: str, array, joints: int) -> np.ndarray:
    array = np.asarray(array, dtype=np.float32)
    if array.ndim != 3 or array.shape[1:] != (joints, 3):
        raise ValueError(
            f"`{name}` must have shape (T, {joints}, 3) as (x, y, confidence). Received: shape {array.shape}"
        )
    return array


def _vector(name: str, array, frames: int | None = None) -> np.ndarray:
    array = np.asarray(array, dtype=np.float64)
    if array.ndim != 1 or (frames is not None and array.shape[0] != frames):
        expected = f"({frames},)" if frames is not None else "(T,)"
        raise ValueError(f"`{name}` must have shape {expected}. Received: shape {array.shape}")
    return array


# --------------------------------------------------------------------------- geometry
def _frames_match(name: str, array: np.ndarray, frames: int) -> None:
    if array.shape[0] != frames:
        raise ValueError(f"`{name}` must have as many frames as `body` ({frames}). Received: {array.shape[0]} frames")


def _pose_hand_points(pose_hand, frames: int, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """``(knuckles (T, 2), present (T,))``: the pose model's wrist and knuckle midpoint, when all three are present."""
    if pose_hand is None:
        return np.zeros((frames, 2, 2), np.float64), np.zeros(frames, bool)
    pose_hand = _points("pose_hand", pose_hand, NUM_POSE_HAND_POINTS)
    _frames_match("pose_hand", pose_hand, frames)
    needed = pose_hand[:, (POSE_HAND_WRIST, POSE_HAND_PINKY, POSE_HAND_INDEX)]
    present = (needed[..., 2] > threshold).all(axis=1)
    wrist = needed[:, 0, :2].astype(np.float64)
    knuckles = (needed[:, 1, :2].astype(np.float64) + needed[:, 2, :2]) / 2.0
    present &= np.abs(knuckles - wrist).sum(axis=1) > 1e-6
    return np.stack([wrist, knuckles], axis=1), present


def hand_locations(
    body,
    hand,
    side: str,
    threshold: float = 0.0,
    pose_hand=None,
    hand_held=None,
    pose_hand_reach: float | None = None,
) -> dict[str, np.ndarray]:
    """Hand centres, orientations and where each came from, over ``T`` frames.

    Order of preference per frame (the module docstring says why):

    1. ``"hand"``: the mean of the present 21 hand keypoints *seen* in this frame;
    2. ``"pose_hand"``: the pose model's own hand points,
       ``wrist + pose_hand_reach * (knuckles - wrist)`` (``knuckles`` = midpoint of
       its index and pinky points);
    3. ``"held"``: the mean of hand keypoints the skeleton filter carried over from an
       earlier frame (``hand_held``), moved with the wrist;
    4. ``"forearm"``: ``wrist + 0.5 * (wrist - elbow)``; ``"wrist"``: the wrist alone
       when the elbow is missing;
    5. ``"absent"``: none of these.

    Orientation: the forearm (elbow -> wrist) when both are present, as the paper;
    else the pose model's hand axis (wrist -> knuckles) when it is present; else
    upright (90).

    Args:
        body: ``(T, 25, 3)`` BODY_25 keypoints ``(x, y, confidence)``.
        hand: ``(T, 21, 3)`` keypoints of that hand.
        side: ``"left"`` or ``"right"`` (the person's own side, as ``hand`` is).
        threshold: a keypoint is present when its confidence is ``> threshold``.
        pose_hand: optional ``(T, 4, 3)`` pose-model hand points of that side
            (:data:`~stadnet_keras.pose.keypoints.POSE_HAND_NAMES`).
        hand_held: optional ``(T,)`` bool, the frames whose 21 hand keypoints were not
            seen but carried by the filter (``None``: every present hand counts as seen).
        pose_hand_reach: see step 2; ``None`` = :data:`POSE_HAND_REACH`.

    Returns:
        ``{"centres": (T, 2) float32, "present": (T,) bool, "angles": (T,) float32
        degrees, "source": (T,) int8}`` with ``source`` an index into
        :data:`CENTRE_SOURCES`.

    Example:
    >>> import numpy as np
    >>> body = np.zeros((1, 25, 3)); body[0, 3] = (100, 200, 1); body[0, 4] = (100, 100, 1)
    >>> pose_hand = np.array([[[100, 100, 1], [90, 80, 1], [110, 80, 1], [115, 90, 1]]])
    >>> located = hand_locations(body, np.zeros((1, 21, 3)), "right", pose_hand=pose_hand, pose_hand_reach=1.5)
    >>> located["centres"].tolist(), CENTRE_SOURCES[located["source"][0]]
    ([[100.0, 70.0]], 'pose_hand')
    """
    elbow_index, wrist_index = _check_side(side)
    body = _points("body", body, NUM_BODY_JOINTS)
    hand = _points("hand", hand, NUM_HAND_JOINTS)
    frames = body.shape[0]
    _frames_match("hand", hand, frames)
    reach = POSE_HAND_REACH if pose_hand_reach is None else float(pose_hand_reach)
    hand_present = hand[..., 2] > threshold  # (T, 21)
    count = hand_present.sum(axis=1)
    mean = (hand[..., :2] * hand_present[..., None]).sum(axis=1) / np.maximum(count, 1)[:, None]
    has_hand = count > 0
    held = np.zeros(frames, bool) if hand_held is None else np.asarray(hand_held, bool).reshape(-1)
    _frames_match("hand_held", held, frames)
    held &= has_hand
    seen = has_hand & ~held

    pose_points, has_pose_hand = _pose_hand_points(pose_hand, frames, threshold)
    pose_centre = pose_points[:, 0] + reach * (pose_points[:, 1] - pose_points[:, 0])

    elbow, wrist = body[:, elbow_index].astype(np.float64), body[:, wrist_index].astype(np.float64)
    elbow_present, wrist_present = elbow[:, 2] > threshold, wrist[:, 2] > threshold
    extended = np.where(elbow_present[:, None], wrist[:, :2] + 0.5 * (wrist[:, :2] - elbow[:, :2]), wrist[:, :2])

    choices = (
        (seen, mean, SOURCE_HAND),
        (has_pose_hand, pose_centre, SOURCE_POSE_HAND),
        (held, mean, SOURCE_HELD),
        (wrist_present & elbow_present, extended, SOURCE_FOREARM),
        (wrist_present, extended, SOURCE_WRIST),
    )
    centres = np.zeros((frames, 2), np.float64)
    source = np.full(frames, SOURCE_ABSENT, np.int8)
    for usable, values, code in choices:
        use = usable & (source == SOURCE_ABSENT)
        centres[use] = values[use]
        source[use] = code

    angles = forearm_angles(body, side, threshold)
    forearm_known = _forearm_known(body, side, threshold)
    axis = pose_points[:, 1] - pose_points[:, 0]
    hand_axis = _angle_degrees(axis)
    angles = np.where(~forearm_known & has_pose_hand, hand_axis, angles).astype(np.float32)
    return {"centres": centres.astype(np.float32), "present": source != SOURCE_ABSENT, "angles": angles,
            "source": source}


def hand_centres(body, hand, side: str, threshold: float = 0.0, pose_hand=None, hand_held=None) -> tuple[np.ndarray, np.ndarray]:
    """Hand centres of one side over ``T`` frames (any pixel frame; the reference frame in the pipeline).

    Args:
        body: ``(T, 25, 3)`` BODY_25 keypoints ``(x, y, confidence)``.
        hand: ``(T, 21, 3)`` keypoints of that hand.
        side: ``"left"`` or ``"right"`` (the person's own side, as ``hand`` is).
        threshold: a keypoint is present when its confidence is ``> threshold``.
        pose_hand: optional ``(T, 4, 3)`` pose-model hand points (see :func:`hand_locations`).
        hand_held: optional ``(T,)`` bool, frames whose hand keypoints the filter carried.

    Returns:
        ``(centres (T, 2) float32, present (T,) bool)``, in the order of preference of
        :func:`hand_locations`: the mean of the present hand keypoints; the pose
        model's hand points; ``wrist + 0.5 * (wrist - elbow)``; the wrist when the
        elbow is missing; ``(0, 0)`` and ``False`` when there is none of them.

    Example:
    >>> import numpy as np
    >>> body = np.zeros((1, 25, 3)); body[0, 3] = (100, 200, 1); body[0, 4] = (100, 100, 1)
    >>> hand_centres(body, np.zeros((1, 21, 3)), "right")[0].tolist()
    [[100.0, 50.0]]
    """
    located = hand_locations(body, hand, side, threshold, pose_hand=pose_hand, hand_held=hand_held)
    return located["centres"], located["present"]


def pose_hand_from_hand(hand) -> np.ndarray:
    """The pose model's four hand points ``(T, 4, 3)`` taken from 21 hand keypoints ``(T, 21, 3)``.

    Wrist, little and index knuckles, thumb knuckle (:data:`HAND_KEYPOINTS_AS_POSE_HAND`):
    the points MediaPipe's pose model marks, so a hand seen without a body gets the hand
    axis (wrist -> knuckles) of :func:`hand_locations` as its orientation.

    Example:
    >>> import numpy as np
    >>> hand = np.zeros((1, 21, 3)); hand[0, :, 2] = 1; hand[0, 0, :2] = (5, 9)
    >>> pose_hand_from_hand(hand)[0, 0].tolist()
    [5.0, 9.0, 1.0]
    """
    return _points("hand", hand, NUM_HAND_JOINTS)[:, list(HAND_KEYPOINTS_AS_POSE_HAND)]


def hand_own_sides(hand, scale: float = HAND_BOX_SCALE, threshold: float = 0.0) -> np.ndarray:
    """Box sides of hands seen without a body: ``scale`` times the wrist -> knuckles length (``(T,)`` float32).

    The knuckles are the midpoint of the index and little-finger knuckles (keypoints 5
    and 17), as for the pose model's hand points in :func:`hand_locations`. A frame
    without the wrist or either knuckle gets 0 (no box).

    Args:
        hand: ``(T, 21, 3)`` hand keypoints in any pixel frame.
        scale: side in wrist -> knuckles lengths (:data:`HAND_BOX_SCALE`).
        threshold: a keypoint is present when its confidence is ``> threshold``.

    Example:
    >>> import numpy as np
    >>> hand = np.zeros((1, 21, 3)); hand[0, [0, 5, 17], 2] = 1
    >>> hand[0, 0, :2] = (50, 100); hand[0, 5, :2] = (40, 60); hand[0, 17, :2] = (60, 60)
    >>> hand_own_sides(hand, scale=2.0).tolist()
    [80.0]
    """
    if not float(scale) > 0:
        raise ValueError(f"`scale` must be > 0. Received: scale={scale}")
    points, present = _pose_hand_points(pose_hand_from_hand(hand), len(np.asarray(hand)), threshold)
    length = np.linalg.norm(points[:, 1] - points[:, 0], axis=1)
    return np.where(present, float(scale) * length, 0.0).astype(np.float32)


def _angle_degrees(delta: np.ndarray) -> np.ndarray:
    """Inclination of image vectors ``(..., 2)`` to the horizontal, image up positive, in ``(-180, 180]``."""
    angles = np.degrees(np.arctan2(-delta[..., 1], delta[..., 0])) + 0.0  # no negative zero
    return np.where(angles <= -180.0, angles + 360.0, angles)


def _forearm_known(body: np.ndarray, side: str, threshold: float) -> np.ndarray:
    elbow_index, wrist_index = _check_side(side)
    elbow, wrist = body[:, elbow_index].astype(np.float64), body[:, wrist_index].astype(np.float64)
    delta = wrist[:, :2] - elbow[:, :2]
    return (elbow[:, 2] > threshold) & (wrist[:, 2] > threshold) & (np.abs(delta).sum(axis=1) > 1e-6)


def forearm_angles(body, side: str, threshold: float = 0.0) -> np.ndarray:
    """Forearm inclination to the horizontal, degrees (``(T,)`` float32).

    ``atan2(-(wrist_y - elbow_y), wrist_x - elbow_x)``: counter-clockwise from the image x
    axis with image up positive, in ``(-180, 180]``; ``90`` = pointing up. Frames with the
    elbow or the wrist missing (or both at the same point) get ``90``: no rotation.

    Example:
    >>> import numpy as np
    >>> body = np.zeros((1, 25, 3)); body[0, 6] = (0, 0, 1); body[0, 7] = (10, 0, 1)
    >>> forearm_angles(body, "left").tolist()
    [0.0]
    """
    elbow_index, wrist_index = _check_side(side)
    body = _points("body", body, NUM_BODY_JOINTS)
    delta = body[:, wrist_index, :2].astype(np.float64) - body[:, elbow_index, :2]
    return np.where(_forearm_known(body, side, threshold), _angle_degrees(delta), UPRIGHT).astype(np.float32)


def box_sides(
    hand_depth,
    focal: float = FOCAL_LENGTH,
    hand_extent: float = HAND_EXTENT,
    min_side: float = MIN_SIDE,
    max_side: float = MAX_SIDE,
    default_depth: float = DEFAULT_DEPTH,
) -> np.ndarray:
    """Box sides in reference-frame pixels: ``clip(focal * hand_extent / depth, min_side, max_side)``.

    Args:
        hand_depth: ``(T,)`` hand depths in metres; values that are not finite or not
            positive are replaced by ``default_depth``.
        focal: ``fy`` of the reference camera, pixels.
        hand_extent: physical size covered by the crop, metres.
        min_side: smallest side, pixels.
        max_side: largest side, pixels.
        default_depth: depth for missing estimates, metres.

    Returns:
        ``(T,)`` float32 sides.

    Example:
    >>> box_sides([1.3, 2.6]).tolist()
    [212.0, 106.0]
    """
    depth = _vector("hand_depth", hand_depth)
    if not (0 < min_side <= max_side) or not (default_depth > 0) or not (focal > 0 and hand_extent > 0):
        raise ValueError(
            "box_sides needs 0 < min_side <= max_side and positive focal, hand_extent, default_depth. "
            f"Received: min_side={min_side}, max_side={max_side}, focal={focal}, "
            f"hand_extent={hand_extent}, default_depth={default_depth}"
        )
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, default_depth)
    return np.clip(focal * hand_extent / depth, min_side, max_side).astype(np.float32)


def _axes(angles) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (image coordinates) of the crop's +x ("right") and +y ("down") axes."""
    theta = np.radians(np.asarray(angles, np.float64))
    cos, sin = np.cos(theta), np.sin(theta)
    # The forearm direction in image coordinates is (cos, -sin); crop "up" is that
    # direction, so crop "down" = (-cos, sin) and crop "right" = (sin, cos) (a rotation).
    right = np.stack([sin, cos], axis=-1)
    down = np.stack([-cos, sin], axis=-1)
    return right, down


def crop_matrices(
    centres,
    sides,
    angles,
    size: int = CROP_SIZE,
) -> np.ndarray:
    """Affine maps from crop pixels to source pixels, all frames at once (``(T, 2, 3)`` float64).

    Crop pixel ``q = (u, v)`` (``0 .. size-1``) comes from source point
    ``c + (s / size) * (R @ (q - (size - 1) / 2))``, ``R = [right, down]``: the crop's pixel
    extent ``[-0.5, size - 0.5]`` covers exactly the box ``c ± s/2`` (the same pixel
    convention as ``cv2.resize``). Use with ``cv2.WARP_INVERSE_MAP``.

    Args:
        centres: ``(T, 2)`` box centres in the pixels of the frame the crop is cut from.
        sides: ``(T,)`` box sides in those pixels.
        angles: ``(T,)`` forearm angles, degrees (see :func:`forearm_angles`).
        size: output side ``S``.
    """
    centres = np.asarray(centres, np.float64)
    if centres.ndim != 2 or centres.shape[1] != 2:
        raise ValueError(f"`centres` must have shape (T, 2). Received: shape {centres.shape}")
    frames = centres.shape[0]
    sides = _vector("sides", sides, frames)
    angles = _vector("angles", angles, frames)
    right, down = _axes(angles)
    scale = (sides / float(size))[:, None]
    half = (float(size) - 1.0) / 2.0
    matrices = np.empty((frames, 2, 3), np.float64)
    matrices[:, :, 0] = scale * right
    matrices[:, :, 1] = scale * down
    matrices[:, :, 2] = centres - half * scale * (right + down)
    return matrices


def box_corners(boxes) -> np.ndarray:
    """Corners of oriented boxes ``(..., 4)`` = ``(cx, cy, side, angle)`` -> ``(..., 4, 2)``.

    Order: crop top-left, top-right, bottom-right, bottom-left (the crop's "top" edge is
    the one the forearm points to).
    """
    boxes = np.asarray(boxes, np.float64)
    if boxes.shape[-1] != 4:
        raise ValueError(f"`boxes` must end with (centre_x, centre_y, side, angle). Received: shape {boxes.shape}")
    right, down = _axes(boxes[..., 3])
    half = (boxes[..., 2] / 2.0)[..., None]
    centre = boxes[..., :2]
    signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
    return np.stack([centre + half * (sx * right + sy * down) for sx, sy in signs], axis=-2)


def points_in_boxes(points, boxes) -> np.ndarray:
    """Whether points ``(..., 2)`` lie inside oriented boxes ``(..., 4)`` (same pixel frame)."""
    points = np.asarray(points, np.float64)
    boxes = np.asarray(boxes, np.float64)
    right, down = _axes(boxes[..., 3])
    offset = points - boxes[..., :2]
    half = boxes[..., 2] / 2.0
    along_right = np.abs((offset * right).sum(axis=-1))
    along_down = np.abs((offset * down).sum(axis=-1))
    return (along_right <= half) & (along_down <= half) & (boxes[..., 2] > 0)


# --------------------------------------------------------------------------- cropping
def _cv2():
    import cv2

    return cv2


def _check_frame(frame, index: int, height: int | None, source: str) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"{source}: frame {index} must be (H, W, 3) uint8 RGB. Received: {frame.shape} {frame.dtype}")
    if height is not None and frame.shape[0] != height:
        raise ValueError(
            f"{source}: frame {index} must have {height} rows like the pose. Received: {frame.shape[0]} rows"
        )
    return frame


def _warp(frame: np.ndarray, matrix: np.ndarray, size: int) -> np.ndarray:
    cv2 = _cv2()
    return cv2.warpAffine(
        frame,
        matrix,
        (size, size),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0),
    )


def _crop_stream(
    frames: Iterable[np.ndarray],
    matrices: list[np.ndarray],
    present: list[np.ndarray],
    size: int,
    height: int | None,
    source: str,
) -> tuple[list[np.ndarray], int]:
    """Crop several hands from each frame of a stream; stops after ``T`` frames.

    Returns the crops ``[(T, S, S, 3) uint8, ...]`` (one per hand, zeros where absent or
    past the end of the stream) and the number of frames consumed (``<= T``).
    """
    frames_total = matrices[0].shape[0]
    crops = [np.zeros((frames_total, size, size, 3), np.uint8) for _ in matrices]
    consumed = 0
    if frames_total == 0:
        return crops, 0
    for index, frame in enumerate(frames):
        frame = _check_frame(frame, index, height, source)
        for hand, (hand_matrices, hand_present) in enumerate(zip(matrices, present)):
            if hand_present[index]:
                crops[hand][index] = _warp(frame, hand_matrices[index], size)
        consumed = index + 1
        if consumed >= frames_total:
            break
    return crops, consumed


def _to_original(centres_ref, sides_ref, height: float, reference_height: float):
    scale = float(height) / float(reference_height)
    return np.asarray(centres_ref, np.float64) * scale, np.asarray(sides_ref, np.float64) * scale


def crop_hands(
    frames,
    centres_ref,
    sides_ref,
    angles,
    present,
    height: int,
    size: int = CROP_SIZE,
    reference_height: float = REFERENCE_HEIGHT,
) -> np.ndarray:
    """Oriented ``S x S`` crops of one hand from original-resolution frames.

    Args:
        frames: ``(T, H, W, 3)`` uint8 RGB array or any iterable of ``(H, W, 3)`` frames
            (read one at a time; iteration stops after ``T`` frames).
        centres_ref: ``(T, 2)`` centres in reference-frame pixels.
        sides_ref: ``(T,)`` sides in reference-frame pixels.
        angles: ``(T,)`` forearm angles, degrees.
        present: ``(T,)`` bool; absent hands give zero images.
        height: rows ``H`` of the original frames (boxes are scaled by ``H / reference_height``).
        size: output side ``S`` (>= 75).
        reference_height: rows of the reference frame.

    Returns:
        ``(n, S, S, 3)`` uint8 with ``n = min(T, number of frames)``; pixels outside the
        frame are 0.

    Example:
    >>> import numpy as np
    >>> frames = np.full((2, 240, 320, 3), 200, np.uint8)
    >>> crops = crop_hands(frames, [[720, 540]] * 2, [200, 200], [90, 90], [True, False], 240, 96)
    >>> crops.shape, int(crops[0].min()), int(crops[1].max())
    ((2, 96, 96, 3), 200, 0)
    """
    size = check_crop_side(size)
    centres, sides = _to_original(centres_ref, sides_ref, height, reference_height)
    matrices = crop_matrices(centres, sides, angles, size)
    present = np.asarray(present, bool).reshape(-1)
    if present.shape[0] != matrices.shape[0]:
        raise ValueError(f"`present` must have shape ({matrices.shape[0]},). Received: shape {present.shape}")
    (crops,), consumed = _crop_stream(frames, [matrices], [present], size, int(height), "crop_hands")
    return crops[:consumed]


__all__ = [
    "CENTRE_SOURCES",
    "HAND_BOX_SCALE",
    "HAND_KEYPOINTS_AS_POSE_HAND",
    "POSE_HAND_REACH",
    "FOCAL_LENGTH",
    "HAND_EXTENT",
    "MIN_SIDE",
    "MAX_SIDE",
    "DEFAULT_DEPTH",
    "REFERENCE_HEIGHT",
    "box_corners",
    "box_sides",
    "crop_hands",
    "crop_matrices",
    "forearm_angles",
    "hand_centres",
    "hand_locations",
    "hand_own_sides",
    "points_in_boxes",
    "pose_hand_from_hand",
]
