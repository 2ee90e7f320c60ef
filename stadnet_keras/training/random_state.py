"""The random state a resumed training run restores to continue bit-identically.

Saved with every checkpoint as ``random.json`` (:class:`~stadnet_keras.training.trainer.RunRecorder`)
and restored after the checkpoint is loaded (:func:`~stadnet_keras.training.trainer.train`
with ``resume=True``).
"""

from __future__ import annotations

import numpy as np


def capture_random_state(model=None) -> dict:
    """The random state a resumed run needs to continue bit-identically (JSON-able).

    Python's and NumPy's global generators, Keras' global `SeedGenerator` (unseeded
    initialisers) and the state of every `SeedGenerator` of `model` (the dropout masks),
    in `model.variables` order. A `.keras` file does not hold the seed generators, and
    loading one draws new seeds from Python's generator, so both are restored after the
    checkpoint is loaded (:func:`restore_random_state`).

    Args:
        model: the model whose seed generators are saved (None: only the global state).

    Returns:
        `{"python", "numpy", "keras_global", "seed_generators"}`.
    """
    import random

    from keras.src.backend.common import global_state
    from keras.src.random.seed_generator import GLOBAL_SEED_GENERATOR

    version, internal, gauss = random.getstate()
    name, keys, position, has_gauss, cached = np.random.get_state()
    generator = global_state.get_global_attribute(GLOBAL_SEED_GENERATOR)
    return {
        "python": [version, list(internal), gauss],
        "numpy": [name, keys.tolist(), int(position), int(has_gauss), float(cached)],
        "keras_global": None if generator is None else np.asarray(generator.state.value).tolist(),
        "seed_generators": [] if model is None else [np.asarray(variable.value).tolist() for variable in _seed_states(model)],
    }


def _seed_states(model) -> list:
    return [variable for variable in model.variables if variable.name == "seed_generator_state"]


def restore_random_state(document: dict, model=None) -> None:
    """Set the random state :func:`capture_random_state` returned (after loading the checkpoint).

    Raises:
        ValueError: the model has another number of seed generators than the checkpoint.
    """
    import random

    from keras.src.backend.common import global_state
    from keras.src.random.seed_generator import GLOBAL_SEED_GENERATOR, global_seed_generator

    version, internal, gauss = document["python"]
    random.setstate((version, tuple(internal), gauss))
    name, keys, position, has_gauss, cached = document["numpy"]
    np.random.set_state((name, np.asarray(keys, np.uint32), position, has_gauss, cached))
    if document.get("keras_global") is not None:
        generator = global_state.get_global_attribute(GLOBAL_SEED_GENERATOR) or global_seed_generator()
        generator.state.assign(np.asarray(document["keras_global"], generator.state.dtype))
    if model is not None:
        states, saved = _seed_states(model), document.get("seed_generators", [])
        if len(states) != len(saved):
            raise ValueError(f"random.json: the checkpoint has {len(saved)} seed generators, the model "
                             f"{len(states)}. Received: {model.name!r}")
        for variable, value in zip(states, saved):
            variable.assign(np.asarray(value, variable.dtype))
