"""Augmented pose vectors of StaDNet: ``x_n`` (97-d), ``x_r`` / ``x_l`` (54-d), ``x_dyn`` (129-d).

Every function is vectorised over frames and joints (index arrays are built once, at
import time, from the small fixed joint lists below). Inputs are reference-frame pixels
(the caller scales keypoints into the virtual 1080-row frame); outputs are ``float32``;
arithmetic is done in float64.

**Joints.** ``xy (T, 8, 2)`` and ``present (T, 8)`` hold the 8 upper-body joints in
:data:`~stadnet_keras.pose.keypoints.UPPER_BODY` order; positions in that array
(:data:`BODY_JOINT_NAMES`)::

    0 Neck  1 Nose  2 RShoulder  3 RElbow  4 RWrist  5 LShoulder  6 LElbow  7 LWrist

**Pair quantities** (``docs/architecture.md#pair-quantities``), for an ordered joint list ``J``:

- pair vectors ``v_ab = p_b - p_a`` for every ``a < b`` in the list order
  (:data:`BODY_PAIRS`: 28 for the 8 body joints, :data:`HAND_PAIRS`: 15 for 6), written
  interleaved ``(x, y)``, and their lengths ``|v_ab|``;
- interior angles of anatomical triplets ``(end1, centre, end2)``: the angle at
  ``centre`` between ``p_end1 - p_centre`` and ``p_end2 - p_centre``;
- angles between pair vectors and the *line of best fit*: the total-least-squares
  (principal-axis) line through the present joints of ``J``, with direction ``u``
  oriented so that ``u . (p_Nose - p_Neck) >= 0``, or ``u . (0, -1) >= 0`` (image up)
  when the Nose or the Neck is missing.

Angles are ``atan2(|a x b|, a . b)``: radians in ``[0, pi]``, 0 for a zero-length
vector. A quantity that touches a missing joint is 0; line angles are 0 when fewer than
two joints of ``J`` are present. No NaN is ever produced.

Line of best fit: with ``S`` the 2x2 scatter matrix of the present joints about their
mean, ``u = (cos t, sin t)`` with ``t = atan2(2 S_xy, S_xx - S_yy) / 2`` (the principal
eigenvector). Ties are broken deterministically: an isotropic ``S`` gives ``t = 0``;
when ``u . (p_Nose - p_Neck) == 0`` exactly the image-up rule decides, and when that is
0 too (``u`` horizontal) ``u_x >= 0``.

**Column layouts** (``T`` rows; column names in :data:`BODY_VECTOR_COLUMNS`,
:data:`HAND_VECTOR_COLUMNS`, :data:`DYNAMIC_COLUMNS`):

``body_pose_vector(..., layout="paper")`` -> ``(T, 97)`` (the paper's text)

=========  =====  ===========================================================
columns    count  content
=========  =====  ===========================================================
0-41       42     ``(x, y)`` of the 21 non-anatomical pair vectors
                  (:data:`BODY_NON_ANATOMICAL_PAIRS`, in :data:`BODY_PAIRS` order)
42-62      21     their lengths
63-68      6      triplet angles (:data:`BODY_TRIPLETS`)
69-96      28     angles of all 28 pair vectors (:data:`BODY_PAIRS`) to the line
=========  =====  ===========================================================

``body_pose_vector(..., layout="released")`` -> ``(T, 97)`` (the authors' code)

=========  =====  ===========================================================
0-55       56     ``(x, y)`` of all 28 pair vectors (:data:`BODY_PAIRS`)
56-83      28     their lengths
84-89      6      triplet angles (:data:`BODY_TRIPLETS`)
90-96      7      angles of the 7 anatomical vectors (:data:`BODY_ANATOMICAL_PAIRS`,
                  in ``ANATOMICAL_EDGES`` order) to the line
=========  =====  ===========================================================

``hand_pose_vector(..., side)`` -> ``(T, 54)``; joints :data:`HAND_JOINTS` ``[side]``
(right: Nose, Neck, RShoulder, RElbow, RWrist, LShoulder; left, mirrored: Nose, Neck,
LShoulder, LElbow, LWrist, RShoulder; "mirrored" swaps the joint list only, coordinates
are not flipped). Local positions 0-5 are those lists.

=========  =====  ===========================================================
0-29       30     ``(x, y)`` of the 15 pair vectors (:data:`HAND_PAIRS`)
30-44      15     their lengths
45-48      4      triplet angles (:data:`HAND_TRIPLETS`): at Neck (Nose, S), at
                  Neck (S, S_other), at S (Neck, E), at E (S, W)
49-53      5      angles to the line of the 5 edge vectors (:data:`HAND_EDGES`):
                  Neck-Nose, Neck-S, S-E, E-W, Neck-S_other
=========  =====  ===========================================================

(``S, E, W`` = shoulder, elbow, wrist of the hand's side, ``S_other`` the other
shoulder.) Edge vectors are the pair vectors of those pairs, so they point from the
joint that comes first in the list (e.g. the hand vectors' Neck-Nose edge is
``p_Neck - p_Nose`` because the Nose comes first).

``dynamic_features(...)`` -> ``(T, 129)``

=========  =====  ===========================================================
0-96       97     ``x_n`` of the normalised joints ``p^`` (configured layout)
97-112     16     velocities ``(p^_{k+1} - p^_{k-1}) * fps``, ``(x, y)`` per joint
113-128    16     accelerations ``(p^_{k+2} + p^_{k-2} - 2 p^_k) * fps``
=========  =====  ===========================================================

Frame indices outside ``0 .. T-1`` are clipped (edges replicated). A joint's velocity
or acceleration at frame ``k`` is 0 when it is missing in any frame the difference uses
or at ``k`` itself; joints of a frame whose Neck is missing count as missing.

Scale normalisation (``docs/architecture.md#scale-normalisation``): ``p^ = (p - p_Neck) * d_neck / d_ref`` with
``d_ref = 1.5 m``: offsets are *multiplied* by the depth (the paper's Eq. 3 divides,
which is not scale-invariant; the authors' code multiplies).

No Keras import in this module.

Reference:
    Mazhar, Ramdani, Cherubini, Sensors 21(6), 2021, §5.1.2, §5.1.3, §5.2.2, §6.1.
"""

