"""Pose extractors: MediaPipe Holistic -> OpenPose BODY_25 body + 21-point hands.

A backend turns RGB frames into a :class:`~stadnet_keras.pose.keypoints.PoseSequence`
(or one person dict per frame, for streaming) in the same conventions as real OpenPose
output, so either can feed the rest of the pipeline:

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
- left/right: MediaPipe pose landmarks ``LEFT_*`` and Holistic's
  ``left_hand_landmarks`` are the *person's own* left (the hand crop is attached to
  pose landmark ``LEFT_WRIST``), which is OpenPose's convention for ``LWrist`` and
  ``hand_left``; no swap is needed. Checked on the real DGS clips against real
  OpenPose: ``hand_left`` wrists lie ~5 px from OpenPose's ``LWrist`` and ~140 px from
  its ``RWrist`` (``tests/pose/test_backends.py`` asserts it).

**Person-locked extraction** (``person=``, default ``"center"``). Holistic follows one
person and, when it loses them, re-detects whoever its detector prefers: with several
people in view it jumps to a neighbour for a few frames. The backend therefore chooses
the person itself and runs Holistic on a region of interest around them:

1. *Choice* (first frame, and again when the person is lost): every person in the frame
   is found with MediaPipe Pose in static-image mode, detect-and-blank (the person found
   is blanked out and the frame searched again, at most ``max_people`` times; the pose
   detector sees one person at a time). The rule is that of the OpenPose path,
   :func:`stadnet_keras.pose.tracking.choose_person`: ``"center"`` (the most central,
   largest upper body), ``"largest"``, ``"left"``, ``"right"`` or an integer (rank from
   the image's left).
2. *Region*: a square of ``roi_scale`` times the person's scale (shoulder width, or
   0.55 times the upper-body size when that is larger), with the Neck at mid-width and
   45 % of its height from the top: room for both arms stretched out and raised (an arm
   is about two shoulder widths long). Parts outside the frame are black (Holistic
   letterboxes its input to a square anyway). The people found at the choice other
   than the chosen one are blanked out in that region (except where they overlap the
   chosen person's own box), so Holistic cannot lock onto them. When the chosen person
   was alone, or the square holds the whole frame, the frame itself is processed,
   exactly as without a lock: on single-person IsoGD clips a region smaller than the
   frame (a small or off-centre person) lost hand detections near the frame border
   (clip 17: 30 hand detections in full frame, 0 in its 247-pixel region).
3. *Following*: Holistic (video mode) runs on the region of every frame; landmarks are
   mapped back to frame pixels (points outside the region or the frame are missing).
   The region is re-centred (and, when it is in use, Holistic's tracking reset) only
   when the Neck drifted more than a tenth of the region's side, so Holistic tracks in
   a still image frame.
4. *Lost*: no pose in the region, or a Neck more than one person scale away from the
   last one (another person) -> the people are found again on the whole frame and the
   one nearest the last Neck (within two scales) is taken, and the frame is processed
   in the new region. Only when the person has been lost for more than
   ``reacquire_after`` frames (10, one second at IsoGD's 10 fps) does the rule choose
   again among whoever is there; until then a frame without the chosen person is all
   missing: a missing frame (the skeleton filter bridges short gaps) is better than a
   neighbour's skeleton. (The OpenPose path, which sees every person in every frame,
   re-chooses at once.)

``person=None`` runs Holistic on the full frame with no choice (the behaviour before
the lock). On single-person video the keypoints are those of full-frame Holistic; the
choice costs two static Pose calls on the first frame (``benchmarks/bench_mediapipe.py``
times both, and the region on two-person scenes).

Only ``model_complexity=1`` works out of the box: its pose model ships inside the
``mediapipe`` wheel, while complexity 0 and 2 make MediaPipe download a model at run
time, which this package never does (they work if that model file is already there).

No Keras import in this module. Importing ``mediapipe`` itself imports TensorFlow when
it is installed (MediaPipe's optional ``tensorflow`` dependency probe), so it is
imported lazily, only when a backend is built.

Reference:
    Lugaresi et al., *MediaPipe: A Framework for Building Perception Pipelines*, 2019;
    Cao et al., *OpenPose*, TPAMI 2019 (BODY_25 and hand keypoint layouts).
"""

from __future__ import annotations

