"""``stadnet embed``: features HDF5 -> embeddings HDF5 with a static detector.

Loads the detector (the models stage) and hands it to
:func:`stadnet_keras.data.embed.embed_features`, which writes the embeddings file.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def configure_parser(parser: argparse.ArgumentParser):
    """Arguments of ``stadnet embed``."""
    parser.add_argument("features", type=Path, metavar="FEATURES.h5", help="features HDF5 (from `stadnet prepare`)")
    parser.add_argument("--detector", type=Path, required=True, metavar="PATH",
                        help="static detector .keras file (from `stadnet train-static`)")
    parser.add_argument("--out", type=Path, required=True, metavar="EMB.h5", help="embeddings HDF5 to write")
    parser.add_argument("--batch-size", type=int, default=64, help="frames per detector call (default: 64)")
    parser.add_argument("--overwrite", action="store_true", help="recompute even if the output exists")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    """Runs ``stadnet embed``; returns the exit status."""
    import keras

    from stadnet_keras.data.embed import embed_features
    from stadnet_keras.models.static_detector import static_class_names

    if not Path(args.detector).exists():
        raise FileNotFoundError(f"{args.detector}: static detector file not found")
    detector = keras.saving.load_model(str(args.detector), safe_mode=True)
    result = embed_features(
        args.features,
        detector,
        args.out,
        static_class_names=static_class_names(detector),
        detector_label=str(Path(args.detector).resolve()),
        batch_size=args.batch_size,
        overwrite=args.overwrite,
        progress=not args.no_progress,
    )
    if result["frames_embedded"] == 0 and result["frames_absent"] == 0 and result["complete"]:
        print(f"{result['path']}: already complete ({result['samples']} samples); use --overwrite to recompute")
    else:
        print(
            f"{result['path']}: {result['done']}/{result['samples']} samples; this run embedded "
            f"{result['frames_embedded']} hand crops, {result['frames_absent']} absent (zero embeddings)"
        )
    return 0 if result["complete"] else 1