from __future__ import annotations

import numpy as np

from stadnet_keras.parameters import POSE_DIM
from stadnet_keras.pose.keypoints import (
    ANATOMICAL_EDGES,
    NUM_BODY_JOINTS,
    UPPER_BODY,
    UPPER_BODY_NAMES,
    present_mask,
)

__all__ = [
    "BODY_VECTOR_DIM",
    "HAND_VECTOR_DIM",
    "DYNAMIC_DIM",
    "LAYOUTS",
    "SIDES",
    "BODY_JOINT_NAMES",
    "BODY_PAIRS",
    "BODY_ANATOMICAL_PAIRS",
    "BODY_NON_ANATOMICAL_PAIRS",
    "BODY_TRIPLETS",
    "HAND_JOINTS",
    "HAND_PAIRS",
    "HAND_EDGES",
    "HAND_TRIPLETS",
    "BODY_VECTOR_COLUMNS",
    "HAND_VECTOR_COLUMNS",
    "DYNAMIC_COLUMNS",
    "upper_body",
    "line_of_best_fit",
    "body_pose_vector",
    "hand_pose_vector",
    "normalise_joints",
    "dynamic_features",
]

BODY_VECTOR_DIM = 97
HAND_VECTOR_DIM = 54
DYNAMIC_DIM = POSE_DIM  # the width of x_dyn, checked against DYNAMIC_COLUMNS below
LAYOUTS = ("paper", "released")
SIDES = ("right", "left")

# --------------------------------------------------------------------------- index tables
#: Names of the 8 positions of ``xy``: Neck, Nose, RShoulder, RElbow, RWrist, LShoulder, LElbow, LWrist.
BODY_JOINT_NAMES = tuple(UPPER_BODY_NAMES)
NECK_POSITION, NOSE_POSITION = BODY_JOINT_NAMES.index("Neck"), BODY_JOINT_NAMES.index("Nose")
_POSITION = {name: position for position, name in enumerate(BODY_JOINT_NAMES)}


def _pairs(count: int) -> tuple[tuple[int, int], ...]:
    return tuple((a, b) for a in range(count) for b in range(a + 1, count))


