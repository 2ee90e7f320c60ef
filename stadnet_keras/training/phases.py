"""The four-phase transfer schedule of StaDNet (paper §9) for Keras 3.

After pre-training on the 47 most frequent classes and replacing the classifier
(`dynamic_fc` + `dynamic_gesture`), the paper unlocks the network from the top down:

1. `head`: only `dynamic_fc` and `dynamic_gesture` are trainable;
2. `last_rnn`: + the last recurrent block;
3. `all_rnn`: + every recurrent block;
4. `all`: the whole head (`pose_fc`, `fusion_fc`, `fusion_norm`); the static detector CNN
   only when `train_cnn=True`.

Keras 3 fixes the trainable variables when `fit()` builds its train step, and an optimizer
refuses variables it was not built with. So a phase is one `fit()` call: the
`PhaseUnlock` callback ends it after its epochs (`model.stop_training`), and `fit_phases`
sets the next phase's trainability, recompiles with a *fresh* optimizer and resumes at
the next epoch of one global epoch counter.

Learning-rate decay: the paper uses Adam with the old Keras `decay=1e-3`, i.e.
`lr_t = lr / (1 + decay * iterations)` where `iterations` counts the updates made by that
optimizer object. `old_keras_decay` reproduces it with
`keras.optimizers.schedules.InverseTimeDecay(lr, decay_steps=1, decay_rate=decay)`.
Decision: **the iteration count restarts at every phase**. Each phase needs a new optimizer
(new trainable set, Adam moments of the new variables start at zero), and in old Keras a
new optimizer started with `iterations = 0`, so the learning rate goes back to `lr` at
each unlock, the usual way such schedules were run (a recompile with a new `Adam(...)`).
Within a phase, a resumed run continues the saved optimizer, so its count (and the
learning rate) continues where the interrupted run stopped.

Reference:
    Mazhar, Ramdani, Cherubini, "A Deep Learning Framework for Recognizing both Static and
    Dynamic Gestures", Sensors 21(6), 2021, §9.
"""

from __future__ import annotations

import contextlib
import re
from dataclasses import dataclass, field

import keras

from stadnet_keras.training.compiling import compile_for_fit
from stadnet_keras.training.strategy import replica_consistent_fit

#: the four transfer phases, in order
PHASES = ("head", "last_rnn", "all_rnn", "all")
#: the pre-training stage unlocks what phase `all` unlocks
PRETRAIN = "pretrain"
CLASSIFIER_LAYERS = ("dynamic_fc", "dynamic_gesture")
#: head layers unlocked in phase `all` besides the recurrent blocks and the classifier
BODY_LAYERS = ("pose_normalization", "pose_fc", "fusion_fc", "fusion_norm")
_RNN_NAME = re.compile(r"^rnn_(\d+)$")


@dataclass(frozen=True)
class Phase:
    """One stage of the schedule: a trainability rule (`name`) run for `epochs` epochs.

    Args:
        name: `head`, `last_rnn`, `all_rnn`, `all` or `pretrain`.
        epochs: number of epochs (0 skips the phase).
    """

    name: str
    epochs: int

    def __post_init__(self):
        if self.name not in PHASES + (PRETRAIN,):
            raise ValueError(
                f"unknown phase; expected one of {', '.join(PHASES + (PRETRAIN,))}. Received: {self.name!r}"
            )
        if int(self.epochs) < 0:
            raise ValueError(f"phase {self.name!r} needs epochs >= 0. Received: {self.epochs}")


def phase_schedule(epochs) -> list[Phase]:
    """The four transfer phases with their epochs.

    Args:
        epochs: a mapping or object with attributes `head`, `last_rnn`, `all_rnn`, `all`
            (e.g. `config.training.phases`).

    Returns:
        `[Phase("head", ...), Phase("last_rnn", ...), Phase("all_rnn", ...), Phase("all", ...)]`.
    """
    get = epochs.get if isinstance(epochs, dict) else (lambda name, default=0: getattr(epochs, name, default))
    return [Phase(name, int(get(name, 0))) for name in PHASES]


def phase_boundaries(phases, first_epoch: int = 0) -> list[tuple[str, int, int]]:
    """`[(name, start_epoch, end_epoch), ...]` on the global epoch counter (end exclusive)."""
    bounds = []
    start = int(first_epoch)
    for phase in phases:
        phase = _as_phase(phase)
        bounds.append((phase.name, start, start + phase.epochs))
        start += phase.epochs
    return bounds


def recurrent_layer_names(model) -> list[str]:
    """Names `rnn_1 ... rnn_n` of the model's recurrent blocks, in depth order."""
    found = [(int(match.group(1)), layer.name) for layer in model.layers if (match := _RNN_NAME.match(layer.name))]
    return [name for _, name in sorted(found)]


