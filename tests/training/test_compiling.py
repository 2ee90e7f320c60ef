"""compile_for_fit (the train step traced once) and FusedAdam (Keras' Adam in one kernel)."""

import keras
import numpy as np
import pytest
import tensorflow as tf

from stadnet_keras.training.compiling import FusedAdam, compile_for_fit, resolve_metrics


def _model(seed=0):
    keras.utils.set_random_seed(seed)
    inputs = keras.Input((6,))
    hidden = keras.layers.Dense(8, activation="relu")(inputs)
    hidden = keras.layers.BatchNormalization()(hidden)
    return keras.Model(inputs, keras.layers.Dense(3, activation="softmax")(hidden))


def _data():
    rng = np.random.default_rng(1)
    return rng.normal(size=(24, 6)).astype("float32"), rng.integers(0, 3, 24).astype("int32")


def _variables_created_while_tracing(model):
    """Names of the variables that ``fit`` creates inside a traced function."""
    created = []

    def creator(next_creator, **kwargs):
        if not tf.executing_eagerly():
            created.append(kwargs.get("name"))
        return next_creator(**kwargs)

    x, y = _data()
    with tf.variable_creator_scope(creator):
        history = model.fit(x, y, batch_size=8, epochs=1, validation_data=(x, y), verbose=0)
    return created, history


def test_plain_compile_creates_variables_inside_the_trace_and_compile_for_fit_does_not():
    # the control: Keras builds Adam's moments and the metric's total/count inside the first trace,
    # which makes tf.function trace the train step a second time
    plain = _model()
    plain.compile(optimizer=keras.optimizers.Adam(1e-3), loss="sparse_categorical_crossentropy", metrics=["accuracy"])
    created, plain_history = _variables_created_while_tracing(plain)
    assert any("momentum" in str(name) for name in created) and any(str(name) in ("total", "count") for name in created)

    built = compile_for_fit(_model(), keras.optimizers.Adam(1e-3), "sparse_categorical_crossentropy", ["accuracy"])
    created, built_history = _variables_created_while_tracing(built)
    assert created == []
    # same metric names in the history, so val_accuracy monitors still find theirs
    assert sorted(built_history.history) == sorted(plain_history.history) == ["accuracy", "loss", "val_accuracy", "val_loss"]
    # and the same training: both models start from the same seed and see the same batches
    for key in ("loss", "accuracy"):
        np.testing.assert_allclose(built_history.history[key], plain_history.history[key], rtol=1e-5)


def test_compile_for_fit_builds_the_optimizer_on_the_trainable_variables_only():
    model = _model()
    model.layers[1].trainable = False
    optimizer = keras.optimizers.Adam(1e-3)
    compile_for_fit(model, optimizer, "sparse_categorical_crossentropy")
    assert optimizer.built
    frozen = model.layers[1].kernel
    before = frozen.numpy().copy()
    x, y = _data()
    model.fit(x, y, batch_size=8, epochs=1, verbose=0)
    np.testing.assert_array_equal(frozen.numpy(), before)


def test_resolve_metrics_replaces_accuracy_for_sparse_losses_only():
    resolved = resolve_metrics(["accuracy", "mae"], "sparse_categorical_crossentropy")
    assert isinstance(resolved[0], keras.metrics.SparseCategoricalAccuracy) and resolved[0].name == "accuracy"
    assert resolved[1] == "mae"
    per_output = resolve_metrics({"dynamic_gesture": ["accuracy"], "static_left": ["acc"]},
                                 keras.losses.SparseCategoricalCrossentropy())
    assert per_output["static_left"][0].name == "acc"
    assert isinstance(per_output["dynamic_gesture"][0], keras.metrics.SparseCategoricalAccuracy)
    assert resolve_metrics(["accuracy"], "categorical_crossentropy") == ["accuracy"]
    assert resolve_metrics(None, "sparse_categorical_crossentropy") is None


def _run_updates(optimizer_class, init, gradients, **kwargs):
    variable = keras.Variable(init.copy())
    optimizer = optimizer_class(learning_rate=1e-3, **kwargs)
    optimizer.build([variable])
    step = tf.function(lambda gradient: optimizer.apply_gradients([(gradient, variable)]))
    for gradient in gradients:
        step(tf.constant(gradient))
    return variable.numpy()


@pytest.mark.parametrize("amsgrad", [False, True])
def test_fused_adam_follows_keras_adam(amsgrad):
    rng = np.random.default_rng(0)
    init = rng.normal(size=(500,)).astype("float32")
    # gradients over six orders of magnitude, so epsilon and the bias corrections matter
    gradients = [(rng.normal(size=(500,)) * 10 ** rng.uniform(-6, 0)).astype("float32") for _ in range(20)]
    expected = _run_updates(keras.optimizers.Adam, init, gradients, amsgrad=amsgrad)
    fused = _run_updates(FusedAdam, init, gradients, amsgrad=amsgrad)
    assert np.abs(expected - init).max() > 1e-3  # the updates moved the weights
    np.testing.assert_allclose(fused, expected, atol=1e-6)


def test_fused_adam_serialises_as_a_registered_class():
    optimizer = FusedAdam(learning_rate=2e-3, beta_1=0.8)
    config = keras.saving.serialize_keras_object(optimizer)
    restored = keras.saving.deserialize_keras_object(config)
    assert type(restored) is FusedAdam
    assert restored.get_config()["beta_1"] == pytest.approx(0.8)
    assert float(restored.learning_rate) == pytest.approx(2e-3)
