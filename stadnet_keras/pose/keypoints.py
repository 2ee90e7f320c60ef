"""Joint indices and the `PoseSequence` container (OpenPose JSON files: :mod:`.openpose`).

Data schema (every array is ``float32``; ``T`` frames):

==============  ===============  ==================================================
field           shape            meaning
==============  ===============  ==================================================
``body``        ``(T, 25, 3)``   BODY_25 keypoints ``(x, y, confidence)``, pixels
``hand_left``   ``(T, 21, 3)``   the person's own left hand (OpenPose convention)
``hand_right``  ``(T, 21, 3)``   the person's own right hand
``fps``         scalar           frames per second of the source
``width``,      scalars          frame size in pixels of the source
``height``
==============  ===============  ==================================================

A keypoint is *missing* when its confidence is 0 (OpenPose writes ``0,0,0``) or below
a threshold given to :func:`present_mask`. COCO-18 files are mapped to BODY_25 indices
(both share indices 0-7, which is all the upper body needs).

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

    def __post_init__(self):
        self.body = _as_points("body", self.body, NUM_BODY_JOINTS, self.source)
        frames = self.body.shape[0]
        for name in ("hand_left", "hand_right"):
            value = getattr(self, name)
            if value is None:
                value = np.zeros((frames, NUM_HAND_JOINTS, 3), np.float32)
            value = _as_points(name, value, NUM_HAND_JOINTS, self.source)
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
        return dataclasses.replace(
            self,
            body=self.body[index],
            hand_left=self.hand_left[index],
            hand_right=self.hand_right[index],
        )

    @property
    def frame_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return (self.width, self.height)

    def replace(self, **changes) -> "PoseSequence":
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def copy(self) -> "PoseSequence":
        return self.replace(
            body=self.body.copy(), hand_left=self.hand_left.copy(), hand_right=self.hand_right.copy()
        )

    def present(self, threshold: float = 0.0) -> dict[str, np.ndarray]:
        """Presence masks ``{"body": (T, 25), "hand_left": (T, 21), "hand_right": (T, 21)}``."""
        return {
            "body": present_mask(self.body, threshold),
            "hand_left": present_mask(self.hand_left, threshold),
            "hand_right": present_mask(self.hand_right, threshold),
        }

    def with_threshold(self, threshold: float) -> "PoseSequence":
        """A copy in which keypoints with confidence ``<= threshold`` are zeroed (missing)."""
        arrays = {}
        for name in ("body", "hand_left", "hand_right"):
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
        for name in ("body", "hand_left", "hand_right"):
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
    def concatenate(cls, sequences: Sequence["PoseSequence"]) -> "PoseSequence":
        """Frames of several sequences one after the other (metadata of the first)."""
        if not sequences:
            raise ValueError("concatenate needs at least one sequence. Received: []")
        first = sequences[0]
        return first.replace(
            body=np.concatenate([s.body for s in sequences]),
            hand_left=np.concatenate([s.hand_left for s in sequences]),
            hand_right=np.concatenate([s.hand_right for s in sequences]),
        )