def phase_trainable_names(model, phase: str, train_cnn: bool = False) -> list[str]:
    """Names of the model's layers that are trainable in `phase`.

    Args:
        model: a StaDNet head or full model (layer names as in `models/stadnet.py`).
        phase: `head`, `last_rnn`, `all_rnn`, `all` or `pretrain` (= `all`).
        train_cnn: in `all`/`pretrain`, also unlock every other layer with weights (the
            static detector CNN of the full model).

    Returns:
        Layer names, in model order.
    """
    if phase not in PHASES + (PRETRAIN,):
        raise ValueError(f"unknown phase; expected one of {', '.join(PHASES + (PRETRAIN,))}. Received: {phase!r}")
    names = [layer.name for layer in model.layers]
    missing = [name for name in CLASSIFIER_LAYERS if name not in names]
    recurrent = recurrent_layer_names(model)
    if missing or not recurrent:
        raise ValueError(
            f"model {model.name!r} lacks the StaDNet layers {', '.join(missing) or 'rnn_1..rnn_n'} "
            f"needed by the phase schedule. Received: layers {', '.join(names)}"
        )
    unlocked = set(CLASSIFIER_LAYERS)
    if phase == "last_rnn":
        unlocked.add(recurrent[-1])
    elif phase == "all_rnn":
        unlocked.update(recurrent)
    elif phase in ("all", PRETRAIN):
        unlocked.update(recurrent)
        unlocked.update(BODY_LAYERS)
        if train_cnn:
            unlocked.update(names)
    return [name for name in names if name in unlocked]


def set_phase_trainable(model, phase: str, train_cnn: bool = False) -> list[str]:
    """Set `layer.trainable` of every layer of `model` for `phase`.

    Layers not unlocked are frozen (a frozen `BatchNormalization` also stops updating its
    moving statistics and runs in inference mode). Recompile afterwards.

    Returns:
        The names of the unlocked layers.

    Example:
    ```python
    set_phase_trainable(head, "last_rnn")   # dynamic_fc, dynamic_gesture, rnn_3
    head.compile(optimizer=make_optimizer(1e-3, 1e-3), loss="sparse_categorical_crossentropy")
    ```
    """
    unlocked = phase_trainable_names(model, phase, train_cnn=train_cnn)
    model.trainable = True
    keep = set(unlocked)
    for layer in model.layers:
        layer.trainable = layer.name in keep
    return unlocked


def old_keras_decay(learning_rate: float, decay: float):
    """The old Keras `decay` as a Keras 3 schedule: `lr / (1 + decay * iterations)`.

    Returns a float when `decay == 0`, else
    `keras.optimizers.schedules.InverseTimeDecay(learning_rate, decay_steps=1, decay_rate=decay)`.
    """
    if decay < 0:
        raise ValueError(f"decay must be >= 0. Received: {decay}")
    if decay == 0:
        return float(learning_rate)
    return keras.optimizers.schedules.InverseTimeDecay(
        initial_learning_rate=float(learning_rate), decay_steps=1, decay_rate=float(decay)
    )


def make_optimizer(learning_rate: float = 1e-3, decay: float = 1e-3, **kwargs):
    """A fresh Adam with the old Keras `decay` semantics (paper: lr 1e-3, decay 1e-3)."""
    return keras.optimizers.Adam(learning_rate=old_keras_decay(learning_rate, decay), **kwargs)


def current_learning_rate(optimizer) -> float:
    """The learning rate the optimizer uses at its current iteration."""
    return float(keras.ops.convert_to_numpy(optimizer.learning_rate))


class PhaseUnlock(keras.callbacks.Callback):
    """Ends the current phase once the global epoch counter reaches `end_epoch`.

    It sets `model.stop_training = True` after epoch `end_epoch - 1` (0-based) and records
    the boundary; the caller (`fit_phases`) then unlocks the next phase and calls `fit()`
    again with `initial_epoch=end_epoch`.

    Args:
        phase: the phase name.
        end_epoch: first global epoch of the next phase.
        start_epoch: first global epoch of this phase (recorded only).
        on_unlock: optional `callable(phase, end_epoch)` run at the boundary.

    Example:
    ```python
    unlock = PhaseUnlock("head", end_epoch=5)
    model.fit(train, epochs=100, callbacks=[unlock])   # stops after epoch index 4
    unlock.boundary                                     # 5
    ```
    """

    def __init__(self, phase: str, end_epoch: int, start_epoch: int | None = None, on_unlock=None):
        super().__init__()
        self.phase = phase
        self.end_epoch = int(end_epoch)
        self.start_epoch = start_epoch
        self.on_unlock = on_unlock
        self.boundary = None
        self.epochs_run = 0

    @property
    def fired(self) -> bool:
        return self.boundary is not None

    def on_epoch_end(self, epoch, logs=None):
        self.epochs_run += 1
        if epoch + 1 >= self.end_epoch and self.boundary is None:
            self.boundary = epoch + 1
            self.model.stop_training = True
            if self.on_unlock is not None:
                self.on_unlock(self.phase, self.boundary)


