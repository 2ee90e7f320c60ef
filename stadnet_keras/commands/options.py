"""Options shared by the ``stadnet`` commands that read the pipeline config.

``prepare``, ``train-static``, ``embed``, ``train``, ``predict`` and ``stream`` take
``--config PRESET_OR_FILE`` and ``--set key=value`` (:mod:`stadnet_keras.config`). Their
own options default to ``None`` and fall back to the config, so an option given on the
command line wins, then ``--set``, then the config file, then the dataclass default.

Example:
    ``stadnet prepare --config demo --set prepare.crop_size=96 --manifest m.csv --out f.h5``
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stadnet_keras.config import PRESETS
from stadnet_keras.progress import PROGRESS_CHOICES  # ``--progress`` -> Keras verbosity (train-static, train)
from stadnet_keras.parameters import check_crop_size


def add_progress_option(parser: argparse.ArgumentParser, config_key: str | None = None) -> None:
    """``--progress auto|bar|epoch|none``: what Keras ``fit`` prints (``config_key``: the config value it overrides)."""
    default = f"{config_key}, auto" if config_key else "auto"
    parser.add_argument("--progress", choices=tuple(PROGRESS_CHOICES), default=None if config_key else "auto",
                        help=f"Keras progress: bar (per batch), epoch (one line per epoch), none (default: {default}: "
                             "bar in a terminal, epoch in a log)")


def add_config_options(parser: argparse.ArgumentParser, config_help: str | None = None) -> None:
    """Add ``--config`` and ``--set`` (stored as ``args.config`` and ``args.overrides``)."""
    parser.add_argument(
        "--config", default=None, metavar="PRESET_OR_FILE",
        help=config_help or f"pipeline config: a preset ({', '.join(PRESETS)}) or a YAML file (default: the built-in defaults)",
    )
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a config key, dotted, value read as YAML (e.g. prepare.crop_size=75); repeatable",
    )


def add_wait_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--wait`` (stored as ``args.wait``): wait for another run holding the output's lock
    (:class:`stadnet_keras.locks.OutputLock`) instead of stopping with the holder's pid."""
    parser.add_argument("--wait", action="store_true",
                        help="when another run is writing the same output (OUT.lock), wait for it to finish "
                             "instead of stopping")


def add_pose_format_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--pose-format`` (stored as ``args.pose_format``): the format of the pose given with
    ``--pose-dir`` / ``--pose-root`` (:mod:`stadnet_keras.pose.formats`; NumPy only, no TensorFlow)."""
    from stadnet_keras.pose.formats import FORMAT_CHOICES

    parser.add_argument(
        "--pose-format", default="auto", choices=FORMAT_CHOICES,
        help="openpose (JSON per frame), mmpose (COCO-WholeBody JSON), mediapipe-json (landmark lists), "
             "pose-format (.pose file); default auto: recognised from the files",
    )


def person_choice(text: str):
    """``--person``: ``center``, ``largest``, ``left``, ``right``, an index (rank from the image's left) or ``none``."""
    from stadnet_keras.pose.person import check_person

    try:
        return check_person(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_person_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--person`` (stored as ``args.person``): whom to follow when several people are in view."""
    parser.add_argument(
        "--person", type=person_choice, default="center", metavar="center|largest|left|right|INDEX|none",
        help="the person followed when several are in view: the most central large upper body (center, default), "
             "the largest, the leftmost or rightmost in the image, or the INDEX-th from the image's left (0-based); "
             "MediaPipe runs on a region around that person (none: full-frame MediaPipe, no choice)",
    )


def load_command_config(args):
    """The :class:`~stadnet_keras.config.StaDNetConfig` of ``--config`` (or the defaults) and ``--set``."""
    from stadnet_keras.config import load_config

    return load_config(args.config, args.overrides)


def given_or(value, configured):
    """An option given on the command line (not ``None``), else the config's value."""
    return configured if value is None else value


def config_given(args) -> bool:
    """True when the command line names a config or a ``--set``."""
    return args.config is not None or bool(args.overrides)


def depth_estimators(args, config):
    """The depth estimators of ``--depth-weights`` or ``depth.weights``; None for the shipped ones."""
    folder = given_or(args.depth_weights, config.depth.weights)
    if not folder:
        return None
    from stadnet_keras.depth.estimators import load_depth_estimators

    return load_depth_estimators(folder)


def features_crop_size(path) -> int:
    """The crop side ``S`` of a features file (its ``S`` attribute, else the shape of ``left``).

    Raises:
        ValueError: not a readable features file.
    """
    from stadnet_keras.data.hdf5 import open_hdf5

    with open_hdf5(path, what="features file") as handle:
        if "S" in handle.attrs:
            return int(handle.attrs["S"])
        if "left" in handle and handle["left"].ndim == 5:
            return int(handle["left"].shape[2])
    raise ValueError(f"{path}: not a features file (no 'S' attribute, no (N, T, S, S, 3) 'left'). Received: no crop size")


def check_run_crop_size(args, config, detector_size: int, run) -> None:
    """With ``--config`` / ``--set``: the config's crop size must be the run detector's input side."""
    if not config_given(args):
        return
    key = "static_detector.input_size" if config.static_detector.input_size is not None else "prepare.crop_size"
    configured = config.static_detector.input_size or config.prepare.crop_size
    check_crop_size(configured, f"the config's {key}", detector_size, f"the static detector of {run}",
                    f"pass --set {key}={int(detector_size)} or leave --config out (the run's detector decides)")


def check_output_file(path, option: str = "--out", example: str = "out.h5") -> None:
    """An option that names a file to write must not name an existing folder.

    Args:
        path: the option's value (``None``: not given, nothing to check).
        option: the option, for the message (``"--out"``, ``"--output"``, ``"--render"``).
        example: a file name to suggest inside the folder.

    Raises:
        ValueError: one line naming the folder and a file name to give instead.

    Example:
    >>> check_output_file(None)
    >>> check_output_file(".", "--out", "features.h5")
    Traceback (most recent call last):
    ...
    ValueError: .: --out must name a file to write, but this is an existing folder; give a file name such as features.h5. Received: a directory
    """
    if path is None or not Path(path).is_dir():
        return
    raise ValueError(f"{path}: {option} must name a file to write, but this is an existing folder; give a file name "
                     f"such as {Path(path) / example}. Received: a directory")
