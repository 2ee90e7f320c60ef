"""``stadnet bench``: run the benchmark suite and write ``benchmarks/results.md``.

The benchmarks live in the repository's ``benchmarks/`` folder, beside the package
(an editable install, ``pip install -e .``); they are not part of the installed
package. This command finds that folder from the package's own file and loads
``benchmarks/run_all.py`` by path, which runs each benchmark in its own process.

Example:
    stadnet bench --quick --only pose,crops
    stadnet bench --out benchmarks/results.md --json benchmarks/results.json
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

RUNNER_NAME = "run_all.py"


def benchmarks_dir() -> Path:
    """The repository's ``benchmarks/`` folder (beside the ``stadnet_keras`` package folder).

    Raises:
        FileNotFoundError: when the package is not an editable checkout with ``benchmarks/``.
    """
    package = Path(__file__).resolve().parents[1]
    folder = package.parent / "benchmarks"
    if not (folder / RUNNER_NAME).is_file():
        raise FileNotFoundError(
            f"{folder / RUNNER_NAME}: the benchmark suite ships with the source checkout, not with an "
            "installed package; run `pip install -e .` in a clone. Received: no such file"
        )
    return folder


def load_runner():
    """``benchmarks/run_all.py`` as a module (imported by path, cached in ``sys.modules``)."""
    path = benchmarks_dir() / RUNNER_NAME
    name = "stadnet_benchmarks_run_all"
    module = sys.modules.get(name)
    if module is not None and Path(getattr(module, "__file__", "")).resolve() == path.resolve():
        return module
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet bench`` (those of ``benchmarks/run_all.py``)."""
    try:
        runner = load_runner()
    except FileNotFoundError as error:
        parser.description = f"{parser.description or ''} (unavailable: {error})".strip()
        parser.set_defaults(_runner_error=str(error))
        # The same options, so the command line parses and run() can say what is missing.
        parser.add_argument("--quick", action="store_true")
        parser.add_argument("--only", default=None)
        parser.add_argument("--out", default=None)
        parser.add_argument("--json", default=None)
        parser.add_argument("--resume", action="store_true")
        parser.add_argument("--timeout", type=float, default=None)
        parser.add_argument("--stream-run", default=None)
        parser.add_argument("--verbose", action="store_true")
        parser.add_argument("--list", action="store_true")
        return
    runner.configure_parser(parser)


def run(args) -> int:
    """Runs the benchmark suite; returns the exit status."""
    error = getattr(args, "_runner_error", None)
    if error:
        raise FileNotFoundError(error)
    runner = load_runner()
    words = ["stadnet bench"]
    for option in ("quick", "resume", "verbose"):
        if getattr(args, option, False):
            words.append(f"--{option}")
    for option in ("only", "out", "json", "timeout", "stream_run"):
        value = getattr(args, option, None)
        if value is not None and not (option == "out" and Path(value) == runner.DEFAULT_OUT):
            words.append(f"--{option.replace('_', '-')} {value}")
    return runner.run_from_args(args, command=" ".join(words))

