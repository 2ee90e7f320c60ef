"""Whether a run learned: the accuracy of its exported epoch against chance, and that epoch against the start.

On small own data the best validation checkpoint can be the first epoch at chance level,
and ``head.keras`` is exported from it. The end of ``stadnet train`` and ``stadnet
evaluate`` check the exported head and say so (a warning through ``logging``, shown as
``stadnet train: ...`` by the command line); ``train`` records the check in ``run.json``
(``learning``), ``evaluate`` in ``metrics.json`` (``learning``).

- **At chance**: the accuracy is not significantly above guessing. Guessing scores the
  share of the most frequent class among the samples it is measured on (at least
  1 / classes: always answering that class). With ``n`` samples at that chance level
  ``p``, the accuracy must reach ``k / n``, the smallest ``k`` with ``P(X >= k) <= 0.05``
  for ``X ~ Binomial(n, p)`` (a one-sided binomial test at 5 %). A set too small for any
  accuracy to pass the test counts as at chance: it cannot show learning. The test is not
  corrected for picking the best of several epochs, so a run that learned nothing can
  still pass it by luck; one it flags has not shown that it learned.
- **In the first epochs**: the exported epoch lies in the first tenth (at least the first
  epoch) of the epochs trained after pre-training, in a schedule of at least 10 such
  epochs (with fewer, every epoch is among the first): later epochs never improved on it.
  A perfect accuracy is exempt (no later epoch could beat it).

Example:
>>> check = check_learning(0.3, [0, 1, 2, 3] * 5, num_classes=4, epoch=0, first_epoch=0, epochs=20)
>>> check.chance, round(check.threshold, 2), check.at_chance, check.early
(0.25, 0.45, True, True)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from stadnet_keras.training.phases import PRETRAIN

#: significance level of the binomial test
ALPHA = 0.05
#: share of the trained epochs that counts as "the first epochs"
EARLY_FRACTION = 0.1
#: fewest trained epochs for "the first epochs" to mean anything
MIN_EPOCHS = 10


def binomial_tail(samples: int, chance: float) -> np.ndarray:
    """``(n + 1,)`` ``P(X >= k)`` for ``k = 0 … n``, ``X ~ Binomial(n, chance)``.

    Example:
    >>> binomial_tail(2, 0.5).tolist()
    [1.0, 0.75, 0.25]
    """
    samples, chance = int(samples), float(chance)
    k = np.arange(samples + 1)
    if chance <= 0.0 or chance >= 1.0:
        return (k <= samples * chance).astype(np.float64) if chance >= 1.0 else (k == 0).astype(np.float64)
    log_factorial = np.cumsum(np.log(np.maximum(np.arange(samples + 1), 1)))
    log_pmf = (log_factorial[samples] - log_factorial[k] - log_factorial[samples - k]
               + k * math.log(chance) + (samples - k) * math.log1p(-chance))
    pmf = np.exp(log_pmf - log_pmf.max())
    tail = np.cumsum(pmf[::-1])[::-1] / pmf.sum()
    return np.minimum(tail, 1.0)


def significance_threshold(samples: int, chance: float, alpha: float = ALPHA) -> float:
    """The smallest accuracy ``k / n`` that ``n`` samples show above ``chance`` at level ``alpha`` (``inf``: none can).

    Example:
    >>> significance_threshold(20, 0.25), significance_threshold(3, 0.5)
    (0.45, inf)
    """
    if int(samples) < 1:
        return math.inf
    tail = binomial_tail(samples, chance)
    passing = np.flatnonzero(tail <= alpha)
    return float(passing[0]) / int(samples) if passing.size else math.inf


def chance_accuracy(labels: Sequence[int], num_classes: int) -> float:
    """What guessing scores on ``labels``: the share of the most frequent class, at least ``1 / num_classes``."""
    labels = np.asarray(labels, np.int64).reshape(-1)
    labels = labels[labels >= 0]
    majority = float(np.bincount(labels).max()) / labels.size if labels.size else 0.0
    return max(majority, 1.0 / max(int(num_classes), 1))


@dataclasses.dataclass
class LearningCheck:
    """The check of one head (see the module docs).

    Attributes:
        accuracy: its accuracy on the samples (``None``: none measured).
        samples: labelled samples it was measured on.
        split: which samples (``"valid"``, ``"test"``, ...).
        chance: what guessing scores on them.
        threshold: the accuracy that shows learning (``inf``: too few samples).
        at_chance: ``accuracy`` below ``threshold``.
        epoch: the exported epoch (global, 0-based; ``None`` when unknown).
        first_epoch: the first epoch after pre-training.
        epochs: epochs of the schedule after pre-training.
        early: ``epoch`` is among the first epochs.
    """

    accuracy: float | None
    samples: int
    split: str
    chance: float
    threshold: float
    at_chance: bool
    epoch: int | None
    first_epoch: int
    epochs: int
    early: bool

    @property
    def learned(self) -> bool:
        """Neither at chance nor in the first epochs."""
        return not (self.at_chance or self.early)

    def warning(self, model: str = "head.keras") -> str | None:
        """One line for a person when ``model`` is at chance or from the first epochs; ``None`` otherwise."""
        if self.learned:
            return None
        where = f"epoch {self.epoch}" if self.epoch is not None else "its epoch"
        parts = []
        if self.at_chance:
            shown = ("no accuracy can show learning on so few samples" if math.isinf(self.threshold)
                     else f"learning shows from {self.threshold:.3f}")
            parts.append(f"is at chance: {self.split} accuracy {self.accuracy:.3f} on {self.samples} samples, guessing "
                         f"scores {self.chance:.3f} ({shown}, binomial test at {ALPHA:.0%})")
        if self.early:
            parts.append(f"is from the first epochs ({where} of the {self.epochs} trained after pre-training, "
                         f"starting at {self.first_epoch}: later epochs never beat it)")
        return (f"{model} ({where}) " + " and ".join(parts)
                + "; the run has not shown that it learned: check the labels, add data, or change the learning rate or "
                  "the schedule")

    def to_json(self) -> dict:
        """The check as JSON values (``threshold`` ``null`` when no accuracy can show learning)."""
        document = dataclasses.asdict(self)
        document["threshold"] = None if math.isinf(self.threshold) else self.threshold
        document["learned"] = self.learned
        return document


def check_learning(accuracy, labels, num_classes: int, epoch: int | None = None, first_epoch: int = 0,
                   epochs: int = 0, split: str = "valid") -> LearningCheck:
    """Check a head's accuracy on labelled samples and its epoch (module docs).

    Args:
        accuracy: its top-1 accuracy on ``labels`` (``None``: not measured).
        labels: the samples' labels (``-1`` ignored).
        num_classes: classes of the head.
        epoch: its epoch (global, 0-based), ``None`` when unknown.
        first_epoch: the first epoch after pre-training.
        epochs: epochs of the schedule after pre-training.
        split: the samples' name, for the message.
    """
    labels = np.asarray(labels, np.int64).reshape(-1)
    samples = int((labels >= 0).sum())
    chance = chance_accuracy(labels, num_classes)
    threshold = significance_threshold(samples, chance)
    at_chance = accuracy is not None and samples > 0 and int(num_classes) > 1 and float(accuracy) < threshold
    early = (epoch is not None and int(epochs) >= MIN_EPOCHS and (accuracy is None or float(accuracy) < 1.0)
             and int(epoch) - int(first_epoch) < max(1, math.ceil(EARLY_FRACTION * int(epochs))))
    return LearningCheck(accuracy=None if accuracy is None else float(accuracy), samples=samples, split=str(split),
                         chance=chance, threshold=threshold, at_chance=bool(at_chance), epoch=None if epoch is None else
                         int(epoch), first_epoch=int(first_epoch), epochs=int(epochs), early=bool(early))


def schedule_epochs(schedule) -> tuple[int, int]:
    """``(first epoch after pre-training, epochs after it)`` of a run's ``[(phase, start, end), ...]`` schedule."""
    stages = [(int(start), int(end)) for phase, start, end in schedule or [] if phase != PRETRAIN]
    if not stages:
        return 0, 0
    return stages[0][0], stages[-1][1] - stages[0][0]