import weakref
from pathlib import Path
from typing import Iterable

import numpy as np

from stadnet_keras.pose.keypoints import KEYPOINT_FIELDS, NUM_BODY_JOINTS, NUM_HAND_JOINTS, PoseSequence
from stadnet_keras.pose.tracking import check_person, choose_person, person_anchors, shoulder_widths, upper_body_size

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
#: MediaPipe Pose landmarks of the upper body and hands (nose .. right thumb) and hips: a person's box.
_BOX_LANDMARKS = np.arange(25)

#: Side of the person-locked region, in person scales (shoulder widths); see the module docstring.
ROI_SCALE = 5.0
#: Where the Neck sits in the region, as fractions of its side (from the left, from the top).
ROI_ANCHOR = (0.5, 0.45)
#: The region is re-centred when the Neck drifted more than this fraction of its side.
ROI_DEADBAND = 0.1
#: Most people looked for when choosing (detect-and-blank rounds).
MAX_PEOPLE = 4
#: Frames a lost person is looked for where they were before the rule chooses again (1 s at 10 fps).
REACQUIRE_AFTER = 10

_BODY_TARGETS = np.array(sorted(BODY25_FROM_MEDIAPIPE), dtype=np.int64)
_BODY_SOURCES = np.array([BODY25_FROM_MEDIAPIPE[index] for index in _BODY_TARGETS], dtype=np.int64)

#: Pose landmark model file per ``model_complexity`` (relative to the mediapipe package).
_POSE_MODEL_FILES = {
    0: "modules/pose_landmark/pose_landmark_lite.tflite",
    1: "modules/pose_landmark/pose_landmark_full.tflite",
    2: "modules/pose_landmark/pose_landmark_heavy.tflite",
}


def _import_holistic():
    try:
        import mediapipe
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError(
            "The MediaPipe pose backend needs the `mediapipe` package: "
            "pip install 'stadnet-keras[mediapipe]' (mediapipe==0.10.21). "
            f"Import failed with: {error}"
        ) from error
    return mediapipe, mediapipe.solutions.holistic


def _empty_person() -> dict[str, np.ndarray]:
    return {name: np.zeros((joints, 3), np.float32) for name, joints in KEYPOINT_FIELDS}


def _landmark_array(landmarks, count: int) -> np.ndarray | None:
    """``(count, 3)`` float32 ``(x, y, visibility)`` of a MediaPipe landmark list, or None."""
    if landmarks is None:
        return None
    points = landmarks.landmark
    if len(points) != count:
        raise RuntimeError(f"MediaPipe returned {len(points)} landmarks, expected {count}")
    return np.array([(point.x, point.y, point.visibility) for point in points], dtype=np.float32)


def _inside(points_xy: np.ndarray, width: int, height: int) -> np.ndarray:
    return (
        (points_xy[:, 0] >= 0) & (points_xy[:, 0] < width) & (points_xy[:, 1] >= 0) & (points_xy[:, 1] < height)
    )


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
    keep = (pixels[:, 2] >= visibility_threshold) & (pixels[:, 2] > 0) & _inside(pixels, width, height)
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
    hand[~_inside(hand, width, height)] = 0.0
    return hand


def _check_frame(frame, index) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8 or frame.shape[0] < 1 or frame.shape[1] < 1:
        where = "frame" if index is None else f"frame {index}"
        raise ValueError(
            f"{where} must be an (H, W, 3) uint8 RGB image. "
            f"Received: shape {frame.shape}, dtype {frame.dtype}"
        )
    return np.ascontiguousarray(frame)


# --------------------------------------------------------------------------- person lock
def _holistic_person(results, width: int, height: int, visibility_threshold: float, hand_confidence: float) -> dict:
    """One Holistic result -> person dict (every :data:`KEYPOINT_FIELDS` field) in pixels of its image."""
    person = _empty_person()
    pose = _landmark_array(results.pose_landmarks, NUM_MEDIAPIPE_POSE_LANDMARKS)
    if pose is not None:
        person["body"] = mediapipe_pose_to_body25(pose, width, height, visibility_threshold)
        person.update(mediapipe_pose_hands(pose, width, height, visibility_threshold))
    for side in ("left", "right"):
        hand = _landmark_array(getattr(results, f"{side}_hand_landmarks"), NUM_HAND_JOINTS)
        person[f"hand_{side}"] = mediapipe_hand_to_openpose(hand, width, height, hand_confidence)
    return person


