"""The ``stadnet`` command (also ``python -m stadnet_keras``).

Every sub-command is a thin module ``stadnet_keras/commands/<name>.py`` with two
functions: ``configure_parser(parser)`` adds its arguments and ``run(args) -> int`` does
the work by calling the library (imported inside ``run``, so ``stadnet <cmd> --help``
never imports TensorFlow). The table below names them; a module is imported only when its
command runs, so ``stadnet --help`` and the NumPy-only commands stay fast.

Messages (``docs/architecture.md#messages``): results a user pipes are the command's
``print`` to stdout; the library's notices and warnings (``stadnet_keras.*`` loggers) are
shown on stderr as ``stadnet <command>: <message>`` (:func:`command_messages`); an error
is the one line ``stadnet <command>: error: ...`` of :func:`main`.

Logs are quiet by default: TensorFlow's, absl's and MediaPipe's own messages are hidden
(:mod:`stadnet_keras.commands.logs`); ``--verbose`` shows their warnings and errors,
``--debug`` everything plus full Python tracebacks. Both go before or after the command
name (``stadnet --verbose train ...`` or ``stadnet train ... --verbose``).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
from typing import Protocol

from stadnet_keras.registry import Registry


class Command(Protocol):
    """What a ``stadnet_keras/commands/<name>.py`` module provides."""

    def configure_parser(self, parser: argparse.ArgumentParser) -> None:
        """Add the command's arguments to ``parser``."""

    def run(self, args: argparse.Namespace) -> int:
        """Do the work by calling the library; the exit status."""


#: command name -> its module (imported only when the command runs) and one-line help
COMMANDS = Registry("command", Command)
COMMANDS.register("extract-pose", "stadnet_keras.commands.extract_pose",
                  help="video(s) -> OpenPose-format JSON per frame (MediaPipe Holistic)")
COMMANDS.register("synth", "stadnet_keras.commands.synth", help="write the synthetic IsoGD-format data set")
COMMANDS.register("prepare", "stadnet_keras.commands.prepare", help="videos (+ pose) -> features HDF5 (x_dyn, hand crops)")
COMMANDS.register("merge", "stadnet_keras.commands.merge", help="merge sharded features files")
COMMANDS.register("train-depth", "stadnet_keras.commands.train_depth", help="train the depth estimators f_n, f_l, f_r")
COMMANDS.register("train-static", "stadnet_keras.commands.train_static", help="train the static hand gesture detector")
COMMANDS.register("embed", "stadnet_keras.commands.embed", help="features HDF5 -> embeddings HDF5 with a static detector")
COMMANDS.register("train", "stadnet_keras.commands.train", help="train StaDNet (pre-training, transfer, four phases)")
COMMANDS.register("evaluate", "stadnet_keras.commands.evaluate", help="metrics, tables and figures of a trained run")
COMMANDS.register("predict", "stadnet_keras.commands.predict", help="recognise gestures in a video")
COMMANDS.register("stream", "stadnet_keras.commands.stream", help="recognise gestures in a live stream or camera")
COMMANDS.register("bench", "stadnet_keras.commands.bench", help="run the benchmark suite and write benchmarks/results.md")
COMMANDS.register("demo", "stadnet_keras.commands.demo",
                  help="the whole pipeline end to end on a small synthetic set (make demo)")
COMMANDS.register("paper", "stadnet_keras.commands.paper",
                  help="the paper's pipeline on IsoGD or Praxis (make train-chalearn / train-praxis)")
COMMANDS.register("export", "stadnet_keras.commands.export",
                  help="a trained run as SavedModel, LiteRT/TFLite, ONNX or a preset, with a model card")


def build_parser() -> argparse.ArgumentParser:
    from stadnet_keras import __version__

    parser = argparse.ArgumentParser(
        prog="stadnet",
        description="StaDNet: static and dynamic gesture recognition from RGB video (Keras 3).",
    )
    parser.add_argument("--version", action="version", version=f"stadnet-keras {__version__}")
    add_log_options(parser)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, entry in COMMANDS.items():
        subparsers.add_parser(name, help=entry.help, add_help=False)
    return parser


def add_log_options(parser: argparse.ArgumentParser) -> None:
    """``--verbose`` and ``--debug`` (those a command already defines keep its meaning)."""
    taken = set(parser._option_string_actions)
    group = parser.add_argument_group("logs (quiet by default: TensorFlow, absl and MediaPipe messages hidden)")
    if "--verbose" not in taken:
        group.add_argument("--verbose", action="store_true", default=argparse.SUPPRESS,
                           help="also show the warnings and errors of TensorFlow, absl and MediaPipe")
    if "--debug" not in taken:
        group.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                           help="show every library log line and full Python tracebacks")


