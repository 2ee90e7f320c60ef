"""One CLI convention: every sub-command is a thin `commands/<name>.py` registered in `cli.py`,
`--help` never imports TensorFlow, and library modules hold no argparse code."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from stadnet_keras.cli import COMMANDS, command_parser, main

PACKAGE = Path(__file__).resolve().parents[2] / "stadnet_keras"
#: DESIGN §8's sub-commands, plus the make targets' drivers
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
        "print(json.dumps({'codes': codes, 'tf': 'tensorflow' in sys.modules, 'keras': 'keras' in sys.modules}))\n"
    )
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["codes"] == {name: [0, True] for name in ["None", *COMMANDS]}
    assert report["tf"] is False and report["keras"] is False


@pytest.mark.parametrize("argv, prog", [(["no-such-command"], "stadnet"), (["demo", "--no-such-option"], "stadnet demo")])
def test_unknown_command_or_option_exits_2_naming_the_command(argv, prog, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert f"usage: {prog}" in capsys.readouterr().err