@dataclass
class PhaseHistory:
    """What `fit_phases` ran.

    Attributes:
        records: one dict per epoch: `epoch` (global, 0-based), `phase`, and the logs.
        boundaries: `(phase, start_epoch, end_epoch)` of each phase that ran (part of it
            when resumed), end exclusive.
        epoch: number of global epochs completed (the next epoch's index).
        completed: False when a callback other than `PhaseUnlock` stopped training.
    """

    records: list = field(default_factory=list)
    boundaries: list = field(default_factory=list)
    epoch: int = 0
    completed: bool = True


def _as_phase(phase) -> Phase:
    if isinstance(phase, Phase):
        return phase
    name, epochs = phase
    return Phase(name, int(epochs))


def fit_phases(
    model,
    train_ds,
    val_ds,
    phases,
    optimizer_factory,
    callbacks=None,
    initial_epoch: int = 0,
    *,
    first_epoch: int = 0,
    loss="sparse_categorical_crossentropy",
    metrics=("accuracy",),
    train_cnn: bool = False,
    strategy=None,
    steps_per_epoch=None,
    validation_steps=None,
    resume_optimizer=None,
    compile_kwargs=None,
    verbose=0,
) -> PhaseHistory:
    """Run a phase schedule: per phase set trainability, recompile with a fresh optimizer, fit.

    The phases lie back to back on one global epoch counter starting at `first_epoch`;
    phase `i` covers epochs `[start_i, start_i + epochs_i)`. Epochs before `initial_epoch`
    are considered done, so a resumed run starts inside the right phase.

    Args:
        model: a StaDNet head (or full model); built inside `strategy.scope()` if given.
        train_ds: training `tf.data.Dataset` (or anything `fit` accepts).
        val_ds: validation data or None.
        phases: list of `Phase` or `(name, epochs)`.
        optimizer_factory: `callable(phase: Phase) -> optimizer`, called once per phase
            (a fresh optimizer: Keras 3 optimizers are bound to the variables they built).
        callbacks: extra Keras callbacks, shared by all phases. A callback with a
            `set_phase(phase, index)` method is told each phase before its `fit`.
        initial_epoch: global epochs already completed.
        first_epoch: global epoch at which `phases[0]` starts.
        loss: compile loss.
        metrics: compile metrics: a list for every output, or a dict ``{output: [...]}``.
        train_cnn: unlock the static detector CNN in `all`/`pretrain`.
        strategy: a `tf.distribute.Strategy` (compile runs in its scope) or None.
        steps_per_epoch: `fit` argument.
        validation_steps: `fit` argument.
        resume_optimizer: optimizer to continue with when `initial_epoch` falls strictly
            inside a phase (the one restored from the checkpoint), instead of a fresh one.
        compile_kwargs: extra `compile` arguments (e.g. `jit_compile=False`).
        verbose: `fit` verbosity.

    Returns:
        A `PhaseHistory`.

    Example:
    ```python
    history = fit_phases(head, train, valid, phase_schedule(config.training.phases),
                         lambda phase: make_optimizer(1e-3, 1e-3))
    ```
    """
    phases = [_as_phase(phase) for phase in phases]
    callbacks = list(callbacks or [])
    bounds = phase_boundaries(phases, first_epoch)
    result = PhaseHistory(epoch=max(int(initial_epoch), int(first_epoch)))
    total_end = bounds[-1][2] if bounds else first_epoch
    scope = strategy.scope if strategy is not None else contextlib.nullcontext
    for index, (phase, (name, start, end)) in enumerate(zip(phases, bounds)):
        if end <= result.epoch or phase.epochs == 0:
            continue
        begin = max(start, result.epoch)
        with scope():
            set_phase_trainable(model, name, train_cnn=train_cnn)
            if resume_optimizer is not None and begin > start:
                optimizer = resume_optimizer
            else:
                optimizer = optimizer_factory(phase)
            # optimizer and metric variables built up front, so fit traces its train step once; a dict of
            # per-output metrics (the three-output full model) keeps its outputs (resolve_metrics copies it)
            compile_for_fit(model, optimizer, loss, metrics, **dict(compile_kwargs or {}))
        resume_optimizer = None
        unlock = PhaseUnlock(name, end_epoch=end, start_epoch=start)
        for callback in callbacks:
            if hasattr(callback, "set_phase"):
                callback.set_phase(name, index)
        with replica_consistent_fit(model, strategy):
            history = model.fit(
                train_ds,
                validation_data=val_ds,
                epochs=total_end,
                initial_epoch=begin,
                callbacks=callbacks + [unlock],
                steps_per_epoch=steps_per_epoch,
                validation_steps=validation_steps,
                shuffle=False,  # datasets are shuffled by the reader
                verbose=verbose,
            )
        for offset, epoch in enumerate(history.epoch):
            record = {"epoch": int(epoch), "phase": name}
            record.update({key: float(values[offset]) for key, values in history.history.items()})
            result.records.append(record)
        result.epoch = begin + len(history.epoch)
        result.boundaries.append((name, begin, result.epoch))
        if not unlock.fired:
            result.completed = False
            break
    return result
