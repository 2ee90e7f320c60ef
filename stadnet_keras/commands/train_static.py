"""``stadnet train-static``: train the static hand gesture detector ``g_sta``.

The data sources, the augmentation and the outputs are described in
:mod:`stadnet_keras.training.static`. Input size, initial weights, epochs, batch size,
learning rate and eager mode come from the pipeline config (section ``static_detector``;
``--config``, ``--set``) unless given as options here.

DATA is a folder with one sub-folder of images per class, or a features file. The images
may be photos of people (``--photos people``): the hand is found with the pipeline's pose
models (MediaPipe Holistic in still-image mode, MediaPipe Hands for a hand it misses) and
cropped as ``stadnet prepare`` crops a video frame (oriented along the forearm, sized
from the learned depth; the hand's own box where no body is visible), the raised hand
when two are found. Or they may be ready hand crops (``--photos crops``), used as they
are. The default ``--photos auto`` decides per image: one within 2 % of square with no
body in it is a crop, any other a photo. The crops go to ``OUT/hand_crops/`` (listed in
``OUT/hand_crops.csv``; a rerun with the same photos and settings reuses them), and the
photos with no hand found are left out, listed on standard error and in
``OUT/failures.csv``. The pose backend, person choice and depth weights are the
pipeline config's (``prepare.backend``, ``depth.weights``; ``--person``, ``--depth-weights``).

The detector takes the crops of its training data: with a features file, the file's crop
side ``S`` (a different ``--input-size`` / ``static_detector.input_size`` is an error,
never a silent resize); with an image folder, ``static_detector.input_size`` or else
``prepare.crop_size``, the side ``stadnet prepare`` cuts. ``--epochs 0`` saves the
initial detector (e.g. ImageNet weights, untrained top layers) without training; DATA may
then be left out.

Nothing is downloaded unless asked: the default ``--weights none`` trains Inception V3
from scratch; ``--weights imagenet`` needs Keras' one-time download of the ImageNet
weights (offline, a one-line error says how to pass the local file instead).

Progress: a line stating the crops, epochs and steps, then Keras' per-batch bar in a
terminal or one line per epoch in a log (``--progress`` to choose).

Example:
    ``stadnet train-static features.h5 --out static/ --config demo``
    ``stadnet train-static hand_photos/ --out static/ --weights imagenet --input-size 224``
    ``stadnet train-static crops/ --out static/ --photos crops``
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stadnet_keras.commands.options import (
    add_config_options,
    add_person_option,
    add_progress_option,
    features_crop_size,
    given_or,
    load_command_config,
)
from stadnet_keras.data.hand_photos import PHOTO_MODES
from stadnet_keras.parameters import MIN_CROP_SIZE, check_crop_size


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet train-static``."""
    parser.add_argument("data", type=Path, metavar="DATA", nargs="?", default=None,
                        help="folder with one sub-folder of images per class (photos of people or hand crops), "
                             "or a features HDF5 with static labels")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--input-size", type=int, default=None,
                        help=f"crop side in pixels, >= {MIN_CROP_SIZE} (default: static_detector.input_size, else the features "
                             "file's crop size, else prepare.crop_size)")
    parser.add_argument("--weights", default=None, metavar="none|imagenet|PATH",
                        help="initial weights: none (from scratch), imagenet (downloaded by Keras once) or a weights "
                             "file (default: static_detector.weights, none)")
    parser.add_argument("--epochs", type=int, default=None,
                        help="training epochs; 0 saves the initial detector untrained (default: static_detector.epochs, 10)")
    parser.add_argument("--batch-size", type=int, default=None, help="crops per batch (default: static_detector.batch_size, 32)")
    parser.add_argument("--learning-rate", type=float, default=None,
                        help="Adam learning rate (default: static_detector.learning_rate, 1e-4)")
    parser.add_argument("--validation-split", type=float, default=0.2,
                        help="held-out fraction when the data has no valid split (default: 0.2)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--flip", action="store_true", help="also mirror crops horizontally (off: left/right matters)")
    parser.add_argument("--no-augment", action="store_true", help="no augmentation")
    parser.add_argument("--max-rotation", type=float, default=15.0, help="rotation range in degrees (default: 15)")
    parser.add_argument("--bn-recalibration-batches", type=int, default=None,
                        help="batches over which BatchNorm statistics are re-estimated after training (0: off; "
                             "default: static_detector.bn_recalibration_batches, 50)")
    parser.add_argument("--batch-norm-momentum", type=float, default=None, metavar="M",
                        help="BatchNorm momentum while training, in [0, 1) (short runs from scratch: 0.9; "
                             "default: static_detector.batch_norm_momentum, Inception V3's 0.99)")
    parser.add_argument("--frame-stride", type=int, default=None, metavar="K",
                        help="features file: train and validate on the crops of every K-th frame (neighbouring "
                             "frames are near copies; default: static_detector.frame_stride, 1)")
    parser.add_argument("--photos", choices=PHOTO_MODES, default=None,
                        help="what an image folder holds: people (photos of people: the hand is found and cropped as "
                             "the pipeline crops it), crops (ready hand crops, used as they are) or auto (default: per "
                             "image, one within 2%% of square with no body in it is a crop, any other a photo)")
    add_person_option(parser)
    parser.add_argument("--depth-weights", default=None,
                        help="photos of people: depth estimator folder (default: depth.weights, the shipped weights/depth)")
    add_progress_option(parser)
    parser.add_argument("--run-eagerly", action="store_true",
                        help="no graph tracing (quicker for a few tiny steps, slower for real training; "
                             "default: static_detector.run_eagerly)")
    add_config_options(parser)


