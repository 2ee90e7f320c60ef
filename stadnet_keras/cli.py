"""The ``stadnet`` command (also ``python -m stadnet_keras``).

Each sub-command lives beside the code it drives, as a module with two functions:
``configure_parser(parser)`` adds its arguments and ``run(args) -> int`` does the work.
The table below names them; modules are imported only when their command runs, so
``stadnet --help`` and the NumPy-only commands stay fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: command -> (module, one-line help)
COMMANDS = {
    "extract-pose": ("stadnet_keras.pose.extract", "video(s) -> OpenPose-format JSON per frame (MediaPipe Holistic)"),
    "synth": ("stadnet_keras.data.synthetic", "write the synthetic IsoGD-format data set"),
    "prepare": ("stadnet_keras.data.prepare", "videos (+ pose) -> features HDF5 (x_dyn, hand crops)"),
    "merge": ("stadnet_keras.data.merge", "merge sharded features files"),
    "train-depth": ("stadnet_keras.depth.train", "train the depth estimators f_n, f_l, f_r"),
    "train-static": ("stadnet_keras.training.static", "train the static hand gesture detector"),
    "embed": ("stadnet_keras.commands.embed", "features HDF5 -> embeddings HDF5 with a static detector"),
    "train": ("stadnet_keras.training.cli", "train StaDNet (pre-training, transfer, four phases)"),
    "evaluate": ("stadnet_keras.evaluation.cli", "metrics, tables and figures of a trained run"),
    "predict": ("stadnet_keras.commands.predict", "recognise gestures in a video"),
    "stream": ("stadnet_keras.commands.stream", "recognise gestures in a live stream or camera"),
    "bench": ("stadnet_keras.commands.bench", "run the benchmark suite and write benchmarks/results.md"),
}


def build_parser() -> argparse.ArgumentParser:
    from stadnet_keras import __version__

    parser = argparse.ArgumentParser(
        prog="stadnet",
        description="StaDNet: static and dynamic gesture recognition from RGB video (Keras 3).",
    )
    parser.add_argument("--version", action="version", version=f"stadnet-keras {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        subparsers.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] not in COMMANDS:
        args = parser.parse_args(argv)
        parser.print_help()
        return 0 if args.command is None and argv[:1] in ([], ["-h"], ["--help"]) else 2
    name = argv[0]
    module_name, help_text = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        print(f"stadnet {name}: this command is not available ({error}).", file=sys.stderr)
        return 2
    sub = argparse.ArgumentParser(prog=f"stadnet {name}", description=help_text)
    module.configure_parser(sub)
    args = sub.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except (ValueError, FileNotFoundError) as error:
        print(f"stadnet {name}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"stadnet {name}: interrupted; rerun the same command to resume.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
