"""``stadnet stream --source VIDEO_OR_CAMERA_INDEX --run RUN_DIR``: live recognition.

Frames are read one at a time with ``cv2.VideoCapture`` (a camera index such as ``0`` or
a video file), pushed into :class:`stadnet_keras.inference.live.StreamRecognizer` and the
results written as soon as they come out:

- per-frame static gestures of each hand and spotted dynamic gestures as JSON lines
  (``--jsonl OUT.jsonl``): ``{"type": "frame", "frame", "left", "right", "energy",
  "in_gesture", "processing_ms"}`` and ``{"type": "gesture", "start", "end", "label",
  "index", "score", "top_k", "reported_at", "delay_frames", "delay_ms", "wall_delay_ms"}``;
- every gesture also as one line on stdout;
- ``--render OUT.webm``: an overlay video (skeleton, hand boxes, static labels, the current /
  last dynamic gesture), written frame by frame;
- at the end (end of the file, or Ctrl-C on a camera), the latency summary: per-frame
  processing time and end-of-gesture-to-report delay;
- while it runs, a frame counter with the current processing rate on stderr
  (:class:`FrameCounter`: one updating line in a terminal, a line every 10 s in a log;
  ``--no-progress`` turns it off).

By default the stream is pipelined (:class:`stadnet_keras.inference.pipelined.PipelinedStream`):
a reader, a pose thread (the backend is built and used there only) and a recognition
thread, with queues of ``--queue-size`` frames between them. ``--drop auto|yes|no``: a full
queue drops its oldest frame, counted (``auto``: yes for a camera, no for a file, which
can wait); ``--realtime`` releases a file's frames at its frame rate as a camera would;
``--no-pipeline`` runs everything in one thread (the same records when nothing is
dropped). When frames were dropped, the JSONL frame records of later frames carry
``source_frame`` (the index in the source; ``frame`` counts the frames processed) and
gesture records ``source_start`` / ``source_end``. ``--show`` opens an OpenCV window with
the overlay and the current fps where a display exists (:func:`display_problem`; one line
``no display; --show ignored`` otherwise); q or Esc in the window ends the stream. The
latency summary adds fps in / out, drops and the end-to-end delay per frame.

The pose backend and the depth weights come from the pipeline config (``prepare.backend``,
``depth.weights``; ``--config``, ``--set``) unless given as options; with ``--config`` /
``--set``, a config whose crop size differs from the run's detector is an error.

``--pose-dir DIR`` gives the video's pose from another tool instead of running MediaPipe
Holistic: OpenPose JSON per frame (real OpenPose or ``stadnet extract-pose``), MMPose
COCO-WholeBody JSON, MediaPipe landmark JSON or a ``.pose`` file (``--pose-format``,
detected by default; :mod:`stadnet_keras.pose.formats`).

Spotting frame counts (``--start-frames``, ``--stop-frames``, ``--min-length``,
``--max-length``) and the smoothing are given for 10 fps; unless set on the command line
they are scaled to the source's frame rate (:func:`stadnet_keras.inference.live.scale_spotting`).
Energy thresholds are in normalised reference-frame pixels per second and do not depend on
the frame rate.

Example:
    ``stadnet stream --source 0 --run runs/demo/train --jsonl live.jsonl``
    ``stadnet stream --source clip.avi --pose-dir clip_pose/ --run RUN --render overlay.webm``
    ``stadnet stream --source clip.avi --run RUN --realtime --drop yes --show``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from stadnet_keras.commands.options import (
    add_config_options,
    add_person_option,
    add_pose_format_option,
    check_output_file,
    check_run_crop_size,
    depth_estimators,
    given_or,
    load_command_config,
)

#: ``--drop``: ``auto`` drops frames from a camera (it cannot wait) and never from a file.
DROP_CHOICES = ("auto", "yes", "no")

SPOTTING_OPTIONS = (
    ("start_threshold", float, "smoothed energy that opens a gesture, normalised px/s"),
    ("stop_threshold", float, "smoothed energy below which a gesture ends (hysteresis: <= start)"),
    ("start_frames", int, "frames above --start-threshold to open a gesture"),
    ("stop_frames", int, "frames below --stop-threshold to close it"),
    ("min_length", int, "shortest gesture kept, frames"),
    ("max_length", int, "longest gesture; longer motion is cut, frames"),
    ("smoothing", float, "EMA factor of the energy in (0, 1], 1 = none"),
)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    from stadnet_keras.spotting import SpottingConfig

    defaults = SpottingConfig()
    parser.add_argument("--source", required=True, help="camera index (0, 1, ...) or a video file")
    parser.add_argument("--run", required=True, help="training run directory (head.keras, static_detector.keras, ...)")
    parser.add_argument("--render", default=None, help="write an overlay video (.webm plays in browsers; .mp4 / .avi also work)")
    parser.add_argument("--jsonl", default=None, help="write frame and gesture records as JSON lines")
    parser.add_argument("--pose-dir", default=None,
                        help="the video's pose from another tool: OpenPose JSON folder, MMPose or MediaPipe JSON, .pose file "
                             "(else MediaPipe Holistic runs)")
    add_pose_format_option(parser)
    parser.add_argument("--backend", default=None,
                        help="pose backend when --pose-dir is not given (default: prepare.backend, mediapipe)")
    parser.add_argument("--fps", type=float, default=None, help="frame rate (default: the source's; 30 for a camera that reports none)")
    parser.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    parser.add_argument("--top-k", type=int, default=3, help="dynamic gestures listed per event (default 3)")
    parser.add_argument("--depth-weights", default=None,
                        help="depth estimator folder (default: depth.weights, the shipped weights/depth)")
    parser.add_argument("--no-frames", action="store_true", help="leave the per-frame records out of the JSONL")
    parser.add_argument("--no-progress", action="store_true", help="no frame counter on stderr")
    group = parser.add_argument_group("pipeline (reader, pose and recognition threads with bounded queues)")
    group.add_argument("--no-pipeline", action="store_true",
                       help="one thread: pose, crops, CNN and head one after the other for each frame")
    group.add_argument("--queue-size", type=int, default=2, help="frames each queue between the stages holds (default 2)")
    group.add_argument("--drop", choices=DROP_CHOICES, default="auto",
                       help="drop the oldest queued frame (counted) when a stage falls behind instead of waiting: "
                            "auto (default) = yes for a camera, no for a file")
    group.add_argument("--realtime", action="store_true",
                       help="release a file's frames at its frame rate, as a camera would (with --drop yes: its drops)")
    group.add_argument("--show", action="store_true",
                       help="preview window with the overlay and the current fps (needs a display; q or Esc stops)")
    group = parser.add_argument_group("gesture spotting (frame counts for 10 fps, scaled to the source's rate unless given)")
    for name, kind, text in SPOTTING_OPTIONS:
        group.add_argument(f"--{name.replace('_', '-')}", type=kind, default=None,
                           help=f"{text} (default {getattr(defaults, name)})")
    add_person_option(parser)
    add_config_options(parser)


# --------------------------------------------------------------------------- sources
def _quiet_opencv():
    """Silence OpenCV's own log (a camera that cannot open prints several lines); returns the undo."""
    import cv2

    previous = cv2.setLogLevel(0)  # 0 = silent; returns the previous level
    return lambda: cv2.setLogLevel(previous)


