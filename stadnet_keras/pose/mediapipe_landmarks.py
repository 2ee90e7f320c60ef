"""MediaPipe landmarks -> OpenPose conventions: BODY_25 body, 21-point hands, the pose model's hand points.

One mapping for everything MediaPipe produces here: the Holistic backend
(:mod:`.mediapipe_holistic`), the landmark JSON files (:mod:`.landmarks_json`) and the
holistic ``.pose`` files (:mod:`.poseformat`), so each gives the same keypoints for the
same landmarks:

- pixel coordinates of the source frame (MediaPipe's normalised ``x, y`` times the
  frame width and height; its ``z`` is dropped);
- body confidence = MediaPipe landmark *visibility*; a landmark whose visibility is
  below ``visibility_threshold``, or that lies outside the frame (MediaPipe
  extrapolates joints beyond the image border, OpenPose never reports them), is
  missing: ``(0, 0, 0)``;
- MediaPipe has no Neck: it is the midpoint of the shoulders when both are present,
  with confidence ``min`` of the two; MidHip likewise from the hips. BODY_25 joints
  MediaPipe does not have (the small toes) are always missing;
- hands: MediaPipe's 21 hand landmarks are in OpenPose's order already. Hand landmarks
  carry no visibility or score in Holistic, so every landmark of a detected hand
  inside the frame gets confidence ``hand_confidence`` (1.0 by default); an undetected
  hand is all missing;
- the pose model's own hand points (landmarks 15-22: wrist, pinky, index, thumb) go to
  ``pose_hand_left`` / ``pose_hand_right`` with the body's rules;
- left/right: MediaPipe pose landmarks ``LEFT_*`` and Holistic's
  ``left_hand_landmarks`` are the *person's own* left (the hand crop is attached to
  pose landmark ``LEFT_WRIST``), which is OpenPose's convention for ``LWrist`` and
  ``hand_left``; no swap is needed. Checked on the real DGS clips against real
  OpenPose: ``hand_left`` wrists lie ~5 px from OpenPose's ``LWrist`` and ~140 px from
  its ``RWrist`` (``tests/pose/test_backends.py`` asserts it).

No Keras import in this module, and no MediaPipe import either: it maps arrays (and the
landmark lists of a result already computed).

Reference:
    Lugaresi et al., *MediaPipe: A Framework for Building Perception Pipelines*, 2019;
    Cao et al., *OpenPose*, TPAMI 2019 (BODY_25 and hand keypoint layouts).
"""

from __future__ import annotations

import numpy as np

from stadnet_keras.pose.keypoints import NUM_BODY_JOINTS, NUM_HAND_JOINTS, empty_person, inside_frame

#: BODY_25 index -> MediaPipe Pose landmark index, for the joints both models have.
BODY25_FROM_MEDIAPIPE = {
    0: 0,  # Nose <- nose
    2: 12,  # RShoulder <- right_shoulder
    3: 14,  # RElbow <- right_elbow
    4: 16,  # RWrist <- right_wrist
    5: 11,  # LShoulder <- left_shoulder
    6: 13,  # LElbow <- left_elbow
    7: 15,  # LWrist <- left_wrist
    9: 24,  # RHip <- right_hip
    10: 26,  # RKnee <- right_knee
    11: 28,  # RAnkle <- right_ankle
    12: 23,  # LHip <- left_hip
    13: 25,  # LKnee <- left_knee
    14: 27,  # LAnkle <- left_ankle
    15: 5,  # REye <- right_eye
    16: 2,  # LEye <- left_eye
    17: 8,  # REar <- right_ear
    18: 7,  # LEar <- left_ear
    19: 31,  # LBigToe <- left_foot_index
    21: 29,  # LHeel <- left_heel
    22: 32,  # RBigToe <- right_foot_index
    24: 30,  # RHeel <- right_heel
}
#: BODY_25 joints built as midpoints of two MediaPipe-mapped BODY_25 joints.
BODY25_MIDPOINTS = {1: (2, 5), 8: (9, 12)}  # Neck = shoulders, MidHip = hips
#: MediaPipe Pose landmarks of each hand, in the order of ``POSE_HAND_NAMES`` (wrist, pinky, index, thumb).
POSE_HAND_FROM_MEDIAPIPE = {"left": (15, 17, 19, 21), "right": (16, 18, 20, 22)}

NUM_MEDIAPIPE_POSE_LANDMARKS = 33
_BODY_TARGETS = np.array(sorted(BODY25_FROM_MEDIAPIPE), dtype=np.int64)
_BODY_SOURCES = np.array([BODY25_FROM_MEDIAPIPE[index] for index in _BODY_TARGETS], dtype=np.int64)


