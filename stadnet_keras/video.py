"""Video decoding and writing with OpenCV (no Keras import).

Frames are ``uint8`` RGB arrays of shape ``(H, W, 3)``; a whole video is ``(T, H, W, 3)``.
Every error names the file and, where it applies, the frame.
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


def _open(path):
    cv2 = _cv2()
    path = str(path)
    if not os.path.exists(path):
        raise ValueError(f"{path}: video file not found. Received: a path that does not exist")
    capture = cv2.VideoCapture(path)
    if not capture.isOpened():
        capture.release()
        raise ValueError(f"{path}: OpenCV cannot open this video. Received: an unreadable or unsupported file")
    return capture


def video_info(path, default_fps: float = 30.0) -> VideoInfo:
    """Frame rate, size and (container-reported) frame count of a video file."""
    cv2 = _cv2()
    capture = _open(path)
    try:
        fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        if not np.isfinite(fps) or fps <= 0 or fps > 1000:
            fps = default_fps
        return VideoInfo(
            path=str(path),
            fps=fps,
            width=int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            height=int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            frame_count=int(capture.get(cv2.CAP_PROP_FRAME_COUNT)),
        )
    finally:
        capture.release()


def iter_frames(path, max_frames: int | None = None) -> Iterator[np.ndarray]:
    """Yield the RGB frames of a video one at a time (constant memory)."""
    cv2 = _cv2()
    capture = _open(path)
    try:
        count = 0
        while max_frames is None or count < max_frames:
            ok, frame = capture.read()
            if not ok:
                break
            count += 1
            yield cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
    finally:
        capture.release()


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
