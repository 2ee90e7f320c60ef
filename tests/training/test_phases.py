"""Phase schedule: trainability per phase, PhaseUnlock, fit_phases, old-Keras decay."""

import keras
import numpy as np
import pytest
import tensorflow as tf

from stadnet_keras.training.phases import (
    PHASES,
    Phase,
    PhaseUnlock,
    current_learning_rate,
    fit_phases,
    make_optimizer,
    old_keras_decay,
    phase_boundaries,
    phase_schedule,
    phase_trainable_names,
    set_phase_trainable,
)

SEQUENCE_LENGTH, EMBEDDING_DIM, POSE_DIM, UNITS = 4, 6, 5, 8


def build_tiny_head(num_classes=3, rnn_layers=3, with_cnn=False, units=UNITS, name="tiny_head"):
    """A small functional model with the StaDNet head's layer names.

    `with_cnn` adds a weighted layer `hand_cnn` on the left embeddings, standing for the
    static detector CNN of the full model (it must stay frozen unless `train_cnn`).
    """
    left = keras.Input((SEQUENCE_LENGTH, EMBEDDING_DIM), name="left_embedding")
    right = keras.Input((SEQUENCE_LENGTH, EMBEDDING_DIM), name="right_embedding")
    pose = keras.Input((SEQUENCE_LENGTH, POSE_DIM), name="pose")
    normalised = keras.layers.Normalization(
        axis=-1, mean=np.full(POSE_DIM, 0.1), variance=np.full(POSE_DIM, 2.0), name="pose_normalization"
    )(pose)
    pose_features = keras.layers.TimeDistributed(keras.layers.Dense(units, activation="relu"), name="pose_fc")(
        normalised
    )
    left_features = left
    if with_cnn:
        left_features = keras.layers.TimeDistributed(keras.layers.Dense(EMBEDDING_DIM), name="hand_cnn")(left)
    fused = keras.layers.Concatenate(name="fusion")([left_features, pose_features, right])
    fused = keras.layers.TimeDistributed(keras.layers.Dense(units, activation="relu"), name="fusion_fc")(fused)
    fused = keras.layers.Dropout(0.2, name="fusion_dropout")(fused)
    hidden = keras.layers.BatchNormalization(name="fusion_norm")(fused)
    for index in range(rnn_layers):
        hidden = keras.layers.LSTM(units, return_sequences=index < rnn_layers - 1, name=f"rnn_{index + 1}")(hidden)
    hidden = keras.layers.Dense(units, activation="relu", name="dynamic_fc")(hidden)
    hidden = keras.layers.Dropout(0.1, name="dynamic_dropout")(hidden)
    output = keras.layers.Dense(num_classes, activation="softmax", name="dynamic_gesture")(hidden)
    return keras.Model(
        {"left_embedding": left, "right_embedding": right, "pose": pose}, {"dynamic_gesture": output}, name=name
    )


def tiny_dataset(samples=16, num_classes=3, batch_size=8, seed=0):
    rng = np.random.default_rng(seed)
    inputs = {
        "left_embedding": rng.normal(size=(samples, SEQUENCE_LENGTH, EMBEDDING_DIM)).astype("float32"),
        "right_embedding": rng.normal(size=(samples, SEQUENCE_LENGTH, EMBEDDING_DIM)).astype("float32"),
        "pose": rng.normal(size=(samples, SEQUENCE_LENGTH, POSE_DIM)).astype("float32"),
    }
    labels = rng.integers(0, num_classes, samples).astype("int32")
    return tf.data.Dataset.from_tensor_slices((inputs, {"dynamic_gesture": labels})).batch(batch_size)


def snapshot(model):
    """{(layer name, weight path): copy} for every weight, trainable or not."""
    return {
        (layer.name, weight.path): np.array(keras.ops.convert_to_numpy(weight))
        for layer in model.layers
        for weight in layer.weights
    }


def learnable_paths(model):
    """Paths of the weights that are trainable when their layer is unlocked."""
    set_phase_trainable(model, "all", train_cnn=True)
    return {weight.path for weight in model.trainable_weights}