def log_level(*namespaces) -> str | None:
    """``"debug"``, ``"verbose"`` or None (the enclosing level, else quiet) from parsed arguments."""
    if any(getattr(namespace, "debug", False) for namespace in namespaces):
        return "debug"
    if any(getattr(namespace, "verbose", False) is True for namespace in namespaces):
        return "verbose"
    return None


def command_parser(name: str) -> tuple[argparse.ArgumentParser, object]:
    """``(parser, module)`` of the sub-command ``name``: the parser ``stadnet NAME`` uses.

    Raises:
        ValueError: not a command of :data:`COMMANDS`.
        ModuleNotFoundError: its module cannot be imported.
    """
    module = COMMANDS.get(name)
    parser = argparse.ArgumentParser(prog=f"stadnet {name}", description=COMMANDS.help(name))
    module.configure_parser(parser)
    add_log_options(parser)
    return parser, module


#: the package's root logger, and its level while a command runs (per ``--verbose`` / ``--debug`` level)
PACKAGE_LOGGER = "stadnet_keras"
PACKAGE_LEVEL = {"quiet": logging.INFO, "verbose": logging.INFO, "debug": logging.DEBUG}
_messages = {"commands": [], "handler": None}


class CommandMessages(logging.Handler):
    """One line ``stadnet <command>: <message>`` on the current ``sys.stderr`` per record.

    The command is the innermost of :func:`command_messages`; ``sys.stderr`` is looked up
    per record, so a filtered or captured stderr gets the line.
    """

    def emit(self, record: logging.LogRecord) -> None:
        try:
            commands = _messages["commands"]
            prefix = f"stadnet {commands[-1]}: " if commands else "stadnet: "
            sys.stderr.write(prefix + record.getMessage() + "\n")
            sys.stderr.flush()
        except Exception:  # a message must never end a command
            self.handleError(record)


@contextlib.contextmanager
def command_messages(command: str, level: str | None = None):
    """Show the package's log messages on stderr, prefixed ``stadnet <command>: ``, for the block.

    Nested blocks (a pipeline running commands) name the innermost command; the handler
    and the logger's level are put back when each block ends.

    Args:
        command: the command's name (``"prepare"``).
        level: ``"quiet"``, ``"verbose"`` (INFO and above) or ``"debug"`` (DEBUG too); None: quiet.
    """
    package = logging.getLogger(PACKAGE_LOGGER)
    outermost = _messages["handler"] is None
    if outermost:
        _messages["handler"] = CommandMessages()
        package.addHandler(_messages["handler"])
    previous_level = package.level
    package.setLevel(PACKAGE_LEVEL.get(level or "quiet", logging.INFO))
    _messages["commands"].append(command)
    try:
        yield
    finally:
        _messages["commands"].pop()
        package.setLevel(previous_level)
        if outermost:
            package.removeHandler(_messages["handler"])
            _messages["handler"] = None


def main(argv=None) -> int:
    from stadnet_keras.commands.logs import quiet_logs
    from stadnet_keras.failures import VideoFailure

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    leading = []
    while argv and argv[0] in ("--verbose", "--debug"):
        leading.append(argv.pop(0))
    if not argv or argv[0] not in COMMANDS:
        args = parser.parse_args(leading + argv)
        parser.print_help()
        return 0 if args.command is None and argv[:1] in ([], ["-h"], ["--help"]) else 2
    name = argv[0]
    try:
        sub, module = command_parser(name)
    except ModuleNotFoundError as error:
        print(f"stadnet {name}: this command is not available ({error}).", file=sys.stderr)
        return 2
    args = sub.parse_args(argv[1:])
    level = log_level(parser.parse_args(leading), args)
    with quiet_logs(level) as active, command_messages(name, active):
        try:
            return int(module.run(args) or 0)
        except VideoFailure as failure:  # the input broke a rule (stadnet_keras.input_rules): it failed, exit 1
            print(f"stadnet {name}: failed: {failure.reason}: {failure}", file=sys.stderr)
            return 1
        except (ValueError, FileNotFoundError) as error:
            if active == "debug":
                import traceback

                traceback.print_exc()
            print(f"stadnet {name}: error: {error}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"stadnet {name}: interrupted; rerun the same command to resume.", file=sys.stderr)
            return 130


if __name__ == "__main__":
    raise SystemExit(main())