def _shift_person(person: dict, offset_x: float, offset_y: float, width: int, height: int) -> dict:
    """Move a person from region pixels to frame pixels; points that land outside the frame are missing."""
    moved = {}
    for name, points in person.items():
        points = points.copy()
        present = points[:, 2] > 0
        points[present, 0] += offset_x
        points[present, 1] += offset_y
        points[present & ~_inside(points, width, height)] = 0.0
        moved[name] = points
    return moved


def _person_box(person: dict, width: int, height: int, margin: float = 0.15) -> tuple[int, int, int, int] | None:
    """``(x0, y0, x1, y1)`` around every present keypoint, grown by ``margin`` of its larger side, clipped to the frame."""
    points = np.concatenate([points[points[:, 2] > 0, :2] for points in person.values()])
    if len(points) < 2:
        return None
    low, high = points.min(axis=0), points.max(axis=0)
    grow = margin * float(max(high - low)) + 2.0
    x0, y0 = np.floor(low - grow).astype(int)
    x1, y1 = np.ceil(high + grow).astype(int)
    return max(0, x0), max(0, y0), min(width, x1), min(height, y1)


def _person_scale(body: np.ndarray) -> float:
    """Shoulder width, or 0.55 times the upper-body size when that is larger (a turned torso); 0 if unknown."""
    return float(max(shoulder_widths(body[None])[0], 0.55 * upper_body_size(body[None])[0]))


def _blank_others(image: np.ndarray, others, own_box, offset_x: int, offset_y: int) -> None:
    """Black out the other people's boxes (frame pixels) in a region image at ``offset``, except the own box."""
    height, width = image.shape[:2]

    def window(box):
        x0, y0, x1, y1 = box
        return (slice(min(max(y0 - offset_y, 0), height), min(max(y1 - offset_y, 0), height)),
                slice(min(max(x0 - offset_x, 0), width), min(max(x1 - offset_x, 0), width)))

    kept = None
    if own_box is not None:
        own = window(own_box)
        kept = image[own].copy()
    for box in others:
        image[window(box)] = 0
    if kept is not None:
        image[own] = kept


class _PeopleFinder:
    """Every person of a frame: MediaPipe Pose in static-image mode, detect, blank out, repeat.

    Args:
        model_complexity: the pose landmark model (as the Holistic backend's).
        min_detection_confidence: the pose detector's threshold.
        visibility_threshold: as :func:`mediapipe_pose_to_body25`.
        max_people: most detect-and-blank rounds.
    """

    def __init__(self, model_complexity: int, min_detection_confidence: float, visibility_threshold: float,
                 max_people: int):
        mediapipe, _ = _import_holistic()
        self._pose = mediapipe.solutions.pose.Pose(
            static_image_mode=True,
            model_complexity=model_complexity,
            smooth_landmarks=False,
            enable_segmentation=False,
            min_detection_confidence=min_detection_confidence,
        )
        self._finalizer = weakref.finalize(self, self._pose.close)
        self.visibility_threshold = visibility_threshold
        self.max_people = max_people

    def close(self) -> None:
        self._finalizer()

    def find(self, frame: np.ndarray) -> list[dict]:
        """People of an ``(H, W, 3)`` RGB frame: ``[{"body": (25, 3), "pose_hand_*": (4, 3), "box": (x0, y0, x1, y1)}]``."""
        height, width = frame.shape[:2]
        image = frame.copy()
        people = []
        for _ in range(self.max_people):
            landmarks = _landmark_array(self._pose.process(image).pose_landmarks, NUM_MEDIAPIPE_POSE_LANDMARKS)
            if landmarks is None:
                break
            person = {"body": mediapipe_pose_to_body25(landmarks, width, height, self.visibility_threshold)}
            person.update(mediapipe_pose_hands(landmarks, width, height, self.visibility_threshold))
            outline = landmarks[_BOX_LANDMARKS].copy()  # every upper-body landmark, however visible
            outline[:, 0] *= width
            outline[:, 1] *= height
            outline[:, 2] = 1.0
            outline[~_inside(outline, width, height)] = 0.0
            box = _person_box({"outline": outline}, width, height)
            if box is None or not person_anchors(person["body"][None])[1][0]:
                break
            person["box"] = box
            people.append(person)
            x0, y0, x1, y1 = box
            image[y0:y1, x0:x1] = 0
        return people


