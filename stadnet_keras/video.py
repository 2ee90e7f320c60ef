"""Video decoding (files and cameras) and writing with OpenCV (no Keras import).

Frames are ``uint8`` RGB arrays of shape ``(H, W, 3)``; a whole video is ``(T, H, W, 3)``.
Every error names the file and, where it applies, the frame. A file or a camera is
opened and read through :class:`VideoSource` (:func:`iter_frames` and :func:`video_info`
use it), frames are written through :class:`VideoWriter`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from pathlib import Path
from typing import Iterator

import numpy as np
from stadnet_keras.io import publish, temporary_beside


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    """What OpenCV reports about a video file before decoding it."""

    path: str
    fps: float
    width: int
    height: int
    frame_count: int


def _cv2():
    import cv2

    return cv2


@contextlib.contextmanager
def _opencv_log_silenced():
    """Silence OpenCV's own log for the block (a camera that cannot open prints several lines)."""
    cv2 = _cv2()
    previous = cv2.setLogLevel(0)  # 0 = silent; returns the previous level
    try:
        yield
    finally:
        cv2.setLogLevel(previous)


def open_capture(source, allow_camera: bool = False):
    """``(capture, is_camera, name)``: an opened ``cv2.VideoCapture`` of a video file or a camera.

    Args:
        source: a video file, or (with ``allow_camera``) a camera index such as ``0``.
        allow_camera: a source made of digits is a camera index (OpenCV's own log is
            silenced while it opens: a missing camera prints several lines).

    Raises:
        ValueError: a missing file, or a file / camera OpenCV cannot open (one line).
    """
    cv2 = _cv2()
    text = str(source).strip() if allow_camera else str(source)
    is_camera = allow_camera and text.isdigit()
    hint = " (give a camera index like 0, or a video file)" if allow_camera else ""
    if not is_camera and not os.path.exists(text):
        raise ValueError(f"{text}: video file not found{hint}. Received: a path that does not exist")
    with _opencv_log_silenced() if allow_camera else contextlib.nullcontext():
        capture = cv2.VideoCapture(int(text)) if is_camera else cv2.VideoCapture(text)
        opened = capture.isOpened()
    if not opened:
        capture.release()
        if is_camera:
            raise ValueError(f"camera {text}: OpenCV cannot open this camera index. "
                             "Received: a camera index that cannot be opened")
        raise ValueError(f"{text}: OpenCV cannot open this video. Received: an unreadable or unsupported file")
    return capture, is_camera, (f"camera {text}" if is_camera else text)


