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
  (:class:`stadnet_keras.progress.FrameCounter`: one updating line in a terminal, a line
  every 10 s in a log; ``--no-progress`` turns it off).

The outputs are written by :class:`stadnet_keras.inference.stream_outputs.StreamOutputs`,
the frames read by :class:`stadnet_keras.video.VideoSource`; this module only wires them.

By default the stream is pipelined (:class:`stadnet_keras.inference.pipelined.PipelinedStream`):
a reader, a pose thread (the backend is built and used there only) and a recognition
thread, with queues of ``--queue-size`` frames between them. ``--drop auto|yes|no``: a full
queue drops its oldest frame, counted (``auto``: yes for a camera, no for a file, which
can wait); ``--realtime`` releases a file's frames at its frame rate as a camera would;
``--no-pipeline`` runs everything in one thread (the same records when nothing is
dropped). When frames were dropped, the JSONL frame records of later frames carry
``source_frame`` (the index in the source; ``frame`` counts the frames processed) and
gesture records ``source_start`` / ``source_end``. ``--show`` opens an OpenCV window with
the overlay and the current fps where a display exists
(:func:`~stadnet_keras.inference.stream_outputs.display_problem`; one line
``no display; --show ignored`` otherwise); q or Esc in the window ends the stream. The
latency summary adds fps in / out, drops and the end-to-end delay per frame.

The pose backend and the depth weights come from the pipeline config (``prepare.backend``,
``depth.weights``; ``--config``, ``--set``) unless given as options; with ``--config`` /
``--set``, a config whose crop size differs from the run's detector is an error.

``--pose-dir DIR`` gives the video's pose from another tool instead of running MediaPipe
Holistic: OpenPose JSON per frame (real OpenPose or ``stadnet extract-pose``), MMPose
COCO-WholeBody JSON, MediaPipe landmark JSON or a ``.pose`` file (``--pose-format``,
detected by default; :mod:`stadnet_keras.pose.formats`).

A video file and a ``--pose-dir`` pose pass ``prepare``'s input rules
(:mod:`stadnet_keras.input_rules`) before any model loads: the file is read through once
(frame rate, truncation, too few frames; ``--fps`` replaces the stated rate), the pose's
coordinates, confidences and that someone is there are checked; a broken rule ends the
command with ``stadnet stream: failed: <code>: ...`` and exit 1. A stretch without a
person gives no gesture event.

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
import functools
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
    from stadnet_keras.inference.pipelined import DROP_CHOICES
    from stadnet_keras.spotting import SpottingConfig

    defaults = SpottingConfig()
    parser.add_argument("--source", required=True, help="camera index (0, 1, ...) or a video file")
    parser.add_argument("--run", required=True,
                        help="training run directory (head.keras, static_detector.keras, ...) or a preset folder / .zip")
    parser.add_argument("--render", default=None, help="write an overlay video (.webm plays in browsers; .mp4 / .avi also work)")
    parser.add_argument("--jsonl", default=None, help="write frame and gesture records as JSON lines")
    parser.add_argument("--pose-dir", default=None,
                        help="the video's pose from another tool: OpenPose JSON folder, MMPose or MediaPipe JSON, .pose file "
                             "(else MediaPipe Holistic runs)")
    add_pose_format_option(parser)
    parser.add_argument("--backend", default=None,
                        help="pose backend when --pose-dir is not given (default: prepare.backend, mediapipe)")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate, replacing the source's (default: the source's, which must lie in 1-240 for a "
                             "file; 30 for a camera that reports none)")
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


def spotting_from_args(args, fps: float):
    """The :class:`SpottingConfig` of the command line: defaults scaled to ``fps``, then the given options."""
    import dataclasses

    from stadnet_keras.inference.live import scale_spotting
    from stadnet_keras.spotting import SpottingConfig

    scaled = scale_spotting(SpottingConfig(), fps)
    given = {name: getattr(args, name) for name, _, _ in SPOTTING_OPTIONS if getattr(args, name, None) is not None}
    try:
        return dataclasses.replace(scaled, **given)
    except ValueError as error:
        raise ValueError(f"spotting options: {error}") from None


def _check_pipeline_options(args, is_camera: bool) -> bool:
    """Validate ``--queue-size`` / ``--drop``; returns the drop policy."""
    from stadnet_keras.inference.pipelined import drop_policy

    if args.queue_size < 1:
        raise ValueError(f"--queue-size must be >= 1. Received: {args.queue_size}")
    if args.realtime and is_camera:
        print("stream: --realtime paces files; a camera paces itself (ignored)", file=sys.stderr)
    return drop_policy(args.drop, is_camera)


