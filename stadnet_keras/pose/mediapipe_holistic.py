"""MediaPipe Holistic as a pose backend: RGB images -> OpenPose BODY_25 body + 21-point hands.

:class:`MediaPipeHolisticBackend` follows :class:`~stadnet_keras.pose.backends.PoseBackend`:

- :meth:`~MediaPipeHolisticBackend.track`: Holistic in video mode (landmark tracking
  between calls) on an image: the one person it follows, body and hands;
- :meth:`~MediaPipeHolisticBackend.detect`: MediaPipe Pose in static-image mode: the
  person its detector finds first in a still image (no state), with an outline of its
  upper body for the person's box;
- :meth:`~MediaPipeHolisticBackend.detect_hands`: MediaPipe Hands in static-image mode
  (palm detector + hand landmarks, both in the wheel): every hand in a still image,
  with or without a body around it (photos where Holistic, which looks for hands
  only around a body's wrists, misses them).

Landmarks are mapped by :mod:`.mediapipe_landmarks` (pixels, visibility as confidence,
Neck and MidHip as midpoints). Whom to follow when several people are in view is not
this module's business: :func:`~stadnet_keras.pose.backends.get_backend` wraps the
backend in :class:`~stadnet_keras.pose.person_lock.PersonLock`, which chooses the person
(with :meth:`detect`) and runs :meth:`track` on a region around them.

Only ``model_complexity=1`` works out of the box: its pose model ships inside the
``mediapipe`` wheel, while complexity 0 and 2 make MediaPipe download a model at run
time, which this package never does (they work if that model file is already there).

No Keras import in this module. Importing ``mediapipe`` itself imports TensorFlow when
it is installed (MediaPipe's optional ``tensorflow`` dependency probe), so it is
imported lazily, only when a backend is built.

Reference:
    Lugaresi et al., *MediaPipe: A Framework for Building Perception Pipelines*, 2019.
"""

from __future__ import annotations

import weakref
from pathlib import Path

import numpy as np

from stadnet_keras.pose.keypoints import NUM_HAND_JOINTS, check_frame, inside_frame
from stadnet_keras.pose.mediapipe_landmarks import (
    NUM_MEDIAPIPE_POSE_LANDMARKS,
    holistic_result_person,
    landmark_array,
    mediapipe_hand_to_openpose,
    mediapipe_pose_hands,
    mediapipe_pose_to_body25,
)

#: MediaPipe Pose landmarks of the upper body and hands (nose .. right thumb) and hips: a person's outline.
_OUTLINE_LANDMARKS = np.arange(25)

#: Pose landmark model file per ``model_complexity`` (relative to the mediapipe package).
_POSE_MODEL_FILES = {
    0: "modules/pose_landmark/pose_landmark_lite.tflite",
    1: "modules/pose_landmark/pose_landmark_full.tflite",
    2: "modules/pose_landmark/pose_landmark_heavy.tflite",
}
#: The hand model files MediaPipe Hands (``model_complexity=1``) loads; both ship inside the wheel.
_HANDS_MODEL_FILES = ("modules/palm_detection/palm_detection_full.tflite", "modules/hand_landmark/hand_landmark_full.tflite")
#: MediaPipe Hands' handedness assumes a mirrored (selfie) image: its label -> the person's own side.
_HANDEDNESS_SIDE = {"Left": "right", "Right": "left"}


def _import_mediapipe():
    try:
        import mediapipe
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError(
            "The MediaPipe pose backend needs the `mediapipe` package: "
            "pip install 'stadnet-keras[mediapipe]' (mediapipe==0.10.21). "
            f"Import failed with: {error}"
        ) from error
    return mediapipe


