"""``stadnet train``: pre-training, transfer and the four phases on an embeddings file.

The schedule and the run directory are :func:`stadnet_keras.training.trainer.train`'s.
The whole resolved config (every section, ``prepare`` and ``static_detector``
included) is saved as ``RUN/config.yaml``.

The static detector the embeddings came from (the ``detector`` attribute ``stadnet embed``
writes) is recorded and copied into the run as ``RUN/static_detector.keras`` unless
``data.static_detector`` names another, so ``stadnet predict --run RUN`` finds it.
Progress: each stage's name, epochs and unlocked layers as it starts, then Keras' bar per
batch in a terminal or one line per epoch in a log (``--progress``).

Example:
```
stadnet train --config demo --run runs/demo --embeddings embeddings.h5
stadnet train --config chalearn --run runs/chalearn --set training.batch_size=64 --set training.strategy=mirrored
stadnet train --run runs/chalearn --resume          # continues in the right phase and epoch
```

One run at a time per run directory: ``train`` holds ``RUN.lock`` (:mod:`stadnet_keras.locks`);
a second ``train`` on the same ``--run`` stops with the holder's pid, host and start
time (exit 2), or waits for it with ``--wait``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from stadnet_keras.commands.options import PROGRESS_CHOICES, add_config_options, add_progress_option, add_wait_option
from stadnet_keras.config import PRESETS


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet train``."""
    parser.add_argument("--run", required=True, help="run directory (config, logs, checkpoints, final head)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --run from its last checkpoint")
    parser.add_argument("--embeddings", nargs="+", default=None, metavar="EMB.h5", help="embeddings HDF5 file(s)")
    add_progress_option(parser, "training.verbose")
    add_wait_option(parser)
    add_config_options(parser, f"preset ({', '.join(PRESETS)}) or YAML file; with --resume, default: RUN/config.yaml")


def command_line(args) -> str:
    """The `stadnet train ...` command equivalent to the parsed arguments (for run.json)."""
    parts = ["stadnet", "train"]
    if args.config is not None:
        parts += ["--config", str(args.config)]
    parts += ["--run", str(args.run)]
    for item in args.overrides:
        parts += ["--set", shlex.quote(item)]
    if args.resume:
        parts.append("--resume")
    if args.embeddings:
        parts += ["--embeddings"] + [str(path) for path in args.embeddings]
    return " ".join(parts)


def _attribute_text(value) -> str | None:
    if isinstance(value, bytes):
        value = value.decode()
    return str(value) if value else None


def embeddings_provenance(embeddings) -> tuple[str | None, str | None]:
    """``(detector, source features)`` recorded by ``stadnet embed`` in the first embeddings file.

    The detector is ``None`` when the file does not name one or it no longer exists (the
    run then has no detector unless ``data.static_detector`` is set).
    """
    from stadnet_keras.data.hdf5 import open_hdf5

    paths = [embeddings] if isinstance(embeddings, (str, Path)) else list(embeddings or [])
    if not paths or not Path(paths[0]).is_file():
        return None, None
    try:
        with open_hdf5(paths[0], what="embeddings file") as handle:
            detector, features = handle.attrs.get("detector"), handle.attrs.get("source_features")
    except ValueError:
        return None, None  # not an HDF5 file: the trainer says so
    detector, features = _attribute_text(detector), _attribute_text(features)
    if detector and not Path(detector).is_file():
        print(f"train: the embeddings name the detector {detector}, which no longer exists; `stadnet predict --run` "
              "will need --set data.static_detector=PATH here", flush=True)
        detector = None
    return detector, features


def run(args) -> int:
    """Runs ``stadnet train``; returns the exit status."""
    from stadnet_keras.config import load_config
    from stadnet_keras.training.run_directory import RunDirectory

    run_dir = Path(args.run)
    if args.config is not None:
        config = load_config(str(args.config), args.overrides)
    elif args.resume:
        config = RunDirectory(run_dir).config(args.overrides)  # the run's saved config.yaml
    else:
        raise ValueError("--config is required for a new run (chalearn, praxis, demo or a YAML file). Received: none")
    if args.progress is not None:
        config.training.verbose = PROGRESS_CHOICES[args.progress]
    if not config.data.static_detector:
        detector, features = embeddings_provenance(args.embeddings or config.data.embeddings)
        if detector is not None:
            config.data.static_detector = detector
            config.data.features = config.data.features or features
            print(f"train: static detector of the embeddings: {detector} (copied into {run_dir})", flush=True)
    from stadnet_keras.training.strategy import PeerLostError
    from stadnet_keras.training.trainer import train  # after the config: a bad value is reported at once

    try:
        result = train(config, run_dir, resume=args.resume, embeddings=args.embeddings, command=command_line(args),
                       wait=args.wait)
    except PeerLostError as error:
        print(f"stadnet train: error: {error}", file=sys.stderr, flush=True)
        return 3
    last = result["history"][-1] if result["history"] else {}
    print(
        f"stadnet train: {run_dir}: {result['epoch']} epochs"
        + (f", last phase {last.get('phase')}, val_accuracy {last.get('val_accuracy')}" if last else "")
        + (f", best {result['best']:.4f}" if result.get("best") is not None else "")
        + ("" if result["finished"] else " (stopped before the end of the schedule)")
    )
    return 0
