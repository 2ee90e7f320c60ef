"""The README's Layout is generated from the tree (``tools/layout.py``) and cannot go stale."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _layout_tool():
    spec = importlib.util.spec_from_file_location("layout_tool", ROOT / "tools" / "layout.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_layout_is_the_tools_output():
    tool = _layout_tool()
    assert tool.readme_block((ROOT / "README.md").read_text(encoding="utf-8")) == tool.layout(), (
        "README.md's Layout differs from the tree; run: python tools/layout.py --write")
    assert tool.main(["--check"]) == 0


def test_every_module_is_listed_once_with_a_one_sentence_first_docstring_line():
    tool = _layout_tool()
    listed = {}
    folder = None
    for line in tool.layout().splitlines()[2:-1]:
        name, _, summary = line.strip().partition(" ")
        if name == "#":
            continue
        if name.endswith("/"):
            folder = name
            listed[folder + "__init__.py"] = summary.strip()  # a package: its __init__'s docstring
        elif line.startswith("    "):
            listed[folder + name] = summary.strip()
        else:
            listed[name] = summary.strip()
    modules = sorted(path.relative_to(tool.PACKAGE).as_posix() for path in tool.PACKAGE.rglob("*.py")
                     if "__pycache__" not in path.parts)
    assert sorted(listed) == modules
    assert all(summary and summary.endswith(".") for summary in listed.values()), listed


def test_a_module_without_a_docstring_or_a_stage_is_refused(tmp_path, monkeypatch):
    tool = _layout_tool()
    bare = tmp_path / "bare.py"
    bare.write_text("x = 1\n")
    with pytest.raises(ValueError, match="a module without a docstring"):
        tool.summary(bare)
    package = tmp_path / "stadnet_keras"
    package.mkdir()
    (package / "__init__.py").write_text('"""The package."""\n')
    (package / "io.py").write_text('"""Writes."""\n')
    (package / "newcomer.py").write_text('"""Not in STAGES yet."""\n')
    monkeypatch.setattr(tool, "PACKAGE", package)
    with pytest.raises(ValueError, match=r"modules without a stage in test_layering.py: \['newcomer'\]"):
        tool.layout()
    assert tool.summary(package / "io.py") == "Writes."