class MediaPipeHolisticBackend:
    """MediaPipe Holistic as an OpenPose-compatible pose extractor (one person, person-locked).

    Args:
        model_complexity: pose landmark model, 0, 1 or 2. Only 1 ships inside the
            ``mediapipe`` wheel; 0 and 2 need a model file MediaPipe would download,
            so they are refused unless that file is already installed.
        min_detection_confidence: MediaPipe's person detection threshold.
        min_tracking_confidence: MediaPipe's landmark tracking threshold (video mode).
        visibility_threshold: body landmarks with visibility below this are missing.
            0.3 is measured on the two real DGS clips against real OpenPose
            (``benchmarks/compare_openpose.py``): same agreement as 0.0 (median 0.025
            shoulder widths) with the same joints kept, while 0.5 (MediaPipe's drawing
            default) drops half of the left wrists both detect (146 -> 76).
        hand_confidence: confidence given to every landmark of a detected hand
            (Holistic gives no per-landmark score for hands).
        static_image_mode: treat every frame independently (no tracking, slower);
            ``False`` (default) is MediaPipe's video mode.
        smooth_landmarks: MediaPipe's temporal landmark smoothing (video mode only).
        person: which person to follow: ``"center"`` (default), ``"largest"``,
            ``"left"``, ``"right"``, an integer (rank from the image's left, 0-based), or
            ``None`` for full-frame Holistic without a choice (module docstring).
        roi_scale: side of the person-locked region in person scales (shoulder widths).
        max_people: most people looked for when choosing.
        reacquire_after: frames the chosen person may stay lost (searched for near
            where they were last seen) before the rule chooses again.

    Example:
    >>> with MediaPipeHolisticBackend(person="left") as backend:  # doctest: +SKIP
    ...     sequence = backend.extract_video("clip.mp4")
    >>> sequence.body.shape  # doctest: +SKIP
    (149, 25, 3)

    Reference:
        https://github.com/google-ai-edge/mediapipe/blob/master/docs/solutions/holistic.md
    """

    name = "mediapipe"

    def __init__(
        self,
        model_complexity: int = 1,
        min_detection_confidence: float = 0.5,
        min_tracking_confidence: float = 0.5,
        visibility_threshold: float = 0.3,
        hand_confidence: float = 1.0,
        static_image_mode: bool = False,
        smooth_landmarks: bool = True,
        person: str | int | None = "center",
        roi_scale: float = ROI_SCALE,
        max_people: int = MAX_PEOPLE,
        reacquire_after: int = REACQUIRE_AFTER,
    ):
        if model_complexity not in _POSE_MODEL_FILES:
            raise ValueError(f"`model_complexity` must be 0, 1 or 2. Received: model_complexity={model_complexity!r}")
        for name, value in (
            ("min_detection_confidence", min_detection_confidence),
            ("min_tracking_confidence", min_tracking_confidence),
            ("visibility_threshold", visibility_threshold),
            ("hand_confidence", hand_confidence),
        ):
            if not (0.0 <= float(value) <= 1.0):
                raise ValueError(f"`{name}` must be in [0, 1]. Received: {name}={value!r}")
        if float(hand_confidence) <= 0.0:
            raise ValueError(f"`hand_confidence` must be > 0 (0 means missing). Received: hand_confidence={hand_confidence!r}")
        person = None if person is None else check_person(person)
        if not (np.isfinite(roi_scale) and float(roi_scale) >= 1.0):
            raise ValueError(f"`roi_scale` must be >= 1 (person scales). Received: roi_scale={roi_scale!r}")
        for name, value in (("max_people", max_people), ("reacquire_after", reacquire_after)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < (1 if name == "max_people" else 0):
                raise ValueError(f"`{name}` must be a {'positive' if name == 'max_people' else 'non-negative'} integer. "
                                 f"Received: {name}={value!r}")
        mediapipe, holistic = _import_holistic()
        model_file = Path(mediapipe.__file__).parent / _POSE_MODEL_FILES[model_complexity]
        if not model_file.exists():
            raise ValueError(
                f"model_complexity={model_complexity} needs {model_file.name}, which is not inside the installed "
                "mediapipe wheel and would be downloaded at run time (this package never downloads); "
                f"use model_complexity=1. Received: model_complexity={model_complexity}"
            )
        self.model_complexity = int(model_complexity)
        self.min_detection_confidence = float(min_detection_confidence)
        self.min_tracking_confidence = float(min_tracking_confidence)
        self.visibility_threshold = float(visibility_threshold)
        self.hand_confidence = float(hand_confidence)
        self.static_image_mode = bool(static_image_mode)
        self.smooth_landmarks = bool(smooth_landmarks)
        self.person = person
        self.roi_scale = float(roi_scale)
        self.max_people = int(max_people)
        self.reacquire_after = int(reacquire_after)
        self._finder = None  # built on first use (person-locked only)
        self._lock = None  # the chosen person's region and last position, see _locked_frame
        self.last_region = None  # (x0, y0, side) of the last frame's region; None = the full frame
        self._holistic = holistic.Holistic(
            static_image_mode=self.static_image_mode,
            model_complexity=self.model_complexity,
            smooth_landmarks=self.smooth_landmarks,
            enable_segmentation=False,
            refine_face_landmarks=False,
            min_detection_confidence=self.min_detection_confidence,
            min_tracking_confidence=self.min_tracking_confidence,
        )
        self._fresh = True
        # An open MediaPipe graph makes the interpreter hang at exit: close it when this
        # object is collected or, at the latest, when the interpreter exits.
        self._finalizer = weakref.finalize(self, self._holistic.close)

    def get_config(self) -> dict:
        """Constructor arguments (to build the same backend in another process)."""
        return {
            "model_complexity": self.model_complexity,
            "min_detection_confidence": self.min_detection_confidence,
            "min_tracking_confidence": self.min_tracking_confidence,
            "visibility_threshold": self.visibility_threshold,
            "hand_confidence": self.hand_confidence,
            "static_image_mode": self.static_image_mode,
            "smooth_landmarks": self.smooth_landmarks,
            "person": self.person,
            "roi_scale": self.roi_scale,
            "max_people": self.max_people,
            "reacquire_after": self.reacquire_after,
        }

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Release the MediaPipe graphs (idempotent)."""
        if self._holistic is not None:
            self._holistic = None
            self._finalizer()
        if self._finder is not None:
            self._finder.close()
            self._finder = None

    def __enter__(self) -> "MediaPipeHolisticBackend":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def reset(self) -> None:
        """Forget the tracking state (start of a new video); cheap, keeps the models loaded."""
        if self._holistic is None:
            raise ValueError("this MediaPipeHolisticBackend is closed. Received: a call after close()")
        if not self._fresh:
            self._holistic.reset()
            self._fresh = True
        self._lock = None
        self.last_region = None

    # ------------------------------------------------------------------ extraction
    def holistic_results(self, rgb, index: int | None = None):
        """MediaPipe's own Holistic output for one RGB frame, before any mapping (frames in temporal order).

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            index: frame number, only used in error messages.

        Returns:
            MediaPipe's result: ``pose_landmarks``, ``left_hand_landmarks``,
            ``right_hand_landmarks`` (normalised landmark lists, or ``None``), ...;
            :func:`stadnet_keras.pose.landmarks_json.record_mediapipe_json` saves them.
        """
        if self._holistic is None:
            raise ValueError("this MediaPipeHolisticBackend is closed. Received: a call after close()")
        results = self._holistic.process(_check_frame(rgb, index))
        self._fresh = False
        return results

    def process_frame(self, rgb, index: int | None = None) -> dict[str, np.ndarray]:
        """Keypoints of the chosen person in one RGB frame (streaming: frames in temporal order).

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            index: frame number, only used in error messages.

        Returns:
            ``{"body": (25, 3), "hand_left": (21, 3), "hand_right": (21, 3),
            "pose_hand_left": (4, 3), "pose_hand_right": (4, 3)}`` float32 in pixels of
            ``rgb``; all missing when nobody (or not the chosen person) is detected.
        """
        frame = _check_frame(rgb, index)
        if self.person is None:
            height, width = frame.shape[:2]
            results = self.holistic_results(frame, index)
            return _holistic_person(results, width, height, self.visibility_threshold, self.hand_confidence)
        if self._holistic is None:
            raise ValueError("this MediaPipeHolisticBackend is closed. Received: a call after close()")
        return self._locked_frame(frame)

    # ------------------------------------------------------------------ person lock
    def _choose(self, frame: np.ndarray, near: dict | None, near_only: bool = False) -> bool:
        """Find the people of ``frame`` and lock onto one: the one nearest ``near``'s Neck, else the rule.

        With ``near_only`` nobody is chosen when no one is near ``near``'s Neck.
        """
        if self._finder is None:
            self._finder = _PeopleFinder(self.model_complexity, self.min_detection_confidence,
                                         self.visibility_threshold, self.max_people)
        height, width = frame.shape[:2]
        people = self._finder.find(frame)
        self._lock = None
        if not people:
            return False
        bodies = np.stack([person["body"] for person in people])
        anchors, valid = person_anchors(bodies)
        pick = -1
        if near is not None:
            distance = np.where(valid, np.linalg.norm(anchors - near["anchor"], axis=1), np.inf)
            nearest = int(np.argmin(distance))
            if distance[nearest] <= 2.0 * near["scale"]:
                pick = nearest
        if pick < 0 and not near_only:
            pick = choose_person(bodies, anchors, valid, width, height, self.person)
        if pick < 0:
            return False
        chosen = people[pick]
        scale = _person_scale(chosen["body"]) or (near["scale"] if near else 0.25 * height)
        self._lock = {
            "anchor": anchors[pick].astype(np.float64),
            "scale": float(scale),
            "own_box": chosen["box"],
            "others": [person["box"] for number, person in enumerate(people) if number != pick],
        }
        self._place_region()
        return True

    def _place_region(self, reset: bool = True) -> None:
        """Centre the lock's region on its anchor (side ``roi_scale`` scales); ``reset`` restarts Holistic's tracking."""
        lock = self._lock
        side = max(int(round(self.roi_scale * lock["scale"])), 16)
        lock["region"] = (
            int(round(lock["anchor"][0] - ROI_ANCHOR[0] * side)),
            int(round(lock["anchor"][1] - ROI_ANCHOR[1] * side)),
            side,
        )
        lock["region_anchor"] = lock["anchor"].copy()
        if reset:
            self._holistic.reset()
            self._fresh = True

    def _region_person(self, frame: np.ndarray) -> dict:
        """Holistic on the lock's region (others blanked out), mapped back to frame pixels."""
        lock = self._lock
        height, width = frame.shape[:2]
        x0, y0, side = lock["region"]
        # alone in view, or a region holding the whole frame: process the frame itself
        whole = not lock["others"] or (x0 <= 0 and y0 <= 0 and x0 + side >= width and y0 + side >= height)
        if whole:
            offset_x = offset_y = 0
            image = frame.copy() if lock["others"] else frame
            self.last_region = None
        else:
            offset_x, offset_y = x0, y0
            image = np.zeros((side, side, 3), np.uint8)
            left, top, right, bottom = max(x0, 0), max(y0, 0), min(x0 + side, width), min(y0 + side, height)
            if right > left and bottom > top:
                image[top - y0 : bottom - y0, left - x0 : right - x0] = frame[top:bottom, left:right]
            self.last_region = (x0, y0, side)
        if lock["others"]:
            _blank_others(image, lock["others"], lock["own_box"], offset_x, offset_y)
        results = self._holistic.process(np.ascontiguousarray(image))
        self._fresh = False
        person = _holistic_person(results, image.shape[1], image.shape[0], self.visibility_threshold,
                                  self.hand_confidence)
        return _shift_person(person, offset_x, offset_y, width, height) if not whole else person

    def _on_track(self, person: dict) -> np.ndarray | None:
        """The person's anchor when it is the locked person (within one scale of the last Neck), else ``None``."""
        anchors, valid = person_anchors(person["body"][None])
        if not valid[0] or np.linalg.norm(anchors[0] - self._lock["anchor"]) > self._lock["scale"]:
            return None
        return anchors[0].astype(np.float64)

    def _locked_frame(self, frame: np.ndarray) -> dict:
        height, width = frame.shape[:2]
        if self._lock is None and not self._choose(frame, near=None):
            self.last_region = None
            return _empty_person()
        person = self._region_person(frame)
        anchor = self._on_track(person)
        if anchor is None:  # lost, or another person: find the people again
            previous = self._lock
            previous["lost"] = previous.get("lost", 0) + 1
            if not self._choose(frame, near=previous, near_only=previous["lost"] <= self.reacquire_after):
                self._lock = previous  # not there now: keep looking where the person was
                return _empty_person()
            person = self._region_person(frame)
            anchor = self._on_track(person)
            if anchor is None:
                return _empty_person()
        lock = self._lock
        lock["lost"] = 0
        lock["anchor"] = anchor
        scale = _person_scale(person["body"])
        if scale > 0:
            lock["scale"] = scale
        lock["own_box"] = _person_box(person, width, height) or lock["own_box"]
        if np.linalg.norm(anchor - lock["region_anchor"]) > ROI_DEADBAND * lock["region"][2]:
            # from the next frame; Holistic's tracking restarts only when it sees the region
            self._place_region(reset=bool(lock["others"]))
        return person

    def _run(self, frames: Iterable[np.ndarray]) -> tuple[list[dict[str, np.ndarray]], int, int]:
        self.reset()
        people = []
        width = height = 0
        for index, frame in enumerate(frames):
            frame = _check_frame(frame, index)
            size = frame.shape[:2]
            if index == 0:
                height, width = size
            elif size != (height, width):
                raise ValueError(
                    f"frame {index} is {size[1]}x{size[0]} but the clip started at {width}x{height}; "
                    f"all frames must have one size. Received: shape {frame.shape}"
                )
            people.append(self.process_frame(frame, index=index))
        return people, width, height

    @staticmethod
    def _sequence(people, fps, width, height, source) -> PoseSequence:
        arrays = {name: np.stack([person[name] for person in people]) for name, _ in KEYPOINT_FIELDS}
        return PoseSequence(fps=fps, width=width, height=height, source=source, **arrays)

    def extract_frames(self, frames: Iterable[np.ndarray], fps: float, source: str = "<frames>") -> PoseSequence:
        """Keypoints of a whole clip given as RGB frames (tracking state reset first).

        Args:
            frames: ``(T, H, W, 3)`` uint8 array or an iterable of ``(H, W, 3)`` frames.
            fps: frame rate stored in the result.
            source: name used in the result and in error messages.

        Returns:
            A :class:`PoseSequence` with the size of the first frame.
        """
        people, width, height = self._run(frames)
        if not people:
            raise ValueError(f"{source}: expected at least one frame. Received: 0 frames")
        return self._sequence(people, fps, width, height, source)

    def extract_video(self, path, max_frames: int | None = None) -> PoseSequence:
        """Keypoints of every frame of a video file.

        Args:
            path: any video OpenCV can decode.
            max_frames: stop after this many frames.

        Returns:
            A :class:`PoseSequence` with the video's fps and decoded frame size.

        Raises:
            ValueError: the file is missing, OpenCV cannot open it, or it has no
                decodable frame.
        """
        from stadnet_keras.video import iter_frames, video_info

        info = video_info(path)
        people, width, height = self._run(iter_frames(path, max_frames=max_frames))
        if not people:
            raise ValueError(
                f"{path}: expected a video with at least 1 decodable frame. "
                f"Received: 0 frames (the container reports {info.frame_count})"
            )
        return self._sequence(people, info.fps, width, height, str(path))


#: backend name -> class
BACKENDS = {"mediapipe": MediaPipeHolisticBackend}


def get_backend(name: str = "mediapipe", **kwargs):
    """Build a pose backend by name (``"mediapipe"``), passing ``kwargs`` to its constructor.

    Example:
    >>> backend = get_backend("mediapipe", visibility_threshold=0.5)  # doctest: +SKIP
    """
    key = str(name).lower()
    if key not in BACKENDS:
        raise ValueError(f"Unknown pose backend; expected one of {sorted(BACKENDS)}. Received: {name!r}")
    return BACKENDS[key](**kwargs)


__all__ = [
    "BACKENDS",
    "BODY25_FROM_MEDIAPIPE",
    "MediaPipeHolisticBackend",
    "get_backend",
    "mediapipe_hand_to_openpose",
    "mediapipe_pose_hands",
    "mediapipe_pose_to_body25",
]
