"""Joint indices and the `PoseSequence` container (OpenPose JSON files: :mod:`.openpose`).

Data schema (every array is ``float32``; ``T`` frames):

===================  ===============  =============================================
field                shape            meaning
===================  ===============  =============================================
``body``             ``(T, 25, 3)``   BODY_25 keypoints ``(x, y, confidence)``, pixels
``hand_left``        ``(T, 21, 3)``   the person's own left hand (OpenPose convention)
``hand_right``       ``(T, 21, 3)``   the person's own right hand
``pose_hand_left``   ``(T, 4, 3)``    the *pose model's* points of the left hand:
                                      wrist, pinky, index, thumb (see below)
``pose_hand_right``  ``(T, 4, 3)``    the same for the right hand
``fps``              scalar           frames per second of the source
``width``,           scalars          frame size in pixels of the source
``height``
===================  ===============  =============================================

A keypoint is *missing* when its confidence is 0 (OpenPose writes ``0,0,0``) or below
a threshold given to :func:`present_mask`. COCO-18 files are mapped to BODY_25 indices
(both share indices 0-7, which is all the upper body needs).

**Pose-model hand points** (``pose_hand_*``, not part of BODY_25). MediaPipe's pose
model locates four points of each hand in every frame it sees the body (its landmarks
15-22: wrist, pinky knuckle, index knuckle, thumb tip), also when its separate 21-point
hand model finds no hand (a fist, a hand seen edge-on, a blurred fast swing). They
are kept apart from ``hand_left`` / ``hand_right`` because they are coarser and are
not what OpenPose calls a hand; :mod:`stadnet_keras.hands` uses them for the hand
centre and orientation when the 21 points are absent. OpenPose output has no such
points: they are all missing there (``None`` gives zeros).

Shared by every pose source: :func:`empty_person` (one frame, nobody), :func:`inside_frame`
(points inside the image), :func:`check_frame` (the ``(H, W, 3)`` uint8 RGB image a pose
backend takes) and :meth:`PoseSequence.from_people` (one person dict per frame -> a
sequence).

No Keras import in this module: ``stadnet_keras.pose`` is plain NumPy.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np


# --------------------------------------------------------------------------- indices
BODY_25_NAMES = (
    "Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist",
    "MidHip", "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye",
    "REar", "LEar", "LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel",
)
NUM_BODY_JOINTS = 25
NUM_HAND_JOINTS = 21
#: Points of each hand located by the pose model itself (``pose_hand_left`` / ``_right``).
POSE_HAND_NAMES = ("wrist", "pinky", "index", "thumb")
NUM_POSE_HAND_POINTS = len(POSE_HAND_NAMES)
POSE_HAND_WRIST, POSE_HAND_PINKY, POSE_HAND_INDEX, POSE_HAND_THUMB = range(NUM_POSE_HAND_POINTS)

#: Every keypoint field of a :class:`PoseSequence`, with its number of points.
KEYPOINT_FIELDS = (
    ("body", NUM_BODY_JOINTS),
    ("hand_left", NUM_HAND_JOINTS),
    ("hand_right", NUM_HAND_JOINTS),
    ("pose_hand_left", NUM_POSE_HAND_POINTS),
    ("pose_hand_right", NUM_POSE_HAND_POINTS),
)
#: The optional fields (all missing when not given).
_OPTIONAL_FIELDS = KEYPOINT_FIELDS[1:]

NOSE, NECK, R_SHOULDER, R_ELBOW, R_WRIST, L_SHOULDER, L_ELBOW, L_WRIST = range(8)

#: The 8 upper-body joints in the order used by every descriptor; the Neck is the root.
UPPER_BODY = (NECK, NOSE, R_SHOULDER, R_ELBOW, R_WRIST, L_SHOULDER, L_ELBOW, L_WRIST)
UPPER_BODY_NAMES = tuple(BODY_25_NAMES[index] for index in UPPER_BODY)

#: Anatomical edges between the upper-body joints (OpenPose indices).
ANATOMICAL_EDGES = (
    (NECK, NOSE), (NECK, R_SHOULDER), (R_SHOULDER, R_ELBOW), (R_ELBOW, R_WRIST),
    (NECK, L_SHOULDER), (L_SHOULDER, L_ELBOW), (L_ELBOW, L_WRIST),
)



# --------------------------------------------------------------------------- helpers
def present_mask(points: np.ndarray, threshold: float = 0.0) -> np.ndarray:
    """Boolean mask of present keypoints: confidence ``> threshold`` (``(..., J, 3)`` -> ``(..., J)``)."""
    points = np.asarray(points)
    return points[..., 2] > threshold


def empty_person() -> dict[str, np.ndarray]:
    """One frame's person with every keypoint missing: ``{field: zeros (points, 3)}`` for every :data:`KEYPOINT_FIELDS` field."""
    return {name: np.zeros((joints, 3), np.float32) for name, joints in KEYPOINT_FIELDS}