def expected_unlocked(phase, rnn_layers=3):
    """The layers the paper's schedule unlocks, written out by hand."""
    classifier = {"dynamic_fc", "dynamic_gesture"}
    recurrent = {f"rnn_{index + 1}" for index in range(rnn_layers)}
    return {
        "head": classifier,
        "last_rnn": classifier | {f"rnn_{rnn_layers}"},
        "all_rnn": classifier | recurrent,
        "all": classifier | recurrent | {"pose_fc", "fusion_fc", "fusion_norm", "pose_normalization"},
    }[phase]


EXPECTED = {phase: expected_unlocked(phase) for phase in PHASES}


def test_trainable_names_per_phase():
    model = build_tiny_head(with_cnn=True)
    for phase, expected in EXPECTED.items():
        assert set(phase_trainable_names(model, phase)) == expected, phase
        unlocked = set_phase_trainable(model, phase)
        assert {layer.name for layer in model.layers if layer.trainable} == expected
        assert set(unlocked) == expected
    # pretraining unlocks what `all` unlocks; train_cnn adds the CNN (and every other layer)
    assert set(phase_trainable_names(model, "pretrain")) == EXPECTED["all"]
    with_cnn = set(phase_trainable_names(model, "all", train_cnn=True))
    assert with_cnn == {layer.name for layer in model.layers}
    assert "hand_cnn" not in phase_trainable_names(model, "all_rnn", train_cnn=True)
    # the last recurrent block is found by number, not by layer order in the name list
    two = build_tiny_head(rnn_layers=2)
    assert set(phase_trainable_names(two, "last_rnn")) == {"dynamic_fc", "dynamic_gesture", "rnn_2"}


def test_trainable_names_reject_unknown_phase_and_foreign_model():
    model = build_tiny_head()
    with pytest.raises(ValueError, match="unknown phase"):
        phase_trainable_names(model, "everything")
    plain = keras.Sequential([keras.Input((3,)), keras.layers.Dense(2, name="dense")])
    with pytest.raises(ValueError, match="dynamic_fc"):
        phase_trainable_names(plain, "head")
    with pytest.raises(ValueError, match="epochs >= 0"):
        Phase("head", -1)


class PhaseSnapshots(keras.callbacks.Callback):
    """Snapshot all weights when each phase starts (`set_phase`) and when its fit ends."""

    def __init__(self):
        super().__init__()
        self.before, self.after, self.iterations = {}, {}, {}
        self.current = None

    def set_phase(self, phase, index):
        self.current = phase
        self.before[phase] = snapshot(self.model_ref)

    def on_train_end(self, logs=None):
        self.after[self.current] = snapshot(self.model)
        self.iterations[self.current] = int(keras.ops.convert_to_numpy(self.model.optimizer.iterations))


def test_each_phase_moves_exactly_the_unlocked_weights():
    keras.utils.set_random_seed(1)
    model = build_tiny_head(with_cnn=True, rnn_layers=2)
    dataset = tiny_dataset(samples=16, batch_size=8)  # 2 steps per epoch
    snapshots = PhaseSnapshots()
    snapshots.model_ref = model
    phases = [Phase(name, 1) for name in PHASES]
    history = fit_phases(
        model,
        dataset,
        None,  # no validation: fewer graphs to trace, the weights are what is checked
        phases,
        lambda phase: make_optimizer(1e-2, 1e-3),
        callbacks=[snapshots],
        compile_kwargs={"jit_compile": False},
    )
    assert history.completed and history.epoch == 4
    assert [(record["epoch"], record["phase"]) for record in history.records] == list(enumerate(PHASES))
    assert history.boundaries == [(name, index, index + 1) for index, name in enumerate(PHASES)]
    learnable = learnable_paths(model)
    for phase in PHASES:
        before, after = snapshots.before[phase], snapshots.after[phase]
        assert before.keys() == after.keys()
        moved = 0
        for (layer_name, path), value in before.items():
            if layer_name not in expected_unlocked(phase, rnn_layers=2):
                assert np.array_equal(value, after[(layer_name, path)]), (phase, path)  # frozen: bit-identical
            elif path in learnable:
                assert not np.array_equal(value, after[(layer_name, path)]), (phase, path)  # unlocked: moved
                moved += 1
        assert moved >= 4  # at least the kernels and biases of dynamic_fc and dynamic_gesture
        # a fresh optimizer per phase: its iteration count restarted (2 steps each phase)
        assert snapshots.iterations[phase] == 2
    # frozen BatchNorm statistics did not move before phase `all`, and did in `all`
    norm_keys = [key for key in snapshots.before["head"] if key[0] == "fusion_norm"]
    for phase in ("head", "last_rnn", "all_rnn"):
        assert all(np.array_equal(snapshots.before[phase][key], snapshots.after[phase][key]) for key in norm_keys)
    assert any(not np.array_equal(snapshots.before["all"][key], snapshots.after["all"][key]) for key in norm_keys)
    # the learning rate restarted with the last phase's optimizer: lr / (1 + decay * 2)
    assert current_learning_rate(model.optimizer) == pytest.approx(1e-2 / (1 + 1e-3 * 2), rel=1e-6)


