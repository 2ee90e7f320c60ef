"""Name -> implementation tables for the package's pluggable things, one idiom for all of them.

A :class:`Registry` holds one kind of thing (the ``stadnet`` sub-commands, pose backends,
pose file formats, export formats), each entry a name, the implementation and a one-line
help text. An implementation is registered either as the object itself (usually with the
:meth:`Registry.register` decorator) or as the string ``"package.module"`` /
``"package.module:Name"``, imported the first time the entry is asked for: that keeps
``stadnet --help`` from importing any command, and a table of backends from importing a
backend's module. A registry may name a :class:`typing.Protocol` its entries follow; an
entry missing one of the protocol's members is refused when it is resolved, with the
members it lacks.

Entries keep their registration order (the order of ``--help`` choices), and an unknown
name is a one-line error listing the known ones.

Leaf module: imports nothing from the package.

Example:
>>> from typing import Protocol
>>> class Greeter(Protocol):
...     def greet(self) -> str: ...
>>> GREETERS = Registry("greeter", Greeter)
>>> @GREETERS.register("plain", help="says hello")
... class Plain:
...     def greet(self):
...         return "hello"
>>> GREETERS.get("plain")().greet(), list(GREETERS), "plain" in GREETERS
('hello', ['plain'], True)
>>> GREETERS.get("loud")
Traceback (most recent call last):
...
ValueError: Unknown greeter; expected one of plain. Received: 'loud'
"""

from __future__ import annotations

import importlib
from typing import Any, Iterator, NamedTuple


class Entry(NamedTuple):
    """One registered implementation: the object, or the ``"module[:attribute]"`` it is imported from, and its help."""

    target: Any
    help: str


def protocol_members(protocol: type) -> tuple[str, ...]:
    """The public members a :class:`typing.Protocol` declares: its annotated attributes and its methods.

    Example:
    >>> from typing import Protocol
    >>> class Reader(Protocol):
    ...     suffix: str
    ...     def read(self, path): ...
    >>> protocol_members(Reader)
    ('read', 'suffix')
    """
    names = set()
    for base in protocol.__mro__:
        if base is object or not getattr(base, "_is_protocol", False) or base.__name__ in ("Protocol", "Generic"):
            continue
        names.update(getattr(base, "__annotations__", {}))
        names.update(name for name, value in vars(base).items() if callable(value) or isinstance(value, (property, staticmethod, classmethod)))
    return tuple(sorted(name for name in names if not name.startswith("_")))


class Registry:
    """Names -> implementations of one kind of pluggable thing (see the module docstring).

    Args:
        kind: what the entries are, for error messages (``"pose backend"``).
        protocol: a :class:`typing.Protocol` every entry must follow (checked member by
            member when an entry is resolved); ``None``: no check.
    """

    def __init__(self, kind: str, protocol: type | None = None):
        self.kind = str(kind)
        self.protocol = protocol
        self._entries: dict[str, Entry] = {}
        self._resolved: dict[str, Any] = {}

    def register(self, name: str, target: Any = None, *, help: str = ""):
        """Register ``target`` under ``name``; without ``target``, a decorator that registers what it decorates.

        Args:
            name: the entry's name (a command-line choice: lower case, ``-`` between words).
            target: the implementation, or ``"package.module"`` / ``"package.module:Name"``
                to import on first use.
            help: one line saying what the entry is (``--help`` text, error messages).

        Returns:
            ``target`` (or the decorator, which returns what it decorates).

        Raises:
            ValueError: ``name`` is already registered.
        """
        if target is None:
            def decorator(implementation):
                self.register(name, implementation, help=help)
                return implementation

            return decorator
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is already registered ({self._entries[name].target!r}). "
                             f"Received: a second registration of {target!r}")
        self._entries[name] = Entry(target, str(help))
        return target

    def get(self, name: str) -> Any:
        """The implementation registered as ``name`` (imported now when it was registered by its module path).

        Raises:
            ValueError: ``name`` is not registered (the message lists the names that are).
            TypeError: the implementation lacks members of the registry's protocol.
        """
        if name not in self._entries:
            raise ValueError(f"Unknown {self.kind}; expected one of {', '.join(self._entries)}. Received: {name!r}")
        if name not in self._resolved:
            target = self._entries[name].target
            if isinstance(target, str):
                module_name, _, attribute = target.partition(":")
                target = importlib.import_module(module_name)
                if attribute:
                    target = getattr(target, attribute)
            if self.protocol is not None:
                missing = [member for member in protocol_members(self.protocol) if not hasattr(target, member)]
                if missing:
                    raise TypeError(f"{self.kind} {name!r} does not follow {self.protocol.__name__}: it lacks "
                                    f"{', '.join(missing)}. Received: {target!r}")
            self._resolved[name] = target
        return self._resolved[name]

    def unregister(self, name: str) -> None:
        """Remove ``name`` (a plug-in or a test that registered it for a while).

        Raises:
            ValueError: ``name`` is not registered.
        """
        self._check(name)
        del self._entries[name]
        self._resolved.pop(name, None)

    def help(self, name: str) -> str:
        """The help text of ``name`` (without importing it)."""
        self._check(name)
        return self._entries[name].help

    def target(self, name: str) -> Any:
        """What ``name`` was registered with: the object, or its ``"module[:attribute]"`` (not imported)."""
        self._check(name)
        return self._entries[name].target

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def items(self) -> list[tuple[str, Entry]]:
        """``(name, Entry(target, help))`` pairs in registration order (nothing is imported)."""
        return list(self._entries.items())

    def _check(self, name: str) -> None:
        if name not in self._entries:
            self.get(name)  # the unknown-name error

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._entries)})"


__all__ = ["Entry", "Registry", "protocol_members"]
