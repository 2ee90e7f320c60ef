"""The skeleton filter of StaDNet (§5.1.1, Eqs. 1-2): replace missing keypoints, then smooth.

The filter works per keypoint on a window of ``K`` consecutive frames (``K`` odd, 7 in
the paper); the newest frame of the window is frame ``K`` and the filtered keypoint is
produced for the window's centre frame, ``h = (K - 1) / 2`` frames in the past.

**Step 1: replacement (Eqs. 1-2).** When a new frame enters the window (it becomes frame
``K``), each keypoint ``i`` with replacement counter ``r^i`` is processed as follows
(first matching case wins):

====  ================================================================  ==========================
case  condition                                                          action
====  ================================================================  ==========================
2a    missing at ``K``, ``r^i >= r̄`` (and ``r^i > 0``)                  the keypoint is marked
                                                                         missing in *all* ``K``
                                                                         frames; ``r^i = 0``
1     missing at ``K``, present in every frame ``1 .. K-1``, ``r^i < r̄``  copy frame ``K-1`` into
                                                                         ``K``; ``r^i += 1``
1'    missing at ``K``, otherwise                                        nothing; ``r^i = 0``
2b    present at ``K``, missing in every frame ``1 .. K-1``              back-fill frames
                                                                         ``1 .. K-1`` with ``K``;
                                                                         ``r^i = 0``
1''   present at ``K``, otherwise                                        nothing; ``r^i = 0``
====  ================================================================  ==========================

"Present in every earlier frame" is evaluated on the window *as modified by earlier
steps* (replaced and back-filled samples count as present). A copy carries the whole
``(x, y, confidence)`` triple.

**Step 2: smoothing.** The keypoint of the centre frame is the Gaussian-weighted mean of
the window, ``w_k = exp(-(k - h)^2 / (2 sigma^2))`` for ``k = 0 .. K-1``, with the
weights renormalised over the samples that are present in the window (missing samples
get weight 0). All three channels ``(x, y, confidence)`` are smoothed, so a filtered
confidence is a weighted mean of confidences above the threshold and the output stays
consistent with :func:`stadnet_keras.pose.keypoints.present_mask` at the same
threshold. A keypoint missing at the centre of the window stays missing: the output is
``(0, 0, 0)`` there.

**Edges (offline and streaming alike).** The filter behaves as if the stream were the
*raw* first frame repeated ``h`` extra times, then frames ``0 .. T-1``, then the raw
last frame repeated ``h`` extra times: ``T + 2h`` frames pushed one by one, through the
rules above, into a window that starts with all ``K`` slots missing and all counters at
0. The output for frame ``t`` is the smoothed centre of the window right after raw frame
``t + h`` of that padded stream entered it (the padded frame with index ``t + 2h``),
so the output has exactly ``T`` frames. :class:`SkeletonFilter` does the same: its first
``push`` enters the first frame ``h + 1`` times, and ``flush`` enters the last frame
``h`` more times. Replicas go through the rules like any frame (e.g. a keypoint missing
in the last frame keeps being replaced during the flush while the counter allows).

**Resolution of the paper's ambiguities** (``docs/architecture.md#skeleton-filter`` states
the reading used where the paper's equations and text disagree):

- *Counter limit.* Eq. 1 writes ``r^i <= r̄`` and Eq. 2 ``r^i > r̄``, which would allow
  ``r̄ + 1`` consecutive copies; the text says "only r̄ consecutive replacements are
  allowed", and the released code allows ``r̄``. We copy while
  ``r^i < r̄`` (at most ``r̄`` consecutive copies) and mark the window missing when the
  keypoint is missing again with ``r^i >= r̄``.
- *Order of the two equations.* The wipe (Eq. 2, first case) is checked before the copy;
  when it fires, the counter is reset by the wipe (the copy's "otherwise reset" does not
  also apply). The back-fill (Eq. 2, second case) can only fire when the keypoint is
  present at ``K``, so it never competes with the other two.
- *``r̄ = 0``.* Literally "limit reached" would then hold for every missing frame and
  wipe the window each time. We read the wipe as discarding a run of stale copies, so it
  requires ``r^i > 0``: with ``max_replacements=0`` the filter never replaces and never
  wipes (back-fill and smoothing remain). For ``r̄ >= 1`` this changes nothing, because
  ``r^i >= r̄`` already implies ``r^i > 0``.
- *Reset.* Any frame that does not copy (present at ``K``, not copied, or wiped) sets
  the counter to 0, as the paper's text says ("if any of the conditions is false ... we
  reset the replacement counter").
- *Frames already output.* The wipe and the back-fill change earlier frames of the
  window. In the streaming form the outputs of frames older than the centre have already
  been produced and are not revised; the changed samples only enter the smoothing of
  later centres. The offline form reproduces this exactly (it is the same recursion).
- *Initial window.* Before the first frame the window is all missing; with the edge
  replication above, a keypoint present in the first frame is back-filled at once.

A consequence worth knowing (and tested): for ``r̄ >= 1``, after every step each body
keypoint's window is either entirely present or entirely missing, because a missing
frame after a fully present window is always copied (or the whole window wiped), and a
present frame after a fully missing window back-fills it. Renormalised smoothing over a
*partially* present window therefore only happens with ``max_replacements=0``, or for
a hand keypoint that was dropped (below).

**Hands: held keypoints follow the wrist** (:func:`filter_pose`, ``anchors`` of
:func:`filter_keypoints`). The rules above are the paper's; they apply unchanged to the
body and to the pose model's own hand points. For the 21 keypoints of each hand they
apply with one difference: a hand keypoint that is copied (case 1) or back-filled
(case 2b) moves with its body wrist (``LWrist`` for ``hand_left``, ``RWrist`` for
``hand_right``) instead of staying where it was seen,

- copy: ``p_K = p_{K-1} + (w_K - w_{K-1})``;
- back-fill: ``p_k = p_K + (w_k - w_K)`` for the earlier frames ``k``,

with the wrist ``w`` as the same step leaves it (a wrist that was itself copied has not
moved, so the hand stays put: the paper's behaviour). When the wrist is missing in one
of the two frames its motion is unknown and the hand keypoint is *dropped* there (not
copied, not back-filled) rather than held at a stale place. Counter, wipe, smoothing and
edge replication are unchanged, so the streaming and offline forms are still one
recursion and stay bit-identical.

Why hands differ: a body joint goes missing for a moment (an occlusion, a low score),
so holding it still is a good guess; the 21-point hand model (MediaPipe's as
OpenPose's) loses the hand precisely when it moves fast or turns, while the body model
still follows the wrist. Held in place for up to ``r̄ = 7`` frames (0.7 s at 10 fps),
the copies float near where the arm was: on IsoGD sample clips 1-20, crops built on
held hand keypoints contained the hand detector's box centre in 78 % of the cases
(232 boxes), against 99 % when the hand was seen; moved with the wrist, 92 % (243 boxes;
``benchmarks/check_hand_boxes.py``, the rest of the pipeline as before).

Shapes: ``points`` are ``(T, J, 3)`` ``(x, y, confidence)``; a keypoint is present when
its confidence is ``> threshold``. Outputs are ``float32`` with missing keypoints
``(0, 0, 0)``.

No Keras import in this module.

Reference:
    Mazhar, Ramdani, Cherubini, "A Deep Learning Framework for Recognizing both Static and
    Dynamic Gestures", Sensors 21(6), 2021, §5.1.1.
"""