#: All 28 pairs ``(a, b)``, ``a < b``, of positions in ``xy``; ``v_ab = p_b - p_a``.
BODY_PAIRS = _pairs(len(UPPER_BODY))
#: The 7 anatomical pairs (positions), in ``ANATOMICAL_EDGES`` order.
BODY_ANATOMICAL_PAIRS = tuple(
    tuple(sorted((UPPER_BODY.index(first), UPPER_BODY.index(second)))) for first, second in ANATOMICAL_EDGES
)
#: The 21 other pairs, in ``BODY_PAIRS`` order.
BODY_NON_ANATOMICAL_PAIRS = tuple(pair for pair in BODY_PAIRS if pair not in BODY_ANATOMICAL_PAIRS)


def _triplets(names: tuple[str, ...], spec) -> tuple[tuple[int, int, int], ...]:
    position = {name: index for index, name in enumerate(names)}
    return tuple((position[end1], position[centre], position[end2]) for end1, centre, end2 in spec)


#: The 6 body triplets ``(end1, centre, end2)`` (positions); the angle is at ``centre``.
BODY_TRIPLETS = _triplets(
    BODY_JOINT_NAMES,
    (
        ("Nose", "Neck", "RShoulder"),
        ("Nose", "Neck", "LShoulder"),
        ("Neck", "RShoulder", "RElbow"),
        ("RShoulder", "RElbow", "RWrist"),
        ("Neck", "LShoulder", "LElbow"),
        ("LShoulder", "LElbow", "LWrist"),
    ),
)

_HAND_NAMES = {
    "right": ("Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder"),
    "left": ("Nose", "Neck", "LShoulder", "LElbow", "LWrist", "RShoulder"),
}
#: Positions in ``xy`` of the 6 joints of each hand vector (left = mirrored joint list).
HAND_JOINTS = {side: tuple(_POSITION[name] for name in names) for side, names in _HAND_NAMES.items()}
#: The 15 pairs ``(a, b)``, ``a < b``, of local positions 0-5 of the hand joint list.
HAND_PAIRS = _pairs(6)
#: The 5 edges as local pairs: Neck-Nose, Neck-S, S-E, E-W, Neck-S_other.
HAND_EDGES = ((0, 1), (1, 2), (2, 3), (3, 4), (1, 5))
#: The 4 hand triplets ``(end1, centre, end2)`` in local positions.
HAND_TRIPLETS = ((0, 1, 2), (2, 1, 5), (1, 2, 3), (2, 3, 4))

_HAND_NOSE, _HAND_NECK = 0, 1


def _pair_name(names, pair) -> str:
    return f"{names[pair[0]]}-{names[pair[1]]}"


def _vector_columns(names, pairs) -> list[str]:
    columns = []
    for pair in pairs:
        columns += [f"vec_x:{_pair_name(names, pair)}", f"vec_y:{_pair_name(names, pair)}"]
    return columns


def _body_columns(layout: str) -> tuple[str, ...]:
    names = BODY_JOINT_NAMES
    vector_pairs = BODY_NON_ANATOMICAL_PAIRS if layout == "paper" else BODY_PAIRS
    line_pairs = BODY_PAIRS if layout == "paper" else BODY_ANATOMICAL_PAIRS
    columns = _vector_columns(names, vector_pairs)
    columns += [f"length:{_pair_name(names, pair)}" for pair in vector_pairs]
    columns += [f"angle:{names[a]}-{names[c]}-{names[b]}" for a, c, b in BODY_TRIPLETS]
    columns += [f"line_angle:{_pair_name(names, pair)}" for pair in line_pairs]
    return tuple(columns)


def _hand_columns(side: str) -> tuple[str, ...]:
    names = _HAND_NAMES[side]
    columns = _vector_columns(names, HAND_PAIRS)
    columns += [f"length:{_pair_name(names, pair)}" for pair in HAND_PAIRS]
    columns += [f"angle:{names[a]}-{names[c]}-{names[b]}" for a, c, b in HAND_TRIPLETS]
    columns += [f"line_angle:{_pair_name(names, pair)}" for pair in HAND_EDGES]
    return tuple(columns)