def landmark_array(landmarks, count: int) -> np.ndarray | None:
    """``(count, 3)`` float32 ``(x, y, visibility)`` of a MediaPipe landmark list, or None."""
    if landmarks is None:
        return None
    points = landmarks.landmark
    if len(points) != count:
        raise RuntimeError(f"MediaPipe returned {len(points)} landmarks, expected {count}")
    return np.array([(point.x, point.y, point.visibility) for point in points], dtype=np.float32)


def _pose_landmarks(landmarks) -> np.ndarray:
    landmarks = np.asarray(landmarks, np.float32)
    if landmarks.shape != (NUM_MEDIAPIPE_POSE_LANDMARKS, 3):
        raise ValueError(
            f"MediaPipe pose landmarks must have shape ({NUM_MEDIAPIPE_POSE_LANDMARKS}, 3). "
            f"Received: shape {landmarks.shape}"
        )
    return landmarks


def _to_pixels(points: np.ndarray, width: int, height: int, visibility_threshold: float) -> np.ndarray:
    """Normalised ``(x, y, visibility)`` -> pixels; below the threshold or outside the frame -> ``(0, 0, 0)``."""
    pixels = np.empty(points.shape, np.float32)
    pixels[:, 0] = points[:, 0] * width
    pixels[:, 1] = points[:, 1] * height
    pixels[:, 2] = np.clip(points[:, 2], 0.0, 1.0)
    keep = (pixels[:, 2] >= visibility_threshold) & (pixels[:, 2] > 0) & inside_frame(pixels, width, height)
    pixels[~keep] = 0.0
    return pixels


def mediapipe_pose_to_body25(
    landmarks: np.ndarray, width: int, height: int, visibility_threshold: float = 0.3
) -> np.ndarray:
    """MediaPipe Pose landmarks ``(33, 3)`` normalised ``(x, y, visibility)`` -> BODY_25 ``(25, 3)`` pixels.

    Args:
        landmarks: ``(33, 3)`` MediaPipe Pose landmarks, ``x``/``y`` in ``[0, 1]`` of the
            frame width/height, third column the visibility.
        width: frame width in pixels.
        height: frame height in pixels.
        visibility_threshold: landmarks with visibility below this (or ``<= 0``) are missing.

    Returns:
        ``(25, 3)`` float32 ``(x, y, confidence)``; missing joints are ``(0, 0, 0)``.

    Example:
    >>> import numpy as np
    >>> landmarks = np.zeros((33, 3), np.float32)
    >>> landmarks[11] = (0.6, 0.5, 0.9); landmarks[12] = (0.4, 0.5, 0.8)
    >>> [round(float(value), 3) for value in mediapipe_pose_to_body25(landmarks, 100, 100)[1]]  # Neck
    [50.0, 50.0, 0.8]
    """
    landmarks = _pose_landmarks(landmarks)
    body = np.zeros((NUM_BODY_JOINTS, 3), np.float32)
    body[_BODY_TARGETS] = _to_pixels(landmarks[_BODY_SOURCES], width, height, visibility_threshold)
    for target, (first, second) in BODY25_MIDPOINTS.items():
        if body[first, 2] > 0 and body[second, 2] > 0:
            body[target, :2] = (body[first, :2] + body[second, :2]) / 2
            body[target, 2] = min(body[first, 2], body[second, 2])
    return body


def mediapipe_pose_hands(
    landmarks: np.ndarray, width: int, height: int, visibility_threshold: float = 0.3
) -> dict[str, np.ndarray]:
    """The pose model's own hand points (landmarks 15-22) -> ``{"pose_hand_left", "pose_hand_right"}`` ``(4, 3)`` pixels.

    Same rules as :func:`mediapipe_pose_to_body25`: visibility is the confidence, and a
    point below ``visibility_threshold`` or outside the frame is missing.

    Args:
        landmarks: ``(33, 3)`` MediaPipe Pose landmarks ``(x, y, visibility)``, normalised.
        width: frame width in pixels.
        height: frame height in pixels.
        visibility_threshold: points with lower visibility are missing.

    Returns:
        ``{"pose_hand_left": (4, 3), "pose_hand_right": (4, 3)}`` float32, rows in the
        order of :data:`~stadnet_keras.pose.keypoints.POSE_HAND_NAMES`.

    Example:
    >>> import numpy as np
    >>> landmarks = np.zeros((33, 3), np.float32); landmarks[19] = (0.5, 0.25, 0.9)
    >>> [round(float(value), 3) for value in mediapipe_pose_hands(landmarks, 200, 100)["pose_hand_left"][2]]
    [100.0, 25.0, 0.9]
    """
    landmarks = _pose_landmarks(landmarks)
    return {f"pose_hand_{side}": _to_pixels(landmarks[list(indices)], width, height, visibility_threshold)
            for side, indices in POSE_HAND_FROM_MEDIAPIPE.items()}