def _keypoints(args, fps: float, width: int, height: int, rules):
    """The per-frame keypoints of ``--pose-dir``, checked by the input ``rules`` (None without it: a pose backend runs)."""
    from stadnet_keras.inference.stream_outputs import pose_file_keypoints

    if not args.pose_dir:
        return None
    if not Path(args.pose_dir).exists():
        raise ValueError(f"{args.pose_dir}: --pose-dir must be this video's pose (a folder or a file). Received: no such path")
    keypoints = pose_file_keypoints(args.pose_dir, fps, width, height, args.pose_format, args.person)
    return rules.check_keypoint_frames(keypoints, args.source, width, height, source=args.pose_dir)


def _preview(show: bool):
    """The ``--show`` window, or None (with one line on stderr when there is no display)."""
    from stadnet_keras.inference.stream_outputs import Preview, display_problem

    problem = display_problem() if show else None
    if problem is not None:
        print(f"stream: {problem}", file=sys.stderr)
    return Preview() if show and problem is None else None


def _mode_text(args, drop: bool, pacing) -> str:
    mode = "one thread" if args.no_pipeline else f"pipelined (pose | recognition threads, queues of {args.queue_size})"
    return f"{mode}, drop {'on' if drop else 'off'}" + (f", paced at {pacing:g} fps" if pacing else "")


def run(args) -> int:
    from stadnet_keras.inference.live import StreamRecognizer
    from stadnet_keras.inference.pipelined import PipelinedStream
    from stadnet_keras.inference.stream_outputs import StreamOutputs
    from stadnet_keras.input_rules import InputRules
    from stadnet_keras.pose.backends import get_backend
    from stadnet_keras.progress import FrameCounter
    from stadnet_keras.video import VideoSource

    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1. Received: {args.max_frames}")
    check_output_file(args.jsonl, "--jsonl", "events.jsonl")
    check_output_file(args.render, "--render", "overlay.webm")
    config = load_command_config(args)
    backend_name = given_or(args.backend, config.prepare.backend)
    source = VideoSource(args.source, allow_camera=True)
    recognizer = stream = preview = outputs = None
    finished = interrupted = False
    try:
        drop = _check_pipeline_options(args, source.is_camera)
        rules = InputRules(min_frames=config.prepare.min_frames, fps=args.fps)  # prepare's input rules
        fps = rules.source_rate(source)  # a file is read through once first: its rate, frame count, truncation
        height, width = source.first_frame().shape[:2]
        keypoints = _keypoints(args, fps, width, height, rules)
        preview = _preview(args.show)
        spotting = spotting_from_args(args, fps)
        # pipelined: the pose backend is built inside the pose thread, not by the recognizer
        own_backend = keypoints is None and args.no_pipeline
        recognizer = StreamRecognizer.from_run(
            args.run, fps=fps, frame_height=height, spotting=spotting,
            backend=backend_name if own_backend else None, depth_estimators=depth_estimators(args, config),
            top_k=args.top_k, keep_images=args.render is not None or preview is not None, person=args.person,
        )
        check_run_crop_size(args, config, recognizer.crop_size, args.run)
        pacing = fps if args.realtime and not source.is_camera else None
        pose_factory = None if keypoints is not None or own_backend else functools.partial(
            get_backend, backend_name, person=args.person)  # called in the pose thread: MediaPipe stays there
        stream = PipelinedStream(recognizer, queue_size=args.queue_size, drop=drop, realtime_fps=pacing,
                                 threaded=not args.no_pipeline, pose_factory=pose_factory)
        print(f"stream: {source.name}, {width}x{height} at {fps:g} fps, pose from "
              f"{'pose file(s) ' + str(args.pose_dir) if keypoints is not None else backend_name}; "
              f"{_mode_text(args, drop, pacing)}; {spotting}", file=sys.stderr)
        counter = None if args.no_progress else FrameCounter(
            None if source.is_camera else source.expected_frames(args.max_frames))
        outputs = StreamOutputs(stream, fps, width, height, jsonl=args.jsonl, overlay=args.render, preview=preview,
                                counter=counter, frame_records=not args.no_frames)
        interrupted = outputs.run(source.frames(args.max_frames), keypoints)
        if outputs.pose_ended:
            print(f"stream: the pose in {args.pose_dir} ends at frame {len(keypoints)}; stopped there", file=sys.stderr)
        finished = True
    finally:
        if stream is not None:
            stream.close()
        source.close()
        if outputs is not None:
            outputs.close(keep=finished)
        elif preview is not None:
            preview.close()
        backend = getattr(recognizer, "backend", None)
        if backend is not None and hasattr(backend, "close"):
            backend.close()
    print(stream.format_latency())
    written = [f"{label} {path}" for label, path in (("records", args.jsonl), ("overlay", args.render)) if path]
    dropped = stream.frames_dropped
    print(f"stream: {len(recognizer.events)} gestures in {recognizer.latency_summary()['frames']} frames"
          + (f" ({dropped} dropped)" if dropped else "")
          + ("; interrupted" if interrupted else "") + (f"; wrote {', '.join(written)}" if written else ""),
          file=sys.stderr)
    return 0