def open_source(source: str):
    """``(capture, is_camera, name)`` for a camera index or a video file.

    Raises:
        ValueError: a missing file, or a file / camera OpenCV cannot open (one line).
    """
    import cv2

    text = str(source).strip()
    is_camera = text.isdigit()
    if not is_camera and not Path(text).exists():
        raise ValueError(f"{text}: video file not found (give a camera index like 0, or a video file). Received: a path that does not exist")
    restore = _quiet_opencv()
    try:
        capture = cv2.VideoCapture(int(text)) if is_camera else cv2.VideoCapture(text)
        opened = capture.isOpened()
    finally:
        restore()
    if not opened:
        capture.release()
        what = f"camera {text}: OpenCV cannot open this camera index" if is_camera else f"{text}: OpenCV cannot open this video"
        raise ValueError(f"{what}. Received: {'a camera index that cannot be opened' if is_camera else 'an unreadable or unsupported file'}")
    return capture, is_camera, (f"camera {text}" if is_camera else text)


def _source_fps(capture, override, is_camera: bool) -> float:
    import cv2

    if override is not None:
        if not override > 0:
            raise ValueError(f"--fps must be positive. Received: {override}")
        return float(override)
    fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
    return fps if 0 < fps <= 1000 else 30.0


def _frame_count(capture, max_frames):
    """Frames the file will give (its frame count, capped by ``--max-frames``); None when unknown."""
    import cv2

    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    if count <= 0:
        return max_frames
    return min(count, max_frames) if max_frames else count