from __future__ import annotations

import numpy as np

from stadnet_keras.pose.keypoints import KEYPOINT_FIELDS, L_WRIST, R_WRIST, PoseSequence

__all__ = [
    "gaussian_weights",
    "filter_keypoints",
    "SkeletonFilter",
    "filter_pose",
    "pose_anchors",
    "PoseStreamFilter",
]

_CHANNELS = 3
_CHUNK = 1024  # offline form: windows smoothed per chunk of frames to bound memory


# --------------------------------------------------------------------------- helpers
def _check_parameters(window, max_replacements, sigma, threshold) -> tuple[int, int, float, float]:
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 3 or window % 2 == 0:
        raise ValueError(f"`window` must be an odd integer >= 3 (K in Eq. 1). Received: window={window!r}")
    if (
        isinstance(max_replacements, bool)
        or not isinstance(max_replacements, (int, np.integer))
        or max_replacements < 0
    ):
        raise ValueError(
            f"`max_replacements` must be a non-negative integer (r̄ in Eq. 1). "
            f"Received: max_replacements={max_replacements!r}"
        )
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"`sigma` must be a positive number of frames. Received: sigma={sigma!r}")
    if not np.isfinite(threshold):
        raise ValueError(f"`threshold` must be a finite confidence. Received: threshold={threshold!r}")
    return int(window), int(max_replacements), float(sigma), float(threshold)


