"""``stadnet prepare``: videos (+ pose) -> features HDF5 (x_dyn, hand crops).

The per-video pipeline, the work folder, sharding and ``failures.csv`` are described in
:mod:`stadnet_keras.data.prepare`; the data sources in :mod:`stadnet_keras.data.sources`, which
:func:`load_records` maps the source options onto. Crop size, frames per clip, layout, minimum length,
workers and the depth weights come from the pipeline config (``--config``, ``--set``,
sections ``prepare`` and ``depth``) unless given as options here.

Example:
    ``stadnet prepare --isogd /data/IsoGD --pose-root /data/IsoGD_openpose --split paper
    --config chalearn --out features.h5 --workers 8``
"""

from __future__ import annotations

import argparse
import dataclasses
from functools import partial
from pathlib import Path

from stadnet_keras.commands.options import (
    add_config_options, add_person_option, add_wait_option, check_output_file, given_or, load_command_config,
)
from stadnet_keras.parameters import CROP_SIZE, MIN_CROP_SIZE, SEQUENCE_LENGTH


def _workers(value: str):
    """``--workers``: a count >= 1 or ``auto``."""
    if value.strip().lower() == "auto":
        return "auto"
    try:
        count = int(value)
    except ValueError:
        count = 0
    if count < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1 or 'auto'. Received: {value!r}")
    return count