def model_epoch(run, model_path) -> tuple[int | None, int, int]:
    """``(epoch, first epoch after pre-training, epochs after it)`` of the model a reader of ``run`` loads.

    ``head.keras``: the epoch ``train`` checked when it exported it (``run.json``'s
    ``learning``); otherwise, or for a checkpoint, from the committed state (the best
    epoch for ``best.keras``, the last one for ``last.keras``); ``None`` when unknown.

    Args:
        run: a :class:`~stadnet_keras.training.run_directory.RunDirectory`.
        model_path: the model file read (:meth:`RunDirectory.model_path`).
    """
    from pathlib import Path

    state = run.state() or {}
    first, epochs = schedule_epochs(state.get("schedule"))
    name = Path(model_path).name
    if name == Path(run.LAST).name and Path(model_path).parent.name == Path(run.LAST).parent.name:
        return (int(state["epoch"]) - 1 if state.get("epoch") else None), first, epochs
    if name == run.HEAD:
        try:
            learning = run.provenance().get("learning")
        except ValueError:  # a run directory without run.json
            learning = None
        if isinstance(learning, dict) and learning.get("epoch") is not None:
            return int(learning["epoch"]), int(learning["first_epoch"]), int(learning["epochs"])
    return state.get("best_epoch"), first, epochs


__all__ = ["ALPHA", "EARLY_FRACTION", "LearningCheck", "MIN_EPOCHS", "binomial_tail", "chance_accuracy",
           "check_learning", "model_epoch", "schedule_epochs", "significance_threshold"]
