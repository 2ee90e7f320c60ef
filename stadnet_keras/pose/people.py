"""People per frame -> one :class:`~stadnet_keras.pose.keypoints.PoseSequence` (shared by the pose readers).

Every reader of another tool's output (:mod:`.wholebody`, :mod:`.landmarks_json`,
:mod:`.poseformat`) first turns each frame into a list of person dicts in OpenPose
conventions (``{"body": (25, 3), "hand_left": (21, 3), ...}``, the fields of
:data:`~stadnet_keras.pose.keypoints.KEYPOINT_FIELDS`), then calls
:func:`sequence_from_people`.

No Keras import in this module.
"""

from __future__ import annotations

from stadnet_keras.pose.keypoints import PoseSequence
from stadnet_keras.pose.person import DEFAULT_PERSON, Person
from stadnet_keras.pose.tracking import track_person


def sequence_from_people(frames, fps: float, width: int = 0, height: int = 0, source: str = "<people>",
                         person: Person = DEFAULT_PERSON) -> PoseSequence:
    """One person per frame out of ``frames[t]`` = the list of people of frame ``t``.

    A frame without people is all missing. When every frame holds at most one person it
    is taken as is (every field it has, e.g. MediaPipe's ``pose_hand_*`` points);
    otherwise :func:`~stadnet_keras.pose.tracking.track_person` follows one person
    (body and 21-point hands).

    Args:
        frames: list (one entry per frame) of lists of person dicts.
        fps: frame rate stored in the result.
        width: frame width in pixels (0 when unknown).
        height: frame height in pixels (0 when unknown).
        source: name used in the result and in error messages.
        person: whom to follow when a frame holds several (:mod:`stadnet_keras.pose.person`).

    Returns:
        A :class:`PoseSequence` as long as ``frames``.

    Example:
    >>> import numpy as np
    >>> body = np.zeros((25, 3), np.float32); body[1] = (50, 40, 1)
    >>> sequence = sequence_from_people([[{"body": body}], []], fps=10)
    >>> sequence.body[:, 1].tolist()
    [[50.0, 40.0, 1.0], [0.0, 0.0, 0.0]]
    """
    frames = list(frames)
    if not frames:
        raise ValueError(f"{source}: expected at least one frame. Received: 0 frames")
    if any(len(people) > 1 for people in frames):
        chosen = track_person(frames, width=width, height=height, person=person)
    else:
        chosen = [people[0] if people else {} for people in frames]
    return PoseSequence.from_people(chosen, fps=fps, width=width, height=height, source=source)


__all__ = ["sequence_from_people"]