def _holdout(value: str):
    """``--holdout VALID,TEST``."""
    from stadnet_keras.data.records import parse_holdout

    try:
        return parse_holdout(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet prepare``."""
    from stadnet_keras.data.isogd import SPLITS
    from stadnet_keras.data.records import DEFAULT_HOLDOUT, SPLIT_METHODS

    source = parser.add_argument_group("data source (one of)")
    source.add_argument("--isogd", metavar="ROOT", help="IsoGD root holding train/ valid/ test/ and the *_list.txt files")
    source.add_argument("--lists", help="IsoGD list files (comma-separated, relative to ROOT; default: the three standard ones)")
    source.add_argument("--manifest", metavar="CSV", help="manifest CSV: video,label[,split][,subject][,pose_dir]")
    source.add_argument("--folder", metavar="ROOT", help="folder-per-class layout ROOT/<label>/<clip> (its manifest is written next to --out)")
    parser.add_argument("--out", required=True, help="features HDF5 to write (e.g. features.h5)")
    parser.add_argument("--pose-root", help="OpenPose JSON root: <pose-root>/<video path without suffix>/*_keypoints.json (default: MediaPipe)")
    parser.add_argument("--static-labels", help="root of per-frame static labels <root>/<video without suffix>.csv")
    parser.add_argument("--split", default="official", choices=SPLITS, help="'official' (as listed) or 'paper' (random re-split, seed 7)")
    own = parser.add_argument_group("splits of --folder / --manifest when the source gives none (no split folders, "
                                    "no split column)")
    own.add_argument("--split-by", choices=SPLIT_METHODS, default="auto",
                     help="subject: whole subjects held out; clip: a seeded fraction of each class; none: all train; "
                          "default auto: subject when every clip has one, else clip")
    own.add_argument("--holdout", type=_holdout, default=DEFAULT_HOLDOUT, metavar="VALID,TEST",
                     help="fractions of the clips (or subjects) held out for valid and test (default 0.2,0.2)")
    own.add_argument("--split-seed", type=int, default=7, help="seed of the split draw (default 7)")
    own.add_argument("--subject-pattern", default=None, metavar="REGEX",
                     help="subject from the clip's file name, e.g. '^(s\\d+)_' (default: ROOT/<label>/<subject>/ "
                          "folders, a manifest's subject column)")
    parser.add_argument("--only-splits", help="prepare only these splits (comma-separated)")
    parser.add_argument("--classes", help="known classes in label order: 'a,b,c' or @file (IsoGD: labels 1..249); others fail with unknown_label")
    parser.add_argument("--top-classes", type=int, help="keep only the K classes with most training videos (e.g. 47)")
    parser.add_argument("--size", type=int, default=None, help=f"hand crop side S in pixels, >= {MIN_CROP_SIZE} (default: prepare.crop_size, {CROP_SIZE})")
    parser.add_argument("--layout", default=None, choices=("paper", "released"), help="97-d pose vector layout (default: prepare.layout, paper)")
    parser.add_argument("--sequence-length", type=int, default=None, help=f"frames per sequence T (default: prepare.sequence_length, {SEQUENCE_LENGTH})")
    parser.add_argument("--min-frames", type=int, default=None, help="shorter videos fail (default: prepare.min_frames, 5)")
    parser.add_argument("--depth-weights", help="depth estimator folder (default: depth.weights, the shipped weights/depth)")
    parser.add_argument("--workers", type=_workers, default=None, help="worker processes, or 'auto' (from the cores and free memory; default: prepare.workers, 1)")
    parser.add_argument("--shard", help="'i/n': prepare the i-th of n slices (1-based); join with `stadnet merge`")
    parser.add_argument("--failures", help="failures CSV (default: <out>.failures.csv)")
    parser.add_argument("--allow-failures", action="store_true", help="exit 0 even when some videos failed")
    parser.add_argument("--restart", action="store_true", help="discard finished videos of an earlier run")
    parser.add_argument("--keep-parts", action="store_true", help="keep OUT.parts/ (one file per video) after the videos are in OUT")
    parser.add_argument("--clean-parts", action="store_true", help=argparse.SUPPRESS)  # the default now; kept for old scripts
    parser.add_argument("--keep-empty", action="store_true",
                        help="keep videos with no person in any frame (all-zero samples; by default they fail with "
                             "no_person in the failures CSV)")
    parser.add_argument("--crop-encoding", choices=("lzf", "jpeg", "png"), default=None,
                        help="hand crops stored as uint8 arrays (lzf), one JPEG or one PNG per crop "
                             "(default: prepare.crop_encoding, lzf)")
    parser.add_argument("--jpeg-quality", type=int, default=None,
                        help="JPEG quality 1..100 of --crop-encoding jpeg (default: prepare.jpeg_quality, 90)")
    parser.add_argument("--embed", metavar="DETECTOR",
                        help="static detector .keras file: embed the crops as they are made and write an embeddings "
                             "file for `stadnet train` (no crop is stored; frames per call: "
                             "static_detector.embed_batch_size)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_wait_option(parser)
    add_person_option(parser)
    add_config_options(parser)


def load_records(args):
    """Records, class names and a description from the data-source options (:func:`~stadnet_keras.data.sources.load_video_source`).

    Raises:
        ValueError: no source option given (one line naming the options).
    """
    from stadnet_keras.data.sources import load_video_source

    if args.isogd:
        kind, path = "isogd", args.isogd
    elif args.folder or args.manifest:  # --folder wins, as it always did
        kind, path = ("folder", args.folder) if args.folder else ("manifest", args.manifest)
    else:
        raise ValueError("give a data source: --isogd ROOT, --manifest CSV or --folder ROOT. Received: none")
    out = Path(args.out)
    return load_video_source(
        kind, path, lists=_items(args.lists), manifest_out=out.with_name(out.stem + ".manifest.csv"),
        split=args.split, classes=args.classes, split_by=args.split_by, holdout=args.holdout, seed=args.split_seed,
        subject_pattern=args.subject_pattern, top_classes=args.top_classes, only_splits=_items(args.only_splits))


def _items(text):
    """``"a,b"`` -> ``["a", "b"]`` (``None`` stays ``None``)."""
    return [item for item in text.split(",") if item] if text else None


def static_detector_file(path):
    """The ``--embed`` detector as the workers receive it: the package's ``.keras`` loader and class names."""
    from stadnet_keras.data.prepare_embed import DetectorFile
    from stadnet_keras.models.static_detector import static_class_names
    from stadnet_keras.training.run_directory import load_keras

    return DetectorFile(path, partial(load_keras, what="static detector", kind="detector", compile=True),
                        static_class_names)


def run(args) -> int:
    """Runs ``stadnet prepare``; 1 when a video failed (unless ``--allow-failures``)."""
    from stadnet_keras.data.prepare import prepare_dataset
    from stadnet_keras.data.records import split_summary
    from stadnet_keras.pose.backends import BACKENDS

    check_output_file(args.out, "--out", "features.h5")
    check_output_file(args.failures, "--failures", "features.failures.csv")
    config = load_command_config(args)
    settings = config.prepare
    if settings.backend not in BACKENDS:
        raise ValueError(f"config key 'prepare.backend' must be one of {', '.join(sorted(BACKENDS))}. Received: {settings.backend!r}")
    records, class_names, description = load_records(args)
    if not records:
        raise ValueError("no videos to prepare after the source, split and class options. Received: 0 records")
    prepare_config = dataclasses.replace(
        settings, crop_size=given_or(args.size, settings.crop_size), layout=given_or(args.layout, settings.layout),
        sequence_length=given_or(args.sequence_length, settings.sequence_length),
        min_frames=given_or(args.min_frames, settings.min_frames), pose_root=args.pose_root,
        static_labels=args.static_labels, depth_weights=given_or(args.depth_weights, config.depth.weights),
        person=args.person, crop_encoding=given_or(args.crop_encoding, settings.crop_encoding),
        jpeg_quality=given_or(args.jpeg_quality, settings.jpeg_quality),
    )
    embedder = None
    if args.embed:
        embedder = static_detector_file(args.embed)
        embed = embedder.settings(config.static_detector.embed_batch_size, prepare_config.crop_size)
        prepare_config = dataclasses.replace(prepare_config, embed=embed)
    splits = ", ".join(f"{name} {count}" for name, count in split_summary(records).items())
    print(f"prepare: {len(records)} videos ({splits}), {len(class_names)} classes, {prepare_config.crop_size}-px crops, "
          f"{prepare_config.sequence_length} frames")
    if description.get("splits"):
        print(f"prepare: splits {description['splits']}" + (f"; written to {description['manifest']}"
                                                            if description.get("manifest") else ""))
    result = prepare_dataset(records, args.out, class_names, prepare_config, workers=given_or(args.workers, settings.workers),
                             shard=args.shard, restart=args.restart, failures_path=args.failures,
                             description=description, progress=not args.no_progress, keep_parts=args.keep_parts,
                             keep_empty=args.keep_empty, wait=args.wait, embedder=embedder)
    print(result.summary())
    return 1 if result.failed and not args.allow_failures else 0
