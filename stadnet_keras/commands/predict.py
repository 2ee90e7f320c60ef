"""``stadnet predict VIDEO --run RUN_DIR``: dynamic and per-frame static gestures of one clip, as JSON."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("video", help="any video file OpenCV reads (any resolution and frame rate)")
    parser.add_argument("--run", required=True, help="training run directory (head.keras, static_detector.keras, ...)")
    parser.add_argument("--pose-dir", default=None, help="OpenPose JSON of this video (else MediaPipe Holistic runs)")
    parser.add_argument("--render", default=None, help="write an overlay video (.webm plays in browsers; .mp4/.avi) or one .png frame")
    parser.add_argument("--top-k", type=int, default=5, help="dynamic gestures listed (default 5)")
    parser.add_argument("--backend", default="mediapipe", help="pose backend when --pose-dir is not given")
    parser.add_argument("--depth-weights", default=None, help="depth estimator folder (default: shipped weights/depth)")
    parser.add_argument("--output", default=None, help="also write the JSON to this file")
    parser.add_argument("--no-static", action="store_true", help="leave the per-frame static gestures out of the JSON")


def run(args) -> int:
    from stadnet_keras.inference import Recognizer

    if not Path(args.video).exists():
        raise ValueError(f"{args.video}: video file not found. Received: a path that does not exist")
    depth = None
    if args.depth_weights:
        from stadnet_keras.depth.estimators import load_depth_estimators

        depth = load_depth_estimators(args.depth_weights)
    recognizer = Recognizer.from_run(args.run, backend=args.backend, depth_estimators=depth)
    result = recognizer.predict_video(args.video, pose_dir=args.pose_dir, top_k=args.top_k, render=args.render)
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
