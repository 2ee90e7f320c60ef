"""``stadnet predict VIDEO --run RUN_DIR``: dynamic and per-frame static gestures of one clip, as JSON.

Several videos, a folder or ``--manifest CSV`` (or one video with ``--out X.jsonl``) are a
batch (:mod:`stadnet_keras.inference.batch`): the run is loaded once, ``--video-batch``
videos go through the model per call, one JSON line per video is appended to ``--out``
(flushed and fsync-ed; stdout without ``--out``), a rerun skips the videos already ``ok``
there and retries the ``failed`` ones (``--no-retry-failed`` keeps them), and a summary
lists the failures with their reasons. Exit code of a batch: 0 when every video has an
``ok`` line, 1 when any has a ``failed`` one, 2 for a usage error (nothing run).

The pose backend and the depth weights come from the pipeline config (``prepare.backend``,
``depth.weights``; ``--config``, ``--set``) unless given as options. Crops are cut at the
run's static detector input size; with ``--config`` / ``--set``, a config whose crop size
differs is an error before any work.

Example:
    ``stadnet predict clip.mp4 --run demo_output/train --render overlay.webm --top-k 5``
    ``stadnet predict clips/ --run demo_output/train --out results.jsonl --video-batch 8``
"""

from __future__ import annotations

import argparse
import json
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


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet predict``."""
    parser.add_argument("video", nargs="?", default=None,
                        help="any video file OpenCV reads (any resolution and frame rate), or a folder of videos (a batch)")
    parser.add_argument("more_videos", nargs="*", default=[], metavar="VIDEO",
                        help="more videos or folders: a batch, one JSON line per video")
    parser.add_argument("--run", required=True,
                        help="training run directory (head.keras, static_detector.keras, ...) or a preset folder / .zip")
    parser.add_argument("--pose-dir", default=None,
                        help="this video's pose from another tool: OpenPose JSON folder, MMPose or MediaPipe JSON, .pose file "
                             "(else MediaPipe Holistic runs)")
    add_pose_format_option(parser)
    parser.add_argument("--render", default=None, help="write an overlay video (.webm plays in browsers; .mp4/.avi) or one .png frame")
    parser.add_argument("--top-k", type=int, default=5, help="dynamic gestures listed (default 5)")
    parser.add_argument("--fps", type=float, default=None,
                        help="the videos' frame rate, replacing the one they state (default: theirs, which must lie in 1-240)")
    parser.add_argument("--backend", default=None,
                        help="pose backend when --pose-dir is not given (default: prepare.backend, mediapipe)")
    parser.add_argument("--depth-weights", default=None,
                        help="depth estimator folder (default: depth.weights, the shipped weights/depth)")
    parser.add_argument("--output", "--out", dest="output", default=None,
                        help="write the JSON to this file instead of stdout (a batch: the JSON-lines file, appended and resumed)")
    batch = parser.add_argument_group("batch (several videos, a folder or a manifest; one JSON line per video)")
    batch.add_argument("--manifest", default=None, metavar="CSV",
                       help="the videos of a manifest CSV (video,label[,split][,subject][,pose_dir]); labels become true_label")
    batch.add_argument("--recursive", action="store_true", help="also the videos in sub-folders of a folder given")
    batch.add_argument("--pose-root", default=None, metavar="ROOT",
                       help="each video's pose as ROOT/<path below the folder, or stem, without suffix> (a folder, .json or "
                            ".pose); else a manifest's pose_dir, else MediaPipe")
    batch.add_argument("--video-batch", type=int, default=8, metavar="N",
                       help="videos whose hand crops go through the CNN and the head in one call (default 8)")
    batch.add_argument("--no-retry-failed", action="store_true",
                       help="on a rerun, keep the failed lines and skip those videos (default: try them again)")
    truth = parser.add_argument_group("the clip's true label (optional: recorded as true_label / correct, drawn on the overlay)")
    truth.add_argument("--true-label", default=None, metavar="NAME", help="the clip's class name")
    truth.add_argument("--labels-from", default=None, metavar="CSV",
                       help="a manifest CSV (video,label,...) listing this video: its label is the true label")
    parser.add_argument("--no-static", action="store_true", help="leave the per-frame static gestures out of the JSON")
    add_person_option(parser)
    add_config_options(parser)


def label_from_manifest(manifest, video) -> str | None:
    """The label a manifest CSV gives ``video`` (matched by absolute path); None without a manifest.

    Raises:
        ValueError: the manifest does not list the video, or lists it without a label.
    """
    if manifest is None:
        return None
    import os

    from stadnet_keras.data.manifest import load_manifest

    records, _ = load_manifest(manifest, unknown_labels="keep")
    wanted = Path(os.path.abspath(video))
    for record in records:
        if record.path == wanted:
            if not record.label_name:
                raise ValueError(f"{manifest}: {video} has no label there; pass --true-label NAME. Received: an empty label")
            return record.label_name
    raise ValueError(f"{manifest}: does not list {video} (paths are compared after resolving); pass --true-label NAME "
                     f"instead. Received: {len(records)} other videos")


def is_batch(args) -> bool:
    """Whether the command line asks for a batch: several videos, a folder, ``--manifest``, or ``--out X.jsonl``."""
    return (args.manifest is not None or bool(args.more_videos) or (args.video is not None and Path(args.video).is_dir())
            or str(args.output or "").lower().endswith(".jsonl"))


def load_recognizer(args, config):
    """The :class:`~stadnet_keras.inference.offline.Recognizer` of ``--run`` with the backend, depth and person options."""
    from stadnet_keras.inference import Recognizer
    from stadnet_keras.input_rules import InputRules

    rules = InputRules(min_frames=config.prepare.min_frames, fps=args.fps)  # prepare's input rules
    recognizer = Recognizer.from_run(args.run, backend=given_or(args.backend, config.prepare.backend),
                                     depth_estimators=depth_estimators(args, config), person=args.person, rules=rules)
    check_run_crop_size(args, config, recognizer.crop_size, args.run)
    return recognizer


def check_labels(labels, class_names, run) -> None:
    """Raise when a true label is not a class of the run."""
    unknown = sorted({label for label in labels if label is not None and label not in class_names})
    if unknown:
        raise ValueError(f"true label(s) {', '.join(map(repr, unknown[:5]))}{' ...' if len(unknown) > 5 else ''} not classes "
                         f"of {run} ({', '.join(class_names[:10])}{' ...' if len(class_names) > 10 else ''}); give one "
                         f"of them. Received: {len(unknown)} unknown label(s)")


def batch_items(args):
    """The videos of a batch command line (:class:`~stadnet_keras.inference.batch.BatchItem`), checked before any work."""
    from stadnet_keras.inference.batch import items_from_manifest, items_from_paths, labels_from_manifest

    for option, value in (("--render", args.render), ("--pose-dir", args.pose_dir), ("--true-label", args.true_label)):
        if value is not None:
            raise ValueError(f"{option} is for one video; a batch takes --pose-root / a manifest's pose_dir and labels. "
                             f"Received: {option} {value}")
    paths = [path for path in [args.video, *args.more_videos] if path is not None]
    items = items_from_paths(paths, recursive=args.recursive, pose_root=args.pose_root) if paths else []
    if args.manifest is not None:
        items += items_from_manifest(args.manifest, pose_root=args.pose_root)
    if args.labels_from is not None:
        items = labels_from_manifest(items, args.labels_from)
    if not items:
        raise ValueError("no videos to predict: give VIDEO, a folder or --manifest CSV. Received: none")
    return items


def run_batch(args, config) -> int:
    """``stadnet predict`` on a batch: JSON lines to ``--out`` (resumed) or stdout; 0 all ok, 1 any failed."""
    from stadnet_keras.inference.batch import BatchPredictor, ResultsFile

    items = batch_items(args)
    if args.video_batch < 1:
        raise ValueError(f"--video-batch must be at least 1. Received: {args.video_batch}")
    results = ResultsFile(args.output, stream=sys.stdout)
    done = results.resume(retry_failed=not args.no_retry_failed)
    if results.dropped_truncated:
        print(f"{args.output}: dropped a last line cut short (the video in flight when the run stopped)", file=sys.stderr)
    todo = [item for item in items if item.key not in done]
    skipped = [done[item.key] for item in items if item.key in done]
    if skipped:
        print(f"{args.output}: {len(skipped)} of {len(items)} videos already there, skipped"
              + (f" ({results.dropped_failed} failed ones tried again)" if results.dropped_failed else ""), file=sys.stderr)
    failed = [line for line in skipped if line["status"] == "failed"]
    ok = 0
    if todo:
        recognizer = load_recognizer(args, config)
        check_labels([item.label for item in todo], recognizer.class_names, args.run)
        with BatchPredictor(recognizer, video_batch=args.video_batch, top_k=args.top_k, static=not args.no_static,
                            pose_format=args.pose_format) as predictor, results:
            for number, line in enumerate(predictor.predict(todo), start=1):
                results.append(line)
                if line["status"] == "ok":
                    ok += 1
                    top = line["dynamic"][0]
                    said = f"{top['label']} ({top['probability']:.3f})"
                else:
                    failed.append(line)
                    said = f"failed: {line['error']}"
                print(f"[{number}/{len(todo)}] {line['video']}: {said}", file=sys.stderr)
    print(f"{ok} ok, {len(failed)} failed, {len(skipped)} skipped (already in {args.output or 'the output'})"
          + (f"; results in {args.output}" if args.output else ""), file=sys.stderr)
    for line in failed:
        print(f"  failed {line['video']}: {line['error']}", file=sys.stderr)
    return 1 if failed else 0


def run(args) -> int:
    """Runs ``stadnet predict``; prints the JSON on stdout (or writes it to ``--output``); a batch: :func:`run_batch`."""
    check_output_file(args.output, "--output", "predictions.json")
    check_output_file(args.render, "--render", "overlay.webm")
    config = load_command_config(args)
    if is_batch(args):
        return run_batch(args, config)
    if args.video is None:
        raise ValueError("stadnet predict needs a VIDEO, a folder or --manifest CSV. Received: none")
    if not Path(args.video).exists():
        raise ValueError(f"{args.video}: video file not found. Received: a path that does not exist")
    recognizer = load_recognizer(args, config)
    true_label = args.true_label if args.true_label is not None else label_from_manifest(args.labels_from, args.video)
    if true_label is not None and true_label not in recognizer.class_names:
        raise ValueError(f"--true-label {true_label!r} is not a class of {args.run} ({', '.join(recognizer.class_names[:10])}"
                         f"{' ...' if len(recognizer.class_names) > 10 else ''}); give one of them. Received: {true_label!r}")
    result = recognizer.predict_video(args.video, pose_dir=args.pose_dir, top_k=args.top_k, render=args.render,
                                      pose_format=args.pose_format, true_label=true_label)
    if args.no_static:
        result.pop("static")
    text = json.dumps(result, indent=2)
    if args.output:
        from stadnet_keras.io import atomic_write_text

        atomic_write_text(args.output, text + "\n")
    else:
        sys.stdout.write(text + "\n")
    top = result["dynamic"][0]
    truth = "" if true_label is None else f", true {true_label}: {'right' if result['correct'] else 'wrong'}"
    print(f"{Path(args.video).name}: {top['label']} ({top['probability']:.3f}){truth}"
          + (f"; JSON written to {args.output}" if args.output else "")
          + (f"; overlay written to {result['render']}" if result.get("render") else ""), file=sys.stderr)
    return 0
