"""Atomic writes, JSON and text reading: the one place every writer of the package goes through.

An output is written to a hidden temporary file beside its destination
(``.<name>.<random>.tmp<suffix>``, so the writer's format, chosen by suffix, still
applies) and renamed onto the destination once complete. A reader never sees half a
file, a crash leaves the previous version in place, and the published file gets the
usual permissions (0666 less the umask, not ``mkstemp``'s 0600). NumPy and the standard
library only (no Keras import): models are saved through :func:`atomic_path` by the
caller's ``model.save``.

**The names of unfinished outputs** (every writer of the package uses these, so
:func:`leftover_temporaries` recognises what a killed writer left):

=============================================  ==========================================
name                                           made by
=============================================  ==========================================
``.<stem>.<8 random>.tmp<suffix>``             :func:`temporary_beside` (:func:`atomic_path`
                                               and the writers built on it)
``.<name>.<8 random>.tmp`` / ``.old``          :func:`temporary_directory_beside` (a folder
                                               being written / one being removed)
``OUT.partial``                                :func:`partial_path`: the journal of a
                                               *resumable* writer, continued by the next run
                                               (never removed as a leftover)
=============================================  ==========================================

Example:
>>> with atomic_path("out/model.keras") as temporary:   # doctest: +SKIP
...     model.save(temporary)
>>> atomic_write_json("out/metrics.json", {"top1": 0.9})  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

_MISSING = object()


def publish(temporary, path) -> None:
    """Give ``temporary`` the usual permissions (0666 minus the umask) and rename it to ``path``."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(temporary, 0o666 & ~umask)
    os.replace(temporary, path)


def temporary_beside(path) -> Path:
    """Create and return a fresh hidden temporary file beside ``path`` (same suffix).

    Example:
    >>> temporary_beside("out/features.h5")   # doctest: +SKIP
    PosixPath('out/.features.k2j4_x9a.tmp.h5')
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(handle)
    return Path(temporary)


def temporary_directory_beside(path, suffix: str = ".tmp") -> Path:
    """Create and return a fresh hidden folder ``.<name>.<8 random>.tmp`` (or ``.old``) beside ``path``.

    Args:
        path: the output folder it stands for; parent folders are created.
        suffix: ``".tmp"`` (a folder being written) or ``".old"`` (one moved aside to be removed).
    """
    if suffix not in (".tmp", ".old"):
        raise ValueError(f"`suffix` must be '.tmp' or '.old'. Received: suffix={suffix!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix))


def partial_path(path) -> Path:
    """``OUT.partial``: where a resumable writer keeps an unfinished ``OUT`` (continued by the next run).

    Example:
    >>> partial_path("out/embeddings.h5")
    PosixPath('out/embeddings.h5.partial')
    """
    path = Path(path)
    return path.with_name(path.name + ".partial")


def remove_directory(path) -> None:
    """Remove the folder ``path``: first renamed aside (hidden, ``.old``), then deleted.

    A reader sees the whole folder or none of it, and a kill in the middle leaves a name
    that :func:`leftover_temporaries` of ``path`` finds.
    """
    path = Path(path)
    trash = temporary_directory_beside(path, ".old")
    os.replace(path, trash / path.name)
    shutil.rmtree(trash, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path to write ``path``'s content to; published on success, removed on error.

    Args:
        path: destination; parent folders are created.

    Yields:
        The temporary :class:`~pathlib.Path` (it exists, empty; writers may replace it).
    """
    path = Path(path)
    temporary = temporary_beside(path)
    try:
        yield temporary
        publish(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()


@contextlib.contextmanager
def atomic_directory(path) -> Iterator[Path]:
    """A fresh temporary folder beside ``path``; on success it replaces ``path`` (a folder), else it is removed.

    For outputs that are folders (a TensorFlow SavedModel): a reader sees the old folder or
    the complete new one. The swap is two renames (the old folder aside, the new one in),
    so a crash between them leaves ``path`` missing but the old folder beside it, hidden.

    Args:
        path: destination folder; parent folders are created.

    Yields:
        The temporary :class:`~pathlib.Path` (an empty folder).

    Example:
    >>> with atomic_directory("out/head.savedmodel") as folder:   # doctest: +SKIP
    ...     model.export(folder)
    """
    path = Path(path)
    temporary = temporary_directory_beside(path)
    try:
        yield temporary
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o777 & ~umask)
        if path.exists():
            old = temporary_directory_beside(path, ".old")
            os.replace(path, old / path.name)
            os.replace(temporary, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(temporary, path)
    finally:
        if temporary.exists():
            shutil.rmtree(temporary, ignore_errors=True)


def leftover_temporaries(output) -> list[Path]:
    """Temporary files and folders of interrupted atomic writes of ``output`` (nothing else).

    :func:`temporary_beside` names a temporary ``.<stem>.<8 random
    characters>.tmp<suffix>`` and :func:`temporary_directory_beside`
    ``.<name>.<8 random characters>.tmp`` / ``.old``; a process that holds ``output``'s
    lock owns every such file beside it (a writer still alive would hold the lock). The 8
    characters are those of :mod:`tempfile` (lower-case letters, digits, ``_``), so the
    temporaries of another output whose name starts alike (``features.shard-1-of-2.h5``
    beside ``features.h5``) never match. A resumable writer's ``OUT.partial``
    (:func:`partial_path`) is not a leftover: the next run continues it.

    Args:
        output: the output file or folder.

    Returns:
        The paths found, sorted.

    Example:
    >>> leftover_temporaries("out/features.h5")   # doctest: +SKIP
    [PosixPath('out/.features.k2j4_x9a.tmp.h5')]
    """
    output = Path(output)
    patterns = (
        re.compile(rf"\.{re.escape(output.stem)}\.[a-z0-9_]{{8}}\.tmp{re.escape(output.suffix)}"),
        re.compile(rf"\.{re.escape(output.name)}\.[a-z0-9_]{{8}}\.(tmp|old)"),
    )
    try:
        names = os.listdir(output.parent if str(output.parent) else ".")
    except FileNotFoundError:
        return []
    return sorted(output.parent / name for name in names if any(pattern.fullmatch(name) for pattern in patterns))


def remove_paths(paths) -> list[Path]:
    """Remove each file or folder of ``paths`` (a symbolic link itself, never its target); returns them."""
    removed = [Path(path) for path in paths]
    for path in removed:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    return removed


def remove_leftover_temporaries(output) -> list[Path]:
    """Remove :func:`leftover_temporaries` of ``output`` (call it holding ``output``'s lock); returns them."""
    return remove_paths(leftover_temporaries(output))


def file_sha256(path) -> str:
    """The SHA-256 (hex) of a file's bytes, read in 1 MiB blocks.

    Example:
    >>> file_sha256("static/static_detector.keras")   # doctest: +SKIP
    '3f5a...'
    """
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, document, indent: int | None = 2, sort_keys: bool = False, default=None) -> Path:
    """Write ``document`` as JSON (and a final newline) to ``path`` atomically; returns ``path``."""
    text = json.dumps(document, indent=indent, sort_keys=sort_keys, default=default)
    return atomic_write_text(path, text + "\n")