def test_phase_unlock_stops_fit_at_the_boundary():
    model = keras.Sequential([keras.Input((2,)), keras.layers.Dense(1)])
    model.compile(optimizer="sgd", loss="mse", run_eagerly=True)
    unlocked = []
    unlock = PhaseUnlock("head", end_epoch=3, on_unlock=lambda phase, epoch: unlocked.append((phase, epoch)))
    x = np.ones((4, 2), "float32")
    history = model.fit(x, x[:, :1], epochs=10, initial_epoch=1, callbacks=[unlock], verbose=0)
    assert history.epoch == [1, 2]
    assert unlock.fired and unlock.boundary == 3 and unlock.epochs_run == 2
    assert unlocked == [("head", 3)]


def test_fit_phases_resumes_inside_the_right_phase_and_stops_with_other_callbacks():
    keras.utils.set_random_seed(2)
    model = build_tiny_head(rnn_layers=1)
    dataset = tiny_dataset(samples=8, batch_size=8)
    phases = [Phase("head", 2), Phase("last_rnn", 0), Phase("all_rnn", 2), Phase("all", 1)]
    assert phase_boundaries(phases, first_epoch=3) == [
        ("head", 3, 5),
        ("last_rnn", 5, 5),
        ("all_rnn", 5, 7),
        ("all", 7, 8),
    ]
    created = []

    def factory(phase):
        created.append(phase.name)
        return make_optimizer(1e-3, 1e-3)

    restored = make_optimizer(1e-3, 1e-3)

    class StopAt(keras.callbacks.Callback):
        def on_epoch_end(self, epoch, logs=None):
            if epoch == 2:
                self.model.stop_training = True

    history = fit_phases(
        model,
        dataset,
        None,
        phases,
        factory,
        callbacks=[],
        initial_epoch=6,
        first_epoch=3,
        resume_optimizer=restored,
        compile_kwargs={"run_eagerly": True},
    )
    # epoch 6 is the second epoch of all_rnn: continued with the restored optimizer,
    # then `all` got a fresh one
    assert [(record["epoch"], record["phase"]) for record in history.records] == [(6, "all_rnn"), (7, "all")]
    assert created == ["all"] and history.completed and history.epoch == 8
    assert history.boundaries == [("all_rnn", 6, 7), ("all", 7, 8)]
    # an outside stop (e.g. early stopping) ends the whole schedule
    stopped = fit_phases(
        model,
        dataset,
        None,
        [Phase("head", 1), Phase("all", 3), Phase("all", 1)],
        factory,
        callbacks=[StopAt()],
        initial_epoch=0,
        first_epoch=0,
        compile_kwargs={"run_eagerly": True},
    )
    assert [(record["epoch"], record["phase"]) for record in stopped.records] == [(0, "head"), (1, "all"), (2, "all")]
    assert stopped.completed is False and stopped.epoch == 3


