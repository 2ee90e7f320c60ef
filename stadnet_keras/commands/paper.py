"""``stadnet paper`` (``make train-chalearn`` / ``make train-praxis``): the paper's full pipeline on real data.

    stadnet paper chalearn --data /path/to/IsoGD [--pose /path/to/openpose] [--split paper|official]
    stadnet paper praxis --data manifest.csv

The plan of :func:`stadnet_keras.pipeline.plan` with the ``chalearn`` / ``praxis`` preset
(each step a ``stadnet`` command, printed before it runs, skipped when its output
exists, so a cluster job can be resubmitted until it finishes):

1. ``prepare``: pose (OpenPose JSON from ``--pose``, else MediaPipe Holistic), skeleton
   filter, learned depth, ``x_dyn``, 224-px oriented hand crops, 40-frame sequences
   (the preset's ``prepare`` section; ``--size``, ``--workers`` and ``--set`` change it).
2. the static hand detector: ``--static-detector PATH`` (a trained ``.keras``), or
   ``--static-data DIR`` (folder-per-class hand images) to train one with
   ``train-static`` from ImageNet weights. OpenSign, which the paper fine-tuned on, is
   not public; without either option the ImageNet-initialised detector is used as is
   (``train-static --epochs 0``: its 1024-d embedding layer untrained).
3. ``embed``: 1024-d embeddings of every crop.
4. ``train --config chalearn|praxis``: pre-training on the 47 most frequent classes,
   transfer to all classes, the four phases, with the paper's hyper-parameters.
5. ``evaluate``: Table 1 / Table 2 with this run's row, confusion matrix, curves.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

MISSING_DATA = {
    "chalearn": (
        "make train-chalearn needs the ChaLearn LAP IsoGD data set (about 47,930 RGB-D clips).\n"
        "  1. Request it from the ChaLearn LAP site (IsoGD, 'Isolated Gesture Recognition', 2016) and unpack it so that\n"
        "     DATA/train/001/M_00001.avi ... and DATA/train_list.txt, valid_list.txt, test_list.txt exist\n"
        "     (use the labelled valid/test lists released after the challenge for the 'paper' split).\n"
        "  2. Optionally run OpenPose on every M_*.avi and pass the JSON root as POSE=/path (else MediaPipe runs).\n"
        "  3. make train-chalearn DATA=/path/to/IsoGD [POSE=/path/to/openpose_json] [SPLIT=paper|official]\n"
        "Received: DATA is empty"
    ),
    "praxis": (
        "make train-praxis needs the Praxis gesture data set (Negin et al. 2018, INRIA; 60 subjects, Kinect V2).\n"
        "  1. Request it from its authors and write a manifest CSV with the header video,label,split,subject\n"
        "     listing the 1247 'correct' clips of the 14 dynamic gestures (paths relative to the CSV).\n"
        "  2. make train-praxis DATA=/path/to/manifest.csv\n"
        "Received: DATA is empty"
    ),
}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet paper``."""
    parser.add_argument("dataset", choices=("chalearn", "praxis"))
    parser.add_argument("--data", default="", help="IsoGD root (chalearn) or manifest CSV (praxis)")
    parser.add_argument("--pose", default="", help="OpenPose JSON root (optional; else MediaPipe Holistic)")
    parser.add_argument("--split", default="paper", choices=("paper", "official"), help="IsoGD split (default paper)")
    parser.add_argument("--out", default=None, help="working folder (default runs/<dataset>)")
    parser.add_argument("--static-detector", default=None, help="trained static detector .keras to use")
    parser.add_argument("--static-data", default=None, help="folder-per-class hand images to train the static detector")
    parser.add_argument("--workers", type=int, default=None, help="preparation worker processes (default: the preset's prepare.workers, 4)")
    parser.add_argument("--size", type=int, default=None, help="hand crop side (default: the preset's prepare.crop_size, 224 as in the released code)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="pipeline config overrides (any section: prepare.*, static_detector.*, training.*, ...)")
    parser.add_argument("--dry-run", action="store_true", help="print the commands without running them")


def paper_plan(args):
    """The :func:`~stadnet_keras.pipeline.plan` of ``make train-chalearn`` / ``make train-praxis``."""
    from stadnet_keras.pipeline import plan

    settings = list(args.set)
    if args.size is not None:
        settings.append(f"prepare.crop_size={args.size}")
    if args.workers is not None:
        settings.append(f"prepare.workers={args.workers}")
    chalearn = args.dataset == "chalearn"
    return plan(args.out or f"runs/{args.dataset}", config=args.dataset, settings=settings, data=args.data,
                data_format="isogd" if chalearn else "manifest", pose_root=args.pose or None,
                split=args.split if chalearn else None, static=args.static_data or "initial",
                static_detector=args.static_detector, dataset=args.dataset)


def run(args) -> int:
    """Runs the paper's pipeline; 2 without data, else the first failing step's status."""
    from stadnet_keras.pipeline import StepFailed, run_steps

    if not args.data:
        print(MISSING_DATA[args.dataset], file=sys.stderr)
        return 2
    if not Path(args.data).exists():
        print(f"{args.data}: not found. Received: DATA={args.data}", file=sys.stderr)
        return 2
    try:
        run_steps(paper_plan(args), dry_run=args.dry_run)
    except StepFailed as error:
        print(f"stadnet paper: {error} (the same make command)", file=sys.stderr)
        return error.code
    return 0
