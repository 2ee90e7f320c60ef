"""FastHead: the head's maths outside Keras equals ``predict_on_batch``; steps equal the sequence.

Tiny heads (2 recurrent layers of 6 and 5 units, 7 frames) with non-trivial pose
statistics and BatchNormalization statistics, so the folds (z-score into ``pose_fc``,
``fusion_norm`` into ``rnn_1``'s kernel) are exercised; the reference is Keras itself.
"""

import logging

import keras
import numpy as np
import pytest

from stadnet_keras.models import build_stadnet_head
from stadnet_keras.models.fast_head import FastHead, UnsupportedHead, head_weights

STEPS = 7
EMBEDDING = 5
POSE = 129
#: absolute tolerance on probabilities (measured differences are ~1e-7)
TOLERANCE = 1e-5


def _head(cell, use_mask, seed=0):
    keras.utils.set_random_seed(seed)
    rng = np.random.default_rng(seed)
    head = build_stadnet_head(3, sequence_length=STEPS, embedding_dim=EMBEDDING, pose_units=4, fusion_units=6,
                              rnn_units=(6, 5), cell=cell, dynamic_units=4, use_mask=use_mask,
                              pose_mean=rng.normal(size=POSE), pose_std=rng.uniform(0.5, 2.0, POSE))
    norm = head.get_layer("fusion_norm")
    for weight, values in ((norm.gamma, rng.uniform(0.5, 2.0, 6)), (norm.beta, rng.normal(size=6)),
                           (norm.moving_mean, rng.normal(size=6)), (norm.moving_variance, rng.uniform(0.2, 3.0, 6))):
        weight.assign(values.astype("float32"))
    return head


def _inputs(batch, use_mask, seed=1):
    rng = np.random.default_rng(seed)
    inputs = {"left_embedding": rng.normal(size=(batch, STEPS, EMBEDDING)).astype("float32"),
              "right_embedding": rng.normal(size=(batch, STEPS, EMBEDDING)).astype("float32"),
              "pose": rng.normal(size=(batch, STEPS, POSE)).astype("float32")}
    if use_mask:  # symmetric padding of different widths per video, and one masked frame inside
        for video in range(batch):
            for name in inputs:
                inputs[name][video, : video % 3] = 0.0
                inputs[name][video, STEPS - 1 - video % 2 :] = 0.0
                inputs[name][video, 3] = 0.0
    return inputs


@pytest.mark.parametrize("cell, use_mask, backends", [
    ("lstm", False, ("numpy", "tensorflow")), ("lstm", True, ("numpy",)),
    ("gru", False, ("numpy",)), ("gru", True, ("numpy", "tensorflow")),
])  # the tensorflow backend runs the same maths (one ops table): two cases of four keep the test time small
def test_fast_head_equals_keras_and_its_steps_equal_the_sequence(cell, use_mask, backends):
    """predict at batch 3 and 1 == predict_on_batch; steps + classify == predict; masked steps carry the state."""
    head = _head(cell, use_mask)
    inputs = _inputs(3, use_mask)
    expected = np.asarray(head.predict_on_batch(inputs))
    assert np.abs(expected - expected[0]).max() > 1e-4  # the videos are told apart: the check can fail
    first = {name: value[:1] for name, value in inputs.items()}
    for backend in backends:
        fast = FastHead(head, backend=backend)
        actual = fast.predict(inputs)
        assert actual.shape == (3, 3) and actual.dtype == np.float32
        np.testing.assert_allclose(actual, expected, atol=TOLERANCE, err_msg=backend)
        np.testing.assert_allclose(fast.predict(first), expected[:1], atol=TOLERANCE, err_msg=backend)
        # the list form, in INPUT_NAMES order, is the same call
        np.testing.assert_allclose(fast([inputs["left_embedding"], inputs["right_embedding"], inputs["pose"]]), actual)
        state, states = fast.initial_state(3), []
        for step in range(STEPS):
            state = fast.step(state, inputs["left_embedding"][:, step], inputs["right_embedding"][:, step],
                              inputs["pose"][:, step])
            states.append(state)
        np.testing.assert_allclose(fast.classify(state), expected, atol=TOLERANCE, err_msg=backend)
        if use_mask:  # frame 3 is all zero in every video: the state after it is the state before it
            for before, after in zip(states[2], states[3]):
                np.testing.assert_array_equal(before, after)
        else:
            assert not np.array_equal(states[2][0], states[3][0])
    # one frame given without its batch axis is a batch of one
    single = fast.step(fast.initial_state(), first["left_embedding"][0, 0], first["right_embedding"][0, 0],
                       first["pose"][0, 0])
    assert [array.shape for array in single] == [array.shape for array in fast.initial_state()]


def test_any_sequence_length_equals_a_variable_length_head():
    head = _head("gru", True, seed=2)
    variable = build_stadnet_head(3, sequence_length=None, embedding_dim=EMBEDDING, pose_units=4, fusion_units=6,
                                  rnn_units=(6, 5), cell="gru", dynamic_units=4, use_mask=True)
    variable.set_weights(head.get_weights())
    inputs = {name: value[:, :4] for name, value in _inputs(2, False).items()}
    np.testing.assert_allclose(FastHead(head, backend="numpy").predict(inputs),
                               np.asarray(variable(inputs, training=False)), atol=TOLERANCE)


def test_weight_traffic_counts_input_kernels_once_and_recurrent_kernels_per_step():
    weights = head_weights(_head("lstm", False))
    # hand count: rnn_1 6 -> 6 (LSTM: 4 gates), rnn_2 6 -> 5; pose_fc 129x4, fusion_fc (5+4+5)x6, dense 5x4, 4x3
    recurrent = (6 * 24 + STEPS * 6 * 24) + (6 * 20 + STEPS * 5 * 20)
    dense = 129 * 4 + 14 * 6 + 5 * 4 + 4 * 3
    assert weights.recurrent_bytes(STEPS) == 4 * (recurrent + dense)


def test_unsupported_heads_fall_back_with_a_debug_log(caplog):
    inputs = keras.Input(shape=(STEPS, POSE), name="pose")
    other = keras.Model(inputs, keras.layers.Dense(3, activation="softmax", name="dynamic_gesture")(inputs))
    with caplog.at_level(logging.DEBUG, logger="stadnet_keras.models.fast_head"):
        assert FastHead.from_head(other) is None
        assert FastHead.from_head(object()) is None
    assert "falling back" in caplog.text and "pose_normalization" in caplog.text
    with pytest.raises(UnsupportedHead, match="Received"):
        FastHead(other)


def test_bad_inputs_are_one_line_errors():
    fast = FastHead(_head("lstm", False), backend="numpy")
    good = _inputs(1, False)
    for bad in ({**good, "pose": good["pose"][:, :, :10]}, {**good, "left_embedding": good["left_embedding"][:, :3]},
                {"pose": good["pose"]}):
        with pytest.raises(ValueError, match="Received"):
            fast.predict(bad)
    with pytest.raises(ValueError, match="Received"):
        fast.step(fast.initial_state(), np.zeros(4), np.zeros(EMBEDDING), np.zeros(POSE))
    with pytest.raises(ValueError, match="Received"):
        FastHead(_head("lstm", False), backend="cuda")