def _dynamic_columns(layout: str) -> tuple[str, ...]:
    columns = list(_body_columns(layout))
    for kind in ("velocity", "acceleration"):
        for name in BODY_JOINT_NAMES:
            columns += [f"{kind}_x:{name}", f"{kind}_y:{name}"]
    return tuple(columns)


#: Column names of ``x_n`` per layout, e.g. ``"vec_x:Neck-Nose"``, ``"length:RShoulder-LWrist"``,
#: ``"angle:Nose-Neck-RShoulder"`` (angle at Neck), ``"line_angle:Neck-Nose"``.
BODY_VECTOR_COLUMNS = {layout: _body_columns(layout) for layout in LAYOUTS}
#: Column names of ``x_r`` / ``x_l``.
HAND_VECTOR_COLUMNS = {side: _hand_columns(side) for side in SIDES}
#: Column names of ``x_dyn`` per layout (``x_n`` names, then ``velocity_x:Neck`` ... ``acceleration_y:LWrist``).
DYNAMIC_COLUMNS = {layout: _dynamic_columns(layout) for layout in LAYOUTS}


def _index_arrays(pairs) -> tuple[np.ndarray, np.ndarray]:
    pairs = np.asarray(pairs, dtype=np.intp)
    return pairs[:, 0], pairs[:, 1]


def _selection(subset, full) -> np.ndarray:
    return np.asarray([full.index(pair) for pair in subset], dtype=np.intp)


_BODY_PAIR_A, _BODY_PAIR_B = _index_arrays(BODY_PAIRS)
_BODY_TRIPLETS = np.asarray(BODY_TRIPLETS, dtype=np.intp)
_BODY_NON_ANATOMICAL = _selection(BODY_NON_ANATOMICAL_PAIRS, BODY_PAIRS)
_BODY_ANATOMICAL = _selection(BODY_ANATOMICAL_PAIRS, BODY_PAIRS)
_BODY_ALL = np.arange(len(BODY_PAIRS), dtype=np.intp)
_HAND_PAIR_A, _HAND_PAIR_B = _index_arrays(HAND_PAIRS)
_HAND_TRIPLETS = np.asarray(HAND_TRIPLETS, dtype=np.intp)
_HAND_EDGES = _selection(HAND_EDGES, HAND_PAIRS)
_HAND_JOINTS = {side: np.asarray(joints, dtype=np.intp) for side, joints in HAND_JOINTS.items()}

assert len(BODY_VECTOR_COLUMNS["paper"]) == len(BODY_VECTOR_COLUMNS["released"]) == BODY_VECTOR_DIM
assert len(HAND_VECTOR_COLUMNS["right"]) == HAND_VECTOR_DIM
assert len(DYNAMIC_COLUMNS["paper"]) == DYNAMIC_DIM


# --------------------------------------------------------------------------- validation
def _check_joints(xy, present, name: str = "xy", joints: int = 8) -> tuple[np.ndarray, np.ndarray]:
    xy = np.asarray(xy)
    if xy.ndim != 3 or xy.shape[1:] != (joints, 2):
        raise ValueError(f"`{name}` must have shape (T, {joints}, 2) as (x, y) pixels. Received: shape {xy.shape}")
    present = np.asarray(present)
    if present.shape != xy.shape[:2]:
        raise ValueError(
            f"`present` must have shape (T, {joints}) = {xy.shape[:2]} like `{name}`. Received: shape {present.shape}"
        )
    present = present.astype(bool)
    xy = xy.astype(np.float64)
    finite = np.isfinite(xy).all(axis=-1)
    if not np.all(finite | ~present):
        frame = int(np.argwhere(~finite & present)[0][0])
        raise ValueError(f"`{name}`: frame {frame} has a present joint with NaN or inf. Received: non-finite values")
    return np.where(present[..., None], xy, 0.0), present


def _check_choice(value, choices, name: str) -> str:
    if value not in choices:
        raise ValueError(f"`{name}` must be one of {choices}. Received: {name}={value!r}")
    return value