class VideoSource:
    """A video file or a camera, read one RGB frame at a time (the one way the package opens either).

    Args:
        source: a video file, or (with ``allow_camera``) a camera index such as ``0``.
        allow_camera: accept camera indices (``stadnet stream --source 0``).
        default_fps: the frame rate when the source reports none (or an implausible one).

    Attributes:
        is_camera, name: whether it is a camera; ``"camera 0"`` or the file's path.
        fps, width, height: as OpenCV reports them (``fps``: ``default_fps`` when unknown).
        frame_count: the container's frame count (``None`` when it reports none, a camera).

    Example:
    >>> with VideoSource("clip.avi") as video:   # doctest: +SKIP
    ...     first = video.first_frame()
    ...     for rgb in video.frames(max_frames=100):   # starts with `first`
    ...         ...
    """

    def __init__(self, source, allow_camera: bool = False, default_fps: float = 30.0):
        cv2 = _cv2()
        self.capture, self.is_camera, self.name = open_capture(source, allow_camera)
        fps = float(self.capture.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if np.isfinite(fps) and 0 < fps <= 1000 else float(default_fps)
        self.width = int(self.capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self.capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self._reported_count = int(self.capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.frame_count = self._reported_count if self._reported_count > 0 and not self.is_camera else None
        self._first = None

    def info(self) -> VideoInfo:
        """The :class:`VideoInfo` of the source (the frame count as the container reports it)."""
        return VideoInfo(path=self.name, fps=self.fps, width=self.width, height=self.height,
                         frame_count=self._reported_count)

    def expected_frames(self, max_frames: int | None = None) -> int | None:
        """Frames :meth:`frames` will give: the frame count capped by ``max_frames`` (``None`` when unknown)."""
        if self.frame_count is None:
            return max_frames
        return min(self.frame_count, max_frames) if max_frames else self.frame_count

    def read(self) -> np.ndarray | None:
        """The next RGB frame, or None at the end."""
        if self._first is not None:
            frame, self._first = self._first, None
            return frame
        cv2 = _cv2()
        ok, frame = self.capture.read()
        return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB) if ok else None

    def first_frame(self) -> np.ndarray:
        """The first frame, read now and given again as the first of :meth:`frames` / :meth:`read`.

        Raises:
            ValueError: the source gives no frame at all.
        """
        if self._first is None:
            frame = self.read()
            if frame is None:
                raise ValueError(f"{self.name}: no frame could be read. Received: an empty stream")
            self._first = frame
        return self._first

    def frames(self, max_frames: int | None = None) -> Iterator[np.ndarray]:
        """Yield the RGB frames one at a time (constant memory), at most ``max_frames``."""
        count = 0
        while max_frames is None or count < max_frames:
            frame = self.read()
            if frame is None:
                return
            count += 1
            yield frame

    def close(self) -> None:
        """Release the capture (idempotent)."""
        self.capture.release()

    def __enter__(self) -> "VideoSource":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def video_info(path, default_fps: float = 30.0) -> VideoInfo:
    """Frame rate, size and (container-reported) frame count of a video file."""
    with VideoSource(path, default_fps=default_fps) as video:
        return video.info()


def iter_frames(path, max_frames: int | None = None) -> Iterator[np.ndarray]:
    """Yield the RGB frames of a video file one at a time (constant memory)."""
    with VideoSource(path) as video:
        yield from video.frames(max_frames)


def read_video(path, max_frames: int | None = None, min_frames: int = 1) -> tuple[np.ndarray, VideoInfo]:
    """Decode a whole video.

    Args:
        path: any file OpenCV reads.
        max_frames: stop after this many frames.
        min_frames: fewer decoded frames than this is an error.

    Returns:
        ``(frames, info)``: ``frames`` is ``(T, H, W, 3)`` uint8 RGB; ``info.frame_count``
        is the number actually decoded.
    """
    info = video_info(path)
    frames = list(iter_frames(path, max_frames=max_frames))
    if len(frames) < min_frames:
        raise ValueError(
            f"{path}: expected a video with at least {min_frames} frame(s). Received: {len(frames)} decodable frames"
        )
    array = np.stack(frames)
    return array, dataclasses.replace(info, frame_count=len(frames), height=array.shape[1], width=array.shape[2])


def read_image(path) -> tuple[np.ndarray, np.ndarray | None]:
    """Decode a still image (any format OpenCV reads) as RGB, with its alpha channel when it has one.

    Args:
        path: the image file.

    Returns:
        ``(rgb (H, W, 3) uint8, alpha (H, W) uint8 or None)``; grey images are made RGB.

    Raises:
        ValueError: a missing, empty or unreadable file (one line naming it).

    Example:
    >>> rgb, alpha = read_image("hand_photos/fist/0.png")  # doctest: +SKIP
    """
    cv2 = _cv2()
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise ValueError(f"{path}: could not read the image. Received: a missing, unreadable or empty file")
    if raw.ndim == 2:
        raw = cv2.cvtColor(raw, cv2.COLOR_GRAY2BGR)
    alpha = raw[:, :, 3] if raw.shape[2] == 4 else None
    return np.ascontiguousarray(cv2.cvtColor(raw[:, :, :3], cv2.COLOR_BGR2RGB)), alpha


#: container suffix -> OpenCV fourcc.  ``.webm`` (VP9) is what current browsers play and
#: what the ``opencv-contrib-python`` wheel encodes (its FFmpeg has no H.264 encoder);
#: ``.mp4``/``.mov`` get MPEG-4 Part 2 (``mp4v``), which desktop players open but Chrome
#: and Firefox do not; ``.avi``/``.mkv`` get Motion-JPEG.
FOURCC = {"webm": "VP90", "mp4": "mp4v", "mov": "mp4v", "avi": "MJPG", "mkv": "MJPG"}

#: the suffix overlays are written with unless the user names another one
BROWSER_SUFFIX = ".webm"


@contextlib.contextmanager
def _stderr_silenced():
    """Send file descriptor 2 to /dev/null for the block (C libraries print there directly)."""
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class VideoWriter:
    """Write RGB frames to a video file frame by frame, published atomically on close.

    The frames go to a hidden temporary file beside ``path``; :meth:`close` renames it to
    ``path`` (with the usual file mode), so a reader never sees half a video and an
    interrupted run leaves the previous file untouched.  The suffix picks the codec
    (:data:`FOURCC`).

    Args:
        path: output file; ``.webm`` (VP9, plays in browsers), ``.mp4``/``.mov`` (mp4v),
            ``.avi``/``.mkv`` (MJPG).
        fps: frame rate written in the container.

    Example:

    >>> with VideoWriter("overlay.webm", fps=10) as writer:   # doctest: +SKIP
    ...     for frame in frames:
    ...         writer.write(frame)
    """

    def __init__(self, path, fps: float):
        self.path = Path(path)
        suffix = self.path.suffix.lower().lstrip(".")
        if suffix not in FOURCC:
            raise ValueError(
                f"{self.path}: expected a video suffix among {sorted('.' + key for key in FOURCC)}. "
                f"Received: {self.path.suffix!r}"
            )
        self.fourcc = FOURCC[suffix]
        self.fps = float(fps)
        self.temporary = str(temporary_beside(self.path))  # `.<stem>.<8 random>.tmp<suffix>`: the suffix picks the codec
        self._writer = None
        self.size = None
        self.frames_written = 0

    def write(self, frame) -> None:
        """Append one ``(H, W, 3)`` uint8 RGB frame (every frame the size of the first)."""
        cv2 = _cv2()
        frame = np.asarray(frame)
        index = self.frames_written
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"{self.path}: frame {index} must be (H, W, 3) uint8 RGB. Received: {frame.shape} {frame.dtype}")
        if self._writer is None:
            self.size = (frame.shape[1], frame.shape[0])
            with _stderr_silenced():  # FFmpeg prints "tag VP90 is not supported" and then writes VP9 anyway
                self._writer = cv2.VideoWriter(self.temporary, cv2.VideoWriter_fourcc(*self.fourcc), self.fps, self.size)
            if not self._writer.isOpened():
                raise ValueError(f"{self.path}: OpenCV cannot write {self.fourcc} video. Received: suffix {self.path.suffix!r}")
        elif (frame.shape[1], frame.shape[0]) != self.size:
            raise ValueError(
                f"{self.path}: frame {index} has size {frame.shape[1]}x{frame.shape[0]}, expected "
                f"{self.size[0]}x{self.size[1]}. Received: a different size"
            )
        self._writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        self.frames_written += 1

    def close(self, keep: bool = True) -> Path | None:
        """Finish the file and publish it (``keep``), or discard it; returns the path published."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.release()
        try:
            if keep:
                if writer is None:
                    raise ValueError(f"{self.path}: no frames to write. Received: an empty frame list")
                publish(self.temporary, self.path)
                return self.path
            return None
        finally:
            if os.path.exists(self.temporary):
                os.unlink(self.temporary)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback):
        self.close(keep=exc_type is None)
        return False


def write_video(path, frames, fps: float) -> Path:
    """Write RGB frames to a video file atomically (the suffix picks the codec, :data:`FOURCC`).

    Args:
        path: output file (``.webm`` plays in browsers).
        frames: iterable of ``(H, W, 3)`` uint8 RGB frames, all the same size.
        fps: frame rate written in the container.
    """
    with VideoWriter(path, fps) as writer:
        for frame in frames:
            writer.write(frame)
    return writer.path
