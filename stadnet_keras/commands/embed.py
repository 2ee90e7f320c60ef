"""``stadnet embed``: features HDF5 -> embeddings HDF5 with a static detector.

Loads the detector (the models stage) and hands it to
:func:`stadnet_keras.data.embed.embed_features`, which writes the embeddings file. The
frames per detector call come from the pipeline config (``static_detector.embed_batch_size``)
unless ``--batch-size`` is given. A detector whose input side differs from the file's
crops is an error before any work, naming both sizes.

Example:
    ``stadnet embed features.h5 --detector static/static_detector.keras --out embeddings.h5``
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stadnet_keras.commands.options import (
    add_config_options,
    add_wait_option,
    check_output_file,
    features_crop_size,
    given_or,
    load_command_config,
)
from stadnet_keras.parameters import check_crop_size


def configure_parser(parser: argparse.ArgumentParser):
    """Arguments of ``stadnet embed``."""
    parser.add_argument("features", type=Path, metavar="FEATURES.h5", help="features HDF5 (from `stadnet prepare`)")
    parser.add_argument("--detector", type=Path, required=True, metavar="PATH",
                        help="static detector .keras file (from `stadnet train-static`)")
    parser.add_argument("--out", type=Path, required=True, metavar="EMB.h5", help="embeddings HDF5 to write")
    parser.add_argument("--batch-size", type=int, default=None,
                        help="frames per detector call (default: static_detector.embed_batch_size, 64)")
    parser.add_argument("--overwrite", action="store_true", help="recompute even if the output exists")
    parser.add_argument("--restart", action="store_true",
                        help="discard an unfinished OUT.partial of an earlier run (another detector, other features) "
                             "instead of continuing it")
    add_wait_option(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_options(parser)


def run(args) -> int:
    """Runs ``stadnet embed``; returns the exit status."""
    import keras

    from stadnet_keras.data.embed import embed_features
    from stadnet_keras.models.static_detector import static_class_names

    check_output_file(args.out, "--out", "embeddings.h5")
    config = load_command_config(args)
    if not Path(args.detector).exists():
        raise FileNotFoundError(f"{args.detector}: static detector file not found")
    crop_size = features_crop_size(args.features)
    detector = keras.saving.load_model(str(args.detector), safe_mode=True)
    check_crop_size(crop_size, str(args.features), int(detector.input_shape[1]), f"the detector {args.detector}",
                    f"train a detector for these crops (`stadnet train-static PHOTOS/ --out DIR --input-size {crop_size}`; "
                    f"`stadnet train-static {args.features} --out DIR` takes the file's size) or prepare the features "
                    f"again with `stadnet prepare ... --size {int(detector.input_shape[1])}`")
    result = embed_features(
        args.features,
        detector,
        args.out,
        static_class_names=static_class_names(detector),
        detector_label=str(Path(args.detector).resolve()),
        detector_file=args.detector,
        restart=args.restart,
        wait=args.wait,
        batch_size=given_or(args.batch_size, config.static_detector.embed_batch_size),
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
