"""Quiet by default: what ``stadnet`` shows of TensorFlow's, absl's and MediaPipe's own logs.

(The package's own messages, ``stadnet_keras.*`` loggers, are shown by
:func:`stadnet_keras.cli.command_messages`: ``docs/architecture.md#messages``.)

On a CPU-only machine TensorFlow and MediaPipe print about 25 lines per command before
any work (oneDNN, "Unable to register cuDNN factory ... already registered", "computation
placer already registered", ``cuInit: UNKNOWN ERROR (303)``, MediaPipe's "Feedback
manager requires a model ..."), none of them a failure. Three levels:

==========  ===============================================================================
level       what is shown
==========  ===============================================================================
quiet       (default) our own output; native log lines are dropped, TensorFlow / absl
            Python loggers at ERROR, warnings issued inside those libraries hidden
verbose     ``--verbose``: also their warnings and errors (``TF_CPP_MIN_LOG_LEVEL=1``)
debug       ``--debug``: everything (``TF_CPP_MIN_LOG_LEVEL=0``) and full Python tracebacks
==========  ===============================================================================

Native (C++) messages are written straight to file descriptor 2, some before absl's
logging is even initialised, so no setting silences all of them. In quiet mode
:class:`NativeLogFilter` points descriptor 2 at a pipe whose reader drops the lines in
absl / glog / TensorFlow format (:data:`NATIVE_LOG_LINE`) and forwards everything else;
Python's ``sys.stderr`` keeps writing to the terminal directly, so our messages, tracebacks
and progress bars are untouched (and ``sys.stderr.isatty()`` stays true in a terminal).
Worker processes inherit descriptor 2, so their native lines are filtered too. The filter
is only installed when ``sys.stderr`` is the process's own (not under pytest's capture,
not inside an already filtered ``stadnet demo``).

Example:
```python
from stadnet_keras.commands.logs import quiet_logs
with quiet_logs("quiet"):
    run_the_command()
```
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import sys
import threading
import warnings

LEVELS = ("quiet", "verbose", "debug")
#: environment per level: TensorFlow C++ (0 all .. 3 fatal only) and glog (0 INFO .. 3 FATAL)
ENVIRONMENT = {
    "quiet": {"TF_CPP_MIN_LOG_LEVEL": "3", "GLOG_minloglevel": "3"},
    "verbose": {"TF_CPP_MIN_LOG_LEVEL": "1", "GLOG_minloglevel": "1"},
    "debug": {"TF_CPP_MIN_LOG_LEVEL": "0", "GLOG_minloglevel": "0"},
}
#: Python loggers of the libraries, and their level per stadnet level
LIBRARY_LOGGERS = ("tensorflow", "absl", "jax", "h5py", "mediapipe")
LOGGER_LEVEL = {"quiet": logging.ERROR, "verbose": logging.WARNING, "debug": logging.DEBUG}
#: modules whose Python warnings quiet mode hides
LIBRARY_MODULES = r"(keras|tensorflow|absl|google|mediapipe|jax|h5py|tf_keras|ml_dtypes)(\.|$)"
#: one native log line: absl / glog ``W0000 00:00:1797302680.967508   30172 file.cc:177] ...``,
#: TensorFlow's ``2026-12-15 02:44:40.877910: I tensorflow/... ] ...``, and the few
#: fixed lines TensorFlow and TFLite print around them
NATIVE_LOG_LINE = re.compile(
    rb"^(?:[IWE]\d{4} \d\d:\d\d:\d+\.\d+ +\d+ [^ \]]+:\d+\]"
    rb"|\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d+: [IWE] "
    rb"|WARNING: All log messages before absl::InitializeLog\(\) is called are written to STDERR"
    rb"|INFO: Created TensorFlow Lite XNNPACK delegate"
    rb"|To enable the following instructions: .*rebuild TensorFlow with the appropriate compiler flags)"
)
#: the start of a line that may still become a native log line (held back until its end)
_NATIVE_START = re.compile(rb"^(?:[IWE]\d|\d{4}-\d|WARNING: All|INFO: Created|To enable)")


def is_native_log_line(line: bytes) -> bool:
    """True for a line in absl / glog / TensorFlow log format (:data:`NATIVE_LOG_LINE`).

    Example:
    >>> is_native_log_line(b"E0000 00:00:1797302680.967508   30172 cuda_dnn.cc:8579] Unable to register cuDNN factory")
    True
    >>> is_native_log_line(b"stadnet train: error: no such file")
    False
    """
    return NATIVE_LOG_LINE.match(line.lstrip(b"\r")) is not None


class NativeLogFilter:
    """Drop native log lines written to file descriptor 2; forward the rest (module docs).

    ``start()`` installs it, ``stop()`` restores descriptor 2 and ``sys.stderr``;
    ``dropped`` counts the lines dropped.
    """

    def __init__(self):
        self.saved = None
        self.thread = None
        self.dropped = 0
        self._python_stderr = None

    def start(self) -> "NativeLogFilter":
        sys.stderr.flush()
        self.saved = os.dup(2)
        read_end, write_end = os.pipe()
        os.dup2(write_end, 2)
        os.close(write_end)
        self._python_stderr = sys.stderr
        # Python keeps writing to the real stderr (a terminal stays a terminal), line-buffered as
        # Python's own stderr: a line (or a flushed progress bar) is one write, so the lines the
        # reader forwards never land inside it
        sys.stderr = io.TextIOWrapper(io.FileIO(os.dup(self.saved), "w"), encoding=getattr(sys.stderr, "encoding", None)
                                      or "utf-8", errors="backslashreplace", line_buffering=True)
        self.thread = threading.Thread(target=self._pump, args=(read_end,), name="stadnet-native-log-filter", daemon=True)
        self.thread.start()
        return self

    def _write(self, data: bytes) -> None:
        while data:
            written = os.write(self.saved, data)
            data = data[written:]

    def _pump(self, read_end: int) -> None:
        pending = b""
        try:
            while True:
                chunk = os.read(read_end, 65536)
                if not chunk:
                    break
                pending += chunk
                *lines, pending = pending.split(b"\n")
                kept = []
                for line in lines:
                    if is_native_log_line(line):
                        self.dropped += 1
                    else:
                        kept.append(line + b"\n")
                if pending and not _NATIVE_START.match(pending.lstrip(b"\r")):
                    kept.append(pending)  # a progress bar or a prompt: forward at once
                    pending = b""
                if kept:
                    self._write(b"".join(kept))
            if pending and not is_native_log_line(pending):
                self._write(pending)
        except OSError:
            pass
        finally:
            os.close(read_end)

    def stop(self) -> None:
        """Put descriptor 2 and ``sys.stderr`` back and let the reader finish."""
        if self.saved is None:
            return
        try:
            sys.stderr.flush()
        except (OSError, ValueError):
            pass
        replacement, sys.stderr = sys.stderr, self._python_stderr
        os.dup2(self.saved, 2)  # closes our write end of the pipe: the reader sees end of file
        if self.thread is not None:
            self.thread.join(timeout=2.0)
        with contextlib.suppress(OSError, ValueError):
            replacement.close()
        os.close(self.saved)
        self.saved = None


_current = {"level": None}


def current_level() -> str | None:
    """The level set by the innermost active :func:`quiet_logs` (None outside)."""
    return _current["level"]


def apply_level(level: str) -> None:
    """Environment, Python loggers and warning filters of ``level`` (no descriptor change).

    The environment only matters before TensorFlow / MediaPipe are imported; in quiet
    mode an environment value the user set is kept.
    """
    if level not in LEVELS:
        raise ValueError(f"log level must be one of {', '.join(LEVELS)}. Received: {level!r}")
    for key, value in ENVIRONMENT[level].items():
        if level == "quiet":
            os.environ.setdefault(key, value)
        else:
            os.environ[key] = value
    for name in LIBRARY_LOGGERS:
        logging.getLogger(name).setLevel(LOGGER_LEVEL[level])
    if level == "quiet":
        warnings.filterwarnings("ignore", module=LIBRARY_MODULES)


def _can_filter() -> bool:
    if sys.stderr is not sys.__stderr__ or sys.__stderr__ is None:
        return False  # captured (pytest, a notebook) or already filtered by an outer command
    try:
        return sys.__stderr__.fileno() == 2
    except (AttributeError, OSError, ValueError):
        return False


@contextlib.contextmanager
def quiet_logs(level: str | None = None):
    """Run a command at ``level`` (``None``: the enclosing command's level, else quiet).

    Args:
        level: ``"quiet"``, ``"verbose"``, ``"debug"`` or None.

    Yields:
        The level in effect.
    """
    previous = _current["level"]
    level = level or previous or "quiet"
    apply_level(level)
    native = NativeLogFilter().start() if level == "quiet" and _can_filter() else None
    _current["level"] = level
    try:
        yield level
    finally:
        _current["level"] = previous
        if native is not None:
            native.stop()
