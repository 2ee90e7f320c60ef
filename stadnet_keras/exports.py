"""Lazy public names for a package: ``import stadnet_keras`` does not start TensorFlow.

A package lists ``{public name: module}`` and gets a module-level ``__getattr__`` that
imports the module the first time the name is used (PEP 562), plus ``__dir__`` and
``__all__``. Module names starting with ``.`` are relative to the package.
"""

from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, str]):
    """``(__getattr__, __dir__, __all__)`` for ``package`` exporting ``exports`` lazily.

    Example:
    ```python
    __getattr__, __dir__, __all__ = lazy_exports(__name__, {"filter_pose": ".filter"})
    ```
    """
    names = sorted(exports)

    def __getattr__(name):  # noqa: N807 (the PEP 562 hook's name)
        if name in exports:
            return getattr(importlib.import_module(exports[name], package), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():  # noqa: N807
        return names

    return __getattr__, __dir__, names