def _check_anchors(anchors, num_joints: int) -> np.ndarray | None:
    """``(J,)`` int64 anchor index per keypoint (-1 = none), or ``None`` when no keypoint has one."""
    if anchors is None:
        return None
    array = np.asarray(anchors)
    if (
        array.shape != (num_joints,)
        or not np.issubdtype(array.dtype, np.integer)
        or np.any((array < -1) | (array >= num_joints))
    ):
        raise ValueError(
            f"`anchors` must be ({num_joints},) integers in [-1, {num_joints}) (-1 = no anchor). "
            f"Received: shape {array.shape}, dtype {array.dtype}"
        )
    array = array.astype(np.int64)
    followers = np.flatnonzero(array >= 0)
    if np.any(array[array[followers]] >= 0) or np.any(array[followers] == followers):
        raise ValueError(
            "`anchors`: an anchor must not follow another keypoint itself. "
            f"Received: anchors={array.tolist()}"
        )
    return array if followers.size else None


def gaussian_weights(window: int = 7, sigma: float = 1.0) -> np.ndarray:
    """Unnormalised Gaussian taps ``exp(-(k - h)^2 / (2 sigma^2))``, ``k = 0 .. K-1``, float64.

    Example:
    >>> gaussian_weights(3, 1.0).round(4).tolist()
    [0.6065, 1.0, 0.6065]
    """
    window, _, sigma, _ = _check_parameters(window, 0, sigma, 0.0)
    offsets = np.arange(window, dtype=np.float64) - (window - 1) / 2
    return np.exp(-(offsets**2) / (2.0 * sigma**2))


