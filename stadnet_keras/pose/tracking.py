"""Choose and follow one person when OpenPose frames hold several.

OpenPose lists the people of each frame in no stable order, so "person 0" may be a
different person from one frame to the next. :func:`track_person` returns one person
per frame:

1. **Selection** (the first frame that has people, and after a lost track), by the
   ``person`` rule (:mod:`stadnet_keras.pose.person`; :func:`choose_person`, shared with
   the person lock around a pose backend, :mod:`stadnet_keras.pose.person_lock`):

   - ``"center"`` (default): the person with the highest score
     ``size * max(0, 1 - d / d_max)``, where ``size`` is the diagonal of the bounding
     box of the person's present upper-body joints (the 8 joints of ``UPPER_BODY``),
     ``d`` the distance of the person's anchor to the frame centre and ``d_max`` the
     frame's half-diagonal: among people of equal size the most central wins, among
     equally central ones the largest;
   - ``"largest"``: the largest ``size`` (ties: the most central);
   - ``"left"`` / ``"right"``: the person whose anchor is leftmost / rightmost in the
     image (image left, not the person's own left);
   - an integer ``n``: the ``n``-th person from the image's left, 0-based (``-1`` the
     rightmost); until a frame holds enough people, nobody is chosen;
   - ``None`` (no choice asked for): ``"center"``.
2. **Following**: in the next frames, the candidate whose anchor is nearest to the last
   anchor of the tracked person, if it is within ``max_jump`` pixels.
3. **Lost track**: no candidate within ``max_jump`` -> selection again among that
   frame's people. A frame without people gives an all-missing person and keeps the
   last position (the person may come back).

Anchor: the Neck; if missing, the shoulder midpoint (both shoulders present); else the
mean of the present upper-body joints; else the mean of any present body or hand
keypoint. A person with no present keypoint at all is never chosen.

Default ``max_jump``: one shoulder width of the tracked person (its last frame with both
shoulders; between consecutive frames a signer's Neck moves a few pixels, a different
person is at least about a shoulder width away), or half its upper-body size when the
shoulders were never both seen, or a tenth of the frame diagonal when neither is known.

Frame size: ``width`` and ``height`` in pixels; when 0 (unknown) they are estimated as
the largest x and y of any keypoint in the input (OpenPose coordinates start at 0).

No Keras import; plain NumPy, vectorised over people and joints (one loop over frames).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from stadnet_keras.pose.keypoints import (
    KEYPOINT_FIELDS,
    L_SHOULDER,
    NECK,
    R_SHOULDER,
    UPPER_BODY,
    empty_person,
)
from stadnet_keras.pose.person import DEFAULT_PERSON, Person, person_rule

_PARTS = KEYPOINT_FIELDS  # body, both 21-point hands, the pose model's hand points
_UPPER = np.array(UPPER_BODY, dtype=np.int64)


def _stack_people(people, frame: int) -> dict[str, np.ndarray]:
    """``{"body": (P, 25, 3), "hand_left": (P, 21, 3), "hand_right": (P, 21, 3)}`` of one frame."""
    stacked = {}
    for name, joints in _PARTS:
        arrays = []
        for number, person in enumerate(people):
            value = person.get(name) if isinstance(person, dict) else None
            if value is None:
                if name == "body" or not isinstance(person, dict):
                    raise ValueError(
                        f"frame {frame}, person {number}: expected a dict with `body` (25, 3). "
                        f"Received: {type(person).__name__}"
                        + (f" with keys {sorted(person)}" if isinstance(person, dict) else "")
                    )
                value = np.zeros((joints, 3), np.float32)
            value = np.asarray(value, np.float32)
            if value.shape != (joints, 3):
                raise ValueError(
                    f"frame {frame}, person {number}: `{name}` must have shape ({joints}, 3). "
                    f"Received: shape {value.shape}"
                )
            arrays.append(value)
        stacked[name] = np.stack(arrays)
    return stacked


def person_anchors(body: np.ndarray, hands: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Anchor point of each person: Neck, else shoulder midpoint, else mean of present joints.

    Args:
        body: ``(P, 25, 3)`` BODY_25 keypoints.
        hands: optional ``(P, 42, 3)`` hand keypoints, the last fallback.

    Returns:
        ``(anchors (P, 2), valid (P,) bool)``; ``valid`` is False for a person with no
        present keypoint (their anchor is 0).
    """
    body = np.asarray(body, np.float32)
    present = body[..., 2] > 0
    neck_ok = present[:, NECK]
    shoulders_ok = present[:, R_SHOULDER] & present[:, L_SHOULDER]
    upper_present = present[:, _UPPER]
    upper_ok = upper_present.any(axis=1)

    def masked_mean(points, mask):
        count = mask.sum(axis=1, keepdims=True)
        return (points[..., :2] * mask[..., None]).sum(axis=1) / np.maximum(count, 1)

    candidates = [
        (neck_ok, body[:, NECK, :2]),
        (shoulders_ok, (body[:, R_SHOULDER, :2] + body[:, L_SHOULDER, :2]) / 2),
        (upper_ok, masked_mean(body[:, _UPPER], upper_present)),
        (present.any(axis=1), masked_mean(body, present)),
    ]
    if hands is not None:
        hands = np.asarray(hands, np.float32)
        hand_present = hands[..., 2] > 0
        candidates.append((hand_present.any(axis=1), masked_mean(hands, hand_present)))
    anchors = np.zeros((body.shape[0], 2), np.float32)
    valid = np.zeros(body.shape[0], bool)
    for ok, points in candidates:
        use = ok & ~valid
        anchors[use] = points[use]
        valid |= use
    return anchors, valid


