"""``stadnet evaluate``: metrics, tables and figures of a trained run.

The work is :func:`stadnet_keras.evaluation.evaluate.evaluate_run`.

Example:
    stadnet evaluate --run runs/chalearn --split test --dataset chalearn
"""

from __future__ import annotations

import argparse


#: :data:`stadnet_keras.metrics.PAPER_THRESHOLD` as the help text shows it (``--help`` stays free of scikit-learn)
PAPER_THRESHOLD_TEXT = "0.65"


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet evaluate``."""
    from stadnet_keras.commands.options import add_pose_format_option
    from stadnet_keras.evaluation.tables import DATASETS

    parser.add_argument("--run", required=True, metavar="RUN", help="training run directory (head.keras, data.json, ...)")
    parser.add_argument("--embeddings", metavar="EMB.h5", default=None, help="embeddings file (default: the one in RUN/data.json)")
    parser.add_argument("--split", default="test", help="split to evaluate: train, valid, test or all (default: test)")
    parser.add_argument("--out", metavar="DIR", default=None, help="output folder (default: RUN/evaluation/SPLIT)")
    parser.add_argument("--dataset", choices=DATASETS, default=None,
                        help="which paper table to compare with (default: from the run's config, else custom)")
    parser.add_argument("--batch-size", type=int, default=64, help="videos per prediction batch (default: 64)")
    parser.add_argument("--threshold", type=float, default=None,  # metrics.PAPER_THRESHOLD: importing it loads scikit-learn
                        help=f"threshold of the thresholded exact-match score (default: {PAPER_THRESHOLD_TEXT}, the "
                             "released evaluation script's)")
    parser.add_argument("--timing-repeats", type=int, default=20,
                        help="timed batch-1 head predictions for the per-video time (0: skip; default: 20)")
    parser.add_argument("--videos", nargs="+", default=None, metavar="VIDEO",
                        help="also time the whole pipeline (pose, depth, crops, CNN, head) on these videos")
    parser.add_argument("--pose-root", default=None,
                        help="with --videos: pose root, <pose-root>/<video stem>/ (OpenPose JSON) or <video stem>.json / "
                             ".pose of another tool (else MediaPipe runs)")
    add_pose_format_option(parser)


def run(args) -> int:
    """Evaluate ``args.run`` and print a summary; returns the exit status."""
    from stadnet_keras.evaluation.evaluate import evaluate_run
    from stadnet_keras.evaluation.tables import format_percent

    from stadnet_keras.metrics import PAPER_THRESHOLD

    threshold = PAPER_THRESHOLD if args.threshold is None else args.threshold
    if args.timing_repeats < 0:
        raise ValueError(f"--timing-repeats must be >= 0. Received: {args.timing_repeats}")
    end_to_end = None
    if args.videos:
        from pathlib import Path

        from stadnet_keras.inference import Recognizer

        recognizer = Recognizer.from_run(args.run)

        def end_to_end(video):
            pose_dir = Path(args.pose_root) / Path(video).stem if args.pose_root else None
            return recognizer.predict_video(video, pose_dir=pose_dir, pose_format=args.pose_format)

    report = evaluate_run(
        args.run, embeddings=args.embeddings, split=args.split, out=args.out, dataset=args.dataset,
        batch_size=args.batch_size, threshold=threshold, timing_repeats=args.timing_repeats,
        end_to_end=end_to_end, end_to_end_videos=args.videos,
    )
    print(
        f"{report['split']}: {report['num_samples']} videos, top-1 {format_percent(report['top1_accuracy'])} %, "
        f"top-5 {format_percent(report['top5_accuracy'])} %, mean class {format_percent(report['mean_class_accuracy'])} %, "
        f"thresholded {format_percent(report['thresholded_accuracy'])} %"
    )
    for timing in report["timings"]:
        print(f"time per video ({timing['method']}): {timing['median_ms']:.2f} ms on {timing['device']}")
    if report["synthetic"]:
        print("synthetic data: NOT a reproduction of the paper")
    print(f"wrote {', '.join(report['files'])} to {report['output_dir']}")
    return 0