def _smooth(values: np.ndarray, present: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Renormalised Gaussian mean at the window centre.

    ``values (..., K, J, 3)``, ``present (..., K, J)`` -> ``(..., J, 3)`` float32, zero
    where the centre sample is missing. The taps are accumulated one after the other with
    element-wise operations only, so the result of one window does not depend on how many
    windows are smoothed together (the streaming and offline forms are bit-identical).
    """
    window = weights.shape[0]
    centre = (window - 1) // 2
    numerator = np.zeros(values.shape[:-3] + values.shape[-2:], np.float64)
    denominator = np.zeros(present.shape[:-2] + present.shape[-1:], np.float64)
    for tap in range(window):
        tap_weight = weights[tap] * present[..., tap, :]
        numerator += tap_weight[..., None] * values[..., tap, :, :]
        denominator += tap_weight
    keep = present[..., centre, :]
    safe = np.where(keep, denominator, 1.0)
    result = np.where(keep[..., None], numerator / safe[..., None], 0.0)
    return result.astype(np.float32)


class _ReplacementWindow:
    """Window state of Eqs. 1-2 for ``J`` keypoints, vectorised over keypoints.

    ``anchors`` (``(J,)`` int, -1 = none) names, per keypoint, the keypoint whose motion
    it follows when it is copied or back-filled (see "Hands" in the module docstring).
    """

    def __init__(self, num_joints: int, window: int, max_replacements: int, anchors: np.ndarray | None = None):
        self.num_joints = num_joints
        self.window = window
        self.max_replacements = max_replacements
        self.anchors = None if anchors is None else np.asarray(anchors, np.int64)
        self.followers = None if anchors is None else np.flatnonzero(self.anchors >= 0)
        self.reset()

    def reset(self) -> None:
        self.values = np.zeros((self.window, self.num_joints, _CHANNELS), np.float32)
        self.present = np.zeros((self.window, self.num_joints), bool)
        self.counter = np.zeros((self.num_joints,), np.int64)

    def push(self, frame: np.ndarray, frame_present: np.ndarray) -> None:
        """Enter one frame (already zeroed where missing) as the newest frame ``K``."""
        values, present = self.values, self.present
        values[:-1] = values[1:]
        present[:-1] = present[1:]
        values[-1] = frame
        present[-1] = frame_present

        earlier = present[:-1]
        earlier_all = earlier.all(axis=0)
        earlier_none = ~earlier.any(axis=0)
        missing = ~frame_present
        limit = self.max_replacements
        wipe = missing & (self.counter >= limit) & (self.counter > 0)
        copy = missing & ~wipe & earlier_all & (self.counter < limit)
        backfill = frame_present & earlier_none

        if copy.any():
            values[-1, copy] = values[-2, copy]
            present[-1, copy] = True
        if wipe.any():
            values[:, wipe] = 0.0
            present[:, wipe] = False
        if backfill.any():
            values[:-1, backfill] = values[-1, backfill]
            present[:-1, backfill] = True
        if self.followers is not None and self.followers.size and (copy.any() or backfill.any()):
            copy = self._follow(copy, backfill)
        self.counter = np.where(copy, self.counter + 1, 0)

    def _follow(self, copy: np.ndarray, backfill: np.ndarray) -> np.ndarray:
        """Move copied / back-filled followers with their anchor; drop them where it is unknown.

        Runs after every keypoint's own step, so the anchors' values are final for this
        frame. Returns the copy mask without the dropped copies.
        """
        values, present = self.values, self.present
        followers, anchors = self.followers, self.anchors[self.followers]
        copied = copy[followers]
        if copied.any():
            joints, anchor = followers[copied], anchors[copied]
            known = present[-1, anchor] & present[-2, anchor]
            values[-1, joints[known], :2] += values[-1, anchor[known], :2] - values[-2, anchor[known], :2]
            dropped = joints[~known]
            values[-1, dropped] = 0.0
            present[-1, dropped] = False
            copy = copy.copy()
            copy[dropped] = False
        filled = backfill[followers]
        if filled.any():
            joints, anchor = followers[filled], anchors[filled]
            known = present[:-1, anchor] & present[-1, anchor][None, :]  # (K-1, n)
            shift = values[:-1, anchor, :2] - values[-1, anchor, :2][None, :, :]
            moved = values[:-1, joints]
            moved[..., :2] += shift
            moved[~known] = 0.0
            values[:-1, joints] = moved
            present[:-1, joints] = known
        return copy


def _as_frames(points, num_joints: int | None, name: str) -> np.ndarray:
    array = np.asarray(points, dtype=np.float32)
    if array.ndim != 3 or array.shape[-1] != _CHANNELS or (num_joints is not None and array.shape[1] != num_joints):
        joints = "J" if num_joints is None else str(num_joints)
        raise ValueError(
            f"{name} must have shape (T, {joints}, 3) as (x, y, confidence). Received: shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        frame = int(np.argwhere(~np.isfinite(array))[0][0])
        raise ValueError(f"{name} must be finite; frame {frame} has NaN or inf. Received: non-finite values")
    return array


def _prepare(frames: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    present = frames[..., 2] > threshold
    return np.where(present[..., None], frames, np.float32(0.0)).astype(np.float32), present


# --------------------------------------------------------------------------- offline form
def filter_keypoints(
    points,
    window: int = 7,
    max_replacements: int = 7,
    sigma: float = 1.0,
    threshold: float = 0.0,
    anchors=None,
) -> np.ndarray:
    """Skeleton filter over a whole sequence (offline form), edges replicated.

    The replacement rules are a recursion over time (run here vectorised over joints and
    channels); the smoothing of all ``T`` windows is then one vectorised weighted sum.
    See the module docstring for the exact rules and the edge replication.

    Args:
        points: ``(T, J, 3)`` keypoints ``(x, y, confidence)``; present when
            ``confidence > threshold``.
        window: ``K``, odd, ``>= 3``.
        max_replacements: ``r̄``, the most consecutive copies of a keypoint.
        sigma: Gaussian standard deviation in frames.
        threshold: confidence threshold of presence.
        anchors: optional ``(J,)`` integers: the keypoint each keypoint follows while it is
            copied or back-filled (``-1`` = none, the paper's rules unchanged); see
            "Hands" in the module docstring.

    Returns:
        ``(T, J, 3)`` float32, missing keypoints ``(0, 0, 0)``. Equal, bit for bit, to the
        concatenated outputs of :class:`SkeletonFilter` ``push`` calls and ``flush``.

    Example:
    >>> import numpy as np
    >>> points = np.zeros((5, 1, 3), np.float32)
    >>> points[:, 0] = [[1, 1, 1], [2, 2, 1], [0, 0, 0], [4, 4, 1], [5, 5, 1]]
    >>> filter_keypoints(points, window=3).shape
    (5, 1, 3)
    """
    window, max_replacements, sigma, threshold = _check_parameters(window, max_replacements, sigma, threshold)
    frames = _as_frames(points, None, "`points`")
    count, num_joints = frames.shape[:2]
    output = np.zeros((count, num_joints, _CHANNELS), np.float32)
    if count == 0:
        return output
    anchors = _check_anchors(anchors, num_joints)
    values, present = _prepare(frames, threshold)
    half = (window - 1) // 2
    order = np.clip(np.arange(count + 2 * half) - half, 0, count - 1)
    weights = gaussian_weights(window, sigma)
    state = _ReplacementWindow(num_joints, window, max_replacements, anchors)

    chunk = min(_CHUNK, count)
    window_values = np.empty((chunk, window, num_joints, _CHANNELS), np.float32)
    window_present = np.empty((chunk, window, num_joints), bool)
    filled, start = 0, 0
    for padded_index, frame_index in enumerate(order):
        state.push(values[frame_index], present[frame_index])
        if padded_index < 2 * half:
            continue
        window_values[filled] = state.values
        window_present[filled] = state.present
        filled += 1
        if filled == chunk or padded_index == order.shape[0] - 1:
            output[start : start + filled] = _smooth(window_values[:filled], window_present[:filled], weights)
            start += filled
            filled = 0
    return output


# --------------------------------------------------------------------------- streaming form
class SkeletonFilter:
    """Streaming skeleton filter: one raw frame in, one filtered frame out, delay ``(K-1)/2``.

    ``push`` returns ``None`` for the first ``(K-1)/2`` frames, then the filtered frame
    ``t - (K-1)/2``; ``flush`` returns the remaining ``min(T, (K-1)/2)`` frames and resets
    the filter for a new stream. Concatenating the outputs equals
    :func:`filter_keypoints` on the same frames exactly (same edge replication, same
    arithmetic).

    Args:
        num_joints: ``J``, keypoints per frame.
        window: ``K``, odd, ``>= 3``.
        max_replacements: ``r̄``.
        sigma: Gaussian standard deviation in frames.
        threshold: confidence threshold of presence.
        anchors: optional ``(J,)`` anchor keypoint per keypoint (``-1`` = none), as in
            :func:`filter_keypoints`.

    Example:
    >>> import numpy as np
    >>> stream = SkeletonFilter(num_joints=2, window=3)
    >>> outputs = [stream.push(np.ones((2, 3), np.float32)) for _ in range(4)]
    >>> outputs[0] is None, len(stream.flush())
    (True, 1)
    """

    def __init__(
        self,
        num_joints: int,
        window: int = 7,
        max_replacements: int = 7,
        sigma: float = 1.0,
        threshold: float = 0.0,
        anchors=None,
    ):
        if isinstance(num_joints, bool) or not isinstance(num_joints, (int, np.integer)) or num_joints < 1:
            raise ValueError(f"`num_joints` must be a positive integer. Received: num_joints={num_joints!r}")
        window, max_replacements, sigma, threshold = _check_parameters(window, max_replacements, sigma, threshold)
        self.num_joints = int(num_joints)
        self.window = window
        self.max_replacements = max_replacements
        self.sigma = sigma
        self.threshold = threshold
        self.anchors = _check_anchors(anchors, self.num_joints)
        self.delay = (window - 1) // 2
        self._weights = gaussian_weights(window, sigma)
        self._state = _ReplacementWindow(self.num_joints, window, max_replacements, self.anchors)
        self.reset()

    def get_config(self) -> dict:
        return {
            "num_joints": self.num_joints,
            "window": self.window,
            "max_replacements": self.max_replacements,
            "sigma": self.sigma,
            "threshold": self.threshold,
            "anchors": None if self.anchors is None else self.anchors.tolist(),
        }

    def reset(self) -> None:
        """Forget the stream: empty window, counters at 0."""
        self._state.reset()
        self._pushed = 0  # frames entered into the window, replicas included
        self._frames = 0  # real frames received
        self._last = None  # last raw frame (values, present)

    def state(self) -> dict[str, np.ndarray]:
        """Copies of the window (``values (K, J, 3)``, ``present (K, J)``, oldest first) and ``counter (J,)``."""
        return {
            "values": self._state.values.copy(),
            "present": self._state.present.copy(),
            "counter": self._state.counter.copy(),
        }

    def _enter(self, values: np.ndarray, present: np.ndarray) -> np.ndarray | None:
        self._state.push(values, present)
        frame_index = self._pushed - 2 * self.delay
        self._pushed += 1
        if 0 <= frame_index < self._frames:
            return _smooth(self._state.values, self._state.present, self._weights)
        return None

    def push(self, frame) -> np.ndarray | None:
        """Enter one raw frame ``(J, 3)``; return the filtered frame ``delay`` frames back, or ``None``."""
        array = np.asarray(frame, dtype=np.float32)
        if array.shape != (self.num_joints, _CHANNELS):
            raise ValueError(
                f"frame {self._frames}: expected shape ({self.num_joints}, 3) as (x, y, confidence). "
                f"Received: shape {array.shape}"
            )
        if not np.all(np.isfinite(array)):
            raise ValueError(f"frame {self._frames}: keypoints must be finite. Received: NaN or inf")
        values, present = _prepare(array, self.threshold)
        self._frames += 1
        self._last = (values, present)
        if self._pushed == 0:
            for _ in range(self.delay):
                self._enter(values, present)
        return self._enter(values, present)

    def flush(self) -> list[np.ndarray]:
        """The filtered frames still pending (last frame replicated), then :meth:`reset`."""
        outputs = []
        if self._last is not None:
            for _ in range(self.delay):
                result = self._enter(*self._last)
                if result is not None:
                    outputs.append(result)
        self.reset()
        return outputs


# --------------------------------------------------------------------------- body + hands
_PARTS = KEYPOINT_FIELDS  # body, hand_left, hand_right, pose_hand_left, pose_hand_right
_WRIST_OF = {"hand_left": L_WRIST, "hand_right": R_WRIST}


def pose_anchors(hands_follow_wrist: bool = True) -> np.ndarray | None:
    """Anchors of the joined ``body + hands + pose-hand points`` keypoints (``(75,)``, -1 = none).

    Each 21-point hand keypoint follows the body wrist of its side (BODY_25 ``LWrist`` /
    ``RWrist``); the body and the pose model's hand points follow nothing (the paper's
    rules). ``hands_follow_wrist=False`` gives ``None``: the paper's rules for all.
    """
    if not hands_follow_wrist:
        return None
    anchors = []
    for name, joints in _PARTS:
        anchors.append(np.full(joints, _WRIST_OF.get(name, -1), np.int64))
    return np.concatenate(anchors)


def filter_pose(sequence: PoseSequence, hands_follow_wrist: bool = True, **kwargs) -> PoseSequence:
    """:func:`filter_keypoints` on every keypoint field of a :class:`PoseSequence`.

    The body, both 21-point hands and the pose model's hand points are filtered in one
    pass over their ``25 + 21 + 21 + 4 + 4`` keypoints (the same numbers as separate
    calls, with a fifth of the per-frame overhead). Body keypoints follow the paper's
    rules exactly; a 21-point hand keypoint that is copied or back-filled moves with its
    body wrist (see "Hands" in the module docstring).

    Args:
        sequence: the raw sequence.
        hands_follow_wrist: move held hand keypoints with the wrist (default); ``False``
            applies the paper's rules unchanged to the hands too.
        **kwargs: ``window``, ``max_replacements``, ``sigma``, ``threshold``.

    Returns:
        A new sequence with the same metadata and filtered keypoints.

    Example:
    >>> import numpy as np
    >>> from stadnet_keras.pose.keypoints import PoseSequence
    >>> filter_pose(PoseSequence(np.zeros((5, 25, 3)), fps=10.0)).pose_hand_left.shape
    (5, 4, 3)
    """
    if not isinstance(sequence, PoseSequence):
        raise ValueError(f"filter_pose expects a PoseSequence. Received: {type(sequence).__name__}")
    joined = np.concatenate([getattr(sequence, name) for name, _ in _PARTS], axis=1)
    filtered = filter_keypoints(joined, anchors=pose_anchors(hands_follow_wrist), **kwargs)
    return sequence.replace(**_split(filtered, axis=1))


def _split(points: np.ndarray, axis: int) -> dict[str, np.ndarray]:
    bounds = np.cumsum([joints for _, joints in _PARTS])[:-1]
    return dict(zip((name for name, _ in _PARTS), np.split(points, bounds, axis=axis)))


class PoseStreamFilter:
    """Streaming :func:`filter_pose`: every keypoint field through one :class:`SkeletonFilter`.

    Args:
        hands_follow_wrist: as in :func:`filter_pose`.
        **kwargs: ``window``, ``max_replacements``, ``sigma``, ``threshold``.

    Example:
    >>> import numpy as np
    >>> stream = PoseStreamFilter(window=3)
    >>> stream.push(np.zeros((25, 3)), np.zeros((21, 3)), np.zeros((21, 3))) is None
    True
    >>> [part.shape for part in stream.flush()[0]]
    [(25, 3), (21, 3), (21, 3), (4, 3), (4, 3)]
    """

    def __init__(self, hands_follow_wrist: bool = True, **kwargs):
        self.filter = SkeletonFilter(
            sum(joints for _, joints in _PARTS), anchors=pose_anchors(hands_follow_wrist), **kwargs
        )
        self.delay = self.filter.delay
        self._frames = 0

    def reset(self) -> None:
        self.filter.reset()
        self._frames = 0

    def _unpack(self, joined: np.ndarray) -> tuple[np.ndarray, ...]:
        parts = _split(joined, axis=0)
        return tuple(parts[name] for name, _ in _PARTS)

    def push(self, body, hand_left, hand_right, pose_hand_left=None, pose_hand_right=None) -> tuple[np.ndarray, ...] | None:
        """Enter one frame; return its five fields ``filter.delay`` frames back, or ``None``.

        Args:
            body: ``(25, 3)``; hand_left, hand_right: ``(21, 3)``; pose_hand_left,
                pose_hand_right: ``(4, 3)`` or ``None`` (all missing).

        Returns:
            ``(body, hand_left, hand_right, pose_hand_left, pose_hand_right)`` of the frame
            ``delay`` frames back, or ``None`` while the window fills.
        """
        arrays = []
        for (name, joints), part in zip(_PARTS, (body, hand_left, hand_right, pose_hand_left, pose_hand_right)):
            array = np.zeros((joints, _CHANNELS), np.float32) if part is None else np.asarray(part, dtype=np.float32)
            if array.shape != (joints, _CHANNELS):
                raise ValueError(
                    f"frame {self._frames}: `{name}` must have shape ({joints}, 3) as (x, y, confidence). "
                    f"Received: shape {array.shape}"
                )
            arrays.append(array)
        self._frames += 1
        output = self.filter.push(np.concatenate(arrays, axis=0))
        return None if output is None else self._unpack(output)

    def flush(self) -> list[tuple[np.ndarray, ...]]:
        """The pending frames as five-field tuples (see :meth:`push`), then reset."""
        outputs = [self._unpack(output) for output in self.filter.flush()]
        self._frames = 0
        return outputs