# --------------------------------------------------------------------------- geometry
def _angle(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Unsigned angle in ``[0, pi]`` between 2-vectors (last axis); 0 when one is zero."""
    cross = first[..., 0] * second[..., 1] - first[..., 1] * second[..., 0]
    dot = np.sum(first * second, axis=-1)
    return np.arctan2(np.abs(cross), dot)


def _line_direction(xy: np.ndarray, present: np.ndarray, nose: int, neck: int) -> tuple[np.ndarray, np.ndarray]:
    """Oriented TLS direction ``u (T, 2)`` and validity ``(T,)`` (at least two present joints)."""
    weight = present.astype(np.float64)
    count = weight.sum(axis=1)
    mean = (xy * weight[..., None]).sum(axis=1) / np.maximum(count, 1.0)[:, None]
    centred = (xy - mean[:, None, :]) * weight[..., None]
    s_xx = np.sum(centred[..., 0] ** 2, axis=1)
    s_yy = np.sum(centred[..., 1] ** 2, axis=1)
    s_xy = np.sum(centred[..., 0] * centred[..., 1], axis=1)
    theta = 0.5 * np.arctan2(2.0 * s_xy, s_xx - s_yy)
    direction = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    has_reference = present[:, nose] & present[:, neck]
    reference = np.where(has_reference[:, None], xy[:, nose] - xy[:, neck], np.array([0.0, -1.0]))
    sign = np.sum(direction * reference, axis=-1)
    sign = np.where(sign == 0.0, -direction[:, 1], sign)
    sign = np.where(sign == 0.0, direction[:, 0], sign)
    direction = np.where((sign < 0.0)[:, None], -direction, direction)
    return direction, count >= 2


def _pair_quantities(xy, present, pair_a, pair_b, triplets, nose: int, neck: int):
    """Pair vectors ``(T,P,2)``, lengths ``(T,P)``, triplet angles ``(T,Q)``, line angles ``(T,P)``.

    Zeros wherever a joint involved is missing (or the line is undefined).
    """
    pair_present = present[:, pair_a] & present[:, pair_b]
    vectors = np.where(pair_present[..., None], xy[:, pair_b] - xy[:, pair_a], 0.0)
    lengths = np.hypot(vectors[..., 0], vectors[..., 1])
    end1, centre, end2 = triplets[:, 0], triplets[:, 1], triplets[:, 2]
    triplet_present = present[:, end1] & present[:, centre] & present[:, end2]
    triplet_angles = _angle(xy[:, end1] - xy[:, centre], xy[:, end2] - xy[:, centre])
    triplet_angles = np.where(triplet_present, triplet_angles, 0.0)
    direction, line_valid = _line_direction(xy, present, nose, neck)
    line_angles = _angle(vectors, direction[:, None, :])
    line_angles = np.where(pair_present & line_valid[:, None], line_angles, 0.0)
    return vectors, lengths, triplet_angles, line_angles


def _interleaved(vectors: np.ndarray) -> np.ndarray:
    return vectors.reshape(vectors.shape[0], vectors.shape[1] * vectors.shape[2])


def line_of_best_fit(xy, present) -> tuple[np.ndarray, np.ndarray]:
    """Oriented direction of the TLS line through the present upper-body joints.

    Args:
        xy: ``(T, 8, 2)`` joints in :data:`BODY_JOINT_NAMES` order.
        present: ``(T, 8)`` bool.

    Returns:
        ``(direction (T, 2) float32 unit vectors, valid (T,) bool)``; ``valid`` is False
        when fewer than two joints are present (the direction is then meaningless).
    """
    xy, present = _check_joints(xy, present)
    direction, valid = _line_direction(xy, present, NOSE_POSITION, NECK_POSITION)
    return direction.astype(np.float32), valid


# --------------------------------------------------------------------------- public API
def upper_body(body, threshold: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The 8 upper-body joints of BODY_25 keypoints, in ``UPPER_BODY`` order.

    Args:
        body: ``(T, 25, 3)`` keypoints ``(x, y, confidence)``.
        threshold: a joint is present when its confidence is ``> threshold``.

    Returns:
        ``(xy (T, 8, 2) float32, present (T, 8) bool)``; missing joints are ``(0, 0)``.

    Example:
    >>> import numpy as np
    >>> xy, present = upper_body(np.ones((2, 25, 3)))
    >>> xy.shape, present.shape
    ((2, 8, 2), (2, 8))
    """
    body = np.asarray(body, dtype=np.float32)
    if body.ndim != 3 or body.shape[1:] != (NUM_BODY_JOINTS, 3):
        raise ValueError(
            f"`body` must have shape (T, {NUM_BODY_JOINTS}, 3) as (x, y, confidence). Received: shape {body.shape}"
        )
    joints = body[:, np.asarray(UPPER_BODY, dtype=np.intp)]
    present = present_mask(joints, threshold)
    xy = np.where(present[..., None], joints[..., :2], np.float32(0.0)).astype(np.float32)
    return xy, present


def body_pose_vector(xy, present, layout: str = "paper") -> np.ndarray:
    """The body augmented pose vector ``x_n`` (97-d, §5.1.3).

    Args:
        xy: ``(T, 8, 2)`` joints in :data:`BODY_JOINT_NAMES` order (reference-frame pixels,
            or normalised offsets).
        present: ``(T, 8)`` bool.
        layout: ``"paper"`` (42 + 21 + 6 + 28) or ``"released"`` (56 + 28 + 6 + 7); see
            the module docstring and :data:`BODY_VECTOR_COLUMNS`.

    Returns:
        ``(T, 97)`` float32.

    Example:
    >>> import numpy as np
    >>> body_pose_vector(np.zeros((3, 8, 2)), np.zeros((3, 8), bool)).shape
    (3, 97)
    """
    _check_choice(layout, LAYOUTS, "layout")
    xy, present = _check_joints(xy, present)
    vectors, lengths, triplets, line_angles = _pair_quantities(
        xy, present, _BODY_PAIR_A, _BODY_PAIR_B, _BODY_TRIPLETS, NOSE_POSITION, NECK_POSITION
    )
    if layout == "paper":
        vector_columns, line_columns = _BODY_NON_ANATOMICAL, _BODY_ALL
    else:
        vector_columns, line_columns = _BODY_ALL, _BODY_ANATOMICAL
    parts = (
        _interleaved(vectors[:, vector_columns]),
        lengths[:, vector_columns],
        triplets,
        line_angles[:, line_columns],
    )
    return np.concatenate(parts, axis=1).astype(np.float32)


def hand_pose_vector(xy, present, side: str = "right") -> np.ndarray:
    """The hand augmented pose vector ``x_r`` / ``x_l`` (54-d, §5.2.2).

    Args:
        xy: ``(T, 8, 2)`` joints in :data:`BODY_JOINT_NAMES` order.
        present: ``(T, 8)`` bool.
        side: ``"right"`` (the person's right hand) or ``"left"`` (mirrored joint list).

    Returns:
        ``(T, 54)`` float32; see :data:`HAND_VECTOR_COLUMNS`.
    """
    _check_choice(side, SIDES, "side")
    xy, present = _check_joints(xy, present)
    joints = _HAND_JOINTS[side]
    xy, present = xy[:, joints], present[:, joints]
    vectors, lengths, triplets, line_angles = _pair_quantities(
        xy, present, _HAND_PAIR_A, _HAND_PAIR_B, _HAND_TRIPLETS, _HAND_NOSE, _HAND_NECK
    )
    parts = (_interleaved(vectors), lengths, triplets, line_angles[:, _HAND_EDGES])
    return np.concatenate(parts, axis=1).astype(np.float32)


def _normalise(xy, present, neck_depth, reference_depth) -> tuple[np.ndarray, np.ndarray]:
    xy, present = _check_joints(xy, present)
    if not (np.isfinite(reference_depth) and reference_depth > 0):
        raise ValueError(f"`reference_depth` must be positive metres. Received: {reference_depth!r}")
    depth = np.asarray(neck_depth, dtype=np.float64)
    if depth.ndim == 0:
        depth = np.full((xy.shape[0],), float(depth))
    if depth.shape != (xy.shape[0],):
        raise ValueError(f"`neck_depth` must have shape (T,) = ({xy.shape[0]},). Received: shape {depth.shape}")
    neck_present = present[:, NECK_POSITION]
    bad = neck_present & ~(np.isfinite(depth) & (depth > 0))
    if bad.any():
        frame = int(np.argmax(bad))
        raise ValueError(
            f"`neck_depth` must be positive and finite where the Neck is present; frame {frame} is not. "
            f"Received: {depth[frame]!r}"
        )
    valid = present & neck_present[:, None]
    scale = np.where(neck_present, depth, 0.0) / reference_depth
    offsets = (xy - xy[:, NECK_POSITION : NECK_POSITION + 1]) * scale[:, None, None]
    return np.where(valid[..., None], offsets, 0.0), valid


def normalise_joints(xy, present, neck_depth, reference_depth: float = 1.5) -> np.ndarray:
    """Position and scale normalisation ``p^ = (p - p_Neck) * d_neck / d_ref`` (§5.1.2).

    The paper's Eq. 3 divides by the depth; apparent offsets shrink as ``1 / depth``, so
    they are *multiplied* by it here (as in the authors' code), which makes ``p^``
    independent of the person's distance.

    Args:
        xy: ``(T, 8, 2)`` joints in :data:`BODY_JOINT_NAMES` order, reference-frame pixels.
        present: ``(T, 8)`` bool.
        neck_depth: ``(T,)`` neck depth in metres (true or estimated); only frames whose
            Neck is present need a positive finite value.
        reference_depth: ``d_ref`` in metres.

    Returns:
        ``(T, 8, 2)`` float32; zeros for missing joints, and for all joints of frames
        whose Neck is missing. The Neck itself maps to ``(0, 0)``.
    """
    normalised, _ = _normalise(xy, present, neck_depth, reference_depth)
    return normalised.astype(np.float32)


def dynamic_features(
    xy,
    present,
    neck_depth,
    fps: float,
    layout: str = "paper",
    reference_depth: float = 1.5,
) -> np.ndarray:
    """The dynamic pose vector ``x_dyn`` (129-d, §6.1) of one sequence.

    ``x_n`` of the normalised joints, then velocities ``(p^_{k+1} - p^_{k-1}) * fps`` and
    accelerations ``(p^_{k+2} + p^_{k-2} - 2 p^_k) * fps`` of the 8 joints, ``(x, y)``
    interleaved, frame indices clipped to the sequence (edges replicated). Note the
    scales are those of the definition: the velocity is twice the derivative
    ``dp/dt`` and the acceleration is ``4 (d^2p/dt^2) / fps``.

    Args:
        xy: ``(T, 8, 2)`` joints in :data:`BODY_JOINT_NAMES` order, reference-frame pixels.
        present: ``(T, 8)`` bool.
        neck_depth: ``(T,)`` neck depth in metres.
        fps: frame rate of the sequence.
        layout: ``"paper"`` or ``"released"`` (layout of the ``x_n`` part).
        reference_depth: ``d_ref`` in metres.

    Returns:
        ``(T, 129)`` float32; see :data:`DYNAMIC_COLUMNS`.

    Example:
    >>> import numpy as np
    >>> dynamic_features(np.zeros((5, 8, 2)), np.zeros((5, 8), bool), np.ones(5), fps=10).shape
    (5, 129)
    """
    _check_choice(layout, LAYOUTS, "layout")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"`fps` must be a positive frame rate. Received: fps={fps!r}")
    normalised, valid = _normalise(xy, present, neck_depth, reference_depth)
    pose = body_pose_vector(normalised, valid, layout=layout)
    count = normalised.shape[0]
    frames, last = np.arange(count), max(count - 1, 0)
    before1, after1 = np.clip(frames - 1, 0, last), np.clip(frames + 1, 0, last)
    before2, after2 = np.clip(frames - 2, 0, last), np.clip(frames + 2, 0, last)
    velocity = (normalised[after1] - normalised[before1]) * fps
    velocity_valid = valid & valid[after1] & valid[before1]
    acceleration = (normalised[after2] + normalised[before2] - 2.0 * normalised) * fps
    acceleration_valid = valid & valid[after2] & valid[before2]
    velocity = np.where(velocity_valid[..., None], velocity, 0.0)
    acceleration = np.where(acceleration_valid[..., None], acceleration, 0.0)
    parts = (pose, _interleaved(velocity), _interleaved(acceleration))
    return np.concatenate(parts, axis=1).astype(np.float32)
