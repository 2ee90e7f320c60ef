"""One CLI convention: every sub-command is a thin `commands/<name>.py` registered in `cli.py`,
`--help` never imports TensorFlow, and library modules hold no argparse code."""

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stadnet_keras.cli import COMMANDS, command_parser, main

PACKAGE = Path(__file__).resolve().parents[2] / "stadnet_keras"
#: The sub-commands of docs/architecture.md#commands, plus the make targets' drivers
EXPECTED = ("extract-pose", "synth", "prepare", "merge", "train-depth", "train-static", "embed", "train", "evaluate",
            "predict", "stream", "bench", "demo", "paper", "export")
#: the commands that read the pipeline config
CONFIGURED = ("prepare", "train-static", "embed", "train", "predict", "stream")


def test_every_command_is_a_module_of_commands_with_configure_parser_and_run():
    assert tuple(COMMANDS) == EXPECTED
    for name, (module_name, help_text) in COMMANDS.items():
        assert module_name == f"stadnet_keras.commands.{name.replace('-', '_')}" and help_text
        parser, module = command_parser(name)
        assert parser.prog == f"stadnet {name}" and callable(module.run)
        options = {option for action in parser._actions for option in action.option_strings}
        assert ({"--config", "--set"} <= options) == (name in CONFIGURED), name


