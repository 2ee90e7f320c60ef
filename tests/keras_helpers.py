"""Shared helpers for tests of Keras models and layers (tiny configurations only).

Inception V3 at 75 px is still ~22M parameters: build it as few times as possible
(module-scoped fixtures) and keep sequences at 2-4 frames.
"""

from __future__ import annotations

import copy
import json
import tempfile
from pathlib import Path

import keras
import numpy as np

#: crop side of the tiny configurations (Inception V3's minimum)
TINY_IMAGE_SIZE = 75
#: embedding width of the tiny static detector
TINY_EMBEDDING_DIM = 16
#: static classes of the tiny static detector
TINY_NUM_STATIC = 4


def _to_numpy(outputs):
    return keras.tree.map_structure(lambda tensor: np.asarray(keras.ops.convert_to_numpy(tensor)), outputs)


def predict(model, inputs):
    """Inference-mode outputs of ``model`` as NumPy (same structure as the model's)."""
    return _to_numpy(model(inputs, training=False))


def assert_outputs_equal(expected, actual, atol=0.0):
    """Asserts two output structures (dicts / lists / arrays) are equal (within ``atol``)."""
    expected_flat = keras.tree.flatten(expected)
    actual_flat = keras.tree.flatten(actual)
    assert len(expected_flat) == len(actual_flat), "different output structures"
    if isinstance(expected, dict):
        assert set(expected) == set(actual), f"output names differ: {sorted(expected)} vs {sorted(actual)}"
    for reference, value in zip(expected_flat, actual_flat):
        reference, value = np.asarray(reference), np.asarray(value)
        assert reference.shape == value.shape
        if atol == 0.0:
            np.testing.assert_array_equal(reference, value)
        else:
            np.testing.assert_allclose(reference, value, atol=atol, rtol=0.0)


def assert_save_load_round_trip(model, inputs, directory=None):
    """Saves ``model`` as ``.keras``, reloads it with ``safe_mode=True`` and asserts the
    reloaded model has the same layers and config and gives identical outputs on
    ``inputs``. Returns the reloaded model."""
    expected = predict(model, inputs)
    with tempfile.TemporaryDirectory(dir=directory) as folder:
        path = Path(folder) / f"{model.name}.keras"
        model.save(path)
        reloaded = keras.saving.load_model(path, safe_mode=True)
    assert type(reloaded).__name__ == type(model).__name__
    assert [layer.name for layer in reloaded.layers] == [layer.name for layer in model.layers]
    assert _canonical(reloaded.get_config()) == _canonical(model.get_config())
    assert_outputs_equal(expected, predict(reloaded, inputs))
    return reloaded


def _canonical(config):
    return json.loads(json.dumps(keras.saving.serialize_keras_object(config), sort_keys=True, default=str))


def assert_config_round_trip(layer_or_model):
    """Asserts ``from_config(get_config())`` rebuilds an object with the same config, and
    that the class is registered (serialize → deserialize by registered name)."""
    config = layer_or_model.get_config()
    cls = type(layer_or_model)
    if isinstance(layer_or_model, keras.Model) and cls.__name__ == "Functional":
        rebuilt = keras.Model.from_config(copy.deepcopy(config))
    else:
        rebuilt = cls.from_config(copy.deepcopy(config))
    assert _canonical(rebuilt.get_config()) == _canonical(config)
    serialized = keras.saving.serialize_keras_object(layer_or_model)
    if cls.__name__ != "Functional":
        assert serialized["registered_name"] is None or serialized["registered_name"].startswith("stadnet_keras>")
    deserialized = keras.saving.deserialize_keras_object(copy.deepcopy(serialized), safe_mode=True)
    assert type(deserialized) is type(rebuilt)
    assert _canonical(deserialized.get_config()) == _canonical(config)
    return rebuilt


def tiny_static_detector(**overrides):
    """A 75-px static detector with random weights, 16-d embedding and 4 classes."""
    from stadnet_keras.models import build_static_detector

    arguments = dict(
        crop_size=TINY_IMAGE_SIZE,
        num_classes=TINY_NUM_STATIC,
        weights=None,
        embedding_dim=TINY_EMBEDDING_DIM,
    )
    arguments.update(overrides)
    return build_static_detector(**arguments)


def tiny_stadnet_kwargs(**overrides):
    """Keyword arguments valid for both ``build_stadnet`` and ``build_stadnet_head``:
    T = 4 frames, small widths. Add ``static_detector`` (full model) or
    ``embedding_dim=TINY_EMBEDDING_DIM`` (head)."""
    arguments = dict(
        num_classes=5,
        sequence_length=4,
        pose_dim=129,
        pose_units=8,
        fusion_units=16,
        rnn_units=(16, 8),
        cell="lstm",
        dynamic_units=8,
        use_mask=False,
    )
    arguments.update(overrides)
    return arguments


def random_videos(batch, steps, size=TINY_IMAGE_SIZE, pose_dim=129, seed=0, absent=()):
    """Random full-model inputs ``{"left_hand", "right_hand", "pose"}`` (float32, images
    in [0, 1]); ``absent`` lists ``(sample, frame, side)`` crops set to zero (side
    "left" / "right"), or ``(sample, frame, "pad")`` for a fully zero (padding) frame."""
    rng = np.random.default_rng(seed)
    inputs = {
        "left_hand": rng.random((batch, steps, size, size, 3), dtype=np.float32),
        "right_hand": rng.random((batch, steps, size, size, 3), dtype=np.float32),
        "pose": rng.normal(size=(batch, steps, pose_dim)).astype("float32"),
    }
    for sample, frame, what in absent:
        names = ("left_hand", "right_hand", "pose") if what == "pad" else (f"{what}_hand",)
        for name in names:
            inputs[name][sample, frame] = 0
    return inputs