def test_phase_schedule_from_config_like_objects():
    class Epochs:
        head, last_rnn, all_rnn = 1, 2, 3
        all = 4

    assert phase_schedule(Epochs()) == [Phase("head", 1), Phase("last_rnn", 2), Phase("all_rnn", 3), Phase("all", 4)]
    assert phase_schedule({"head": 5}) == [Phase("head", 5), Phase("last_rnn", 0), Phase("all_rnn", 0), Phase("all", 0)]


def test_inverse_time_decay_matches_old_keras_formula():
    learning_rate, decay = 1e-3, 1e-3
    schedule = old_keras_decay(learning_rate, decay)
    assert isinstance(schedule, keras.optimizers.schedules.InverseTimeDecay)
    for iterations in (0, 1, 7, 100, 2500, 10**6):
        old = learning_rate * (1.0 / (1.0 + decay * iterations))
        assert float(keras.ops.convert_to_numpy(schedule(iterations))) == pytest.approx(old, rel=1e-6)
    assert old_keras_decay(0.5, 0.0) == 0.5
    with pytest.raises(ValueError, match="decay"):
        old_keras_decay(0.1, -1.0)


def _old_keras_adam(start, target, steps, learning_rate, decay, beta_1=0.9, beta_2=0.999, epsilon=1e-7):
    """Keras 2.2 `Adam.get_updates` with `decay`, in NumPy (float64)."""
    parameter = start.astype("float64").copy()
    first = np.zeros_like(parameter)
    second = np.zeros_like(parameter)
    trajectory = []
    for iterations in range(steps):
        gradient = 2.0 * (parameter - target)
        rate = learning_rate * (1.0 / (1.0 + decay * iterations))
        t = iterations + 1
        rate_t = rate * np.sqrt(1.0 - beta_2**t) / (1.0 - beta_1**t)
        first = beta_1 * first + (1.0 - beta_1) * gradient
        second = beta_2 * second + (1.0 - beta_2) * gradient**2
        parameter = parameter - rate_t * first / (np.sqrt(second) + epsilon)
        trajectory.append(parameter.copy())
    return np.array(trajectory)


def test_adam_with_decay_follows_old_keras_adam():
    start = np.array([1.0, -2.0, 0.5], "float32")
    target = np.array([0.0, 1.0, 3.0], "float32")
    learning_rate, decay, steps = 0.1, 0.5, 6  # a strong decay so that it matters
    variable = keras.Variable(start)
    optimizer = make_optimizer(learning_rate, decay)
    trajectory = []
    for _ in range(steps):
        gradient = 2.0 * (keras.ops.convert_to_numpy(variable) - target)
        optimizer.apply_gradients([(keras.ops.convert_to_tensor(gradient), variable)])
        trajectory.append(np.array(keras.ops.convert_to_numpy(variable)))
    expected = _old_keras_adam(start, target, steps, learning_rate, decay)
    np.testing.assert_allclose(np.array(trajectory), expected, rtol=1e-5, atol=1e-6)
    without_decay = _old_keras_adam(start, target, steps, learning_rate, 0.0)
    assert np.abs(without_decay[-1] - expected[-1]).max() > 1e-2
    assert current_learning_rate(optimizer) == pytest.approx(learning_rate / (1 + decay * steps), rel=1e-6)


def test_full_stadnet_keeps_the_cnn_frozen_unless_train_cnn():
    from stadnet_keras.models import build_stadnet, build_static_detector

    detector = build_static_detector(crop_size=75, num_classes=3, weights=None, embedding_dim=8)
    full = build_stadnet(
        4, static_detector=detector, sequence_length=2, pose_dim=POSE_DIM, pose_units=4, fusion_units=8,
        rnn_units=(4, 4), dynamic_units=4,
    )
    cnn_weights = len(full.get_layer("static_detector").weights)
    assert cnn_weights > 0
    for phase in PHASES:
        unlocked = set_phase_trainable(full, phase)
        assert set(unlocked) == expected_unlocked(phase, rnn_layers=2)
        assert not full.get_layer("static_detector").trainable_weights
    set_phase_trainable(full, "all", train_cnn=True)
    assert len(full.get_layer("static_detector").trainable_weights) > 0
