"""A StaDNet head near its memory bound at batch 1, and its per-frame recurrent step.

:class:`FastHead` reads the weights of a built :class:`~stadnet_keras.models.stadnet.StaDNetHead`
(or any functional head with the same layer names and kinds) and runs the same maths
outside Keras:

    pose ─ (x − mean) / std ─ pose_fc (relu) ─┐
    left_embedding ──────────────────────────┼─ fusion_fc (relu) ─ fusion_norm (affine)
    right_embedding ─────────────────────────┘
    ─ rnn_1 … rnn_n (LSTM or GRU) ─ dynamic_fc (relu) ─ dynamic_gesture (softmax)

**Hoisting.** Dropout is the identity at inference and ``fusion_norm`` is an affine map
with its moving statistics, so both fold into the first recurrent layer's input kernel.
For a whole sequence each recurrent layer's input projection ``x·W + b`` is one matmul
over all ``T`` frames; only ``h·U`` runs per step, layer by layer. At batch 1 the cost
is the weight traffic: per layer ``W`` once plus ``U`` ``T`` times (3 × (16 + 40 × 16) MiB
≈ 2.06 GB for the paper's 3 × LSTM 1024, ``T = 40``).

**Masking** (heads built with ``use_mask=True``): a frame whose raw pose row and both
embeddings are all zero is padding; its step leaves every layer's state unchanged, so
the classification comes from the state after the last real frame, as in Keras.

**Backends.** ``"numpy"``: NumPy with its BLAS, one BLAS thread by default; nothing to
trace, so the first call costs what the next ones cost (0.3 s for the first call at the
paper's size). ``"tensorflow"``: one ``tf.function`` with a fixed input signature
(``(None, None, ·)``: every batch size and length, traced once) and
``reduce_retracing``, each layer's recurrence a ``tf.while_loop`` (a small graph: tracing
or XLA ``jit_compile`` take 2-3 s on a loaded 2-core CPU, where unrolling the 120 steps
took 4-7 s and 12-24 s), the weights held as ``tf.constant``. On that machine the two
were within each other's noise per call (``benchmarks/results.md``, "head at batch 1"), so
``"auto"`` picks ``"tensorflow"`` only when TensorFlow sees a GPU, else ``"numpy"``.

**Per-frame API** (the stream): :meth:`FastHead.initial_state`,
:meth:`FastHead.step` (one frame advances every recurrent layer by one step) and
:meth:`FastHead.classify` (probabilities from a state). Stepping a sequence frame by
frame and classifying gives what :meth:`FastHead.predict` gives on the whole sequence.

Example:
```python
fast = FastHead(head)                          # head: a built StaDNetHead
probabilities = fast.predict(inputs)           # == head.predict_on_batch(inputs), ~1e-6
state = fast.initial_state()
for left, right, pose in frames:               # (E,), (E,), (129,) per frame
    state = fast.step(state, left, right, pose)
fast.classify(state)                           # (num_classes,)
```
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging

import numpy as np

from stadnet_keras.parameters import SEQUENCE_LENGTH

logger = logging.getLogger(__name__)

#: The inputs of a head, in the order of :meth:`FastHead.predict`'s list form.
INPUT_NAMES = ("left_embedding", "right_embedding", "pose")
BACKENDS = ("auto", "numpy", "tensorflow")


class UnsupportedHead(ValueError):
    """The head holds a layer :class:`FastHead` does not reproduce (callers fall back to Keras)."""


@dataclasses.dataclass
class RecurrentWeights:
    """One recurrent layer: ``cell`` ``"lstm"`` (gates i, f, c, o) or ``"gru"`` (z, r, h; reset after)."""

    cell: str
    units: int
    kernel: np.ndarray            # (D, G·units), input projection
    bias: np.ndarray              # (G·units,), input bias (LSTM: the only bias)
    recurrent_kernel: np.ndarray  # (units, G·units)
    recurrent_bias: np.ndarray    # (G·units,): GRU's recurrent bias; zeros for LSTM (unused)


@dataclasses.dataclass
class HeadWeights:
    """Every weight :class:`FastHead` uses, float32, with the folds already applied.

    ``pose_kernel`` / ``pose_bias`` include the z-score of ``pose_normalization``; the
    first recurrent layer's ``kernel`` / ``bias`` include ``fusion_norm``'s affine map.
    """

    embedding_dim: int
    pose_dim: int
    sequence_length: int | None
    use_mask: bool
    pose_kernel: np.ndarray
    pose_bias: np.ndarray
    fusion_kernel: np.ndarray     # rows: [left embedding; pose features; right embedding]
    fusion_bias: np.ndarray
    layers: list
    dynamic_kernel: np.ndarray
    dynamic_bias: np.ndarray
    output_kernel: np.ndarray
    output_bias: np.ndarray

    @property
    def num_classes(self) -> int:
        return int(self.output_kernel.shape[1])

    def recurrent_bytes(self, steps: int) -> int:
        """Bytes of weights read by one batch-1 sequence of ``steps`` frames (hoisted)."""
        total = sum(layer.kernel.nbytes + steps * layer.recurrent_kernel.nbytes for layer in self.layers)
        dense = (self.pose_kernel, self.fusion_kernel, self.dynamic_kernel, self.output_kernel)
        return int(total + sum(array.nbytes for array in dense))


def _layer(head, name):
    try:
        return head.get_layer(name)
    except (ValueError, AttributeError) as error:
        raise UnsupportedHead(f"FastHead: the head has no layer {name!r}. Received: {type(head).__name__}") from error


def _activation(layer) -> str:
    import keras

    activation = getattr(layer, "activation", None)
    return str(keras.activations.serialize(activation)) if activation is not None else "none"


def _dense(layer, expected_activation):
    import keras

    inner = layer.layer if isinstance(layer, keras.layers.TimeDistributed) else layer
    if not isinstance(inner, keras.layers.Dense) or _activation(inner) != expected_activation or not inner.use_bias:
        raise UnsupportedHead(
            f"FastHead: layer {layer.name!r} must be a Dense with {expected_activation} and a bias. "
            f"Received: {type(inner).__name__} activation={_activation(inner)}"
        )
    kernel, bias = (np.asarray(weight, np.float32) for weight in inner.get_weights())
    return kernel, bias


def _recurrent(layer) -> RecurrentWeights:
    import keras

    if isinstance(layer, keras.layers.LSTM):
        cell, gates = "lstm", 4
    elif isinstance(layer, keras.layers.GRU) and bool(layer.reset_after):
        cell, gates = "gru", 3
    else:
        raise UnsupportedHead(f"FastHead: layer {layer.name!r} must be an LSTM or a GRU with reset_after=True. "
                              f"Received: {type(layer).__name__}")
    activation = str(keras.activations.serialize(layer.cell.activation))
    recurrent_activation = str(keras.activations.serialize(layer.cell.recurrent_activation))
    if (activation, recurrent_activation) != ("tanh", "sigmoid") or not layer.cell.use_bias or layer.go_backwards:
        raise UnsupportedHead(
            f"FastHead: layer {layer.name!r} must use tanh / sigmoid, a bias and run forwards. "
            f"Received: {activation} / {recurrent_activation}, use_bias={layer.cell.use_bias}, "
            f"go_backwards={layer.go_backwards}"
        )
    kernel, recurrent_kernel, bias = (np.asarray(weight, np.float32) for weight in layer.get_weights())
    units = int(recurrent_kernel.shape[0])
    if cell == "gru":
        input_bias, recurrent_bias = bias[0], bias[1]
    else:
        input_bias, recurrent_bias = bias, np.zeros(gates * units, np.float32)
    return RecurrentWeights(cell, units, kernel, input_bias, recurrent_kernel, recurrent_bias)


def head_weights(head) -> HeadWeights:
    """The weights of a built StaDNet head, folded for :class:`FastHead`.

    Args:
        head: a :class:`~stadnet_keras.models.stadnet.StaDNetHead` (or a functional
            model with its layer names: ``pose_normalization``, ``pose_fc``, ``fusion``,
            ``fusion_fc``, ``fusion_norm``, ``rnn_1 …``, ``dynamic_fc``, ``dynamic_gesture``).

    Returns:
        A :class:`HeadWeights`.

    Raises:
        UnsupportedHead: a layer is missing or of a kind (activation, cell) not reproduced.

    Example:
    ```python
    weights = head_weights(build_stadnet_head(249))
    weights.recurrent_bytes(40) / 2**20  # MiB read per video at batch 1
    ```
    """
    import keras

    if not isinstance(head, keras.Model):
        raise UnsupportedHead(f"FastHead: expected a Keras head model. Received: {type(head).__name__}")
    normalization = _layer(head, "pose_normalization")
    if type(normalization).__name__ != "PoseNormalization":
        raise UnsupportedHead(f"FastHead: 'pose_normalization' must be a PoseNormalization. "
                              f"Received: {type(normalization).__name__}")
    mean = np.asarray(normalization.mean, np.float32)
    std = np.asarray(normalization.std, np.float32)
    pose_kernel, pose_bias = _dense(_layer(head, "pose_fc"), "relu")
    pose_kernel_folded = (pose_kernel / std[:, None]).astype(np.float32)
    pose_bias_folded = (pose_bias - (mean / std) @ pose_kernel).astype(np.float32)
    fusion = _layer(head, "fusion")
    if not isinstance(fusion, keras.layers.Concatenate) or fusion.axis not in (-1, 2):
        raise UnsupportedHead(f"FastHead: 'fusion' must concatenate the features. Received: {type(fusion).__name__}")
    fusion_kernel, fusion_bias = _dense(_layer(head, "fusion_fc"), "relu")
    norm = _layer(head, "fusion_norm")
    if not isinstance(norm, keras.layers.BatchNormalization) or norm.axis not in (-1, 2):
        raise UnsupportedHead(f"FastHead: 'fusion_norm' must be a BatchNormalization on the feature axis. "
                              f"Received: {type(norm).__name__}")
    units = fusion_kernel.shape[1]
    gamma = np.asarray(norm.gamma, np.float32) if norm.scale else np.ones(units, np.float32)
    beta = np.asarray(norm.beta, np.float32) if norm.center else np.zeros(units, np.float32)
    scale = gamma / np.sqrt(np.asarray(norm.moving_variance, np.float32) + np.float32(norm.epsilon))
    offset = beta - np.asarray(norm.moving_mean, np.float32) * scale
    layers, index = [], 1
    while True:
        try:
            layer = head.get_layer(f"rnn_{index}")
        except ValueError:
            break
        layers.append(_recurrent(layer))
        index += 1
    if not layers:
        raise UnsupportedHead("FastHead: the head has no recurrent layer 'rnn_1'. Received: no rnn_* layers")
    first = layers[0]
    first.bias = (first.bias + offset @ first.kernel).astype(np.float32)
    first.kernel = (scale[:, None] * first.kernel).astype(np.float32)
    dynamic_kernel, dynamic_bias = _dense(_layer(head, "dynamic_fc"), "relu")
    output_kernel, output_bias = _dense(_layer(head, "dynamic_gesture"), "softmax")
    shapes = {str(tensor.name).split(":")[0]: tuple(tensor.shape[1:]) for tensor in head.inputs}
    if "pose" not in shapes:
        raise UnsupportedHead(f"FastHead: the model needs an input named 'pose'. Received: {sorted(shapes)}")
    embedding_dim = (fusion_kernel.shape[0] - pose_kernel.shape[1]) // 2  # fusion rows: [left; pose features; right]
    try:
        head.get_layer("frame_mask")
        use_mask = True
    except ValueError:
        use_mask = False
    return HeadWeights(
        embedding_dim=int(embedding_dim), pose_dim=int(pose_kernel.shape[0]),
        sequence_length=None if shapes["pose"][0] is None else int(shapes["pose"][0]), use_mask=use_mask,
        pose_kernel=pose_kernel_folded, pose_bias=pose_bias_folded, fusion_kernel=fusion_kernel,
        fusion_bias=fusion_bias, layers=layers, dynamic_kernel=dynamic_kernel, dynamic_bias=dynamic_bias,
        output_kernel=output_kernel, output_bias=output_bias,
    )


# ------------------------------------------------------------------------------ maths
class _NumpyOps:
    """The few array operations the maths needs, on NumPy float32."""

    name = "numpy"

    @staticmethod
    def constant(array):
        return np.ascontiguousarray(array, np.float32)

    tanh = staticmethod(np.tanh)

    @staticmethod
    def sigmoid(values):
        return np.float32(0.5) * np.tanh(np.float32(0.5) * values) + np.float32(0.5)

    @staticmethod
    def relu(values):
        return np.maximum(values, np.float32(0.0))

    @staticmethod
    def softmax(logits):
        shifted = np.exp(logits - logits.max(axis=-1, keepdims=True))
        return shifted / shifted.sum(axis=-1, keepdims=True)

    @staticmethod
    def any_nonzero(values):
        return np.any(values != 0, axis=-1, keepdims=True)

    where = staticmethod(np.where)
    concat = staticmethod(lambda tensors: np.concatenate(tensors, axis=-1))
    zeros = staticmethod(lambda batch, units: np.zeros((batch, units), np.float32))
    reshape = staticmethod(np.reshape)
    shape = staticmethod(np.shape)

    @staticmethod
    def run_layer(step, projected, masks, state, steps, keep_outputs):
        """``step(projected_t, state, mask_t)`` over ``steps`` frames; ``(outputs (B, T, U) or None, state)``."""
        outputs = []
        for frame in range(steps):
            state = step(projected[:, frame], state, None if masks is None else masks[:, frame])
            if keep_outputs:
                outputs.append(state[0])
        return (np.stack(outputs, axis=1) if keep_outputs else None), state


class _TensorFlowOps:
    """The same operations in TensorFlow (used inside ``tf.function``)."""

    name = "tensorflow"

    def __init__(self):
        import tensorflow as tf

        self.tf = tf
        self.tanh, self.sigmoid, self.relu = tf.tanh, tf.sigmoid, tf.nn.relu
        self.softmax, self.where, self.reshape, self.shape = tf.nn.softmax, tf.where, tf.reshape, tf.shape

    def constant(self, array):
        return self.tf.constant(np.asarray(array, np.float32))

    def any_nonzero(self, values):
        return self.tf.reduce_any(self.tf.not_equal(values, 0), axis=-1, keepdims=True)

    def concat(self, tensors):
        return self.tf.concat(tensors, axis=-1)

    def zeros(self, batch, units):
        return self.tf.zeros((batch, units), self.tf.float32)

    def run_layer(self, step, projected, masks, state, steps, keep_outputs):
        """The same loop as a ``tf.while_loop`` (a small graph: tracing and XLA take well under a second)."""
        tf = self.tf
        projected = tf.transpose(projected, (1, 0, 2))
        masks = None if masks is None else tf.transpose(masks, (1, 0, 2))

        def body(frame, state, outputs):
            state = step(projected[frame], state, None if masks is None else masks[frame])
            return frame + 1, state, outputs.write(frame, state[0]) if keep_outputs else outputs

        outputs = tf.TensorArray(tf.float32, size=steps)
        _, state, outputs = tf.while_loop(lambda frame, *_: frame < steps, body, (tf.constant(0), state, outputs),
                                          parallel_iterations=1)
        return (tf.transpose(outputs.stack(), (1, 0, 2)) if keep_outputs else None), state


def _cell_step(ops, layer, weights, projected, state, mask):
    """One step of one recurrent layer from its hoisted input projection ``(B, G·units)``."""
    recurrent_kernel, recurrent_bias = weights
    units = layer.units
    recurrent = state[0] @ recurrent_kernel
    if layer.cell == "lstm":
        gates = projected + recurrent
        input_gate = ops.sigmoid(gates[:, :units])
        forget_gate = ops.sigmoid(gates[:, units : 2 * units])
        candidate = ops.tanh(gates[:, 2 * units : 3 * units])
        output_gate = ops.sigmoid(gates[:, 3 * units :])
        cell = forget_gate * state[1] + input_gate * candidate
        new_state = (output_gate * ops.tanh(cell), cell)
    else:
        recurrent = recurrent + recurrent_bias
        update = ops.sigmoid(projected[:, :units] + recurrent[:, :units])
        reset = ops.sigmoid(projected[:, units : 2 * units] + recurrent[:, units : 2 * units])
        candidate = ops.tanh(projected[:, 2 * units :] + reset * recurrent[:, 2 * units :])
        new_state = (update * state[0] + (1.0 - update) * candidate,)
    if mask is None:
        return new_state
    return tuple(ops.where(mask, new, old) for new, old in zip(new_state, state))


class _Maths:
    """The head's maths over one ops table (NumPy or TensorFlow), weights as its constants."""

    def __init__(self, weights: HeadWeights, ops):
        self.weights, self.ops = weights, ops
        constant = ops.constant
        self.pose = (constant(weights.pose_kernel), constant(weights.pose_bias))
        self.fusion = (constant(weights.fusion_kernel), constant(weights.fusion_bias))
        self.kernels = [(constant(layer.kernel), constant(layer.bias)) for layer in weights.layers]
        self.recurrent = [(constant(layer.recurrent_kernel), constant(layer.recurrent_bias)) for layer in weights.layers]
        self.dynamic = (constant(weights.dynamic_kernel), constant(weights.dynamic_bias))
        self.output = (constant(weights.output_kernel), constant(weights.output_bias))

    def features(self, left, right, pose):
        """Fusion features ``(N, F)`` of frames given as ``(N, E)``, ``(N, E)``, ``(N, P)``."""
        ops = self.ops
        pose_features = ops.relu(pose @ self.pose[0] + self.pose[1])
        return ops.relu(ops.concat([left, pose_features, right]) @ self.fusion[0] + self.fusion[1])

    def mask(self, left, right, pose):
        if not self.weights.use_mask:
            return None
        ops = self.ops
        return ops.any_nonzero(ops.concat([left, right, pose]))

    def classify(self, last_hidden):
        ops = self.ops
        hidden = ops.relu(last_hidden @ self.dynamic[0] + self.dynamic[1])
        return ops.softmax(hidden @ self.output[0] + self.output[1])

    def sequence(self, left, right, pose):
        """Probabilities ``(B, C)`` of sequences ``(B, T, ·)``; each layer's input projection hoisted."""
        ops = self.ops
        batch, steps = ops.shape(pose)[0], ops.shape(pose)[1]

        def frames(tensor):
            return ops.reshape(tensor, (-1, tensor.shape[-1]))

        flat_left, flat_right, flat_pose = frames(left), frames(right), frames(pose)
        mask = self.mask(flat_left, flat_right, flat_pose)
        masks = None if mask is None else ops.reshape(mask, (batch, steps, 1))
        hidden = self.features(flat_left, flat_right, flat_pose)
        for index, layer in enumerate(self.weights.layers):
            kernel, bias = self.kernels[index]
            projected = ops.reshape(hidden @ kernel + bias, (batch, steps, -1))
            state = tuple(ops.zeros(batch, layer.units) for _ in range(2 if layer.cell == "lstm" else 1))
            keep_outputs = index < len(self.weights.layers) - 1

            def step(projected_frame, state, mask, layer=layer, weights=self.recurrent[index]):
                return _cell_step(ops, layer, weights, projected_frame, state, mask)

            outputs, state = ops.run_layer(step, projected, masks, state, steps, keep_outputs)
            if keep_outputs:
                hidden = frames(outputs)
        return self.classify(state[0])

    def step(self, state, left, right, pose):
        """One frame ``(B, E)``, ``(B, E)``, ``(B, P)`` advances every layer's state by one step."""
        mask = self.mask(left, right, pose)
        hidden = self.features(left, right, pose)
        new_state, position = [], 0
        for index, layer in enumerate(self.weights.layers):
            size = 2 if layer.cell == "lstm" else 1
            kernel, bias = self.kernels[index]
            layer_state = _cell_step(self.ops, layer, self.recurrent[index], hidden @ kernel + bias,
                                     tuple(state[position : position + size]), mask)
            new_state += layer_state
            hidden = layer_state[0]
            position += size
        return tuple(new_state)


