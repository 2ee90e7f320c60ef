"""What a live stream writes while it runs, and the loop that feeds it (``stadnet stream``'s outputs).

A :class:`StreamOutputs` takes the ``(results, events)`` pairs of a
:class:`~stadnet_keras.inference.pipelined.PipelinedStream` as they come out
(:meth:`StreamOutputs.run` iterates the stream, Ctrl-C included) and writes

- every gesture as one line on stdout (:func:`event_line`);
- the frame and gesture records as JSON lines (:class:`JsonlSink`, published atomically
  through :mod:`stadnet_keras.io` when the stream ends): ``{"type": "frame", ...}`` per
  frame (left out with ``frame_records=False``) and ``{"type": "gesture", ...}`` per
  gesture, with ``source_frame`` / ``source_start`` / ``source_end`` where frames were
  dropped before them;
- an overlay video (:func:`render_frame`: skeleton, hand boxes, static labels, the current /
  last dynamic gesture; :class:`~stadnet_keras.video.VideoWriter`), frame by frame;
- the same overlay in a window with the current fps (:class:`Preview`, where a display
  exists: :func:`display_problem`); closing it (q, Esc) stops the stream;
- the frame counter on stderr (:class:`~stadnet_keras.progress.FrameCounter`).

Example:
>>> outputs = StreamOutputs(stream, fps=10.0, width=320, height=240, jsonl="live.jsonl")  # doctest: +SKIP
>>> interrupted = outputs.run(frames, keypoints)                                          # doctest: +SKIP
>>> outputs.close(keep=True)                                                              # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from stadnet_keras.io import publish, temporary_beside
from stadnet_keras.meters import RateMeter


class JsonlSink:
    """JSON lines written one record at a time to a temporary file beside ``path``, published on close.

    Args:
        path: the ``.jsonl`` file (parent folders are created).

    Example:
    >>> sink = JsonlSink("live.jsonl")        # doctest: +SKIP
    >>> sink.write({"type": "frame", "frame": 0}); sink.close()   # doctest: +SKIP
    """

    def __init__(self, path):
        self.path = Path(path)
        self.temporary = temporary_beside(self.path)
        self.stream = open(self.temporary, "w", encoding="utf-8")

    def write(self, record: dict) -> None:
        """Append one record as a line of JSON."""
        self.stream.write(json.dumps(record) + "\n")

    def flush(self) -> None:
        self.stream.flush()

    def close(self, keep: bool = True) -> Path | None:
        """Publish the file at ``path`` (``keep``) or discard it (idempotent); returns the path published."""
        if self.stream.closed:
            return None
        self.stream.close()
        if keep:
            publish(self.temporary, self.path)
            return self.path
        self.temporary.unlink(missing_ok=True)
        return None


def event_line(event, fps: float) -> str:
    """The stdout line of a :class:`~stadnet_keras.inference.results.GestureEvent` (frames, seconds, delay)."""
    return (f"gesture {event.label} ({event.score:.3f}) frames {event.start}-{event.end} "
            f"[{event.start / fps:.2f}-{event.end / fps:.2f} s], reported at frame {event.reported_at} "
            f"(+{event.delay_frames} frames, {event.delay_ms:.0f} ms)")


def _label(entry):
    return None if entry is None else f"{entry['label']} {entry['probability']:.2f}"


def render_frame(result, fps: float, last_event, width: int, height: int):
    """One overlay frame of a :class:`~stadnet_keras.inference.results.FrameResult` (skeleton, boxes, labels)."""
    import numpy as np

    from stadnet_keras.pose.keypoints import PoseSequence
    from stadnet_keras.render import render_overlay

    keypoints = result.keypoints
    sequence = PoseSequence(keypoints["body"][None], hand_left=keypoints["hand_left"][None],
                            hand_right=keypoints["hand_right"][None], fps=fps, width=width, height=height)
    if last_event is not None:
        dynamic = f"last: {last_event.label} ({last_event.score:.2f}) {last_event.start}-{last_event.end}"
    else:
        dynamic = ""
    if result.in_gesture:
        dynamic = ("[gesture] " + dynamic).strip()
    labels = {"left": [_label(result.left)], "right": [_label(result.right)], "dynamic": [dynamic or None]}
    return render_overlay([result.image], sequence, np.asarray(result.boxes)[None], labels=labels,
                          title=f"frame {result.frame}  energy {result.energy:.0f}")[0]


# --------------------------------------------------------------------------- preview
def display_problem(environ=None, platform: str | None = None, probe=None) -> str | None:
    """Why ``--show`` cannot open a window here (one line ending in "--show ignored"), or None when it can.

    On Linux a display needs ``DISPLAY`` or ``WAYLAND_DISPLAY``; the installed OpenCV must
    have a GUI backend (``opencv-contrib-python`` has Qt 5; a headless build has none).
    Because Qt aborts the whole process when it cannot reach the display, the window is
    first opened by ``probe`` (default: a short-lived ``python -c`` that opens and closes
    one), never in this process.

    Args:
        environ: the environment (default ``os.environ``).
        platform: ``sys.platform`` (default the running one).
        probe: callable returning None when a window opens, else the reason (tests).
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform.startswith("linux") and not (environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")):
        return "no display; --show ignored"
    try:
        import cv2
    except ImportError as error:  # pragma: no cover - OpenCV is a dependency
        return f"OpenCV cannot be imported ({error}); --show ignored"
    gui = next((line.split(":", 1)[1].strip() for line in cv2.getBuildInformation().splitlines()
                if line.strip().startswith("GUI:")), "")
    if not hasattr(cv2, "imshow") or gui.upper() in ("", "NONE"):
        return "this OpenCV build has no window support (headless); --show ignored"
    reason = (probe or _probe_window)()
    return None if reason is None else f"no display ({reason}); --show ignored"


def _probe_window() -> str | None:
    import subprocess

    code = "import cv2; cv2.namedWindow('stadnet-probe'); cv2.waitKey(1); cv2.destroyAllWindows()"
    try:
        completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as error:
        return f"OpenCV window test failed: {error}"
    if completed.returncode == 0:
        return None
    lines = [line.strip() for line in (completed.stderr or "").splitlines() if line.strip()]
    telling = [line for line in lines if "connect" in line.lower()] or lines  # Qt: "could not connect to display :1"
    return telling[0] if telling else f"OpenCV window test exited with {completed.returncode}"


class Preview:
    """``--show``: an OpenCV window with the overlay frames and the current processing rate.

    Args:
        title: window title.
        window: frames the rate is measured over.
        clock: time source (``time.perf_counter``).
    """

    def __init__(self, title: str = "stadnet stream", window: int = 30, clock=None):
        self.title = title
        self.meter = RateMeter(window=max(2, int(window)), clock=clock)

    def fps(self) -> float:
        """Frames shown per second over the last ``window`` frames (0 before two)."""
        return self.meter.rate() or 0.0

    def annotate(self, rgb):
        """A copy of the overlay frame with the current fps written in its top-right corner (BGR for OpenCV)."""
        import cv2

        self.meter.tick()
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        text = f"{self.fps():.1f} fps"
        (width, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 2)
        cv2.putText(bgr, text, (bgr.shape[1] - width - 8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 255), 2,
                    cv2.LINE_AA)
        return bgr

    def show(self, rgb) -> bool:
        """Show one frame; False when the viewer asked to stop (q, Esc or the window closed)."""
        import cv2

        cv2.imshow(self.title, self.annotate(rgb))
        key = cv2.waitKey(1) & 0xFF
        closed = cv2.getWindowProperty(self.title, cv2.WND_PROP_VISIBLE) < 1
        return not (key in (ord("q"), 27) or closed)

    def close(self) -> None:
        import cv2

        try:
            cv2.destroyWindow(self.title)
            cv2.waitKey(1)
        except cv2.error:  # the viewer closed it already (or it never opened)
            pass


# --------------------------------------------------------------------------- the stream's inputs and outputs
def pose_file_keypoints(path, fps: float, width: int, height: int, pose_format: str = "auto",
                        person="center") -> list[dict]:
    """Per-frame keypoints of a video's pose from another tool, for :meth:`PipelinedStream.start`.

    Args:
        path: OpenPose JSON folder, MMPose / MediaPipe JSON or ``.pose`` file
            (:func:`stadnet_keras.pose.formats.read_pose`).
        fps, width, height: the video's frame rate and size.
        pose_format: a format name or ``"auto"``.
        person: the person followed when a frame holds several (``None``: the centre one).

    Returns:
        ``[{"body" (25, 3), "hand_left" (21, 3), "hand_right" (21, 3)}, ...]``, one per frame.

    Raises:
        ValueError: an unreadable pose, or one for frames of another height.
    """
    from stadnet_keras.pose.formats import read_pose

    sequence = read_pose(path, format=pose_format, fps=fps, width=width, height=height,
                         person=person)
    if sequence.height and sequence.height != height:
        raise ValueError(f"{path}: the pose is for frames of {sequence.height} rows, the video has {height}. Received: {sequence.height}")
    return [
        {"body": sequence.body[index], "hand_left": sequence.hand_left[index], "hand_right": sequence.hand_right[index]}
        for index in range(len(sequence))
    ]


class StreamOutputs:
    """The outputs of a live stream, written as its ``(results, events)`` come out (module docs).

    Args:
        stream: the :class:`~stadnet_keras.inference.pipelined.PipelinedStream` (its
            ``source_frame`` maps frames to the source's; the preview's stop calls ``stop``).
        fps: the stream's frame rate (event times in seconds, the overlay's rate).
        width, height: the frames' size.
        jsonl: the JSON-lines file to write (``None``: none).
        overlay: the overlay video to write (``None``: none; the suffix picks the codec).
        preview: a :class:`Preview` (``None``: no window).
        counter: a :class:`~stadnet_keras.progress.FrameCounter` (``None``: no progress line).
        frame_records: write the per-frame records into ``jsonl`` (gestures always).

    Attributes:
        pose_ended: :meth:`run` stopped because the keypoints ended before the frames.
        viewer_stopped: the viewer closed the preview, which stopped the stream.
    """

    def __init__(self, stream, fps: float, width: int, height: int, jsonl=None, overlay=None, preview=None,
                 counter=None, frame_records: bool = True):
        from stadnet_keras.video import VideoWriter

        self.stream, self.fps, self.width, self.height = stream, float(fps), int(width), int(height)
        self.preview, self.counter, self.frame_records = preview, counter, bool(frame_records)
        self.jsonl = self.overlay = self.last_event = None
        self.pose_ended = self.viewer_stopped = False
        try:
            self.jsonl = JsonlSink(jsonl) if jsonl else None
            self.overlay = VideoWriter(overlay, fps) if overlay else None
        except BaseException:
            self.close(keep=False)
            raise

    def _jsonl_record(self, item, fields) -> None:
        record = item.to_json()
        source = tuple(self.stream.source_frame(getattr(item, field)) for field in fields)
        if source != tuple(getattr(item, field) for field in fields):  # frames were dropped before this one
            record.update({f"source_{field}": value for field, value in zip(fields, source)})
        self.jsonl.write(record)

    def emit(self, results, events) -> None:
        """Write one ``(results, events)`` pair of the stream to every output."""
        if self.counter is not None:
            if events:
                self.counter.clear()
            self.counter.update(len(results))
        for event in events:
            print(event_line(event, self.fps), flush=True)
        for result in results:
            if self.jsonl is not None and self.frame_records:
                self._jsonl_record(result, ("frame",))
            if self.overlay is not None or self.preview is not None:
                shown = self.last_event
                for event in events:  # a gesture that ended at or before this frame is known by now
                    if event.end <= result.frame:
                        shown = event
                image = render_frame(result, self.fps, shown, self.width, self.height)
                if self.overlay is not None:
                    self.overlay.write(image)
                if self.preview is not None and not self.preview.show(image) and not self.viewer_stopped:
                    self.viewer_stopped = True
                    self.stream.stop()
        for event in events:
            if self.jsonl is not None:
                self._jsonl_record(event, ("start", "end"))
            self.last_event = event
        if self.jsonl is not None:
            self.jsonl.flush()

    def run(self, frames, keypoints=None) -> bool:
        """Start the stream on ``frames`` (and ``keypoints``), write everything it gives; True after Ctrl-C.

        The stream ends where the frames or the keypoints end (:attr:`pose_ended`), when
        the viewer closes the preview, or at Ctrl-C (the normal way to stop a camera): the
        frames in flight still come out and are written.
        """

        def limited():
            for index, rgb in enumerate(frames):
                if keypoints is not None and index >= len(keypoints):
                    self.pose_ended = True
                    return
                yield rgb

        interrupted = False
        with self.stream.start(limited(), keypoints):
            try:
                for outputs in self.stream:
                    self.emit(*outputs)
            except KeyboardInterrupt:
                interrupted = True
                self.stream.stop()
                for outputs in self.stream:
                    self.emit(*outputs)
        return interrupted

    def close(self, keep: bool = True) -> None:
        """Close every output: the preview window, then the files, published (``keep``) or discarded.

        With ``keep`` the frame counter writes its final line first.
        """
        if keep and self.counter is not None:
            self.counter.close()
        if self.preview is not None:
            self.preview.close()
        if self.jsonl is not None:
            self.jsonl.close(keep=keep)
        if self.overlay is not None:
            self.overlay.close(keep=keep)


__all__ = ["JsonlSink", "Preview", "StreamOutputs", "display_problem", "event_line", "pose_file_keypoints",
           "render_frame"]
