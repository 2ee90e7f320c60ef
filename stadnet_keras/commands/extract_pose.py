"""``stadnet extract-pose``: video(s) -> OpenPose-format JSON per frame (MediaPipe Holistic).

The work is :func:`stadnet_keras.pose.extract.extract_videos` (layout, resumability and
``failures.csv`` are described there); this module parses the command line.

With ``--from FORMAT`` no backend runs: pose files of another tool (MMPose COCO-WholeBody
JSON, MediaPipe landmark JSON, ``.pose`` files, OpenPose JSON; ``auto`` recognises each)
are written as OpenPose JSON per frame in the same layout, with the same done-markers and
``failures.csv`` (:func:`stadnet_keras.pose.formats.convert_to_openpose`).

Example:
    ``stadnet extract-pose clips/ --out pose/ --workers 2``
    ``stadnet extract-pose mmpose_predictions/ --from mmpose --out pose/``
"""

from __future__ import annotations

import argparse

from stadnet_keras.commands.options import add_person_option


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet extract-pose``."""
    from stadnet_keras.pose.backends import BACKENDS
    from stadnet_keras.pose.formats import FORMAT_CHOICES  # NumPy only, like the backends table

    parser.add_argument("input", metavar="VIDEO_OR_DIR", help="a video file, or a folder searched recursively for videos")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (one sub-folder per video)")
    parser.add_argument("--backend", default="mediapipe", choices=sorted(BACKENDS), help="pose extractor (default: mediapipe)")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes, each with its own model (default: 1)")
    parser.add_argument("--model-complexity", type=int, default=1, choices=(0, 1, 2),
                        help="MediaPipe pose model; only 1 ships with the mediapipe wheel (default: 1)")
    parser.add_argument("--visibility-threshold", type=float, default=0.3,
                        help="body landmarks with lower visibility are written as missing (default: 0.3)")
    parser.add_argument("--min-detection-confidence", type=float, default=0.5)
    parser.add_argument("--max-frames", type=int, default=None, help="only the first N frames of each video")
    parser.add_argument("--force", action="store_true", help="redo videos that are already done")
    parser.add_argument("--from", dest="source_format", default=None, choices=FORMAT_CHOICES, metavar="FORMAT",
                        help="convert another tool's pose files instead of running a backend: "
                             f"{', '.join(FORMAT_CHOICES)} (auto: recognised per file)")
    parser.add_argument("--width", type=int, default=0, help="with --from: frame width, for landmark files that lack it")
    parser.add_argument("--height", type=int, default=0, help="with --from: frame height, for landmark files that lack it")
    add_person_option(parser)


def run(args) -> int:
    """Runs ``stadnet extract-pose``; 1 when any video failed."""
    import importlib.util
    import os

    from stadnet_keras.pose.extract import extract_videos

    if args.source_format is not None:
        from stadnet_keras.pose.formats import convert_to_openpose

        converted = convert_to_openpose(args.input, args.out, format=args.source_format, width=args.width,
                                        height=args.height, force=args.force)
        print(converted.summary())
        return 1 if converted.failures else 0
    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1. Received: {args.workers}")
    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames must be at least 1. Received: {args.max_frames}")
    if args.backend == "mediapipe" and importlib.util.find_spec("mediapipe") is None:
        raise ValueError(
            "the MediaPipe pose backend needs the `mediapipe` package: pip install 'stadnet-keras[mediapipe]' "
            "(mediapipe==0.10.21). Received: --backend mediapipe without mediapipe installed"
        )
    os.environ.setdefault("GLOG_minloglevel", "2")  # MediaPipe's C++ logging, in this command's processes only
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    backend_kwargs = {
        "model_complexity": args.model_complexity,
        "visibility_threshold": args.visibility_threshold,
        "min_detection_confidence": args.min_detection_confidence,
        "person": args.person,
    }
    result = extract_videos(args.input, args.out, backend=args.backend, workers=args.workers,
                            backend_kwargs=backend_kwargs, max_frames=args.max_frames, force=args.force)
    print(result.summary())
    return 1 if result.failures else 0