def mediapipe_hand_to_openpose(
    landmarks: np.ndarray | None, width: int, height: int, confidence: float = 1.0
) -> np.ndarray:
    """MediaPipe hand landmarks ``(21, >=2)`` normalised -> OpenPose hand ``(21, 3)`` pixels.

    Both use the same 21-point order (0 wrist, 1-4 thumb, ..., 17-20 little finger).
    ``None`` (hand not detected) gives all missing; landmarks outside the frame are missing.
    """
    hand = np.zeros((NUM_HAND_JOINTS, 3), np.float32)
    if landmarks is None:
        return hand
    landmarks = np.asarray(landmarks, np.float32)
    if landmarks.shape[0] != NUM_HAND_JOINTS or landmarks.ndim != 2 or landmarks.shape[1] < 2:
        raise ValueError(f"MediaPipe hand landmarks must have shape (21, 2+). Received: shape {landmarks.shape}")
    hand[:, 0] = landmarks[:, 0] * width
    hand[:, 1] = landmarks[:, 1] * height
    hand[:, 2] = confidence
    hand[~inside_frame(hand, width, height)] = 0.0
    return hand


def holistic_person(
    pose: np.ndarray | None,
    left_hand: np.ndarray | None,
    right_hand: np.ndarray | None,
    width: int,
    height: int,
    visibility_threshold: float = 0.3,
    hand_confidence: float = 1.0,
) -> dict[str, np.ndarray]:
    """One frame of MediaPipe Holistic landmarks (normalised) -> an OpenPose-convention person dict.

    Args:
        pose: ``(33, 3)`` pose landmarks ``(x, y, visibility)``, or ``None`` (no person).
        left_hand: ``(21, >=2)`` left-hand landmarks ``(x, y, ...)``, or ``None``.
        right_hand: ``(21, >=2)`` right-hand landmarks, or ``None``.
        width: frame width in pixels.
        height: frame height in pixels.
        visibility_threshold: body landmarks with lower visibility are missing.
        hand_confidence: confidence of every point of a detected hand.

    Returns:
        ``{"body", "hand_left", "hand_right", "pose_hand_left", "pose_hand_right"}``
        float32 arrays in pixels (the module docstring's conventions).

    Example:
    >>> import numpy as np
    >>> pose = np.zeros((33, 3), np.float32); pose[11] = (0.6, 0.5, 0.9); pose[12] = (0.4, 0.5, 0.8)
    >>> person = holistic_person(pose, None, None, 100, 100)
    >>> [round(float(value), 2) for value in person["body"][1]]     # Neck
    [50.0, 50.0, 0.8]
    """
    person = {
        "hand_left": mediapipe_hand_to_openpose(left_hand, width, height, hand_confidence),
        "hand_right": mediapipe_hand_to_openpose(right_hand, width, height, hand_confidence),
    }
    if pose is not None:
        person["body"] = mediapipe_pose_to_body25(pose, width, height, visibility_threshold)
        person.update(mediapipe_pose_hands(pose, width, height, visibility_threshold))
    else:
        person["body"] = np.zeros((NUM_BODY_JOINTS, 3), np.float32)
    return person


def holistic_result_person(results, width: int, height: int, visibility_threshold: float = 0.3,
                           hand_confidence: float = 1.0) -> dict[str, np.ndarray]:
    """One MediaPipe Holistic result (``process()``'s output) -> a person dict with every
    :data:`~stadnet_keras.pose.keypoints.KEYPOINT_FIELDS` field.

    What :func:`holistic_person` gives for the result's landmark lists, with the fields of
    a part that was not detected all missing.
    """
    pose = landmark_array(results.pose_landmarks, NUM_MEDIAPIPE_POSE_LANDMARKS)
    hands = [landmark_array(getattr(results, f"{side}_hand_landmarks"), NUM_HAND_JOINTS) for side in ("left", "right")]
    return {**empty_person(), **holistic_person(pose, hands[0], hands[1], width, height, visibility_threshold,
                                                hand_confidence)}


__all__ = [
    "BODY25_FROM_MEDIAPIPE",
    "NUM_MEDIAPIPE_POSE_LANDMARKS",
    "holistic_person",
    "holistic_result_person",
    "landmark_array",
    "mediapipe_hand_to_openpose",
    "mediapipe_pose_hands",
    "mediapipe_pose_to_body25",
]
