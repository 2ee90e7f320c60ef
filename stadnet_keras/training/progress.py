"""What a person watching a training run sees: Keras verbosity and phase headings.

- :func:`keras_verbosity` (from :mod:`stadnet_keras.progress`, the one home of progress
  output) turns ``"auto"`` into Keras' ``fit(verbose=...)``: a per-batch progress bar (1)
  when standard output is a terminal, one line per epoch (2) when it is a file or a pipe
  (a log stays readable), ``0`` for silence.
- :class:`PhaseHeadings` logs one line (INFO) when each stage of a schedule starts: its name,
  its place in the schedule, its epochs on the global counter and what is trainable.

Example:
```python
from stadnet_keras.progress import keras_verbosity
model.fit(data, epochs=4, verbose=keras_verbosity("auto"))
```
"""

from __future__ import annotations

import logging

import keras

from stadnet_keras.progress import PROGRESS_CHOICES, keras_verbosity

logger = logging.getLogger(__name__)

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
    """Logs :func:`phase_heading` when each stage of a run starts (``fit_phases`` tells it the stage).

    Args:
        bounds: ``[(name, start, end), ...]`` of the whole run (pre-training included;
            stages without epochs are left out of the numbering).
        describe: ``callable(model, name) -> list of trainable layer names`` (optional).
        log: where the line goes (default: this module's logger, at INFO).
    """

    def __init__(self, bounds, describe=None, log=None):
        super().__init__()
        self.bounds = [tuple(item) for item in bounds if item[2] > item[1]]  # stages with epochs
        self.names = [item[0] for item in self.bounds]
        self.describe = describe
        self.log = log or logger.info
        self.phase = None

    def set_phase(self, phase, index):
        self.phase = phase

    def on_train_begin(self, logs=None):
        if self.phase not in self.names:
            return
        index = self.names.index(self.phase)
        trainable = self.describe(self.model, self.phase) if self.describe is not None else None
        self.log(phase_heading(self.phase, index, self.bounds, trainable))


__all__ = ["PROGRESS_CHOICES", "PhaseHeadings", "keras_verbosity", "phase_heading"]
