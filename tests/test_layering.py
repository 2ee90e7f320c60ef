"""The package's stages import only downwards, and the NumPy stages never import Keras.

Every ``import`` and ``from ... import`` in ``stadnet_keras/`` is parsed (function-level
imports included, relative imports resolved).  Stages, lowest first:

    io, locks, video, config, metrics, figures, exports, batching, failures, meters, parameters,
    progress, registry, workers  ->  pose  ->  depth, hands, spotting, render  ->  clip  ->  data
    ->  models  ->  training  ->  evaluation, inference  ->  commands, cli, pipeline

A module may import its own stage, a lower stage, or the package root (its
``__version__``); importing a higher stage fails this test.  ``pose/`` and ``hands.py``
are NumPy/OpenCV code: they must not import keras or tensorflow, even inside a function.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "stadnet_keras"

STAGES = [
    {"io", "locks", "video", "config", "metrics", "figures", "exports", "batching", "failures", "meters", "parameters",
     "progress", "registry", "workers"},
    {"pose"},
    {"depth", "hands", "spotting", "render"},
    {"clip"},
    {"data"},
    {"models"},
    {"training"},
    {"evaluation", "inference"},
    {"commands", "cli", "pipeline", "__main__"},
]
LEVEL = {name: level for level, names in enumerate(STAGES) for name in names}
NO_KERAS = ("pose", "hands")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(path: Path):
    """``(line, imported module)`` for every import statement in ``path``."""
    module = _module_name(path)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            yield node.lineno, name
            if node.module is None or name == "stadnet_keras":  # "from . import x" imports x
                for alias in node.names:
                    yield node.lineno, f"{name}.{alias.name}"


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "stadnet_keras" else None


def _sources():
    return sorted(PACKAGE.rglob("*.py"))


def test_every_module_has_a_stage():
    missing = {_stage(_module_name(path)) for path in _sources()} - set(LEVEL) - {None}
    assert not missing, f"add these to STAGES in {Path(__file__).name}: {sorted(missing)}"


def violations(sources):
    found = []
    for path in sources:
        own = _stage(_module_name(path))
        if own is None:
            continue
        for line, imported in imports_of(path):
            target = _stage(imported)
            if target is None or target == own or target not in LEVEL:
                continue
            if LEVEL[target] > LEVEL[own]:
                found.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {imported} ({own} is below {target})")
        for line, imported in imports_of(path):
            top = imported.split(".")[0]
            if own in NO_KERAS and top in ("keras", "tensorflow"):
                found.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {top} (a NumPy stage)")
    return found


def test_stages_import_only_downwards_and_numpy_stages_never_import_keras():
    assert violations(_sources()) == []


def test_the_checker_catches_an_upward_import_and_keras_in_pose(tmp_path):
    fake = tmp_path / "stadnet_keras"
    (fake / "pose").mkdir(parents=True)
    (fake / "pose" / "bad.py").write_text(
        "def f():\n    from stadnet_keras.models import stadnet\n    import keras\n"
    )
    (fake / "pose" / "relative.py").write_text("from ..training import phases\n")
    global PACKAGE
    saved, PACKAGE = PACKAGE, fake
    try:
        found = violations(sorted(fake.rglob("*.py")))
    finally:
        PACKAGE = saved
    assert any("bad.py:2 imports stadnet_keras.models" in item for item in found), found
    assert any("bad.py:3 imports keras" in item for item in found), found
    assert any("relative.py:1 imports stadnet_keras.training" in item for item in found), found


@pytest.mark.parametrize("module", ["stadnet_keras.pose", "stadnet_keras.hands"])
def test_numpy_stages_import_without_tensorflow(module):
    import subprocess
    import sys

    probe = f"import sys, {module}; print('tensorflow' in sys.modules, 'keras' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-1000:]
    assert result.stdout.split() == ["False", "False"]


def import_graph(sources):
    """``{module: {imported stadnet_keras modules}}``, function-level imports included."""
    modules = {_module_name(path): path for path in sources}
    graph = {}
    for module, path in modules.items():
        targets = set()
        for _, imported in imports_of(path):
            while imported and imported not in modules:  # "a.b.name" -> the module "a.b"
                imported = imported.rpartition(".")[0]
            if imported and imported != module and not module.startswith(imported + "."):
                if not (modules[imported].name == "__init__.py"):
                    targets.add(imported)
        graph[module] = targets
    return graph


def cycles(graph):
    found, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for target in sorted(graph.get(node, ())):
            if state.get(target) == "open":
                found.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    return found


def test_no_import_cycles():
    assert cycles(import_graph(_sources())) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c", "a"]]