def upper_body_size(body: np.ndarray) -> np.ndarray:
    """Diagonal of the bounding box of the present upper-body joints, ``(P, 25, 3)`` -> ``(P,)`` (0 if < 2 joints)."""
    upper = np.asarray(body, np.float32)[:, _UPPER]
    present = upper[..., 2] > 0
    large = np.float32(np.finfo(np.float32).max)
    low = np.where(present[..., None], upper[..., :2], large).min(axis=1)
    high = np.where(present[..., None], upper[..., :2], -large).max(axis=1)
    size = np.linalg.norm(high - low, axis=-1)
    return np.where(present.sum(axis=1) >= 2, size, 0.0).astype(np.float32)


def shoulder_widths(body: np.ndarray) -> np.ndarray:
    """``|RShoulder - LShoulder|`` per person, ``(P, 25, 3)`` -> ``(P,)`` (0 when a shoulder is missing)."""
    body = np.asarray(body, np.float32)
    both = (body[:, R_SHOULDER, 2] > 0) & (body[:, L_SHOULDER, 2] > 0)
    width = np.linalg.norm(body[:, R_SHOULDER, :2] - body[:, L_SHOULDER, :2], axis=-1)
    return np.where(both, width, 0.0).astype(np.float32)


def selection_scores(body: np.ndarray, anchors: np.ndarray, valid: np.ndarray, width: float, height: float) -> np.ndarray:
    """``size * max(0, 1 - d / d_max)`` per person (see the module docstring); ``-inf`` for invalid people."""
    size = upper_body_size(body)
    centre = np.array([width / 2.0, height / 2.0], np.float32)
    half_diagonal = max(float(np.hypot(width, height)) / 2.0, 1e-6)
    distance = np.linalg.norm(anchors - centre, axis=-1)
    centrality = np.clip(1.0 - distance / half_diagonal, 0.0, 1.0)
    # A tiny centrality term breaks ties between people without an upper-body size.
    score = size * centrality + 1e-6 * centrality
    return np.where(valid, score, -np.inf)


def choose_person(
    body: np.ndarray,
    anchors: np.ndarray,
    valid: np.ndarray,
    width: float,
    height: float,
    person: Person = DEFAULT_PERSON,
) -> int:
    """Index of the person the rule picks among ``P`` candidates, or ``-1`` (see the module docstring).

    Args:
        body: ``(P, 25, 3)`` BODY_25 keypoints of the candidates.
        anchors: ``(P, 2)`` their anchors (:func:`person_anchors`).
        valid: ``(P,)`` bool, candidates that can be chosen (a present keypoint).
        width: frame width in pixels.
        height: frame height in pixels.
        person: ``"center"``, ``"largest"``, ``"left"``, ``"right"``, an integer or
            ``None`` (``"center"``); see :mod:`stadnet_keras.pose.person`.

    Returns:
        The chosen index; ``-1`` when no candidate is valid, or fewer than the integer
        rule needs.

    Example:
    >>> import numpy as np
    >>> body = np.zeros((2, 25, 3), np.float32)
    >>> anchors, valid = np.array([[500.0, 100.0], [100.0, 100.0]]), np.array([True, True])
    >>> choose_person(body, anchors, valid, 640, 480, "left"), choose_person(body, anchors, valid, 640, 480, 1)
    (1, 0)
    """
    rule = person_rule(person)
    valid = np.asarray(valid, bool)
    if not valid.any():
        return -1
    candidates = np.flatnonzero(valid)
    if isinstance(rule, int):
        by_x = candidates[np.argsort(anchors[candidates, 0], kind="stable")]
        if not -len(by_x) <= rule < len(by_x):
            return -1
        return int(by_x[rule])
    if rule == "left":
        return int(candidates[np.argmin(anchors[candidates, 0])])
    if rule == "right":
        return int(candidates[np.argmax(anchors[candidates, 0])])
    scores = selection_scores(body, anchors, valid, width, height)
    if rule == "largest":
        size = np.where(valid, upper_body_size(body), -np.inf)
        # the centre score only breaks ties between equal sizes
        return int(np.lexsort((scores, size))[-1])
    return int(np.argmax(scores))


def _frame_extent(frames) -> tuple[float, float]:
    """Largest x and y of any present keypoint (frame size estimate when unknown)."""
    width = height = 0.0
    for people in frames:
        for person in people:
            for name, _ in _PARTS:
                value = person.get(name) if isinstance(person, dict) else None
                if value is None:
                    continue
                value = np.asarray(value, np.float32)
                if value.ndim != 2 or value.shape[-1] != 3:
                    continue
                present = value[:, 2] > 0
                if present.any():
                    width = max(width, float(value[present, 0].max()))
                    height = max(height, float(value[present, 1].max()))
    return width, height