def _is_features_file(data: Path) -> bool:
    return not data.is_dir() and (data.suffix.lower() in (".h5", ".hdf5") or data.is_file())


def detector_crop_size(args, config) -> int:
    """The detector's crop side: ``--input-size``, the config, the features file, ``prepare.crop_size``.

    Raises:
        ValueError: a features file whose crops differ from an input size that was asked for.
    """
    asked, source = args.input_size, "--input-size"
    if asked is None and config.static_detector.input_size is not None:
        asked, source = config.static_detector.input_size, "static_detector.input_size"
    if args.data is not None and _is_features_file(args.data):
        size = features_crop_size(args.data)
        if asked is not None:
            check_crop_size(size, str(args.data), asked, source,
                            f"leave {source} unset to train on the file's {size}-px crops, or prepare the "
                            f"features again with `stadnet prepare --size {asked}`")
        return size
    return int(asked if asked is not None else config.prepare.crop_size)


def save_initial_detector(out: Path, size: int, weights) -> Path:
    """``OUT/static_detector.keras``: Inception V3 with ``weights`` and untrained top layers."""
    from stadnet_keras.io import atomic_path
    from stadnet_keras.training.static import build_detector

    path = Path(out) / "static_detector.keras"
    detector = build_detector(int(size), weights=weights)
    with atomic_path(path) as temporary:
        detector.save(str(temporary))
    return path


def photo_cropper(args, config, size):
    """The :class:`~stadnet_keras.data.hand_photos.HandPhotoCropper` of an image folder (None for a features
    file or ``--photos crops``): the config's backend, ``--person`` and the depth weights.

    Raises:
        ValueError: ``--photos`` or ``--depth-weights`` with a features file.
    """
    if args.data is None or _is_features_file(args.data):
        given = [name for name, value in (("--photos", args.photos), ("--depth-weights", args.depth_weights)) if value]
        if given and args.data is not None:
            raise ValueError(f"{' and '.join(given)} only apply to an image folder; {args.data} is a features file. "
                             f"Received: {' '.join(given)}")
        return None
    if args.photos == "crops":
        return None
    from stadnet_keras.data.hand_photos import HandPhotoCropper

    return HandPhotoCropper(size, args.photos or "auto", backend=config.prepare.backend, person=args.person,
                            depth_weights=given_or(args.depth_weights, config.depth.weights) or None,
                            **config.prepare.mediapipe)


def run(args) -> int:
    """Runs ``stadnet train-static``; returns the exit status."""
    from stadnet_keras.config import detector_weights

    config = load_command_config(args)
    settings = config.static_detector
    epochs = given_or(args.epochs, settings.epochs)
    if epochs < 0:
        raise ValueError(f"--epochs must be >= 0. Received: {epochs}")
    if args.data is None and epochs > 0:
        raise ValueError("DATA (an image folder or a features HDF5) is needed to train; only --epochs 0 goes "
                         "without. Received: no DATA")
    size = detector_crop_size(args, config)
    weights = detector_weights(given_or(args.weights, settings.weights))
    if epochs == 0:
        path = save_initial_detector(args.out, size, weights)
        print(f"wrote {path}: the initial detector ({size}-px crops, weights {weights}), not trained")
        return 0
    from stadnet_keras.training.static import train_static_detector

    cropper = photo_cropper(args, config, size)
    try:
        metrics = train_static_detector(
            args.data,
            args.out,
            crop_size=size,
            weights=weights,
            epochs=epochs,
            batch_size=given_or(args.batch_size, settings.batch_size),
            learning_rate=given_or(args.learning_rate, settings.learning_rate),
            validation_split=args.validation_split,
            seed=args.seed,
            augment=not args.no_augment,
            flip=args.flip,
            max_rotation=args.max_rotation,
            verbose=args.progress,
            run_eagerly=args.run_eagerly or settings.run_eagerly,
            bn_recalibration_batches=given_or(args.bn_recalibration_batches, settings.bn_recalibration_batches),
            frame_stride=given_or(args.frame_stride, settings.frame_stride),
            batch_norm_momentum=given_or(args.batch_norm_momentum, settings.batch_norm_momentum),
            graph_optimizer=settings.graph_optimizer,
            photos=args.photos or "auto",
            cropper=cropper,
        )
    finally:
        if cropper is not None:
            cropper.close()
    print(
        f"{metrics['evaluated_on']} accuracy {metrics['accuracy']:.1%} on {metrics['num_evaluated']} crops "
        f"({metrics['num_train']} trained); wrote {Path(args.out) / 'static_detector.keras'}, metrics.json, "
        "confusion.csv, confusion.png"
    )
    return 0