def _resolve_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"FastHead: `backend` must be one of {', '.join(BACKENDS)}. Received: backend={backend!r}")
    if backend != "auto":
        return backend
    import tensorflow as tf

    return "tensorflow" if tf.config.list_logical_devices("GPU") else "numpy"


class FastHead:
    """Batch-1 (and batch-N) inference of a StaDNet head outside Keras, and its per-frame step.

    Equal to ``head.predict_on_batch`` within float tolerance (1e-5 absolute on the
    probabilities in the tests, LSTM and GRU, with and without mask); see the module
    docstring for the folds, hoisting and backends.

    Args:
        head: a built StaDNet head (:func:`head_weights` lists what it must hold).
        backend: ``"auto"``, ``"numpy"`` or ``"tensorflow"``.
        jit_compile: with ``"tensorflow"``, compile the functions with XLA.
        threads: with ``"numpy"``, the BLAS threads of each call (``threadpoolctl``);
            None keeps the library's default (one per core). One by default: on the
            loaded 2-core machine of ``benchmarks/bench_head.py`` two OpenBLAS threads were
            slower at batch 1 (231 vs 273 ms per video, 8.2 vs 20.2 ms per step), and
            the stream's pose stage holds the other core.

    Raises:
        UnsupportedHead: the head holds a layer this class does not reproduce.

    Example:
    ```python
    fast = FastHead(head)
    fast.predict({"left_embedding": l, "right_embedding": r, "pose": p})  # (B, num_classes)
    ```
    """

    def __init__(self, head, backend: str = "auto", jit_compile: bool = False, threads: int | None = 1):
        self.weights = head_weights(head)
        self.backend = _resolve_backend(backend)
        self.jit_compile = bool(jit_compile)
        self.threads = None if threads is None else int(threads)
        self._limits = None
        if self.threads is not None and self.backend == "numpy":
            from threadpoolctl import ThreadpoolController

            self._limits = ThreadpoolController()
        self.ops = _NumpyOps() if self.backend == "numpy" else _TensorFlowOps()
        self.maths = _Maths(self.weights, self.ops)
        # the classifier runs in NumPy on either backend (a few small products; the arrays are shared, not copied)
        self._classifier = self.maths if self.backend == "numpy" else _Maths(self.weights, _NumpyOps())
        self._sequence = None
        self._step_function = None

    def _blas(self):
        """The BLAS thread limit of one NumPy call (a no-op without ``threads``)."""
        if self._limits is None:
            return contextlib.nullcontext()
        return self._limits.limit(limits=self.threads, user_api="blas")

    @classmethod
    def from_head(cls, head, backend: str = "auto", jit_compile: bool = False, threads: int | None = 1):
        """``FastHead(head)``, or None (logged at debug level) when the head is not supported.

        Example:
        ```python
        fast = FastHead.from_head(model)  # None for an unknown model: use model.predict_on_batch
        ```
        """
        try:
            return cls(head, backend=backend, jit_compile=jit_compile, threads=threads)
        except UnsupportedHead as error:
            logger.debug("FastHead unavailable, falling back to the Keras head: %s", error)
            return None

    @property
    def num_classes(self) -> int:
        return self.weights.num_classes

    @property
    def sequence_length(self) -> int | None:
        return self.weights.sequence_length

    # ------------------------------------------------------------------ whole sequences
    def _inputs(self, inputs):
        if isinstance(inputs, dict):
            missing = set(INPUT_NAMES) - set(inputs)
            if missing:
                raise ValueError(f"FastHead.predict: inputs need {', '.join(INPUT_NAMES)}. Received: missing {sorted(missing)}")
            arrays = [np.asarray(inputs[name], np.float32) for name in INPUT_NAMES]
        else:
            arrays = [np.asarray(value, np.float32) for value in inputs]
        left, right, pose = arrays
        widths = (self.weights.embedding_dim, self.weights.embedding_dim, self.weights.pose_dim)
        if any(array.ndim != 3 or array.shape[:2] != pose.shape[:2] or array.shape[2] != width
               for array, width in zip(arrays, widths)) or pose.shape[1] < 1:
            raise ValueError(
                f"FastHead.predict: expected (B, T, {widths[0]}), (B, T, {widths[1]}), (B, T, {widths[2]}) with T >= 1. "
                f"Received: {[array.shape for array in arrays]}"
            )
        return left, right, pose

    def _sequence_function(self):
        """One ``tf.function`` for every batch size and sequence length (fixed signature, traced once)."""
        if self._sequence is None:
            import tensorflow as tf

            weights = self.weights
            signature = [tf.TensorSpec((None, None, weights.embedding_dim), tf.float32),
                         tf.TensorSpec((None, None, weights.embedding_dim), tf.float32),
                         tf.TensorSpec((None, None, weights.pose_dim), tf.float32)]
            self._sequence = tf.function(self.maths.sequence, input_signature=signature,
                                         jit_compile=self.jit_compile, reduce_retracing=True)
        return self._sequence

    def predict(self, inputs) -> np.ndarray:
        """Probabilities ``(B, num_classes)`` float32 of ``B`` sequences.

        Args:
            inputs: ``{"left_embedding", "right_embedding", "pose"}`` arrays ``(B, T, ·)``
                (raw ``x_dyn``), or a list in the order of :data:`INPUT_NAMES`. Any
                ``T >= 1`` (the tensorflow backend traces one function for all).

        Returns:
            ``(B, num_classes)`` float32, as ``head.predict_on_batch(inputs)``.
        """
        left, right, pose = self._inputs(inputs)
        if self.backend == "numpy":
            with self._blas():
                return np.asarray(self.maths.sequence(left, right, pose), np.float32)
        return self._sequence_function()(left, right, pose).numpy()

    __call__ = predict

    # ------------------------------------------------------------------ per frame
    def initial_state(self, batch: int = 1) -> tuple:
        """The zero state of every recurrent layer: LSTM ``(h, c)``, GRU ``(h,)``, each ``(batch, units)``."""
        return tuple(np.zeros((int(batch), layer.units), np.float32)
                     for layer in self.weights.layers for _ in range(2 if layer.cell == "lstm" else 1))

    def _frame(self, array, width, name):
        array = np.asarray(array, np.float32)
        array = array[None] if array.ndim == 1 else array
        if array.ndim != 2 or array.shape[1] != width:
            raise ValueError(f"FastHead.step: `{name}` must be ({width},) or (B, {width}). Received: {array.shape}")
        return array

    def step(self, state, left, right, pose) -> tuple:
        """Advance every recurrent layer by one frame.

        Args:
            state: from :meth:`initial_state` or a previous :meth:`step`.
            left, right: the frame's hand embeddings ``(E,)`` or ``(B, E)``.
            pose: the frame's raw ``x_dyn`` ``(P,)`` or ``(B, P)``.

        Returns:
            The new state (same structure). With a masked head an all-zero frame returns
            the state unchanged.
        """
        weights = self.weights
        left = self._frame(left, weights.embedding_dim, "left")
        right = self._frame(right, weights.embedding_dim, "right")
        pose = self._frame(pose, weights.pose_dim, "pose")
        if self.backend == "numpy":
            with self._blas():
                return self.maths.step(tuple(state), left, right, pose)
        if self._step_function is None:
            import tensorflow as tf

            specs = [tf.TensorSpec((None, array.shape[1]), tf.float32) for array in self.initial_state()]
            signature = [specs, tf.TensorSpec((None, weights.embedding_dim), tf.float32),
                         tf.TensorSpec((None, weights.embedding_dim), tf.float32),
                         tf.TensorSpec((None, weights.pose_dim), tf.float32)]
            self._step_function = tf.function(
                lambda state, left, right, pose: self.maths.step(tuple(state), left, right, pose),
                input_signature=signature, jit_compile=self.jit_compile, reduce_retracing=True)
        return tuple(np.asarray(value) for value in self._step_function(list(state), left, right, pose))

    def classify(self, state) -> np.ndarray:
        """Probabilities ``(B, num_classes)`` from a state (the last layer's ``h``)."""
        last_hidden = np.asarray(state[-2] if self.weights.layers[-1].cell == "lstm" else state[-1], np.float32)
        return np.asarray(self._classifier.classify(last_hidden), np.float32)

    def warm_up(self, steps: int | None = None) -> "FastHead":
        """Trace / touch the functions once on zeros (``steps`` frames, default the head's ``T``); returns ``self``."""
        steps = int(steps or self.sequence_length or SEQUENCE_LENGTH)
        weights = self.weights
        self.predict([np.zeros((1, steps, weights.embedding_dim), np.float32)] * 2
                     + [np.zeros((1, steps, weights.pose_dim), np.float32)])
        zeros = np.zeros(weights.embedding_dim, np.float32)
        self.classify(self.step(self.initial_state(), zeros, zeros, np.zeros(weights.pose_dim, np.float32)))
        return self


