"""The package tree for the README's Layout: every module of ``stadnet_keras/``, by stage.

Each module is listed with the first line of its docstring, grouped by the stages of
``tests/test_layering.py`` (lowest first, the one place the stage order is written), so
the README's block is generated from the tree and cannot go stale
(``tests/test_layout.py`` compares them).

    python tools/layout.py            # print the block
    python tools/layout.py --write    # replace the block between the README's markers
    python tools/layout.py --check    # exit 1 when the README's block differs
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "stadnet_keras"
LAYERING_TEST = ROOT / "tests" / "test_layering.py"
README = ROOT / "README.md"
START = "<!-- layout: python tools/layout.py -->"
END = "<!-- /layout -->"
#: reStructuredText markup shown plainly: ``:class:`~a.b.Name``` -> ``Name``, double backquotes -> one
_ROLE = re.compile(r":[a-z]+:`~?(?:[\w.]+\.)?([^`]+)`")


def stages() -> list[set[str]]:
    """The ``STAGES`` list of the layering test, read without importing it."""
    tree = ast.parse(LAYERING_TEST.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(target, "id", None) == "STAGES" for target in node.targets):
            return [set(stage) for stage in ast.literal_eval(node.value)]
    raise ValueError(f"{LAYERING_TEST}: no STAGES list. Received: a file without it")


def summary(path: Path) -> str:
    """The first line of ``path``'s module docstring, markup removed."""
    docstring = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
    if not docstring:
        raise ValueError(f"{path}: a module without a docstring (the Layout lists its first line). Received: none")
    line = docstring.strip().splitlines()[0].strip()
    return _ROLE.sub(r"`\1`", line).replace("``", "`")


def layout() -> str:
    """The README's Layout block (a fenced code block), from the tree."""
    rows: list[tuple[str, str]] = [("stadnet_keras/", ""), ("  __init__.py", summary(PACKAGE / "__init__.py"))]
    known = {name for stage in stages() for name in stage}
    names = {path.stem if path.is_file() else path.name for path in PACKAGE.iterdir()
             if (path.suffix == ".py" and path.name != "__init__.py") or (path / "__init__.py").is_file()}
    unstaged = sorted(names - known)
    if unstaged:
        raise ValueError(f"modules without a stage in {LAYERING_TEST.name}: {unstaged}. Received: {sorted(known)}")
    for number, stage in enumerate(stages(), start=1):
        present = sorted(name for name in stage if name in names)
        rows.append((f"  # stage {number}: {', '.join(present)}", ""))
        for name in present:
            folder = PACKAGE / name
            if folder.is_dir():
                rows.append((f"  {name}/", summary(folder / "__init__.py")))
                rows += [(f"    {path.name}", summary(path)) for path in sorted(folder.glob("*.py"))
                         if path.name != "__init__.py"]
            else:
                rows.append((f"  {name}.py", summary(PACKAGE / f"{name}.py")))
    width = max(len(name) for name, text in rows if text) + 2
    lines = [name if not text else f"{name:<{width}}{text}" for name, text in rows]
    return "\n".join(["```", *lines, "```"])


def _block_span(text: str) -> tuple[int, int]:
    start, end = text.find(START), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"{README}: the Layout markers {START!r} ... {END!r} are missing. Received: no block")
    return start + len(START), end


def readme_block(text: str) -> str:
    """What stands between the README's markers (without them)."""
    start, end = _block_span(text)
    return text[start:end].strip("\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="replace the README's block")
    parser.add_argument("--check", action="store_true", help="exit 1 when the README's block differs")
    args = parser.parse_args(argv)
    block = layout()
    if not (args.write or args.check):
        print(block)
        return 0
    text = README.read_text(encoding="utf-8")
    if args.check:
        return 0 if readme_block(text) == block else 1
    sys.path.insert(0, str(ROOT))
    from stadnet_keras.io import atomic_write_text

    start, end = _block_span(text)
    atomic_write_text(README, f"{text[:start]}\n{block}\n{text[end:]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
