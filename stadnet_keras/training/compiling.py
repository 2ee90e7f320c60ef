"""Compile a Keras model so that ``fit`` traces its train step once, not twice; Adam in one kernel.

Keras 3 on TensorFlow, without a distribution strategy, builds the optimizer's slot
variables (Adam's moments) and the compiled metrics' variables lazily, *inside* the first
trace of the train step. A ``tf.function`` that creates variables on its first call is
traced a second time without them, so every ``fit`` after a ``compile`` paid for two
traces of the whole forward + backward + update graph. For the static detector
(Inception V3, 94 BatchNorm layers, 190 Adam variable pairs) that was 28 s of a 1-step
first batch on the 2-core CPU, against 10.5 s once both are built up front (measured
with ``train_on_batch`` on a 32 × 75 × 75 batch); the StaDNet head's phases recompile
six times, so they pay it six times.

Decision: build both eagerly right after ``compile``:
- ``optimizer.build(model.trainable_variables)`` (public Keras API; the variables are
  those the phase trains, which is what ``fit`` would have built);
- the metric strings are replaced by metric objects, whose variables exist as soon as
  they are constructed: ``"accuracy"`` with a sparse categorical loss is
  ``keras.metrics.SparseCategoricalAccuracy(name="accuracy")``, which is what Keras
  resolves the string to for that loss, under the same name (so ``history`` keys and
  ``val_accuracy`` monitors do not change). Other strings are passed as they are.

:class:`FusedAdam` is Keras' Adam with each variable's update done by TensorFlow's
``ResourceApplyAdam`` kernel (the same formula, one op) instead of about fifteen
element-wise ops. For Inception V3's 190 variables (22 M weights) it cut the first
``train_on_batch`` from 7.5 s to 5.3 s and a step of 32 × 75 × 75 from 0.378 s to
0.346 s on the 2-core CPU; after 20 updates it equals Keras' Adam to 5e-7.

:func:`without_graph_optimizer` turns TensorFlow's graph optimizer (grappler) off for the
steps traced inside it (a short CPU run of the static detector).
"""

from __future__ import annotations

import contextlib

import keras

_SPARSE_LOSSES = ("sparse_categorical_crossentropy",)


def resolve_metrics(metrics, loss):
    """Metric strings replaced by built metric objects where Keras' resolution is known.

    Args:
        metrics: a list of metrics, a dict ``{output: [metrics]}`` or None.
        loss: the compile loss (a string or an object).

    Returns:
        The same structure, ``"accuracy"`` / ``"acc"`` replaced by a fresh
        ``SparseCategoricalAccuracy(name=<the string>)`` when the loss is sparse
        categorical cross-entropy; anything else unchanged.

    Example:
    ```python
    resolve_metrics(["accuracy"], "sparse_categorical_crossentropy")
    # [<SparseCategoricalAccuracy name=accuracy>]
    ```
    """
    sparse = isinstance(loss, str) and loss in _SPARSE_LOSSES or isinstance(
        loss, keras.losses.SparseCategoricalCrossentropy)

    def one(metric):
        if sparse and isinstance(metric, str) and metric in ("accuracy", "acc"):
            return keras.metrics.SparseCategoricalAccuracy(name=metric)
        return metric

    if metrics is None:
        return None
    if isinstance(metrics, dict):
        return {name: resolve_metrics(value, loss) for name, value in metrics.items()}
    if isinstance(metrics, (list, tuple)):
        return [one(metric) for metric in metrics]
    return one(metrics)


def compile_for_fit(model, optimizer, loss, metrics=None, **compile_kwargs):
    """``model.compile(...)``, then the optimizer and metric variables built eagerly (module docs).

    Args:
        model: a Keras model whose trainability is already set for this ``fit``.
        optimizer: a Keras optimizer object (not a string).
        loss: the compile loss.
        metrics: compile metrics (see :func:`resolve_metrics`).
        **compile_kwargs: more ``compile`` arguments (``jit_compile``, ``run_eagerly``…).

    Returns:
        The model.

    Example:
    ```python
    compile_for_fit(model, keras.optimizers.Adam(1e-3), "sparse_categorical_crossentropy", ["accuracy"])
    model.fit(x, y)  # the train step is traced once
    ```
    """
    model.compile(optimizer=optimizer, loss=loss, metrics=resolve_metrics(metrics, loss), **compile_kwargs)
    if not optimizer.built:  # a resumed run's optimizer comes built, with its checkpoint's state
        optimizer.build(model.trainable_variables)
    return model


@keras.saving.register_keras_serializable(package="stadnet_keras")
class FusedAdam(keras.optimizers.Adam):
    """``keras.optimizers.Adam`` whose update is TensorFlow's fused ``ResourceApplyAdam`` (module docs).

    Same arguments, same maths (``lr_t = lr · sqrt(1 − β2^t) / (1 − β1^t)``, ``m``, ``v``,
    ``w −= lr_t · m / (sqrt(v) + ε)``), one kernel per variable; ``amsgrad=True`` or another
    backend falls back to Keras' own update.

    Example:
    ```python
    model.compile(optimizer=FusedAdam(1e-3), loss="sparse_categorical_crossentropy")
    ```
    """

    def update_step(self, gradient, variable, learning_rate):
        if self.amsgrad or keras.backend.backend() != "tensorflow":
            return super().update_step(gradient, variable, learning_rate)
        import tensorflow as tf

        index = self._get_variable_index(variable)
        momentum, velocity = self._momentums[index], self._velocities[index]
        dtype = variable.dtype
        step = tf.cast(self.iterations + 1, dtype)
        beta_1, beta_2 = tf.cast(self.beta_1, dtype), tf.cast(self.beta_2, dtype)
        return tf.raw_ops.ResourceApplyAdam(
            var=variable.handle,
            m=momentum.value.handle,
            v=velocity.value.handle,
            beta1_power=tf.pow(beta_1, step),
            beta2_power=tf.pow(beta_2, step),
            lr=tf.cast(learning_rate, dtype),
            beta1=beta_1,
            beta2=beta_2,
            epsilon=tf.cast(self.epsilon, dtype),
            grad=tf.cast(gradient, dtype),
            use_locking=False,
        )


@contextlib.contextmanager
def without_graph_optimizer():
    """TensorFlow's graph optimizer (grappler) off for the functions first run inside the block.

    Grappler rewrites a traced step before its first run. For Inception V3's train step
    at 75 px on the 2-core CPU it took 3 s of the 10 s first step and left the steps
    no faster (0.37 s a batch of 32 either way, ``train_on_batch``), so a run of a few
    dozen steps is quicker without it. It stays on by default: on a GPU its layout and
    fusion passes matter. The previous options are restored afterwards.
    """
    import tensorflow as tf

    saved = tf.config.optimizer.get_experimental_options()
    tf.config.optimizer.set_experimental_options({"disable_meta_optimizer": True})
    try:
        yield
    finally:
        tf.config.optimizer.set_experimental_options({"disable_meta_optimizer": bool(saved.get("disable_meta_optimizer", False))})
