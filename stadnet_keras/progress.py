"""What a person watching a long command sees: the one home of progress output (no Keras import).

- :data:`PROGRESS_CHOICES` and :func:`keras_verbosity`: ``--progress auto|bar|epoch|none``
  of the commands that run Keras ``fit`` (``train-static``, ``train``), as Keras'
  ``fit(verbose=...)``: a per-batch bar (1) when standard output is a terminal, one line
  per epoch (2) in a file or a pipe, ``0`` for silence;
- :func:`progress_bar`: a bar of counted work (videos prepared, embedded, synthesised)
  on standard error, resumable (``initial``), off when asked; in a terminal it is tqdm's
  bar rewritten in place, in a log one full line every ``log_interval`` seconds;
- :class:`FrameCounter`: ``stadnet stream``'s ``frame 120/900 (13 %), 14.2 fps`` line,
  with the rate of the last frames (:class:`stadnet_keras.meters.RateMeter`).

Example:
```python
from stadnet_keras.progress import progress_bar
with progress_bar(total=len(videos), initial=done, unit="video", desc="embed", enabled=progress) as bar:
    for video in videos[done:]:
        ...
        bar.update(1)
```
"""

from __future__ import annotations

import sys
from typing import Callable, Iterable

from stadnet_keras.meters import RateMeter

#: ``--progress`` of the commands that run Keras ``fit`` -> Keras verbosity (``auto``: a bar
#: per batch in a terminal, one line per epoch otherwise)
PROGRESS_CHOICES = {"auto": "auto", "bar": 1, "epoch": 2, "none": 0}


def is_terminal(stream) -> bool:
    """Whether ``stream`` is an interactive terminal (its ``isatty()``; False when it has none)."""
    return bool(getattr(stream, "isatty", lambda: False)())


def keras_verbosity(value="auto", stream=None) -> int:
    """Keras ``fit`` verbosity of ``value``.

    Args:
        value: ``"auto"`` (1 in a terminal, else 2), a ``--progress`` name (``bar``,
            ``epoch``, ``none``) or a Keras verbosity 0, 1 or 2.
        stream: the stream Keras writes to (default ``sys.stdout``).

    Returns:
        0, 1 or 2.

    Raises:
        ValueError: any other value.

    Example:
    >>> keras_verbosity("epoch"), keras_verbosity(0)
    (2, 0)
    """
    value = PROGRESS_CHOICES.get(value, value) if isinstance(value, str) else value
    if value == "auto":
        return 1 if is_terminal(sys.stdout if stream is None else stream) else 2
    if isinstance(value, bool) or value not in (0, 1, 2):
        raise ValueError(f"progress must be auto, bar, epoch, none or a Keras verbosity 0, 1, 2. Received: {value!r}")
    return int(value)


class _LogLines:
    """A file for tqdm in a log: each redrawn bar (``"\\r..."``) becomes one full line."""

    def __init__(self, stream):
        self.stream = stream
        self.encoding = getattr(stream, "encoding", None) or "utf-8"

    def write(self, text: str) -> None:
        for part in text.split("\r"):
            part = part.strip()
            if part:
                self.stream.write(part + "\n")

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return False


def progress_bar(iterable: Iterable | None = None, total: int | None = None, initial: int = 0, unit: str = "video",
                 desc: str | None = None, enabled: bool = True, stream=None, log_interval: float = 10.0):
    """A tqdm bar of counted work on standard error.

    A one-line replacement for ``tqdm(total=..., initial=..., unit=..., desc=...,
    file=sys.stderr, disable=not progress)``: in a terminal the bar is redrawn in place
    (its width following the terminal's); in a log (a file, a pipe) a full line is
    written at most every ``log_interval`` seconds, so the log stays readable.

    Args:
        iterable: items to iterate over while counting them (optional).
        total: the amount of work (default: ``len(iterable)`` when it has one).
        initial: work already done (a resumed run starts its count there).
        unit: what is counted (``"video"``).
        desc: the bar's label (``"embed"``).
        enabled: False gives a bar that prints nothing (iterating it still iterates).
        stream: where the bar goes (default ``sys.stderr``).
        log_interval: seconds between lines when ``stream`` is not a terminal.

    Returns:
        A ``tqdm`` object (``update``, ``close``, a context manager, iterable with ``iterable``).

    Example:
    >>> list(progress_bar(range(3), desc="synth", enabled=False))   # off: it only iterates
    [0, 1, 2]
    """
    from tqdm.auto import tqdm

    stream = sys.stderr if stream is None else stream
    terminal = is_terminal(stream)
    return tqdm(iterable, total=total, initial=initial, unit=unit, desc=desc, disable=not enabled,
                file=stream if terminal else _LogLines(stream), dynamic_ncols=terminal,
                mininterval=0.1 if terminal else float(log_interval))


class FrameCounter:
    """``stream: frame 120/900 (13 %), 14.2 fps`` on stderr while frames are processed.

    In a terminal the line is rewritten in place at most every ``interval`` seconds (and
    cleared before other output, :meth:`clear`); in a log a full line is written every
    ``log_interval`` seconds. The rate is that of the last ``window`` frames.

    Args:
        total: frames in the file (``None`` or 0: unknown, e.g. a camera).
        stream: where the line goes (default ``sys.stderr``).
        interval, log_interval: seconds between updates in a terminal / in a log.
        window: frames the current rate is measured over.
        clock: time source (``time.perf_counter``).
        desc: the line's label.
    """

    def __init__(self, total=None, stream=None, interval: float = 0.5, log_interval: float = 10.0, window: int = 30,
                 clock: Callable[[], float] | None = None, desc: str = "stream"):
        self.total = int(total) if total and total > 0 else None
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = is_terminal(self.stream)
        self.interval = interval if self.terminal else log_interval
        self.meter = RateMeter(window=max(2, int(window)), clock=clock)
        self.clock = self.meter.clock
        self.desc = desc
        self.frames = 0
        self.shown_at = None
        self.on_screen = False

    def fps(self) -> float:
        """Frames per second over the last ``window`` frames (0 before two frames)."""
        return self.meter.rate() or 0.0

    def text(self) -> str:
        where = f"frame {self.frames}" + (f"/{self.total} ({100 * self.frames / self.total:.0f} %)" if self.total else "")
        return f"{self.desc}: {where}, {self.fps():.1f} fps"

    def update(self, frames: int = 1) -> None:
        """Count ``frames`` processed frames; show the line when it is due."""
        now = self.clock()
        self.meter.tick(frames, at=now)
        self.frames += int(frames)
        if self.shown_at is None:
            self.shown_at = now
        elif now - self.shown_at >= self.interval:
            self.show(now)

    def show(self, now=None) -> None:
        self.shown_at = self.clock() if now is None else now
        if self.terminal:
            self.stream.write("\r\033[K" + self.text())
            self.on_screen = True
        else:
            self.stream.write(self.text() + "\n")
        self.stream.flush()

    def clear(self) -> None:
        """Erase the terminal line (before printing something else)."""
        if self.on_screen:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.on_screen = False

    def close(self) -> None:
        """The final count, on its own line."""
        if self.frames:
            self.clear()
            self.stream.write(self.text() + " (end)\n")
            self.stream.flush()


__all__ = ["FrameCounter", "PROGRESS_CHOICES", "is_terminal", "keras_verbosity", "progress_bar"]