class FastStaDNet:
    """The full StaDNet (crops in) through its static detector and :class:`FastHead`.

    ``predict_on_batch`` gives what the full model's ``predict_on_batch`` gives: the
    detector runs once on the present crops of both hands (an all-zero crop, an absent
    hand or padding, gets zero embedding and zero static probabilities, as the full model's
    presence gates give), then the head's maths on the embeddings.

    Args:
        model: a :class:`~stadnet_keras.models.stadnet.StaDNet` (its ``static_detector``
            and its dynamic layers are used; nothing is copied).
        backend: as :class:`FastHead`.

    Raises:
        UnsupportedHead: the model has no static detector or a dynamic layer not reproduced.

    Example:
    ```python
    fast = FastStaDNet(StaDNet.from_head(head, detector))
    fast.predict_on_batch({"left_hand": l, "right_hand": r, "pose": p})["dynamic_gesture"]
    ```
    """

    def __init__(self, model, backend: str = "auto"):
        self.detector = getattr(model, "static_detector", None)
        if self.detector is None:
            raise UnsupportedHead(f"FastStaDNet: expected a full StaDNet with a static detector. "
                                  f"Received: {type(model).__name__}")
        self.head = FastHead(model, backend=backend)

    @classmethod
    def from_model(cls, model, backend: str = "auto"):
        """``FastStaDNet(model)``, or None (logged at debug level) when the model is not supported."""
        try:
            return cls(model, backend=backend)
        except UnsupportedHead as error:
            logger.debug("FastStaDNet unavailable, falling back to the Keras model: %s", error)
            return None

    def predict_on_batch(self, inputs: dict) -> dict:
        """``{"dynamic_gesture" (B, C), "static_left" (B, T, n), "static_right" (B, T, n)}`` of
        ``{"left_hand", "right_hand" (B, T, S, S, 3) in [0, 1], "pose" (B, T, P)}``."""
        left, right = (np.asarray(inputs[name], np.float32) for name in ("left_hand", "right_hand"))
        pose = np.asarray(inputs["pose"], np.float32)
        batch, steps = pose.shape[:2]
        images = np.concatenate([left.reshape(-1, *left.shape[2:]), right.reshape(-1, *right.shape[2:])])
        present = images.reshape(len(images), -1).any(axis=1)
        embedding_dim = self.head.weights.embedding_dim
        num_static = int(self.detector.get_layer("static_gesture").units)
        embeddings = np.zeros((len(images), embedding_dim), np.float32)
        static = np.zeros((len(images), num_static), np.float32)
        if present.any():
            detected = self.detector.predict_on_batch(images[present])
            embeddings[present] = np.asarray(detected["embedding"], np.float32)
            static[present] = np.asarray(detected["static_gesture"], np.float32)
        embeddings = embeddings.reshape(2, batch, steps, embedding_dim)
        static = static.reshape(2, batch, steps, num_static)
        return {"dynamic_gesture": self.head.predict([embeddings[0], embeddings[1], pose]),
                "static_left": static[0], "static_right": static[1]}


__all__ = ["FastHead", "FastStaDNet", "HeadWeights", "RecurrentWeights", "UnsupportedHead", "head_weights"]