def _read_first(capture, name: str):
    import cv2

    ok, frame = capture.read()
    if not ok:
        raise ValueError(f"{name}: no frame could be read. Received: an empty stream")
    return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)


def _frames(capture, first, max_frames):
    import cv2

    count = 0
    frame = first
    while frame is not None and (max_frames is None or count < max_frames):
        yield frame
        count += 1
        ok, bgr = capture.read()
        frame = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if ok else None


def _openpose_keypoints(pose_dir, fps, width, height, pose_format="auto", person="center"):
    from stadnet_keras.pose.formats import read_pose

    if not Path(pose_dir).exists():
        raise ValueError(f"{pose_dir}: --pose-dir must be this video's pose (a folder or a file). Received: no such path")
    sequence = read_pose(pose_dir, format=pose_format, fps=fps, width=width, height=height,
                         person=person)
    if sequence.height and sequence.height != height:
        raise ValueError(f"{pose_dir}: the pose is for frames of {sequence.height} rows, the video has {height}. Received: {sequence.height}")
    return [
        {"body": sequence.body[index], "hand_left": sequence.hand_left[index], "hand_right": sequence.hand_right[index]}
        for index in range(len(sequence))
    ]


# --------------------------------------------------------------------------- outputs
class FrameCounter:
    """``stream: frame 120/900 (13 %), 14.2 fps`` on stderr while frames are processed.

    In a terminal the line is rewritten in place at most every ``interval`` seconds (and
    cleared before other output, :meth:`clear`); in a log a full line is written every
    ``log_interval`` seconds. The rate is that of the last ``window`` frames.

    Args:
        total: frames in the file (``None`` or 0: unknown, e.g. a camera).
        stream: where the line goes (default ``sys.stderr``).
        interval, log_interval: seconds between updates in a terminal / in a log.
        window: frames the current rate is measured over.
        clock: time source (``time.perf_counter``).
    """

    def __init__(self, total=None, stream=None, interval: float = 0.5, log_interval: float = 10.0, window: int = 30,
                 clock=None):
        import collections
        import time

        self.total = int(total) if total and total > 0 else None
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval if self.terminal else log_interval
        self.clock = clock or time.perf_counter
        self.times = collections.deque(maxlen=max(2, int(window)))
        self.frames = 0
        self.shown_at = None
        self.on_screen = False

    def fps(self) -> float:
        """Frames per second over the last ``window`` frames (0 before two frames)."""
        if len(self.times) < 2 or self.times[-1] <= self.times[0]:
            return 0.0
        return (len(self.times) - 1) / (self.times[-1] - self.times[0])

    def text(self) -> str:
        where = f"frame {self.frames}" + (f"/{self.total} ({100 * self.frames / self.total:.0f} %)" if self.total else "")
        return f"stream: {where}, {self.fps():.1f} fps"

    def update(self, frames: int = 1) -> None:
        """Count ``frames`` processed frames; show the line when it is due."""
        now = self.clock()
        for _ in range(int(frames)):
            self.times.append(now)
        self.frames += int(frames)
        if self.shown_at is None:
            self.shown_at = now
        elif now - self.shown_at >= self.interval:
            self.show(now)

    def show(self, now=None) -> None:
        self.shown_at = self.clock() if now is None else now
        if self.terminal:
            self.stream.write("\r\033[K" + self.text())
            self.on_screen = True
        else:
            self.stream.write(self.text() + "\n")
        self.stream.flush()

    def clear(self) -> None:
        """Erase the terminal line (before printing something else)."""
        if self.on_screen:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.on_screen = False

    def close(self) -> None:
        """The final count, on its own line."""
        if self.frames:
            self.clear()
            self.stream.write(self.text() + " (end)\n")
            self.stream.flush()