def test_library_modules_hold_no_command_line_code():
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative.startswith("commands/") or relative in ("cli.py", "__main__.py"):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        functions = {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
        assert "argparse" not in imported, relative
        assert not {"configure_parser", "build_parser"} & functions, relative
    assert not (PACKAGE / "training" / "cli.py").exists() and not (PACKAGE / "evaluation" / "cli.py").exists()


def test_help_of_every_command_works_without_tensorflow():
    probe = (
        "import contextlib, io, json, sys\n"
        "from stadnet_keras.cli import COMMANDS, main\n"
        "codes = {}\n"
        "for name in [None, *COMMANDS]:\n"
        "    out = io.StringIO()\n"
        "    with contextlib.redirect_stdout(out):\n"
        "        try:\n"
        "            code = main(['--help'] if name is None else [name, '--help'])\n"
        "        except SystemExit as exit:\n"
        "            code = exit.code\n"
        "    codes[str(name)] = [code, 'usage: stadnet' in out.getvalue()]\n"
        "heavy = sorted({name.split('.')[0] for name in sys.modules} & set(sys.argv[1:]))\n"
        "print(json.dumps({'codes': codes, 'heavy': heavy}))\n"
    )
    # what makes --help slow: TensorFlow (9-50 s), scikit-learn / SciPy (2 s), and the rest of the stack
    heavy = ["tensorflow", "keras", "jax", "sklearn", "scipy", "matplotlib", "mediapipe", "cv2", "h5py"]
    result = subprocess.run([sys.executable, "-c", probe, *heavy], capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["codes"] == {name: [0, True] for name in ["None", *COMMANDS]}
    assert report["heavy"] == []


@pytest.mark.parametrize("argv, prog", [(["no-such-command"], "stadnet"), (["demo", "--no-such-option"], "stadnet demo")])
def test_unknown_command_or_option_exits_2_naming_the_command(argv, prog, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert f"usage: {prog}" in capsys.readouterr().err


# ----------------------------------------------------------------------------- logs

NATIVE_LINES = (  # as TensorFlow 2.19 and MediaPipe 0.10.21 print them on a CPU-only machine
    b"2026-12-15 02:44:40.877910: I tensorflow/core/util/port.cc:153] oneDNN custom operations are on.",
    b"E0000 00:00:1797302680.967508   30172 cuda_dnn.cc:8579] Unable to register cuDNN factory: Attempting to register",
    b"W0000 00:00:1797302681.012920   30172 computation_placer.cc:177] computation placer already registered.",
    b"2026-12-15 02:44:50.241665: E external/local_xla/xla/stream_executor/cuda/cuda_platform.cc:51] failed call "
    b"to cuInit: INTERNAL: CUDA error: Failed call to cuInit: UNKNOWN ERROR (303)",
    b"WARNING: All log messages before absl::InitializeLog() is called are written to STDERR",
    b"W0000 00:00:1797303152.779361     469 inference_feedback_manager.cc:114] Feedback manager requires a model",
    b"INFO: Created TensorFlow Lite XNNPACK delegate for CPU.",
)


def test_native_log_lines_are_told_from_ours():
    from stadnet_keras.commands.logs import is_native_log_line

    assert all(is_native_log_line(line) for line in NATIVE_LINES)
    for ours in (b"stadnet train: error: runs/x: no state.json", b"Epoch 1/4", b"E1 is a class name",
                 b"2026-12-15 is a date", b"prepare:  50%|#####     | 2/4", b"WARNING: our own warning"):
        assert not is_native_log_line(ours), ours


def test_python_lines_stay_whole_beside_forwarded_native_lines():
    """Python's stderr writes a line at once: the filter's forwarded lines never land inside one."""
    script = (
        "import os, sys\n"
        "from stadnet_keras.commands.logs import quiet_logs\n"
        "with quiet_logs('quiet'):\n"
        "    for index in range(500):\n"
        "        os.write(2, b'native text of ours %d\\n' % index)\n"
        "        print('python stderr line', index, file=sys.stderr)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert result.returncode == 0, result.stderr.decode()[-2000:]
    lines = result.stderr.decode().splitlines()
    assert sorted(lines) == sorted([f"native text of ours {index}" for index in range(500)]
                                   + [f"python stderr line {index}" for index in range(500)])


@pytest.mark.parametrize("level", ["quiet", "verbose"])
def test_quiet_mode_filters_descriptor_2_in_a_real_process(level):
    script = (
        "import os, sys\n"
        "from stadnet_keras.commands.logs import quiet_logs\n"
        "lines = [bytes.fromhex(item) for item in sys.argv[2:]]\n"
        "with quiet_logs(sys.argv[1]) as level:\n"
        "    for line in lines:\n"
        "        os.write(2, line + b'\\n')\n"
        "    os.write(2, b'native text of ours\\n')\n"
        "    print('python stderr', file=sys.stderr)\n"
        "    os.write(2, b'\\rbar 50%')\n"
        "    print('tty', sys.stderr.isatty(), level)\n"
        "print('after', file=sys.stderr)\n"
    )
    result = subprocess.run([sys.executable, "-c", script, level, *(line.hex() for line in NATIVE_LINES)],
                            capture_output=True, timeout=60)
    assert result.returncode == 0, result.stderr.decode()[-2000:]
    err = result.stderr
    for ours in (b"native text of ours\n", b"python stderr\n", b"\rbar 50%", b"after\n"):
        assert ours in err
    assert all((line in err) == (level == "verbose") for line in NATIVE_LINES)
    assert result.stdout.decode().split() == ["tty", "False", level]  # a pipe stays a pipe


@pytest.mark.slow
def test_a_tensorflow_command_prints_only_its_own_one_line_error(tmp_path):
    """`embed` imports Keras (TensorFlow: ~25 native lines on a CPU machine) before it finds the detector missing."""
    result = subprocess.run([sys.executable, "-m", "stadnet_keras", "embed", str(tmp_path / "f.h5"), "--detector",
                             str(tmp_path / "d.keras"), "--out", str(tmp_path / "e.h5")],
                            capture_output=True, text=True, timeout=300, env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": ""})
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"stadnet embed: error: {tmp_path / 'd.keras'}: static detector file not found"]


def test_verbose_and_debug_are_accepted_before_or_after_the_command(tmp_path, capsys):
    from stadnet_keras.cli import build_parser, log_level

    parser, _ = command_parser("merge")
    assert log_level(build_parser().parse_args(["--verbose"]), parser.parse_args(["--out", "x", "y"])) == "verbose"
    assert log_level(build_parser().parse_args([]), parser.parse_args(["--out", "x", "y", "--debug"])) == "debug"
    assert log_level(build_parser().parse_args([]), parser.parse_args(["--out", "x", "y"])) is None
    missing = tmp_path / "missing.h5"
    assert main(["--debug", "merge", "--out", str(tmp_path / "m.h5"), str(missing)]) == 2
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and err.strip().splitlines()[-1].startswith("stadnet merge: error:")
    assert main(["merge", "--out", str(tmp_path / "m.h5"), str(missing)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1  # without --debug: one line


#: The one result writer outside commands/: the stream's gesture lines on stdout (docs/architecture.md#messages)
PRINTING_LIBRARY_MODULES = ("inference/stream_outputs.py",)


def test_library_code_does_not_print():
    """Library messages go through logging (the command adds ``stadnet <command>: ``), never ``print``."""
    printing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative.startswith("commands/") or relative in ("cli.py", "__main__.py", "pipeline.py"):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        printing += [f"{relative}:{node.lineno}" for node in ast.walk(tree) if isinstance(node, ast.Call)
                     and isinstance(node.func, ast.Name) and node.func.id == "print"]
    assert sorted({place.split(":")[0] for place in printing}) == list(PRINTING_LIBRARY_MODULES), printing


def test_library_messages_reach_stderr_prefixed_with_the_innermost_command(capsys):
    import logging
    import types

    library = logging.getLogger("stadnet_keras.data.prepare")
    package = logging.getLogger("stadnet_keras")
    level_before, handlers_before = package.level, list(package.handlers)

    def inner(args):
        library.info("video b.avi prepared")
        return 0

    def outer(args):
        library.info("a notice")
        library.warning("video a.avi changed since it was prepared (size/mtime); preparing it again")
        library.debug("only with --debug")
        assert main(["test-inner"]) == 0
        library.info("back in the outer command")
        print('{"result": 1}')
        return 0

    try:
        for name, run in (("test-outer", outer), ("test-inner", inner)):
            COMMANDS.register(name, types.SimpleNamespace(configure_parser=lambda parser: None, run=run), help="test")
        assert main(["test-outer"]) == 0
        printed = capsys.readouterr()
        assert printed.out == '{"result": 1}\n'  # stdout holds only the result
        assert printed.err.splitlines() == [
            "stadnet test-outer: a notice",
            "stadnet test-outer: video a.avi changed since it was prepared (size/mtime); preparing it again",
            "stadnet test-inner: video b.avi prepared",
            "stadnet test-outer: back in the outer command",
        ]
        assert main(["--debug", "test-outer"]) == 0
        assert "stadnet test-outer: only with --debug" in capsys.readouterr().err.splitlines()
    finally:
        for name in ("test-outer", "test-inner"):
            if name in COMMANDS:
                COMMANDS.unregister(name)
    assert (package.level, package.handlers) == (level_before, handlers_before)  # put back after the command
    library.info("outside a command")
    assert "outside a command" not in capsys.readouterr().err
