"""Lazy public names and imports that wait for another library: `import stadnet_keras` starts no TensorFlow.

A package lists ``{public name: module}`` and gets a module-level ``__getattr__`` that
imports the module the first time the name is used (PEP 562), plus ``__dir__`` and
``__all__``. Module names starting with ``.`` are relative to the package.

:func:`import_with` imports modules as soon as another library is imported (at once when
it already is): ``import stadnet_keras`` registers the package's Keras classes the moment
Keras is there, without importing Keras itself.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import sys

logger = logging.getLogger(__name__)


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


def _import_all(modules) -> None:
    for module in modules:
        try:
            importlib.import_module(module)
        except Exception as error:  # noqa: BLE001 (never break the import that triggered it)
            logger.warning(f"could not import {module} after its library: {type(error).__name__}: {error}")


class _ImportWith:
    """A one-shot ``sys.meta_path`` finder: after ``library`` is imported, import ``modules``.

    It finds ``library`` through the other finders, runs its loader unchanged, puts the
    loader back on the module and its spec, imports ``modules`` and leaves ``sys.meta_path``.
    """

    def __init__(self, library: str, modules: tuple[str, ...]):
        self.library, self.modules = library, modules

    def find_spec(self, name, path=None, target=None):
        if name != self.library:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None and hasattr(spec.loader, "exec_module"):
            spec.loader = _ThenImport(spec.loader, self.modules)
        return spec


class _ThenImport:
    """A loader that runs ``loader`` and then imports ``modules`` (see :class:`_ImportWith`)."""

    def __init__(self, loader, modules):
        self.loader, self.modules = loader, modules

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        module.__spec__.loader = module.__loader__ = self.loader
        self.loader.exec_module(module)
        _import_all(self.modules)


def import_with(library: str, modules) -> None:
    """Import ``modules`` once ``library`` is imported: now when it already is, else right after it is.

    ``library`` itself is never imported here; a module that fails to import is logged as
    a warning (the import of ``library`` goes on).

    Args:
        library: a top-level module name (``"keras"``).
        modules: the modules to import with it.

    Example:
    ```python
    import_with("keras", ["stadnet_keras.models"])  # registers the custom layers when Keras comes
    ```
    """
    modules = tuple(modules)
    if library in sys.modules:
        _import_all(modules)
    elif not any(isinstance(finder, _ImportWith) and finder.library == library and finder.modules == modules
                 for finder in sys.meta_path):
        sys.meta_path.insert(0, _ImportWith(library, modules))
