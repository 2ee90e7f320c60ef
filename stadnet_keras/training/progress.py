"""What a person watching a training run sees: Keras verbosity and phase headings.

- :func:`keras_verbosity` turns ``"auto"`` into Keras' ``fit(verbose=...)``: a per-batch
  progress bar (1) when standard output is a terminal, one line per epoch (2) when it is
  a file or a pipe (a log stays readable), ``0`` for silence.
- :class:`PhaseHeadings` prints one line when each stage of a schedule starts: its name,
  its place in the schedule, its epochs on the global counter and what is trainable.

Example:
```python
from stadnet_keras.training.progress import keras_verbosity
model.fit(data, epochs=4, verbose=keras_verbosity("auto"))
```
"""

from __future__ import annotations

import sys

import keras

#: the ``--progress`` choices of ``stadnet train-static`` and ``stadnet train``, and their Keras verbosity
PROGRESS_CHOICES = {"auto": "auto", "bar": 1, "epoch": 2, "none": 0}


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
        stream = sys.stdout if stream is None else stream
        return 1 if getattr(stream, "isatty", lambda: False)() else 2
    if isinstance(value, bool) or value not in (0, 1, 2):
        raise ValueError(f"progress must be auto, bar, epoch, none or a Keras verbosity 0, 1, 2. Received: {value!r}")
    return int(value)


def phase_heading(name: str, index: int, bounds, trainable=None) -> str:
    """One line announcing stage ``index`` of ``bounds`` (``[(name, start, end), ...]``, end exclusive).

    Example:
    >>> phase_heading("head", 1, [("pretrain", 0, 15), ("head", 15, 23)], ["dynamic_fc", "dynamic_gesture"])
    '== stage 2/2 head: epochs 16-23 of 23 (8 epochs); trainable: dynamic_fc, dynamic_gesture'
    """
    _, start, end = bounds[index]
    total = bounds[-1][2] if bounds else end
    line = f"== stage {index + 1}/{len(bounds)} {name}: epochs {start + 1}-{end} of {total} ({end - start} epochs)"
    if trainable is not None:
        line += "; trainable: " + (", ".join(trainable) if trainable else "nothing")
    return line


class PhaseHeadings(keras.callbacks.Callback):
    """Prints :func:`phase_heading` when each stage of a run starts (``fit_phases`` tells it the stage).

    Args:
        bounds: ``[(name, start, end), ...]`` of the whole run (pre-training included;
            stages without epochs are left out of the numbering).
        describe: ``callable(model, name) -> list of trainable layer names`` (optional).
        log: where the line goes (default: ``print``, flushed).
    """

    def __init__(self, bounds, describe=None, log=None):
        super().__init__()
        self.bounds = [tuple(item) for item in bounds if item[2] > item[1]]  # stages with epochs
        self.names = [item[0] for item in self.bounds]
        self.describe = describe
        self.log = log or (lambda text: print(text, flush=True))
        self.phase = None

    def set_phase(self, phase, index):
        self.phase = phase

    def on_train_begin(self, logs=None):
        if self.phase not in self.names:
            return
        index = self.names.index(self.phase)
        trainable = self.describe(self.model, self.phase) if self.describe is not None else None
        self.log(phase_heading(self.phase, index, self.bounds, trainable))