def track_person(
    frames: Sequence[Sequence[dict]],
    width: float = 0,
    height: float = 0,
    max_jump: float | None = None,
    person: Person = DEFAULT_PERSON,
) -> list[dict[str, np.ndarray]]:
    """One person per frame out of OpenPose frames that may hold several people.

    Args:
        frames: ``frames[t]`` is the list of people of frame ``t``, each
            ``{"body": (25, 3), "hand_left": (21, 3), "hand_right": (21, 3)}`` (missing
            hand keys are all-missing hands), as returned by
            :func:`~stadnet_keras.pose.openpose.read_openpose_people`.
        width: frame width in pixels (0 = estimate from the keypoints).
        height: frame height in pixels (0 = estimate from the keypoints).
        max_jump: largest anchor displacement, in pixels, from the tracked person's
            last anchor to a candidate in a later frame; ``None`` = one shoulder width
            of the tracked person (see the module docstring for the fallbacks).
        person: the selection rule, ``"center"`` (default), ``"largest"``, ``"left"``,
            ``"right"``, an integer (rank from the image's left; see :func:`choose_person`)
            or ``None`` (``"center"``).

    Returns:
        A list as long as ``frames`` of person dicts (float32 arrays); frames without
        people, or whose people have no present keypoint, give all-missing persons.

    Example:
    >>> import numpy as np
    >>> def person(x):
    ...     body = np.zeros((25, 3), np.float32)
    ...     body[1] = (x, 100, 1); body[2] = (x - 40, 100, 1); body[5] = (x + 40, 100, 1)
    ...     return {"body": body}
    >>> chosen = track_person([[person(300), person(150)], [person(160), person(305)]], 640, 480)
    >>> [float(p["body"][1, 0]) for p in chosen]
    [300.0, 305.0]
    """
    if isinstance(frames, (dict, np.ndarray)):
        raise ValueError(
            f"`frames` must be a list (one per frame) of lists of person dicts. Received: {type(frames).__name__}"
        )
    frames = list(frames)
    if max_jump is not None and not (np.isfinite(max_jump) and max_jump > 0):
        raise ValueError(f"`max_jump` must be a positive number of pixels or None. Received: max_jump={max_jump!r}")
    person = person_rule(person)
    given_size = (float(width or 0), float(height or 0))
    frame_size: list[tuple[float, float]] = []

    def size_of_frame() -> tuple[float, float]:
        # Estimated only when a choice needs it (single-person input never does).
        if not frame_size:
            frame_width, frame_height = given_size
            if frame_width <= 0 or frame_height <= 0:
                estimated_width, estimated_height = _frame_extent(frames)
                frame_width = frame_width if frame_width > 0 else estimated_width
                frame_height = frame_height if frame_height > 0 else estimated_height
            frame_size.append((frame_width, frame_height))
        return frame_size[0]

    chosen: list[dict[str, np.ndarray]] = []
    last_anchor: np.ndarray | None = None
    last_shoulder_width = 0.0
    last_size = 0.0
    for frame, people in enumerate(frames):
        if people is None or len(people) == 0:
            chosen.append(empty_person())
            continue
        stacked = _stack_people(people, frame)
        hands = np.concatenate([stacked["hand_left"], stacked["hand_right"]], axis=1)
        anchors, valid = person_anchors(stacked["body"], hands)
        if not valid.any():
            chosen.append(empty_person())
            continue
        pick = -1
        if last_anchor is not None:
            if max_jump is not None:
                limit = float(max_jump)
            elif last_shoulder_width > 0:
                limit = last_shoulder_width
            elif last_size > 0:
                limit = 0.5 * last_size
            else:
                frame_diagonal = float(np.hypot(*size_of_frame()))
                limit = 0.1 * frame_diagonal if frame_diagonal > 0 else np.inf
            distance = np.where(valid, np.linalg.norm(anchors - last_anchor, axis=-1), np.inf)
            nearest = int(np.argmin(distance))
            if distance[nearest] <= limit:
                pick = nearest
        if pick < 0:  # first frame with people, or lost track: select again
            if int(valid.sum()) == 1 and not isinstance(person, int):
                pick = int(np.argmax(valid))  # no frame size needed
            else:
                pick = choose_person(stacked["body"], anchors, valid, *size_of_frame(), person=person)
            if pick < 0:  # fewer people than the integer rule needs
                chosen.append(empty_person())
                continue
            last_shoulder_width = 0.0
            last_size = 0.0
        last_anchor = anchors[pick]
        body = stacked["body"][pick : pick + 1]
        shoulder_width = float(shoulder_widths(body)[0])
        if shoulder_width > 0:
            last_shoulder_width = shoulder_width
        size = float(upper_body_size(body)[0])
        if size > 0:
            last_size = size
        chosen.append({name: stacked[name][pick].copy() for name, _ in _PARTS})
    return chosen


__all__ = [
    "choose_person",
    "person_anchors",
    "selection_scores",
    "shoulder_widths",
    "track_person",
    "upper_body_size",
]