def read_json(path, what: str | None = None, default=_MISSING):
    """Parse a JSON file, with one-line errors that name the file.

    Args:
        path: the file.
        what: what the file is, for the error message (default: its name).
        default: returned when the file does not exist; without it a missing file is an error.

    Returns:
        The parsed document.
    """
    path = Path(path)
    what = what or path.name
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        if default is not _MISSING:
            return default
        raise ValueError(f"{path}: {what} not found. Received: a missing file") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: {what} is not valid JSON (line {error.lineno}). Received: {error.msg}") from None


def read_text_file(path, what: str = "text file", encoding: str = "utf-8-sig") -> str:
    """The text of a list, manifest or class file, decoded as UTF-8 (a leading BOM is dropped).

    Args:
        path: the file.
        what: what it is, for the messages (``"manifest"``, ``"IsoGD list file"``).
        encoding: ``"utf-8-sig"`` (default) or another codec.

    Returns:
        The whole text.

    Raises:
        ValueError: one line naming the file, the line and byte that is not UTF-8
            (Python's own message names neither the file nor the line).

    Example:
    >>> read_text_file("manifest.csv", "manifest")  # doctest: +SKIP
    'video,label\nclips/wave_01.mp4,wave\n'
    """
    path = Path(path)
    data = path.read_bytes()
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        column = error.start - (data.rfind(b"\n", 0, error.start) + 1) + 1
        raise ValueError(
            f"{path}:{line}: this {what} is not UTF-8 text (byte 0x{data[error.start]:02x} at column {column}); save it "
            f"as UTF-8 (e.g. `iconv -f latin1 -t utf-8`). Received: {error.reason} at byte {error.start}"
        ) from None
