"""Exclusive output locks: one run per output (``prepare``, ``embed``, ``merge``, ``train``).

A command that writes an output takes :class:`OutputLock` on it for the whole run. The
lock is an ``fcntl.flock`` on a lock file beside the output (``<output>.lock``, or the
file you name): the kernel releases it when the holding process ends, however it ends
(``kill -9`` included), so a lock can never go stale: a lock file left by a dead holder
is taken over silently by the next run. The holder writes its pid, host, command and
start time into the file (JSON) so that a second run can say who holds the output:

    features.h5 is locked by prepare (pid 1234 on host) since 2026-12-15T05:01:02.
    Received: a second run on the same output; wait for it, or pass --wait.

The lock is re-entrant within one process (a command that calls another library
function taking the same lock does not block itself) and released, its file removed,
when the outermost holder leaves the ``with`` block. Standard library only (io stage).

Example:
>>> with OutputLock("features.h5", command="prepare"):   # doctest: +SKIP
...     write_the_output()
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import socket
import threading
import time
from pathlib import Path

#: seconds between two tries of a waiting lock
POLL_SECONDS = 0.2

_HELD: dict[str, list] = {}  # resolved lock file -> [file descriptor, depth]
_HELD_GUARD = threading.Lock()


class LockedError(ValueError):
    """Another run holds the output's lock (the CLI prints it as one line and exits 2).

    Attributes:
        holder: what the holder wrote into the lock file (``pid``, ``host``, ``command``,
            ``since``), or an empty dict when it could not be read.
    """

    def __init__(self, message: str, holder: dict | None = None):
        super().__init__(message)
        self.holder = dict(holder or {})


def lock_file_of(output) -> Path:
    """The lock file of ``output``: ``<output>.lock`` beside it (a folder's beside the folder).

    Args:
        output: the output file or folder.

    Returns:
        The lock file's :class:`~pathlib.Path`.

    Example:
    >>> lock_file_of("out/features.h5").name
    'features.h5.lock'
    """
    output = Path(output)
    return output.with_name(output.name.rstrip("/") + ".lock")


def read_holder(lock_file) -> dict:
    """What the holder of ``lock_file`` wrote (``pid``, ``host``, ``command``, ``since``), else ``{}``."""
    try:
        document = json.loads(Path(lock_file).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return document if isinstance(document, dict) else {}


def holder_of(output, lock_file=None) -> dict | None:
    """Who holds ``output``'s lock now (the lock file's record), or None when it is free.

    Args:
        output: the locked output.
        lock_file: its lock file (default :func:`lock_file_of`).

    Returns:
        The holder's record, or None. A lock file whose holder died counts as free.
    """
    lock_file = Path(lock_file) if lock_file is not None else lock_file_of(output)
    try:
        descriptor = os.open(lock_file, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(descriptor, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return read_holder(lock_file)
    finally:
        os.close(descriptor)
    return None


def locked_message(output, holder: dict, waited: float | None = None) -> str:
    """The one-line message of a second run on a locked ``output``."""
    who = holder.get("command", "another run")
    where = f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}"
    since = holder.get("since", "an unknown time")
    received = (f"a second run on the same output, after waiting {waited:.0f} s; wait longer (--wait) or stop the other run"
                if waited is not None else "a second run on the same output; wait for it, or pass --wait")
    return f"{output} is locked by {who} ({where}) since {since}. Received: {received}."


def _try_lock(lock_file: Path) -> int | None:
    """An open descriptor holding ``lock_file``'s exclusive flock, or None when another holds it."""
    while True:
        descriptor = os.open(lock_file, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(descriptor)
            return None
        except BaseException:
            os.close(descriptor)
            raise
        # The previous holder may have removed the file between our open and flock: then
        # we locked an unlinked inode, and must lock the file that is there now instead.
        try:
            same = os.path.samestat(os.fstat(descriptor), os.stat(lock_file))
        except FileNotFoundError:
            same = False
        if same:
            return descriptor
        os.close(descriptor)


class OutputLock:
    """Exclusive lock on an output for the duration of a ``with`` block.

    Args:
        output: the output file or folder the run writes.
        command: the command name recorded for the message of a second run.
        wait: if True, wait until the holder finishes instead of raising.
        timeout: with ``wait``, seconds to wait at most (None: forever).
        lock_file: the lock file (default ``<output>.lock``, see :func:`lock_file_of`).

    Raises:
        LockedError: on entering, when another process holds the lock (and ``wait`` is
            False, or ``timeout`` passed).

    Example:
    >>> with OutputLock("embeddings.h5", command="embed", wait=True):   # doctest: +SKIP
    ...     embed()
    """

    def __init__(self, output, command: str = "prepare", wait: bool = False, timeout: float | None = None,
                 lock_file=None):
        self.output = Path(output)
        self.command = command
        self.wait = bool(wait)
        self.timeout = timeout
        self.lock_file = Path(lock_file) if lock_file is not None else lock_file_of(self.output)
        self._key = None

    def acquire(self) -> "OutputLock":
        """Take the lock (see the class); returns ``self``."""
        self.lock_file.parent.mkdir(parents=True, exist_ok=True)
        key = str(self.lock_file.resolve())
        with _HELD_GUARD:
            if key in _HELD:
                _HELD[key][1] += 1
                self._key = key
                return self
        started = time.monotonic()
        while True:
            descriptor = _try_lock(self.lock_file)
            if descriptor is not None:
                break
            waited = time.monotonic() - started
            if not self.wait or (self.timeout is not None and waited >= self.timeout):
                raise LockedError(locked_message(self.output, read_holder(self.lock_file),
                                                 waited if self.wait else None), read_holder(self.lock_file))
            time.sleep(POLL_SECONDS)
        record = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": self.command,
            "since": datetime.datetime.now().isoformat(timespec="seconds"),
            "output": str(self.output),
        }
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, (json.dumps(record) + "\n").encode("utf-8"), 0)
        with _HELD_GUARD:
            _HELD[key] = [descriptor, 1]
        self._key = key
        return self

    def release(self) -> None:
        """Leave the lock; the outermost holder removes the lock file and frees it."""
        key, self._key = self._key, None
        if key is None:
            return
        with _HELD_GUARD:
            entry = _HELD[key]
            entry[1] -= 1
            if entry[1] > 0:
                return
            del _HELD[key]
        try:
            os.unlink(self.lock_file)  # while still holding it: a waiter then re-opens the new file
        except FileNotFoundError:
            pass
        os.close(entry[0])

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc_info) -> None:
        self.release()
