"""The input rules of ``prepare``, ``predict`` and ``stream``: what a video and its pose must be.

One set of rules, applied by all three commands (``prepare`` lists a video that breaks
one in ``failures.csv``, ``predict`` gives it a ``failed`` line or exits 1, ``stream``
refuses it), each with its failure code (:data:`stadnet_keras.failures.FAILURE_REASONS`)
and a one-line message that names the video (and the frame and keypoint where one is at
fault) and ends ``Received: ...``:

====================  ===============================================================
code                  rule
====================  ===============================================================
``video_missing``     the file is there
``video_unreadable``  OpenCV opens it and at least one frame decodes
``fps_implausible``   the rate the container states lies in ``[1, 240]`` fps
                      (:data:`FPS_RANGE`); ``--fps`` of ``predict`` / ``stream``
                      replaces the stated rate (and must lie in the range itself); a
                      camera that states none runs at 30 fps
``video_truncated``   the frames the container lists decode, at most
                      :func:`count_tolerance` (2 frames or 5 %) fewer
``too_short``         at least ``min_frames`` (5, ``prepare.min_frames``) frames decode
``pose_confidence``   every keypoint's confidence lies in ``[0, 1]``
``pose_coordinates``  every found keypoint (confidence > 0) lies within the frame
                      enlarged by half its width and height on each side
                      (:data:`FRAME_MARGIN`), and at least half of them
                      (:data:`INSIDE_SHARE`) inside the frame itself
``no_person``         some keypoint is found in some frame (``keep_empty`` waives it)
====================  ===============================================================

Why these thresholds:

- **frame rate**: below 1 fps a dynamic gesture has no motion to speak of, and the
  velocities of ``x_dyn`` are scaled by the time step; above 240 fps (phones' slow-motion
  modes) the number is a time base rather than a rate (1000 is what browsers' recorded
  WebM states). FFmpeg reads an AVI whose header states no rate as 25 fps; the header is
  read instead (:func:`stadnet_keras.video.container_frame_rate`).
- **truncation**: the container's count equals the decodable frames exactly in every
  file measured (the 40 IsoGD sample AVIs, the 2 DGS MP4s, OpenCV's own AVI / MP4 / WebM /
  MKV); FFmpeg estimates the count from duration x rate for containers without a frame
  index, which can be off by a frame or two. A file cut to 90 % of its bytes loses 4 of 40
  frames and is refused; one cut within its last frame or two is not. An MP4 cut anywhere
  loses its index and does not open (``video_unreadable``).
- **coordinates**: OpenPose and MediaPipe give points inside the frame, MMPose within its
  person box; half a frame of margin on each side is generous to any of them and still
  catches coordinates scaled by a wrong factor (x 1e30, a pose for a larger video), and
  the share inside the frame catches negated or shifted coordinates.

Non-finite keypoints are refused when the pose is read
(:class:`~stadnet_keras.pose.keypoints.PoseSequence`; ``prepare`` lists them as ``pose_invalid``);
the checks here treat them as outside any range too.

Example:
>>> rules = InputRules(min_frames=5)
>>> info = rules.probe_video("clip.avi")                                   # doctest: +SKIP
>>> sequence = rules.check_pose(sequence, "clip.avi", info.width, info.height)  # doctest: +SKIP
>>> check_frame_count("clip.avi", decoded=3, listed=3)
Traceback (most recent call last):
...
stadnet_keras.failures.VideoFailure: clip.avi: 3 decodable frames, fewer than 5 (the minimum, prepare.min_frames). Received: 3 frames
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from stadnet_keras.config import PreparationConfig
from stadnet_keras.failures import VideoFailure
from stadnet_keras.video import VideoInfo, VideoSource

#: fewest frames a video must decode (``prepare.min_frames``' default)
MIN_FRAMES = PreparationConfig.min_frames
#: the plausible frame rates, fps (both ends included)
FPS_RANGE = (1.0, 240.0)
#: the rate of a camera that states none (or an implausible one)
CAMERA_FPS = 30.0
#: margin around the frame a found keypoint may lie in, as a fraction of its width / height on each side
FRAME_MARGIN = 0.5
#: the smallest share of the found keypoints that must lie inside the frame itself
INSIDE_SHARE = 0.5


def count_tolerance(listed: int) -> int:
    """Frames a video may decode fewer than its container lists: 2, or 5 % of a longer video.

    Example:
    >>> count_tolerance(40), count_tolerance(160)
    (2, 8)
    """
    return max(2, math.ceil(0.05 * int(listed)))


def check_frame_rate(stated, video, given=None, camera: bool = False) -> float:
    """The frame rate to use: ``given`` (``--fps``), else the rate the video states.

    Args:
        stated: the rate the container states (0: none).
        video: the video, for the message.
        given: the rate the user gave, which replaces the stated one.
        camera: a camera: one that states no plausible rate runs at :data:`CAMERA_FPS`.

    Raises:
        ValueError: ``given`` outside :data:`FPS_RANGE` (an option error).
        VideoFailure: ``fps_implausible``, a file stating no rate or one outside :data:`FPS_RANGE`.

    Example:
    >>> check_frame_rate(25.0, "a.avi"), check_frame_rate(0.0, "a.avi", given=12), check_frame_rate(0.0, "0", camera=True)
    (25.0, 12.0, 30.0)
    """
    low, high = FPS_RANGE
    if given is not None:
        given = float(given)
        if not (np.isfinite(given) and low <= given <= high):
            raise ValueError(f"--fps must be a frame rate in [{low:g}, {high:g}]. Received: {given:g}")
        return given
    stated = float(stated or 0.0)
    plausible = bool(np.isfinite(stated) and low <= stated <= high)
    if camera:
        return stated if plausible else CAMERA_FPS
    if not plausible:
        what = "states no frame rate" if stated == 0 or not np.isfinite(stated) else f"states {stated:g} fps"
        raise VideoFailure("fps_implausible", f"{video}: the video {what}, outside the plausible {low:g}-{high:g} fps; "
                                              f"give its true rate with --fps (predict, stream) or re-encode it. "
                                              f"Received: {stated:g} fps")
    return stated


def check_frame_count(video, decoded: int, listed: int | None, min_frames: int = MIN_FRAMES) -> int:
    """``decoded`` when the video decodes enough of the frames its container lists.

    Args:
        video: the video, for the message.
        decoded: frames that decode.
        listed: frames the container lists (``None`` or 0: it lists none, nothing to compare).
        min_frames: fewest frames.

    Raises:
        VideoFailure: ``video_unreadable`` (no frame), ``video_truncated`` (more than
            :func:`count_tolerance` frames short of the listed count), ``too_short``.

    Example:
    >>> check_frame_count("a.avi", 38, 40)
    38
    >>> check_frame_count("a.avi", 20, 40)
    Traceback (most recent call last):
    ...
    stadnet_keras.failures.VideoFailure: a.avi: only frames 0-19 of the 40 the container lists decode (the file is cut short or damaged; up to 2 missing frames are tolerated). Received: 20 decodable frames of 40
    """
    decoded, listed = int(decoded), int(listed or 0)
    if decoded < 1:
        raise VideoFailure("video_unreadable", f"{video}: no frame decodes (the container lists {listed}). "
                                               "Received: 0 decodable frames")
    if listed > 0 and decoded < listed - count_tolerance(listed):
        raise VideoFailure("video_truncated", f"{video}: only frames 0-{decoded - 1} of the {listed} the container lists "
                                              f"decode (the file is cut short or damaged; up to {count_tolerance(listed)} "
                                              f"missing frames are tolerated). Received: {decoded} decodable frames of {listed}")
    if decoded < int(min_frames):
        plural = "s" if decoded != 1 else ""
        raise VideoFailure("too_short", f"{video}: {decoded} decodable frame{plural}, fewer than {int(min_frames)} (the "
                                        f"minimum, prepare.min_frames). Received: {decoded} frame{plural}")
    return decoded


def _first(mask: np.ndarray) -> tuple[int, int]:
    frame, joint = np.argwhere(mask)[0][:2]
    return int(frame), int(joint)


def _earliest(masks: Mapping[str, np.ndarray]) -> tuple[str, int, int]:
    """``(field, frame, keypoint)`` of the earliest frame where any mask is set (fields in order)."""
    found = [(name, *_first(mask)) for name, mask in masks.items() if mask.any()]
    return min(found, key=lambda item: item[1])


def check_keypoints(keypoints: Mapping[str, np.ndarray], video, width: int, height: int, keep_empty: bool = False,
                    source=None) -> None:
    """Apply the pose rules (confidence, coordinates, someone there) to one video's keypoints.

    Args:
        keypoints: ``{field: (T, J, 3)}`` ``(x, y, confidence)`` in the video's pixels
            (e.g. :meth:`PoseSequence.keypoints() <stadnet_keras.pose.keypoints.PoseSequence.keypoints>`).
        video: the video, for the message.
        width, height: the video's frame size (0: unknown, the coordinates are not checked).
        keep_empty: a video without any keypoint passes.
        source: where the pose came from, named beside the video when it differs.

    Raises:
        VideoFailure: ``pose_confidence``, ``pose_coordinates`` or ``no_person``.
    """
    of_pose = f" of the pose {source}" if source is not None and str(source) != str(video) else ""
    arrays = {name: np.asarray(value, np.float64) for name, value in keypoints.items()}
    frames = max((array.shape[0] for array in arrays.values()), default=0)
    confidences = {name: array[..., 2] for name, array in arrays.items()}
    bad = {name: ~((value >= 0) & (value <= 1)) for name, value in confidences.items()}
    if any(mask.any() for mask in bad.values()):
        name, frame, joint = _earliest(bad)
        value = confidences[name][frame, joint]
        count = int(sum(mask.sum() for mask in bad.values()))
        raise VideoFailure("pose_confidence", f"{video}: frame {frame}, {name} keypoint {joint}{of_pose} has confidence {value:.4g}, "
                                              f"outside [0, 1] ({count} keypoint value(s) are). Received: confidence {value:.4g}")
    found = {name: value > 0 for name, value in confidences.items()}
    total = int(sum(mask.sum() for mask in found.values()))
    if width > 0 and height > 0 and total:
        size = f"{int(width)}x{int(height)}"
        x = {name: array[..., 0] for name, array in arrays.items()}
        y = {name: array[..., 1] for name, array in arrays.items()}
        margin_x, margin_y = FRAME_MARGIN * width, FRAME_MARGIN * height
        beyond = {name: found[name] & ~((x[name] >= -margin_x) & (x[name] <= width + margin_x)
                                        & (y[name] >= -margin_y) & (y[name] <= height + margin_y)) for name in arrays}
        inside = {name: found[name] & (x[name] >= 0) & (x[name] < width) & (y[name] >= 0) & (y[name] < height)
                  for name in arrays}
        inside_count = int(sum(mask.sum() for mask in inside.values()))
        if any(mask.any() for mask in beyond.values()):
            name, frame, joint = _earliest(beyond)
            point = f"({x[name][frame, joint]:.4g}, {y[name][frame, joint]:.4g})"
            count = int(sum(mask.sum() for mask in beyond.values()))
            raise VideoFailure("pose_coordinates", f"{video}: frame {frame}, {name} keypoint {joint}{of_pose} at {point} lies outside "
                                                   f"the {size} frame by more than half its size ({count} of {total} found "
                                                   f"keypoints do; a pose for another video?). Received: {point}")
        if inside_count < INSIDE_SHARE * total:
            outside = {name: found[name] & ~inside[name] for name in arrays}
            name, frame, joint = _earliest(outside)
            point = f"({x[name][frame, joint]:.4g}, {y[name][frame, joint]:.4g})"
            raise VideoFailure("pose_coordinates", f"{video}: only {inside_count} of {total} found keypoints{of_pose} lie inside the "
                                                   f"{size} frame, fewer than half (negated or shifted coordinates, a pose "
                                                   f"for another video?); the first outside: frame {frame}, {name} keypoint "
                                                   f"{joint} at {point}. Received: {inside_count / total:.0%} inside")
    if not total and not keep_empty:
        raise VideoFailure("no_person", f"{video}: no person found in any of {frames} frames{of_pose} (no keypoint: empty `people`, "
                                        "no keypoints, or nobody detected; prepare --keep-empty keeps such videos). "
                                        f"Received: {frames} frames without a keypoint")


def has_person(sequence) -> bool:
    """Whether any keypoint of ``sequence`` (body or hands) is found in any frame."""
    return any(bool((np.asarray(value)[..., 2] > 0).any()) for value in sequence.keypoints().values())


@dataclasses.dataclass(frozen=True)
class InputRules:
    """The rules' settings for one command, and the calls that apply them.

    Args:
        min_frames: fewest frames (``too_short``).
        fps: the frame rate the user gave (``--fps``): replaces the rate the video states.
        keep_empty: a video without any keypoint passes (``prepare --keep-empty``).

    Example:
    >>> InputRules(fps=300)
    Traceback (most recent call last):
    ...
    ValueError: --fps must be a frame rate in [1, 240]. Received: 300
    """

    min_frames: int = MIN_FRAMES
    fps: float | None = None
    keep_empty: bool = False

    def __post_init__(self):
        if int(self.min_frames) < 1:
            raise ValueError(f"min_frames must be at least 1. Received: {self.min_frames}")
        if self.fps is not None:
            object.__setattr__(self, "fps", check_frame_rate(None, None, given=self.fps))

    @staticmethod
    def _open(path) -> VideoSource:
        if not Path(path).is_file():
            raise VideoFailure("video_missing", f"{path}: video file not found. Received: a path that is not a file")
        try:
            return VideoSource(path)
        except ValueError as error:
            raise VideoFailure("video_unreadable", str(error)) from None

    def read_video(self, path) -> tuple[np.ndarray, VideoInfo]:
        """Decode a whole video under the rules (``prepare``).

        Returns:
            ``(frames (T, H, W, 3) uint8 RGB, info)``: ``info.fps`` the rate to use,
            ``info.frame_count`` the frames decoded.

        Raises:
            VideoFailure: ``video_missing``, ``video_unreadable``, ``fps_implausible``,
                ``video_truncated``, ``too_short``.
        """
        with self._open(path) as video:
            fps = check_frame_rate(video.reported_fps, path, self.fps)
            frames = list(video.frames())
        check_frame_count(path, len(frames), video.frame_count, self.min_frames)
        array = np.stack(frames)
        return array, dataclasses.replace(video.info(), path=str(path), fps=fps, frame_count=len(frames),
                                          width=array.shape[2], height=array.shape[1])

    def probe_video(self, path) -> VideoInfo:
        """Check a video under the rules without keeping its frames (``predict``, ``stream``): one pass of ``grab``.

        Returns:
            Its :class:`~stadnet_keras.video.VideoInfo`: ``fps`` the rate to use,
            ``frame_count`` the frames that decode.

        Raises:
            VideoFailure: as :meth:`read_video`.
        """
        with self._open(path) as video:
            fps = check_frame_rate(video.reported_fps, path, self.fps)
            decoded = video.count_frames()
        check_frame_count(path, decoded, video.frame_count, self.min_frames)
        return dataclasses.replace(video.info(), path=str(path), fps=fps, frame_count=decoded)

    def source_rate(self, source: VideoSource) -> float:
        """The frame rate of an open stream source: a camera's (``--fps``, else its own, else 30), a file's after
        :meth:`probe_video` (which reads it once more)."""
        if source.is_camera:
            return check_frame_rate(source.reported_fps, source.name, self.fps, camera=True)
        return self.probe_video(source.name).fps

    def check_pose(self, sequence, video, width: int, height: int):
        """``sequence`` (a :class:`~stadnet_keras.pose.keypoints.PoseSequence`) when it passes the pose rules
        (:func:`check_keypoints`) for a ``width x height`` video."""
        check_keypoints(sequence.keypoints(), video, width, height, keep_empty=self.keep_empty, source=sequence.source)
        return sequence

    def check_keypoint_frames(self, frames: Sequence[Mapping[str, np.ndarray]], video, width: int, height: int,
                              source=None) -> list:
        """``frames`` (one ``{field: (J, 3)}`` per frame, as a stream is fed) when they pass the pose rules."""
        frames = list(frames)
        if frames:
            stacked = {name: np.stack([np.asarray(frame[name]) for frame in frames]) for name in frames[0]}
            check_keypoints(stacked, video, width, height, keep_empty=self.keep_empty, source=source)
        return frames


__all__ = ["CAMERA_FPS", "FPS_RANGE", "FRAME_MARGIN", "INSIDE_SHARE", "InputRules", "MIN_FRAMES", "check_frame_count",
           "check_frame_rate", "check_keypoints", "count_tolerance", "has_person"]
