"""``stadnet predict VIDEO --run RUN_DIR``: dynamic and per-frame static gestures of one clip, as JSON.

The pose backend and the depth weights come from the pipeline config (``prepare.backend``,
``depth.weights``; ``--config``, ``--set``) unless given as options. Crops are cut at the
run's static detector input size; with ``--config`` / ``--set``, a config whose crop size
differs is an error before any work.

Example:
    ``stadnet predict clip.mp4 --run demo_output/train --render overlay.webm --top-k 5``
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
    check_run_crop_size,
    depth_estimators,
    given_or,
    load_command_config,
)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet predict``."""
    parser.add_argument("video", help="any video file OpenCV reads (any resolution and frame rate)")
    parser.add_argument("--run", required=True, help="training run directory (head.keras, static_detector.keras, ...)")
    parser.add_argument("--pose-dir", default=None,
                        help="this video's pose from another tool: OpenPose JSON folder, MMPose or MediaPipe JSON, .pose file "
                             "(else MediaPipe Holistic runs)")
    add_pose_format_option(parser)
    parser.add_argument("--render", default=None, help="write an overlay video (.webm plays in browsers; .mp4/.avi) or one .png frame")
    parser.add_argument("--top-k", type=int, default=5, help="dynamic gestures listed (default 5)")
    parser.add_argument("--backend", default=None,
                        help="pose backend when --pose-dir is not given (default: prepare.backend, mediapipe)")
    parser.add_argument("--depth-weights", default=None,
                        help="depth estimator folder (default: depth.weights, the shipped weights/depth)")
    parser.add_argument("--output", default=None, help="write the JSON to this file instead of stdout")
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


def run(args) -> int:
    """Runs ``stadnet predict``; prints the JSON on stdout (or writes it to ``--output``)."""
    from stadnet_keras.inference import Recognizer

    config = load_command_config(args)
    if not Path(args.video).exists():
        raise ValueError(f"{args.video}: video file not found. Received: a path that does not exist")
    recognizer = Recognizer.from_run(args.run, backend=given_or(args.backend, config.prepare.backend),
                                     depth_estimators=depth_estimators(args, config), person=args.person)
    check_run_crop_size(args, config, recognizer.image_size, args.run)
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