def inside_frame(points: np.ndarray, width: float, height: float) -> np.ndarray:
    """Boolean mask of the points ``(..., >=2)`` whose ``x, y`` lie in a ``width x height`` frame (``0 <= x < width``)."""
    points = np.asarray(points)
    return (points[..., 0] >= 0) & (points[..., 0] < width) & (points[..., 1] >= 0) & (points[..., 1] < height)


def check_frame(frame, index: int | None = None) -> np.ndarray:
    """``frame`` as a C-contiguous ``(H, W, 3)`` uint8 RGB array (what a pose backend takes), else a one-line
    error naming frame ``index``."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8 or frame.shape[0] < 1 or frame.shape[1] < 1:
        where = "frame" if index is None else f"frame {index}"
        raise ValueError(
            f"{where} must be an (H, W, 3) uint8 RGB image. "
            f"Received: shape {frame.shape}, dtype {frame.dtype}"
        )
    return np.ascontiguousarray(frame)


def _as_points(name: str, array, joints: int, source: str) -> np.ndarray:
    array = np.asarray(array, dtype=np.float32)
    if array.ndim != 3 or array.shape[1:] != (joints, 3):
        raise ValueError(
            f"{source}: `{name}` must have shape (T, {joints}, 3) as (x, y, confidence). "
            f"Received: shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        frame = int(np.argwhere(~np.isfinite(array))[0][0])
        raise ValueError(
            f"{source}: `{name}` must hold finite values; frame {frame} has NaN or inf. "
            f"Received: {array[frame][~np.isfinite(array[frame]).any(axis=-1)][:1].tolist()}"
        )
    return array


@dataclasses.dataclass
class PoseSequence:
    """Body and hand keypoints of one person over ``T`` frames.

    Args:
        body: ``(T, 25, 3)`` BODY_25 keypoints ``(x, y, confidence)`` in pixels.
        hand_left: ``(T, 21, 3)`` keypoints of the person's own left hand, or ``None``
            for all-missing.
        hand_right: ``(T, 21, 3)`` keypoints of the person's own right hand, or ``None``.
        pose_hand_left: ``(T, 4, 3)`` the pose model's wrist, pinky, index and thumb
            points of the left hand, or ``None`` (all missing; OpenPose has none).
        pose_hand_right: ``(T, 4, 3)`` the same for the right hand, or ``None``.
        fps: frames per second of the source.
        width: frame width in pixels (0 when unknown).
        height: frame height in pixels (0 when unknown).
        source: where the sequence came from (file or folder), used in error messages.

    Example:
    >>> import numpy as np
    >>> sequence = PoseSequence(np.zeros((4, 25, 3)), fps=10.0, width=320, height=240)
    >>> sequence[1:3].body.shape
    (2, 25, 3)
    """

    body: np.ndarray
    hand_left: np.ndarray | None = None
    hand_right: np.ndarray | None = None
    fps: float = 30.0
    width: int = 0
    height: int = 0
    source: str = "<array>"
    pose_hand_left: np.ndarray | None = None
    pose_hand_right: np.ndarray | None = None

    def __post_init__(self):
        self.body = _as_points("body", self.body, NUM_BODY_JOINTS, self.source)
        frames = self.body.shape[0]
        for name, joints in _OPTIONAL_FIELDS:
            value = getattr(self, name)
            if value is None:
                value = np.zeros((frames, joints, 3), np.float32)
            value = _as_points(name, value, joints, self.source)
            if value.shape[0] != frames:
                raise ValueError(
                    f"{self.source}: `{name}` must have as many frames as `body` ({frames}). "
                    f"Received: {value.shape[0]} frames"
                )
            setattr(self, name, value)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"{self.source}: `fps` must be positive. Received: fps={self.fps}")
        self.width, self.height = int(self.width), int(self.height)
        if self.width < 0 or self.height < 0:
            raise ValueError(
                f"{self.source}: frame size must be non-negative. "
                f"Received: width={self.width}, height={self.height}"
            )

    # ------------------------------------------------------------------ container API
    def __len__(self) -> int:
        return int(self.body.shape[0])

    def __getitem__(self, index) -> "PoseSequence":
        if isinstance(index, (int, np.integer)):
            if not -len(self) <= index < len(self):
                raise IndexError(f"{self.source}: frame {index} out of range for {len(self)} frames")
            index = slice(index, index + 1 if index != -1 else None)
        return dataclasses.replace(self, **{name: getattr(self, name)[index] for name, _ in KEYPOINT_FIELDS})

    @property
    def frame_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return (self.width, self.height)

    def replace(self, **changes) -> "PoseSequence":
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def copy(self) -> "PoseSequence":
        return self.replace(**{name: getattr(self, name).copy() for name, _ in KEYPOINT_FIELDS})

    def keypoints(self) -> dict[str, np.ndarray]:
        """``{field: array}`` of every keypoint field (:data:`KEYPOINT_FIELDS`), not copied."""
        return {name: getattr(self, name) for name, _ in KEYPOINT_FIELDS}

    def present(self, threshold: float = 0.0) -> dict[str, np.ndarray]:
        """Presence masks ``{"body": (T, 25), "hand_left": (T, 21), ..., "pose_hand_right": (T, 4)}``."""
        return {name: present_mask(getattr(self, name), threshold) for name, _ in KEYPOINT_FIELDS}

    def with_threshold(self, threshold: float) -> "PoseSequence":
        """A copy in which keypoints with confidence ``<= threshold`` are zeroed (missing)."""
        arrays = {}
        for name, _ in KEYPOINT_FIELDS:
            points = getattr(self, name).copy()
            points[~present_mask(points, threshold)] = 0.0
            arrays[name] = points
        return self.replace(**arrays)

    def to_reference_frame(self, reference_height: float = 1080.0) -> "PoseSequence":
        """Keypoints scaled by ``reference_height / height`` into the virtual 1080-row frame.

        Missing keypoints stay ``(0, 0, 0)``; confidences are unchanged.
        """
        if self.height <= 0:
            raise ValueError(
                f"{self.source}: the frame height is needed for the 1080-row reference frame. "
                f"Received: height={self.height}"
            )
        scale = np.float32(reference_height / self.height)
        arrays = {}
        for name, _ in KEYPOINT_FIELDS:
            points = getattr(self, name).copy()
            points[..., :2] *= scale
            arrays[name] = points
        return self.replace(
            width=int(round(self.width * float(scale))), height=int(round(reference_height)), **arrays
        )

    @classmethod
    def empty(cls, frames: int, **kwargs) -> "PoseSequence":
        """A sequence of ``frames`` frames with every keypoint missing."""
        return cls(np.zeros((frames, NUM_BODY_JOINTS, 3), np.float32), **kwargs)

    @classmethod
    def from_people(cls, people: Sequence[dict], **kwargs) -> "PoseSequence":
        """A sequence out of one person dict per frame (``{"body": (25, 3), ...}``; a field a dict lacks is all missing).

        Example:
        >>> body = np.zeros((25, 3), np.float32); body[1] = (50, 40, 1)
        >>> PoseSequence.from_people([{"body": body}, {}], fps=10).body[:, 1].tolist()
        [[50.0, 40.0, 1.0], [0.0, 0.0, 0.0]]
        """
        arrays = {}
        for name, joints in KEYPOINT_FIELDS:
            stacked = np.zeros((len(people), joints, 3), np.float32)
            for frame, person in enumerate(people):
                if person.get(name) is not None:
                    stacked[frame] = person[name]
            arrays[name] = stacked
        return cls(**arrays, **kwargs)

    @classmethod
    def concatenate(cls, sequences: Sequence["PoseSequence"]) -> "PoseSequence":
        """Frames of several sequences one after the other (metadata of the first)."""
        if not sequences:
            raise ValueError("concatenate needs at least one sequence. Received: []")
        first = sequences[0]
        return first.replace(
            **{name: np.concatenate([getattr(s, name) for s in sequences]) for name, _ in KEYPOINT_FIELDS}
        )
