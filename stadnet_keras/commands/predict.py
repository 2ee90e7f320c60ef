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
    parser.add_argument("--output", default=None, help="also write the JSON to this file")
    parser.add_argument("--no-static", action="store_true", help="leave the per-frame static gestures out of the JSON")
    add_config_options(parser)


def run(args) -> int:
    """Runs ``stadnet predict``; prints the JSON on stdout."""
    from stadnet_keras.inference import Recognizer

    config = load_command_config(args)
    if not Path(args.video).exists():
        raise ValueError(f"{args.video}: video file not found. Received: a path that does not exist")
    recognizer = Recognizer.from_run(args.run, backend=given_or(args.backend, config.prepare.backend),
                                     depth_estimators=depth_estimators(args, config))
    check_run_crop_size(args, config, recognizer.image_size, args.run)
    result = recognizer.predict_video(args.video, pose_dir=args.pose_dir, top_k=args.top_k, render=args.render,
                                      pose_format=args.pose_format)
    if args.no_static:
        result.pop("static")
    text = json.dumps(result, indent=2)
    if args.output:
        from stadnet_keras.io import atomic_write_text

        atomic_write_text(args.output, text + "\n")
    sys.stdout.write(text + "\n")
    top = result["dynamic"][0]
    print(f"{Path(args.video).name}: {top['label']} ({top['probability']:.3f})"
          + (f"; overlay written to {result['render']}" if result.get("render") else ""), file=sys.stderr)
    return 0