class _AtomicText:
    """A text file written line by line to ``OUT.partial`` and moved to ``OUT`` on close."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.stream = open(self.partial, "w", encoding="utf-8")

    def write(self, record: dict) -> None:
        self.stream.write(json.dumps(record) + "\n")

    def flush(self) -> None:
        self.stream.flush()

    def close(self) -> None:
        self.stream.close()
        os.replace(self.partial, self.path)


def _label(entry):
    return None if entry is None else f"{entry['label']} {entry['probability']:.2f}"


def render_frame(result, fps: float, last_event, width: int, height: int):
    """One overlay frame of a :class:`~stadnet_keras.inference.live.FrameResult` (skeleton, boxes, labels)."""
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


def _event_line(event, fps: float) -> str:
    return (f"gesture {event.label} ({event.score:.3f}) frames {event.start}-{event.end} "
            f"[{event.start / fps:.2f}-{event.end / fps:.2f} s], reported at frame {event.reported_at} "
            f"(+{event.delay_frames} frames, {event.delay_ms:.0f} ms)")


# --------------------------------------------------------------------------- preview
def drop_policy(choice: str, is_camera: bool) -> bool:
    """``--drop``: whether a full queue drops frames (``auto``: a camera yes, a file no).

    Example:
    >>> drop_policy("auto", is_camera=True), drop_policy("auto", is_camera=False), drop_policy("yes", False)
    (True, False, True)
    """
    if choice not in DROP_CHOICES:
        raise ValueError(f"--drop must be one of {', '.join(DROP_CHOICES)}. Received: {choice!r}")
    return is_camera if choice == "auto" else choice == "yes"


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
        import collections
        import time

        self.title = title
        self.clock = clock or time.perf_counter
        self.times = collections.deque(maxlen=max(2, int(window)))

    def fps(self) -> float:
        """Frames shown per second over the last ``window`` frames (0 before two)."""
        if len(self.times) < 2 or self.times[-1] <= self.times[0]:
            return 0.0
        return (len(self.times) - 1) / (self.times[-1] - self.times[0])

    def annotate(self, rgb):
        """A copy of the overlay frame with the current fps written in its top-right corner (BGR for OpenCV)."""
        import cv2

        self.times.append(self.clock())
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
        except cv2.error:  # the viewer closed it already
            pass


# --------------------------------------------------------------------------- command
def spotting_from_args(args, fps: float):
    """The :class:`SpottingConfig` of the command line: defaults scaled to ``fps``, then the given options."""
    import dataclasses

    from stadnet_keras.spotting import SpottingConfig
    from stadnet_keras.inference.live import scale_spotting

    scaled = scale_spotting(SpottingConfig(), fps)
    given = {name: getattr(args, name) for name, _, _ in SPOTTING_OPTIONS if getattr(args, name, None) is not None}
    try:
        return dataclasses.replace(scaled, **given)
    except ValueError as error:
        raise ValueError(f"spotting options: {error}") from None


def _check_pipeline_options(args, is_camera: bool) -> bool:
    """Validate ``--queue-size`` / ``--drop``; returns the drop policy."""
    if args.queue_size < 1:
        raise ValueError(f"--queue-size must be >= 1. Received: {args.queue_size}")
    if args.realtime and is_camera:
        print("stream: --realtime paces files; a camera paces itself (ignored)", file=sys.stderr)
    return drop_policy(args.drop, is_camera)


def _pose_factory(backend_name: str, person):
    """A backend factory for the pose thread (the MediaPipe graph is built and used there only)."""
    def build():
        from stadnet_keras.pose.backends import get_backend

        return get_backend(backend_name, person=person)

    return build


def _mode_text(args, drop: bool, pacing) -> str:
    mode = "one thread" if args.no_pipeline else f"pipelined (pose | recognition threads, queues of {args.queue_size})"
    return f"{mode}, drop {'on' if drop else 'off'}" + (f", paced at {pacing:g} fps" if pacing else "")


def run(args) -> int:
    from stadnet_keras.inference.live import StreamRecognizer
    from stadnet_keras.inference.pipelined import PipelinedStream
    from stadnet_keras.video import VideoWriter

    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1. Received: {args.max_frames}")
    check_output_file(args.jsonl, "--jsonl", "events.jsonl")
    check_output_file(args.render, "--render", "overlay.webm")
    config = load_command_config(args)
    backend_name = given_or(args.backend, config.prepare.backend)
    capture, is_camera, name = open_source(args.source)
    recognizer = stream = jsonl = sink = preview = None
    finished = interrupted = False
    state = {"last": None, "pose_ended": False, "viewer_stopped": False}
    try:
        drop = _check_pipeline_options(args, is_camera)
        fps = _source_fps(capture, args.fps, is_camera)
        first = _read_first(capture, name)
        height, width = first.shape[:2]
        keypoints = (_openpose_keypoints(args.pose_dir, fps, width, height, args.pose_format, args.person)
                     if args.pose_dir else None)
        if args.show:
            problem = display_problem()
            if problem is not None:
                print(f"stream: {problem}", file=sys.stderr)
            else:
                preview = Preview()
        spotting = spotting_from_args(args, fps)
        # pipelined: the pose backend is built inside the pose thread, not by the recognizer
        own_backend = keypoints is None and args.no_pipeline
        recognizer = StreamRecognizer.from_run(
            args.run, fps=fps, frame_height=height, spotting=spotting,
            backend=backend_name if own_backend else None, depth_estimators=depth_estimators(args, config),
            top_k=args.top_k, keep_images=args.render is not None or preview is not None, person=args.person,
        )
        check_run_crop_size(args, config, recognizer.image_size, args.run)
        pacing = fps if args.realtime and not is_camera else None
        stream = PipelinedStream(
            recognizer, queue_size=args.queue_size, drop=drop, realtime_fps=pacing, threaded=not args.no_pipeline,
            pose_factory=None if keypoints is not None or own_backend else _pose_factory(backend_name, args.person),
        )
        print(f"stream: {name}, {width}x{height} at {fps:g} fps, pose from "
              f"{'pose file(s) ' + str(args.pose_dir) if keypoints is not None else backend_name}; "
              f"{_mode_text(args, drop, pacing)}; {spotting}", file=sys.stderr)
        jsonl = _AtomicText(args.jsonl) if args.jsonl else None
        sink = VideoWriter(args.render, fps) if args.render else None
        counter = None if args.no_progress else FrameCounter(None if is_camera else _frame_count(capture, args.max_frames))

        def emit(results, events):
            if counter is not None:
                if events:
                    counter.clear()
                counter.update(len(results))
            for event in events:
                print(_event_line(event, fps), flush=True)
            for result in results:
                source_frame = stream.source_frame(result.frame)
                if jsonl is not None and not args.no_frames:
                    record = result.to_json()
                    if source_frame != result.frame:  # frames were dropped before this one
                        record["source_frame"] = source_frame
                    jsonl.write(record)
                if sink is not None or preview is not None:
                    shown = state["last"]
                    for event in events:  # a gesture that ended at or before this frame is known by now
                        if event.end <= result.frame:
                            shown = event
                    image = render_frame(result, fps, shown, width, height)
                    if sink is not None:
                        sink.write(image)
                    if preview is not None and not preview.show(image) and not state["viewer_stopped"]:
                        state["viewer_stopped"] = True
                        stream.stop()
            for event in events:
                if jsonl is not None:
                    record = event.to_json()
                    source = (stream.source_frame(event.start), stream.source_frame(event.end))
                    if source != (event.start, event.end):
                        record["source_start"], record["source_end"] = source
                    jsonl.write(record)
                state["last"] = event
            if jsonl is not None:
                jsonl.flush()

        def frames():
            for index, rgb in enumerate(_frames(capture, first, args.max_frames)):
                if keypoints is not None and index >= len(keypoints):
                    state["pose_ended"] = True
                    return
                yield rgb

        with stream.start(frames(), keypoints):
            try:
                for outputs in stream:
                    emit(*outputs)
            except KeyboardInterrupt:  # the normal way to stop a camera: the frames in flight still come out
                interrupted = True
                stream.stop()
                for outputs in stream:
                    emit(*outputs)
        if state["pose_ended"]:
            print(f"stream: the pose in {args.pose_dir} ends at frame {len(keypoints)}; stopped there", file=sys.stderr)
        if counter is not None:
            counter.close()
        finished = True
    finally:
        if stream is not None:
            stream.close()
        capture.release()
        if preview is not None:
            preview.close()
        if jsonl is not None:
            if finished:
                jsonl.close()
            else:
                jsonl.stream.close()
        if sink is not None:
            sink.close(keep=finished)
        backend = getattr(recognizer, "backend", None)
        if backend is not None and hasattr(backend, "close"):
            backend.close()
    print(stream.format_latency())
    outputs = [f"{label} {path}" for label, path in (("records", args.jsonl), ("overlay", args.render)) if path]
    dropped = stream.frames_dropped
    print(f"stream: {len(recognizer.events)} gestures in {recognizer.latency_summary()['frames']} frames"
          + (f" ({dropped} dropped)" if dropped else "")
          + ("; interrupted" if interrupted else "") + (f"; wrote {', '.join(outputs)}" if outputs else ""),
          file=sys.stderr)
    return 0
