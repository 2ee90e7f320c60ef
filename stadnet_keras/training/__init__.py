"""StaDNet training: the phase schedule (§9), transfer and the fit loop.

- :mod:`stadnet_keras.training.phases` — `PHASES`, `Phase`, `set_phase_trainable`,
  `PhaseUnlock`, `fit_phases`, `make_optimizer` (Adam with the old Keras `decay`).
- :mod:`stadnet_keras.training.trainer` — `train(config, run_dir, resume=False)`.
- :mod:`stadnet_keras.training.run_directory` — `RunDirectory`, the run directory that
  `train` writes and evaluation, inference, the notebooks and the benchmarks read.
- :mod:`stadnet_keras.training.strategy`, :mod:`stadnet_keras.training.random_state` — the
  `tf.distribute` strategy and the random state a resumed run restores.
- :mod:`stadnet_keras.training.static` — `train_static_detector` (the static hand detector),
  with :mod:`~stadnet_keras.training.augmentation` (its crops and batches) and
  :mod:`~stadnet_keras.training.batch_norm` (its BatchNorm handling).
- :mod:`stadnet_keras.training.compiling` — `compile_for_fit`, `FusedAdam`, `without_graph_optimizer`.
- :mod:`stadnet_keras.training.depth` — `train_depth_estimators` (the depth estimators of
  :mod:`stadnet_keras.depth`, `stadnet train-depth`).

The `stadnet train` command is :mod:`stadnet_keras.commands.train`.

Names are imported lazily, so `stadnet train --help` does not load TensorFlow.
"""

from stadnet_keras.exports import lazy_exports

_EXPORTS = {
    "PHASES": "phases",
    "PRETRAIN": "phases",
    "Phase": "phases",
    "PhaseHistory": "phases",
    "PhaseUnlock": "phases",
    "current_learning_rate": "phases",
    "fit_phases": "phases",
    "make_optimizer": "phases",
    "old_keras_decay": "phases",
    "phase_boundaries": "phases",
    "phase_schedule": "phases",
    "phase_trainable_names": "phases",
    "set_phase_trainable": "phases",
    "load_training_data": "trainer",
    "read_history": "run_directory",
    "RunDirectory": "run_directory",
    "train": "trainer",
    "train_depth_estimators": "depth",
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, {name: '.' + module for name, module in _EXPORTS.items()})