class MediaPipeHolisticBackend:
    """MediaPipe Holistic as an OpenPose-compatible pose backend (one person per image).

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

    Example:
    >>> from stadnet_keras.pose.backends import get_backend
    >>> with get_backend("mediapipe", person="left") as extractor:  # doctest: +SKIP
    ...     sequence = extractor.extract_video("clip.mp4")          # this backend inside a PersonLock
    >>> with MediaPipeHolisticBackend() as backend:                   # doctest: +SKIP
    ...     person = backend.track(rgb)                               # Holistic on the whole image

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
        mediapipe = _import_mediapipe()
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
        self._mediapipe = mediapipe
        self._holistic = mediapipe.solutions.holistic.Holistic(
            static_image_mode=self.static_image_mode,
            model_complexity=self.model_complexity,
            smooth_landmarks=self.smooth_landmarks,
            enable_segmentation=False,
            refine_face_landmarks=False,
            min_detection_confidence=self.min_detection_confidence,
            min_tracking_confidence=self.min_tracking_confidence,
        )
        self._fresh = True
        self._pose = None  # the still-image Pose model of detect(), built on first use
        self._hands = None  # the still-image Hands model of detect_hands(), built on first use
        # An open MediaPipe graph makes the interpreter hang at exit: close it when this
        # object is collected or, at the latest, when the interpreter exits.
        self._finalizers = [weakref.finalize(self, self._holistic.close)]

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
        }

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Release the MediaPipe graphs (idempotent)."""
        self._holistic = self._pose = self._hands = None
        for finalizer in self._finalizers:
            finalizer()

    def __enter__(self) -> "MediaPipeHolisticBackend":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._holistic is None:
            raise ValueError("this MediaPipeHolisticBackend is closed. Received: a call after close()")

    def reset(self) -> None:
        """Forget the tracking state (a new video, or a new region); cheap, keeps the models loaded."""
        self._check_open()
        if not self._fresh:
            self._holistic.reset()
            self._fresh = True

    # ------------------------------------------------------------------ the PoseBackend protocol
    def holistic_results(self, rgb, index: int | None = None):
        """MediaPipe's own Holistic output for one RGB image, before any mapping (images in temporal order).

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            index: frame number, only used in error messages.

        Returns:
            MediaPipe's result: ``pose_landmarks``, ``left_hand_landmarks``,
            ``right_hand_landmarks`` (normalised landmark lists, or ``None``), ...;
            :func:`stadnet_keras.pose.landmarks_json.record_mediapipe_json` saves them.
        """
        self._check_open()
        results = self._holistic.process(check_frame(rgb, index))
        self._fresh = False
        return results

    def track(self, image) -> dict[str, np.ndarray]:
        """Keypoints of the person Holistic follows in ``image`` (video mode: images in temporal order).

        Args:
            image: ``(H, W, 3)`` uint8 RGB image (a frame, or a region of one).

        Returns:
            ``{"body": (25, 3), "hand_left": (21, 3), "hand_right": (21, 3),
            "pose_hand_left": (4, 3), "pose_hand_right": (4, 3)}`` float32 in pixels of
            ``image``; all missing when nobody is detected.
        """
        image = check_frame(image)
        height, width = image.shape[:2]
        return holistic_result_person(self.holistic_results(image), width, height, self.visibility_threshold,
                                      self.hand_confidence)

    def detect(self, image) -> dict[str, np.ndarray] | None:
        """The person MediaPipe Pose (static-image mode) finds in ``image``, or ``None``.

        Args:
            image: ``(H, W, 3)`` uint8 RGB image.

        Returns:
            ``{"body": (25, 3), "pose_hand_left": (4, 3), "pose_hand_right": (4, 3),
            "outline": (25, 3)}`` float32 in pixels of ``image``; ``outline`` holds the
            pose landmarks of the upper body, hands and hips whatever their visibility
            (confidence 1; those outside the image missing), whose box is the person's.
        """
        self._check_open()
        if self._pose is None:
            self._pose = self._mediapipe.solutions.pose.Pose(
                static_image_mode=True,
                model_complexity=self.model_complexity,
                smooth_landmarks=False,
                enable_segmentation=False,
                min_detection_confidence=self.min_detection_confidence,
            )
            self._finalizers.append(weakref.finalize(self, self._pose.close))
        image = check_frame(image)
        height, width = image.shape[:2]
        landmarks = landmark_array(self._pose.process(image).pose_landmarks, NUM_MEDIAPIPE_POSE_LANDMARKS)
        if landmarks is None:
            return None
        person = {"body": mediapipe_pose_to_body25(landmarks, width, height, self.visibility_threshold)}
        person.update(mediapipe_pose_hands(landmarks, width, height, self.visibility_threshold))
        outline = landmarks[_OUTLINE_LANDMARKS].copy()  # every upper-body landmark, however visible
        outline[:, 0] *= width
        outline[:, 1] *= height
        outline[:, 2] = 1.0
        outline[~inside_frame(outline, width, height)] = 0.0
        person["outline"] = outline
        return person

    def detect_hands(self, image, max_hands: int = 2) -> list[dict]:
        """Every hand MediaPipe Hands (static-image mode) finds in ``image``, body or not.

        MediaPipe Hands runs its palm detector on the whole image, then its hand
        landmark model (``model_complexity=1``: ``palm_detection_full`` and
        ``hand_landmark_full``, both inside the wheel; nothing is downloaded).

        Args:
            image: ``(H, W, 3)`` uint8 RGB image.
            max_hands: most hands returned.

        Returns:
            One dict per hand, most confident first: ``{"hand": (21, 3) float32 pixels
            (confidence ``hand_confidence``, points outside the image missing),
            "side": "left" | "right"`` (the person's own side: MediaPipe's handedness
            label assumes a mirrored image and is swapped back), ``"score":`` the
            handedness score ``}``; empty when there is none.
        """
        self._check_open()
        if self._hands is None:
            root = Path(self._mediapipe.__file__).parent
            missing = [name for name in _HANDS_MODEL_FILES if not (root / name).exists()]
            if missing:
                raise ValueError(f"MediaPipe Hands needs {', '.join(missing)}, which the installed mediapipe wheel "
                                 f"lacks (this package never downloads). Received: mediapipe in {root}")
            self._hands = self._mediapipe.solutions.hands.Hands(
                static_image_mode=True, max_num_hands=int(max_hands), model_complexity=1,
                min_detection_confidence=self.min_detection_confidence,
            )
            self._finalizers.append(weakref.finalize(self, self._hands.close))
        image = check_frame(image)
        height, width = image.shape[:2]
        results = self._hands.process(image)
        hands = []
        for landmarks, handedness in zip(results.multi_hand_landmarks or (), results.multi_handedness or ()):
            label = handedness.classification[0]
            points = mediapipe_hand_to_openpose(landmark_array(landmarks, NUM_HAND_JOINTS), width, height,
                                                self.hand_confidence)
            hands.append({"hand": points, "side": _HANDEDNESS_SIDE.get(label.label, "left"), "score": float(label.score)})
        return sorted(hands, key=lambda hand: -hand["score"])[: int(max_hands)]


__all__ = ["MediaPipeHolisticBackend"]
