"""``stadnet synth``: write the synthetic IsoGD-format data set.

The set itself (classes, layout, defects) is described in :mod:`stadnet_keras.data.synthetic`.

Example:
    ``stadnet synth --out /tmp/synth --classes 2x2 --videos-per-class 6``
"""

from __future__ import annotations

import argparse


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet synth``."""
    from stadnet_keras.data.synthetic import SHAPES, TRAJECTORIES

    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--classes", default="2x2", help="class grid 'TxS' (trajectories x hand shapes) or a number (default 2x2 = 4 classes)")
    parser.add_argument("--trajectories", default=None, help=f"comma-separated trajectory names from {','.join(TRAJECTORIES)}")
    parser.add_argument("--shapes", default=None, help=f"comma-separated hand shapes from {','.join(SHAPES)}")
    parser.add_argument("--videos-per-class", type=int, default=6, help="training videos per class (default 6)")
    parser.add_argument("--valid-per-class", type=int, default=2, help="validation videos per class (default 2)")
    parser.add_argument("--test-per-class", type=int, default=2, help="test videos per class (default 2)")
    parser.add_argument("--min-frames", type=int, default=20, help="shortest video in frames (default 20)")
    parser.add_argument("--max-frames", type=int, default=50, help="longest video in frames (default 50)")
    parser.add_argument("--subjects", type=int, default=10, help="size of the subject pool (default 10)")
    parser.add_argument("--noise", type=float, default=1.0, help="scale of keypoint noise and drop-outs (0 = exact)")
    parser.add_argument("--seed", type=int, default=0, help="master seed (default 0)")


def run(args) -> int:
    """Runs ``stadnet synth``; returns the exit status."""
    from stadnet_keras.data.synthetic import write_synthetic_dataset

    trajectories = args.trajectories.split(",") if args.trajectories else None
    shapes = args.shapes.split(",") if args.shapes else None
    classes = args.classes
    if trajectories or shapes:
        classes = f"{len(trajectories) if trajectories else 2}x{len(shapes) if shapes else 2}"
    for name in ("videos_per_class", "valid_per_class", "test_per_class"):
        if getattr(args, name) < 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0. Received: {getattr(args, name)}")
    result = write_synthetic_dataset(
        args.out, classes=classes, videos_per_class=args.videos_per_class, valid_per_class=args.valid_per_class,
        test_per_class=args.test_per_class, min_frames=args.min_frames, max_frames=args.max_frames,
        subjects=args.subjects, seed=args.seed, noise=args.noise, trajectories=trajectories, shapes=shapes,
        progress=True,
    )
    print(
        f"synth: {len(result.records)} videos ({result.frames} frames), {len(result.class_names)} classes "
        f"{result.class_names} in {result.seconds:.1f} s -> {result.root}"
    )
    return 0
