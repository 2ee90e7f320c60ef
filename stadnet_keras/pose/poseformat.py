"""``.pose`` files of the sign-language ``pose-format`` package -> :class:`~stadnet_keras.pose.keypoints.PoseSequence`.

A ``.pose`` file (``pip install pose-format``; read with ``pose_format.Pose.read``) holds a
header naming its components and their points, the frame size and an array of
``frames x people x points x dims`` pixel coordinates with a confidence per point. Three
component layouts written by that package's own converters are mapped (components and
points are looked up by name, so files reduced with ``Pose.get_components`` work too):

=================================  ===============================  ========================================
layout (written by)                component -> ``PoseSequence``    mapping
=================================  ===============================  ========================================
MediaPipe Holistic                 ``POSE_LANDMARKS`` (33)          BODY_25 as the MediaPipe backend does
(``pose_format.utils.holistic``,   -> ``body``, ``pose_hand_*``     (see :mod:`.mediapipe_landmarks`): Nose,
``video_to_pose``)                                                  shoulders, elbows, wrists, eyes, ears,
                                                                    hips, knees, ankles, heels, feet; Neck /
                                                                    MidHip = midpoints; confidence =
                                                                    visibility, missing below 0.3
                                   ``LEFT_HAND_LANDMARKS`` (21)     ``hand_left`` 0-20 (same order)
                                   ``RIGHT_HAND_LANDMARKS`` (21)    ``hand_right`` 0-20
                                   ``FACE_LANDMARKS``,              not used
                                   ``POSE_WORLD_LANDMARKS``
OpenPose (``utils.openpose``)      ``pose_keypoints_2d`` (BODY_25)  ``body``, point by point (by name)
                                   ``hand_left_keypoints_2d``,      ``hand_left``, ``hand_right``
                                   ``hand_right_keypoints_2d``
COCO-WholeBody 133 (``utils.       ``BODY`` (23), ``LEFT_HAND``,    as MMPose's COCO-WholeBody
mmposewholebody``)                 ``RIGHT_HAND`` (21 each)         (:mod:`.wholebody`), missing below 0.3
=================================  ===============================  ========================================

Coordinates are pixels of the header's ``width x height``; a point whose confidence is 0
(``pose-format`` masks it) is missing. ``left`` is the person's own left in all three
layouts. A file with several people per frame is resolved by
:func:`stadnet_keras.pose.tracking.track_person`.

A pitfall of ``pose_format.utils.openpose.load_openpose`` (0.15.0): it fills the points
from each person's flat lists in order, so OpenPose output written without ``--face``
(an empty ``face_keypoints_2d``) puts the hands into the face slots and the file holds
no hands; give it 70 zero face points per person first (``tests/pose/test_poseformat.py``).

No Keras import in this module; ``pose_format`` is imported when a file is read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stadnet_keras.pose.keypoints import BODY_25_NAMES, NUM_BODY_JOINTS, NUM_HAND_JOINTS, PoseSequence
from stadnet_keras.pose.mediapipe_landmarks import holistic_person
from stadnet_keras.pose.person import DEFAULT_PERSON, Person
from stadnet_keras.pose.people import sequence_from_people
from stadnet_keras.pose.wholebody import NUM_WHOLEBODY_KEYPOINTS, wholebody_to_openpose

#: MediaPipe Pose landmark names in index order (``mediapipe.solutions.pose.PoseLandmark``).
MEDIAPIPE_POSE_NAMES = (
    "NOSE", "LEFT_EYE_INNER", "LEFT_EYE", "LEFT_EYE_OUTER", "RIGHT_EYE_INNER", "RIGHT_EYE",
    "RIGHT_EYE_OUTER", "LEFT_EAR", "RIGHT_EAR", "MOUTH_LEFT", "MOUTH_RIGHT", "LEFT_SHOULDER",
    "RIGHT_SHOULDER", "LEFT_ELBOW", "RIGHT_ELBOW", "LEFT_WRIST", "RIGHT_WRIST", "LEFT_PINKY",
    "RIGHT_PINKY", "LEFT_INDEX", "RIGHT_INDEX", "LEFT_THUMB", "RIGHT_THUMB", "LEFT_HIP", "RIGHT_HIP",
    "LEFT_KNEE", "RIGHT_KNEE", "LEFT_ANKLE", "RIGHT_ANKLE", "LEFT_HEEL", "RIGHT_HEEL",
    "LEFT_FOOT_INDEX", "RIGHT_FOOT_INDEX",
)
#: COCO-WholeBody body and feet point names in index order (pose-format's ``BODY`` component).
WHOLEBODY_BODY_NAMES = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
    "right_knee", "left_ankle", "right_ankle", "left_big_toe", "left_small_toe", "left_heel",
    "right_big_toe", "right_small_toe", "right_heel",
)

#: layout -> (body component, its point names in order, left hand, right hand)
LAYOUTS = {
    "holistic": ("POSE_LANDMARKS", MEDIAPIPE_POSE_NAMES, "LEFT_HAND_LANDMARKS", "RIGHT_HAND_LANDMARKS"),
    "openpose": ("pose_keypoints_2d", BODY_25_NAMES, "hand_left_keypoints_2d", "hand_right_keypoints_2d"),
    "wholebody": ("BODY", WHOLEBODY_BODY_NAMES, "LEFT_HAND", "RIGHT_HAND"),
}


def _import_pose_format():
    try:
        from pose_format import Pose
    except ImportError as error:
        raise ValueError(
            "reading .pose files needs the `pose-format` package: pip install 'stadnet-keras[formats]'. "
            f"Received: import failed with {error}"
        ) from None
    return Pose


def _component_points(header, body_data, confidence, name, names, path):
    """``(T, P, len(names), 3)`` ``(x, y, confidence)`` of one component, points found by name."""
    offset = 0
    for component in header.components:
        count = len(component.points)
        if component.name == name:
            points = np.zeros((*confidence.shape[:2], NUM_HAND_JOINTS if names is None else len(names), 3), np.float32)
            if names is None:
                if count != NUM_HAND_JOINTS:
                    raise ValueError(f"{path}: component {name} must have {NUM_HAND_JOINTS} points. Received: {count}")
                columns, positions = np.arange(count), np.arange(count)
            else:
                index = {point: number for number, point in enumerate(component.points)}
                pairs = [(number, index[point]) for number, point in enumerate(names) if point in index]
                columns = np.array([pair[0] for pair in pairs], np.int64)
                positions = np.array([pair[1] for pair in pairs], np.int64)
            points[:, :, columns, :2] = body_data[:, :, offset + positions, :2]
            points[:, :, columns, 2] = confidence[:, :, offset + positions]
            points[points[..., 2] <= 0] = 0.0
            return points
        offset += count
    return None


def pose_layout(header) -> str:
    """The layout name of a ``pose-format`` header (``holistic``, ``openpose`` or ``wholebody``)."""
    names = {component.name for component in header.components}
    for layout, (body, _, _, _) in LAYOUTS.items():
        if body in names:
            return layout
    raise ValueError(
        f"no known body component ({', '.join(spec[0] for spec in LAYOUTS.values())}) in this .pose file. "
        f"Received: components {sorted(names)}"
    )


def read_pose_file(
    path,
    fps: float | None = None,
    width: int = 0,
    height: int = 0,
    visibility_threshold: float = 0.3,
    score_threshold: float = 0.3,
    person: Person = DEFAULT_PERSON,
) -> PoseSequence:
    """Read a ``.pose`` file (holistic, OpenPose or COCO-WholeBody layout) into a :class:`PoseSequence`.

    Args:
        path: the ``.pose`` file.
        fps: frame rate; ``None`` takes the file's.
        width: frame width in pixels stored in the result; 0 takes the header's.
        height: frame height; 0 takes the header's. Coordinates are never rescaled: the
            file holds pixels of the header's frame size.
        visibility_threshold: holistic body landmarks with lower visibility are missing.
        score_threshold: COCO-WholeBody keypoints with a lower score are missing.
        person: whom to follow when a frame holds several (:mod:`stadnet_keras.pose.person`).

    Returns:
        The sequence (one person per frame).

    Example:
    >>> sequence = read_pose_file("clip.pose")  # doctest: +SKIP
    """
    Pose = _import_pose_format()
    path = Path(path)
    try:
        pose = Pose.read(path.read_bytes())
    except FileNotFoundError:
        raise ValueError(f"{path}: .pose file not found. Received: a missing path") from None
    except Exception as error:  # noqa: BLE001 - pose-format raises struct / index errors on bad files
        raise ValueError(f"{path}: not a readable .pose file. Received: {type(error).__name__}: {error}") from None
    header = pose.header
    try:
        layout = pose_layout(header)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
    file_width, file_height = int(header.dimensions.width), int(header.dimensions.height)
    if width and height and file_width and file_height and (int(width), int(height)) != (file_width, file_height):
        raise ValueError(
            f"{path}: the pose is in pixels of {file_width}x{file_height} frames, the video is {int(width)}x{int(height)}. "
            f"Received: header dimensions {file_width}x{file_height}"
        )
    width, height = int(width or file_width), int(height or file_height)
    fps = float(fps or pose.body.fps or 30.0)
    data = np.asarray(np.ma.getdata(pose.body.data), np.float32)
    confidence = np.asarray(pose.body.confidence, np.float32)
    if data.ndim != 4 or data.shape[-1] < 2:
        raise ValueError(f"{path}: expected frames x people x points x (x, y, ...) data. Received: shape {data.shape}")
    body_name, body_names, left_name, right_name = LAYOUTS[layout]
    body = _component_points(header, data, confidence, body_name, body_names, path)
    hands = [_component_points(header, data, confidence, name, None, path) for name in (left_name, right_name)]
    hands = [np.zeros((*confidence.shape[:2], NUM_HAND_JOINTS, 3), np.float32) if hand is None else hand for hand in hands]

    frames = []
    for frame in range(data.shape[0]):
        people = []
        for number in range(data.shape[1]):
            parts = (body[frame, number], hands[0][frame, number], hands[1][frame, number])
            if not any(np.any(part[:, 2] > 0) for part in parts):
                continue
            people.append(_person(layout, *parts, file_width, file_height, visibility_threshold, score_threshold))
        frames.append(people)
    return sequence_from_people(frames, fps=fps, width=width, height=height, source=str(path), person=person)


def _person(layout, body, left, right, width, height, visibility_threshold, score_threshold) -> dict[str, np.ndarray]:
    if layout == "holistic":
        scale = np.array([width, height, 1.0], np.float32)
        if width <= 0 or height <= 0:
            raise ValueError(f"a holistic .pose file needs its frame size in the header. Received: {width}x{height}")
        pose = body / scale if np.any(body[:, 2] > 0) else None
        hands = [hand[:, :2] / scale[:2] if np.any(hand[:, 2] > 0) else None for hand in (left, right)]
        return holistic_person(pose, hands[0], hands[1], width, height, visibility_threshold)
    if layout == "wholebody":
        keypoints = np.zeros((NUM_WHOLEBODY_KEYPOINTS, 3), np.float32)
        keypoints[: len(WHOLEBODY_BODY_NAMES)] = body
        keypoints[91:112], keypoints[112:133] = left, right
        return wholebody_to_openpose(keypoints, width, height, score_threshold)
    if body.shape[0] != NUM_BODY_JOINTS:  # pragma: no cover - LAYOUTS gives 25 names
        raise ValueError(f"OpenPose layout must have {NUM_BODY_JOINTS} body points. Received: {body.shape[0]}")
    return {"body": body, "hand_left": left, "hand_right": right}


__all__ = ["LAYOUTS", "MEDIAPIPE_POSE_NAMES", "pose_layout", "read_pose_file"]
