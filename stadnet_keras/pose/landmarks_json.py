"""MediaPipe Holistic landmark lists saved as JSON: writing (from a real backend run) and reading.

MediaPipe has no file format of its own; what people save is its result messages turned
into JSON by protobuf (``google.protobuf.json_format.MessageToDict``). One file per
video, written by :func:`record_mediapipe_json` / :func:`write_mediapipe_json`::

    {"format": "mediapipe-holistic-landmarks", "mediapipe": "0.10.21",
     "width": 320, "height": 240, "fps": 10.0,
     "frames": [{"frame": 0,
                 "pose_landmarks": {"landmark": [{"x": 0.51, "y": 0.33, "z": -0.62, "visibility": 0.99}, ...]},
                 "left_hand_landmarks": {"landmark": [{"x": ..., "y": ..., "z": ...}, ...]},
                 "right_hand_landmarks": null}, ...]}

``x``, ``y`` are MediaPipe's normalised coordinates (fractions of the frame width and
height); ``z`` is ignored. The reader also takes a bare list of such frames (the frame size
must then be given), a landmark list as a plain list of landmark dicts (the MediaPipe
Tasks style) or as a one-person list of them, and frames that leave a key out (that part
was not detected).

Mapping to :class:`~stadnet_keras.pose.keypoints.PoseSequence` (the same functions as the
MediaPipe backend, :mod:`stadnet_keras.pose.mediapipe_landmarks`, so a file read back
equals what the backend computes from the same results):

======================================  =============================================
MediaPipe                               PoseSequence
======================================  =============================================
``pose_landmarks`` 0 nose               ``body`` 0 Nose
11 / 12 left / right shoulder           5 LShoulder / 2 RShoulder
13 / 14 left / right elbow              6 LElbow / 3 RElbow
15 / 16 left / right wrist              7 LWrist / 4 RWrist
2, 5, 7, 8 eyes and ears                16 LEye, 15 REye, 18 LEar, 17 REar
23-32 hips, knees, ankles, heels, feet  12, 9, 13, 10, 14, 11, 21, 24, 19, 22
midpoint of 11 and 12 / of 23 and 24    1 Neck / 8 MidHip (confidence: the lower one)
15, 17, 19, 21 (16, 18, 20, 22)         ``pose_hand_left`` (``_right``): wrist, pinky,
                                        index, thumb
``left_hand_landmarks`` 0-20            ``hand_left`` 0-20 (same order as OpenPose)
``right_hand_landmarks`` 0-20           ``hand_right`` 0-20
======================================  =============================================

Pixel coordinates are ``x * width``, ``y * height``; a body landmark's confidence is its
``visibility`` (1 when the file has none), and it is missing below
``visibility_threshold`` (0.3, the backend's default) or outside the frame; every point
of a detected hand gets ``hand_confidence`` (Holistic scores hands as a whole). MediaPipe
``left`` is the person's own left, as OpenPose's: no swap.

No Keras import in this module.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stadnet_keras.io import atomic_write_json, read_json
from stadnet_keras.pose.keypoints import NUM_HAND_JOINTS, PoseSequence
from stadnet_keras.pose.mediapipe_landmarks import NUM_MEDIAPIPE_POSE_LANDMARKS, holistic_person
from stadnet_keras.pose.people import sequence_from_people

#: Value of the ``format`` key written by :func:`write_mediapipe_json`.
FORMAT_NAME = "mediapipe-holistic-landmarks"
#: The landmark lists of a Holistic result that are read (face landmarks are not used).
LANDMARK_KEYS = ("pose_landmarks", "left_hand_landmarks", "right_hand_landmarks")


# --------------------------------------------------------------------------- writing
def landmark_list_to_json(landmarks) -> dict | None:
    """A MediaPipe ``NormalizedLandmarkList`` as protobuf's JSON mapping (``None`` stays ``None``)."""
    if landmarks is None:
        return None
    from google.protobuf.json_format import MessageToDict

    return MessageToDict(landmarks)


def holistic_frame_to_json(results, frame: int) -> dict:
    """One Holistic result (the backend's :meth:`holistic_results`) as a JSON-ready frame dict."""
    document = {"frame": int(frame)}
    for key in LANDMARK_KEYS:
        document[key] = landmark_list_to_json(getattr(results, key, None))
    return document


def write_mediapipe_json(path, frames: list[dict], width: int, height: int, fps: float, metadata: dict | None = None) -> Path:
    """Write a landmark JSON file (the module docstring's layout) atomically.

    Args:
        path: the ``.json`` file.
        frames: one dict per frame (:func:`holistic_frame_to_json`).
        width: frame width in pixels of the video.
        height: frame height in pixels.
        fps: its frame rate.
        metadata: more top-level keys (e.g. the backend settings).

    Returns:
        ``path``.
    """
    document = {"format": FORMAT_NAME, **(metadata or {}), "width": int(width), "height": int(height),
                "fps": float(fps), "frames": list(frames)}
    return atomic_write_json(path, document, indent=None)


def record_mediapipe_json(video, path, backend=None, max_frames: int | None = None) -> Path:
    """Run the MediaPipe backend over a video and save its raw landmark lists as JSON.

    Args:
        video: any video OpenCV reads.
        path: the ``.json`` file to write.
        backend: a :class:`~stadnet_keras.pose.mediapipe_holistic.MediaPipeHolisticBackend`
            (its tracking state is reset first); ``None`` builds one with the defaults.
            The file holds Holistic's results on the whole frame (what
            ``get_backend("mediapipe", person=None)`` computes; no person lock).
        max_frames: stop after this many frames.

    Returns:
        ``path``.

    Example:
    >>> record_mediapipe_json("clip.avi", "clip.landmarks.json")  # doctest: +SKIP
    """
    from stadnet_keras.pose.mediapipe_holistic import MediaPipeHolisticBackend
    from stadnet_keras.video import iter_frames, video_info

    info = video_info(video)
    owned = backend is None
    backend = MediaPipeHolisticBackend() if owned else backend
    try:
        backend.reset()
        frames, size = [], None
        for index, rgb in enumerate(iter_frames(video, max_frames=max_frames)):
            size = size or rgb.shape[:2]
            frames.append(holistic_frame_to_json(backend.holistic_results(rgb, index), index))
        if not frames:
            raise ValueError(f"{video}: expected a video with at least 1 decodable frame. Received: 0 frames")
        import mediapipe

        metadata = {"mediapipe": mediapipe.__version__, "video": str(video), "backend": backend.get_config()}
        return write_mediapipe_json(path, frames, size[1], size[0], info.fps, metadata)
    finally:
        if owned:
            backend.close()


# --------------------------------------------------------------------------- reading
def _landmarks(value, count: int, where: str, default_visibility: float) -> np.ndarray | None:
    if value is None:
        return None
    if isinstance(value, dict):
        if "landmark" not in value:
            raise ValueError(f"{where}: expected {{'landmark': [...]}} or a list of landmarks. Received: keys {sorted(value)[:5]}")
        value = value["landmark"]
    if isinstance(value, list) and value and isinstance(value[0], list):
        if len(value) > 1:
            raise ValueError(f"{where}: one person per frame is read; this frame lists {len(value)}. Received: {len(value)} people")
        value = value[0]
    if not isinstance(value, list):
        raise ValueError(f"{where}: landmarks must be a list. Received: {type(value).__name__}")
    if len(value) == 0:
        return None
    if len(value) != count:
        raise ValueError(f"{where}: expected {count} landmarks. Received: {len(value)}")
    try:
        array = np.array(
            [(float(point["x"]), float(point["y"]), float(point.get("visibility", default_visibility))) for point in value],
            dtype=np.float32,
        )
    except (KeyError, TypeError, ValueError, AttributeError):
        raise ValueError(f"{where}: every landmark needs numeric `x` and `y`. Received: {str(value[0])[:60]}") from None
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{where}: landmarks must be finite numbers. Received: NaN or inf")
    return array


def read_mediapipe_json(
    path,
    fps: float | None = None,
    width: int = 0,
    height: int = 0,
    visibility_threshold: float = 0.3,
    hand_confidence: float = 1.0,
) -> PoseSequence:
    """Read a MediaPipe Holistic landmark JSON file into a :class:`PoseSequence`.

    Args:
        path: the ``.json`` file (the module docstring's layout).
        fps: frame rate; ``None`` takes the file's (30 when it has none).
        width: frame width in pixels; 0 takes the file's. The landmarks are normalised,
            so the video's own size is the right one when the file has none.
        height: frame height in pixels; 0 takes the file's.
        visibility_threshold: body landmarks with lower visibility are missing.
        hand_confidence: confidence of every point of a detected hand.

    Returns:
        The sequence, one frame per entry of ``frames``.

    Example:
    >>> sequence = read_mediapipe_json("clip.landmarks.json")  # doctest: +SKIP
    """
    path = Path(path)
    document = read_json(path, "MediaPipe landmark JSON file")
    if isinstance(document, dict):
        if not isinstance(document.get("frames"), list):
            raise ValueError(f"{path}: expected an object with a `frames` list (or a list of frames). Received: keys {sorted(document)[:6]}")
        frames = document["frames"]
        width = int(width or document.get("width") or 0)
        height = int(height or document.get("height") or 0)
        fps = float(fps or document.get("fps") or 30.0)
    elif isinstance(document, list):
        frames, fps = document, float(fps or 30.0)
    else:
        raise ValueError(f"{path}: expected a JSON object or list of frames. Received: {type(document).__name__}")
    if width <= 0 or height <= 0:
        raise ValueError(
            f"{path}: MediaPipe landmarks are normalised, so the frame size is needed (give width and height, "
            f"or store them in the file). Received: width={width}, height={height}"
        )
    people = []
    for number, frame in enumerate(frames):
        where = f"{path}: frame {number}"
        if not isinstance(frame, dict):
            raise ValueError(f"{where}: expected an object with landmark lists. Received: {type(frame).__name__}")
        pose = _landmarks(frame.get("pose_landmarks"), NUM_MEDIAPIPE_POSE_LANDMARKS, f"{where} pose_landmarks", 1.0)
        hands = [_landmarks(frame.get(f"{side}_hand_landmarks"), NUM_HAND_JOINTS, f"{where} {side}_hand_landmarks", 1.0)
                 for side in ("left", "right")]
        if pose is None and hands[0] is None and hands[1] is None:
            people.append([])
        else:
            people.append([holistic_person(pose, hands[0], hands[1], width, height, visibility_threshold, hand_confidence)])
    return sequence_from_people(people, fps=fps, width=width, height=height, source=str(path))


__all__ = [
    "FORMAT_NAME",
    "holistic_frame_to_json",
    "read_mediapipe_json",
    "record_mediapipe_json",
    "write_mediapipe_json",
]
