"""StaDNet: the full CNN-LSTM model and its embedding-input head (paper §7).

See ``docs/architecture.md#stadnet``.

Both models share their layer names, so weights trained on the head (on precomputed
embeddings, the paper's multi-stage training) load into the full model by name:

    left_hand, right_hand (T×S×S×3, [0, 1])      pose (T×129, raw x_dyn)
        │  "static_detector" (g_sta per frame)       │  "pose_normalization" (z-score)
        │  "left_presence"/"right_presence"          │  "pose_fc" (TimeDistributed Dense)
        ▼  "left_embedding"/"right_embedding"        ▼
        e_l, e_r  (zero for frames whose crop is all zero, i.e. absent hands)
                  └──── "fusion": ψ = [e_l; pose; e_r] ────┘
    "fusion_fc" (TimeDistributed Dense) ─► "fusion_dropout" ─► "fusion_norm"
    ─► "rnn_1" … "rnn_n" (LSTM or GRU; the last returns its final state)
    ─► "dynamic_fc" ─► "dynamic_dropout" ─► "dynamic_gesture" (softmax)

The head replaces the image branch by two inputs named ``left_embedding`` and
``right_embedding`` (what ``stadnet embed`` writes).

**Absent hands.** A frame whose hand crop is all zero (the hand was not found; see
``docs/architecture.md#hand-crops``) gets a zero embedding and zero static probabilities in the
full model (``left_presence`` gates ``left_embedding`` and ``static_left``).
``stadnet embed`` writes exactly that for such frames, so the head sees what the full
model computes.

**Padding mask** (``use_mask=True``). The ``frame_mask`` layer marks a frame as padding
when its raw pose row and both hand inputs are all zero (images in the full model,
embeddings in the head: the same frames, because absent hands have zero embeddings).
The mask is passed explicitly to ``fusion_norm`` (batch statistics ignore padding) and
to every recurrent block (masked steps are skipped, so the final state is the state
after the last real frame). Sequences are padded symmetrically (``docs/architecture.md#sequences``) and not
right-padded, so on a GPU the recurrent layers use the generic kernel, not cuDNN.
"""

from __future__ import annotations

import logging
import os

import keras
import numpy as np
from keras import ops

from stadnet_keras.models.static_detector import STATIC_CLASSES, build_static_detector
from stadnet_keras.parameters import (
    CELL,
    CROP_SIZE,
    DROPOUT,
    DYNAMIC_UNITS,
    EMBEDDING_DIM,
    FUSION_DROPOUT,
    FUSION_UNITS,
    POSE_DIM,
    POSE_UNITS,
    RNN_UNITS,
    SEQUENCE_LENGTH,
)

logger = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------
# Custom layers
# ---------------------------------------------------------------------------------------


@keras.saving.register_keras_serializable(package="stadnet_keras")
class PoseNormalization(keras.layers.Layer):
    """Z-scores pose features with fixed statistics: ``(x − mean) / std``.

    The statistics are non-trainable weights (so they travel with the weights, e.g. from
    a trained head into the full model) initialised from the constructor arguments.
    ``mean=None`` / ``std=None`` means 0 / 1 (identity). Standard deviations below
    ``epsilon`` (constant features) are replaced by 1.

    Args:
        mean: per-feature mean, shape ``(D,)``, or None.
        std: per-feature standard deviation, shape ``(D,)``, or None.
        epsilon: smallest standard deviation used as is.

    Example:
    ```python
    layer = PoseNormalization(mean=[1.0, 2.0], std=[2.0, 4.0])
    layer(np.array([[[3.0, 6.0]]]))  # [[[1.0, 1.0]]]
    ```
    """

    def __init__(self, mean=None, std=None, epsilon=1e-6, **kwargs):
        super().__init__(**kwargs)
        self.mean_values = None if mean is None else [float(v) for v in np.asarray(mean, "float32").reshape(-1)]
        self.std_values = None if std is None else [float(v) for v in np.asarray(std, "float32").reshape(-1)]
        self.epsilon = float(epsilon)
        self.supports_masking = True

    def build(self, input_shape):
        dim = input_shape[-1]
        if dim is None:
            raise ValueError(f"{self.name}: the feature axis must be known. Received: input_shape={input_shape}")
        for label, values in (("mean", self.mean_values), ("std", self.std_values)):
            if values is not None and len(values) != dim:
                raise ValueError(
                    f"{self.name}: `{label}` must have {dim} entries (the pose dimension). "
                    f"Received: {len(values)} entries"
                )
        self.mean = self.add_weight(shape=(dim,), initializer="zeros", trainable=False, name="mean")
        self.std = self.add_weight(shape=(dim,), initializer="ones", trainable=False, name="std")
        if self.mean_values is not None:
            self.mean.assign(np.asarray(self.mean_values, "float32"))
        if self.std_values is not None:
            std = np.asarray(self.std_values, "float32")
            self.std.assign(np.where(std < self.epsilon, 1.0, std).astype("float32"))

    def call(self, inputs):
        inputs = ops.cast(inputs, self.compute_dtype)
        return (inputs - ops.cast(self.mean, self.compute_dtype)) / ops.cast(self.std, self.compute_dtype)

    def compute_output_shape(self, input_shape):
        return input_shape

    def get_config(self):
        config = super().get_config()
        config.update({"mean": self.mean_values, "std": self.std_values, "epsilon": self.epsilon})
        return config


@keras.saving.register_keras_serializable(package="stadnet_keras")
class FramePresence(keras.layers.Layer):
    """Per-frame presence of a sequence input: 1 where any value of the frame is non-zero.

    Input ``(B, T, ...)``; output ``(B, T, 1)`` float (broadcasts over feature axes).

    Example:
    ```python
    FramePresence()(np.array([[[0.0, 0.0], [0.0, 2.0]]]))  # [[[0.], [1.]]]
    ```
    """

    def call(self, inputs):
        axes = tuple(range(2, len(inputs.shape)))
        present = ops.any(ops.not_equal(inputs, 0), axis=axes)
        return ops.expand_dims(ops.cast(present, self.compute_dtype), axis=-1)

    def compute_output_shape(self, input_shape):
        return (input_shape[0], input_shape[1], 1)


@keras.saving.register_keras_serializable(package="stadnet_keras")
class FrameMask(keras.layers.Layer):
    """Padding mask from several sequence inputs: a frame is real (True) when any of
    the inputs has a non-zero value in it, padding (False) when all are zero.

    Call with a list of tensors ``(B, T, ...)`` (any ranks); returns ``(B, T)`` bool.

    Example:
    ```python
    FrameMask()([pose, left_images, right_images])
    ```
    """

    def call(self, inputs):
        present = None
        for tensor in inputs:
            axes = tuple(range(2, len(tensor.shape)))
            frame_present = ops.any(ops.not_equal(tensor, 0), axis=axes)
            present = frame_present if present is None else ops.logical_or(present, frame_present)
        return present

    def compute_output_shape(self, input_shape):
        return tuple(input_shape[0][:2])


@keras.saving.register_keras_serializable(package="stadnet_keras")
class FrameDistributed(keras.layers.Wrapper):
    """Applies a layer or model to every frame of a sequence by folding time into batch.

    Like ``keras.layers.TimeDistributed``, but (1) one call on ``B·T`` frames instead of
    one call per time step, and (2) nested outputs (the static detector's dict) are
    supported. Input ``(B, T, ...)``; each output ``(B, T, ...)``.

    Args:
        layer: the layer or model applied to frames.

    Example:
    ```python
    outputs = FrameDistributed(detector)(videos)  # {"embedding": (B, T, 1024), ...}
    ```
    """

    def call(self, inputs, training=None):
        shape = ops.shape(inputs)
        batch, steps = shape[0], shape[1]
        frames = ops.reshape(inputs, (-1, *inputs.shape[2:]))
        outputs = self.layer(frames, training=training)
        return keras.tree.map_structure(lambda tensor: ops.reshape(tensor, (batch, steps, *tensor.shape[1:])), outputs)

    def compute_output_spec(self, inputs, training=None):
        # Symbolic shapes from the wrapped layer's own spec: no graph tracing of it.
        frame = keras.KerasTensor((None, *inputs.shape[2:]), dtype=inputs.dtype)
        outputs = self.layer.compute_output_spec(frame)
        return keras.tree.map_structure(
            lambda spec: keras.KerasTensor((inputs.shape[0], inputs.shape[1], *spec.shape[1:]), dtype=spec.dtype),
            outputs,
        )


# ---------------------------------------------------------------------------------------
# Builders
# ---------------------------------------------------------------------------------------


def _check_arguments(num_classes, rnn_units, cell, sequence_length):
    if int(num_classes) < 1:
        raise ValueError(f"`num_classes` must be at least 1. Received: num_classes={num_classes}")
    if cell not in ("lstm", "gru"):
        raise ValueError(f"`cell` must be 'lstm' or 'gru'. Received: cell={cell!r}")
    units = tuple(int(unit) for unit in (rnn_units if isinstance(rnn_units, (list, tuple)) else [rnn_units]))
    if not units or min(units) < 1:
        raise ValueError(f"`rnn_units` must be one or more positive widths. Received: rnn_units={rnn_units!r}")
    if sequence_length is not None and int(sequence_length) < 1:
        raise ValueError(f"`sequence_length` must be positive or None. Received: sequence_length={sequence_length}")
    return units


def _dynamic_branch(
    left_embedding,
    right_embedding,
    pose,
    mask,
    *,
    num_classes,
    pose_mean,
    pose_std,
    pose_units,
    fusion_units,
    rnn_units,
    cell,
    dynamic_units,
    fusion_dropout,
    dropout,
):
    """The layers shared by the head and the full model (same names in both)."""
    pose_features = PoseNormalization(pose_mean, pose_std, name="pose_normalization")(pose)
    pose_features = keras.layers.TimeDistributed(
        keras.layers.Dense(pose_units, activation="relu"), name="pose_fc"
    )(pose_features)
    fused = keras.layers.Concatenate(axis=-1, name="fusion")([left_embedding, pose_features, right_embedding])
    hidden = keras.layers.TimeDistributed(
        keras.layers.Dense(fusion_units, activation="relu"), name="fusion_fc"
    )(fused)
    hidden = keras.layers.Dropout(fusion_dropout, name="fusion_dropout")(hidden)
    hidden = keras.layers.BatchNormalization(name="fusion_norm")(hidden, mask=mask)
    recurrent_layer = keras.layers.LSTM if cell == "lstm" else keras.layers.GRU
    for index, units in enumerate(rnn_units):
        is_last = index == len(rnn_units) - 1
        hidden = recurrent_layer(units, return_sequences=not is_last, name=f"rnn_{index + 1}")(hidden, mask=mask)
    hidden = keras.layers.Dense(dynamic_units, activation="relu", name="dynamic_fc")(hidden)
    hidden = keras.layers.Dropout(dropout, name="dynamic_dropout")(hidden)
    return keras.layers.Dense(num_classes, activation="softmax", name="dynamic_gesture")(hidden)


#: constructor arguments shared by :class:`StaDNetHead` and :class:`StaDNet` (same layers)
DYNAMIC_ARGUMENTS = (
    "num_classes", "sequence_length", "pose_dim", "pose_units", "fusion_units", "rnn_units", "cell",
    "dynamic_units", "fusion_dropout", "dropout", "use_mask", "pose_mean", "pose_std",
)


def _statistics(values):
    return None if values is None else [float(value) for value in np.asarray(values, "float32").reshape(-1)]


class _DynamicModel(keras.Model):
    """What the head and the full model share: argument checks, config, classifier swap."""

    def _store_dynamic_arguments(self, arguments: dict) -> None:
        self.num_classes = int(arguments["num_classes"])
        self.sequence_length = None if arguments["sequence_length"] is None else int(arguments["sequence_length"])
        self.pose_dim = int(arguments["pose_dim"])
        self.pose_units = int(arguments["pose_units"])
        self.fusion_units = int(arguments["fusion_units"])
        self.rnn_units = tuple(arguments["rnn_units"])
        self.cell = arguments["cell"]
        self.dynamic_units = int(arguments["dynamic_units"])
        self.fusion_dropout = float(arguments["fusion_dropout"])
        self.dropout = float(arguments["dropout"])
        self.use_mask = bool(arguments["use_mask"])
        self.pose_mean = _statistics(arguments["pose_mean"])
        self.pose_std = _statistics(arguments["pose_std"])

    def dynamic_config(self) -> dict:
        """The constructor arguments of the dynamic part (``DYNAMIC_ARGUMENTS``)."""
        return {
            "num_classes": self.num_classes, "sequence_length": self.sequence_length, "pose_dim": self.pose_dim,
            "pose_units": self.pose_units, "fusion_units": self.fusion_units, "rnn_units": list(self.rnn_units),
            "cell": self.cell, "dynamic_units": self.dynamic_units, "fusion_dropout": self.fusion_dropout,
            "dropout": self.dropout, "use_mask": self.use_mask, "pose_mean": self.pose_mean, "pose_std": self.pose_std,
        }

    @classmethod
    def from_config(cls, config):
        return cls(**config)

    @classmethod
    def from_preset(cls, preset, **overrides):
        """The model of a preset folder or ``.zip`` (:mod:`stadnet_keras.models.presets`), read locally.

        ``StaDNetHead.from_preset`` returns the preset's head; ``StaDNet.from_preset`` the
        full model around its static detector (``**overrides`` as in :meth:`StaDNet.from_head`).

        Example:
        ```python
        head = StaDNetHead.from_preset("exports/head.preset")
        full = StaDNet.from_preset("exports/head.preset", sequence_length=None)
        ```
        """
        from stadnet_keras.models.presets import Preset

        preset = Preset(preset)
        head = preset.load_head()
        if issubclass(cls, StaDNet):
            return cls.from_head(head, preset.load_static_detector(), **overrides)
        if overrides:
            raise ValueError(f"{cls.__name__}.from_preset: a head takes no overrides. Received: {sorted(overrides)}")
        return head

    def save_to_preset(self, preset, static_detector=None, class_names=None, layout="paper", depth_estimators=None,
                       metadata=None):
        """Write the model as a preset that :meth:`from_preset` loads (:func:`~stadnet_keras.models.presets.save_preset`).

        Args:
            preset: the folder to write, or a ``.zip`` file.
            static_detector: the detector the head's embeddings come from (a full model's
                own by default; a head without one gives a head-only preset).
            class_names: dynamic class names (default ``"0"``, ``"1"``, ...).
            layout: the 97-d layout of the pose vectors (``"paper"`` or ``"released"``).
            depth_estimators: ``DepthEstimators`` or their folder, carried in ``depth/``.
            metadata: more ``metadata.json`` entries (``source``, ``training_data``, ``metrics``).

        Example:
        ```python
        head.save_to_preset("presets/mine", static_detector=detector, class_names=names)
        ```
        """
        from stadnet_keras.models.presets import save_preset

        return save_preset(preset, self, static_detector=static_detector, class_names=class_names, layout=layout,
                           depth_estimators=depth_estimators, metadata=metadata)


def _dynamic_layers(inputs, mask, arguments, rnn_units):
    left_embedding, right_embedding, pose = inputs
    return _dynamic_branch(
        left_embedding, right_embedding, pose, mask,
        num_classes=int(arguments["num_classes"]),
        pose_mean=arguments["pose_mean"],
        pose_std=arguments["pose_std"],
        pose_units=int(arguments["pose_units"]),
        fusion_units=int(arguments["fusion_units"]),
        rnn_units=rnn_units,
        cell=arguments["cell"],
        dynamic_units=int(arguments["dynamic_units"]),
        fusion_dropout=float(arguments["fusion_dropout"]),
        dropout=float(arguments["dropout"]),
    )


@keras.saving.register_keras_serializable(package="stadnet_keras")
class StaDNetHead(_DynamicModel):
    """The StaDNet head: the dynamic part on precomputed hand embeddings.

    A functional ``keras.Model`` built in ``__init__``; ``get_config()`` returns the
    constructor arguments, so a saved head reloads (``safe_mode=True``) as the same
    class with the same flags, and :meth:`StaDNet.from_head` builds the full model from it.
    The defaults are :mod:`stadnet_keras.parameters`' (those of ``config.ModelConfig`` too).

    Args:
        num_classes: number of dynamic gesture classes.
        sequence_length: frames per sample ``T`` (40), or None for any length.
        embedding_dim: width of the hand embeddings (the static detector's, 1024).
        pose_dim: width of the pose features ``x_dyn`` (129).
        pose_units: width of ``pose_fc`` (256).
        fusion_units: width of ``fusion_fc`` (1024).
        rnn_units: widths of the stacked recurrent blocks ``rnn_1 … rnn_n``.
        cell: ``"lstm"`` (paper) or ``"gru"`` (released code).
        dynamic_units: width of ``dynamic_fc`` (512).
        fusion_dropout: dropout after ``fusion_fc`` (0.85).
        dropout: dropout after ``dynamic_fc``.
        use_mask: skip padding frames (pose row and both embeddings all zero).
        pose_mean, pose_std: ``(pose_dim,)`` statistics for ``pose_normalization``
            (training split, valid frames); None = identity.
        name: model name.

    Inputs ``left_embedding``, ``right_embedding`` ``(B, T, embedding_dim)`` and
    ``pose`` ``(B, T, pose_dim)`` (a dict with these keys, or a list in this order); one
    output, ``dynamic_gesture`` ``(B, n)``.

    Example:
    ```python
    head = StaDNetHead(num_classes=249)
    head.compile("adam", "sparse_categorical_crossentropy", metrics=["accuracy"])
    ```

    Reference:
    - Mazhar et al., Sensors 2021, §7 Eq. 9 and §9 (multi-stage training).
    """

    def __init__(
        self,
        num_classes,
        sequence_length=SEQUENCE_LENGTH,
        embedding_dim=EMBEDDING_DIM,
        pose_dim=POSE_DIM,
        pose_units=POSE_UNITS,
        fusion_units=FUSION_UNITS,
        rnn_units=RNN_UNITS,
        cell=CELL,
        dynamic_units=DYNAMIC_UNITS,
        fusion_dropout=FUSION_DROPOUT,
        dropout=DROPOUT,
        use_mask=False,
        pose_mean=None,
        pose_std=None,
        name="stadnet_head",
        **kwargs,
    ):
        arguments = {key: value for key, value in locals().items() if key in DYNAMIC_ARGUMENTS}
        rnn_units = _check_arguments(num_classes, rnn_units, cell, sequence_length)
        arguments["rnn_units"] = rnn_units
        steps = None if sequence_length is None else int(sequence_length)
        left_embedding = keras.Input(shape=(steps, int(embedding_dim)), name="left_embedding")
        right_embedding = keras.Input(shape=(steps, int(embedding_dim)), name="right_embedding")
        pose = keras.Input(shape=(steps, int(pose_dim)), name="pose")
        mask = FrameMask(name="frame_mask")([pose, left_embedding, right_embedding]) if use_mask else None
        outputs = _dynamic_layers((left_embedding, right_embedding, pose), mask, arguments, rnn_units)
        inputs = {"left_embedding": left_embedding, "right_embedding": right_embedding, "pose": pose}
        super().__init__(inputs=inputs, outputs=outputs, name=name, **kwargs)
        self._store_dynamic_arguments(arguments)
        self.embedding_dim = int(embedding_dim)

    def get_config(self):
        return {"name": self.name, "trainable": self.trainable, "embedding_dim": self.embedding_dim,
                **self.dynamic_config()}


@keras.saving.register_keras_serializable(package="stadnet_keras")
class StaDNet(_DynamicModel):
    """The full StaDNet: hand crops + pose in, dynamic and static gestures out.

    A functional ``keras.Model`` built in ``__init__`` around a static detector;
    ``get_config()`` returns the constructor arguments with the detector serialised, so
    the ``.keras`` file reloads (``safe_mode=True``) as the same class.

    Args:
        num_classes: number of dynamic gesture classes.
        static_detector: the static detector ``g_sta`` (a model from
            :func:`build_static_detector`, its serialised config, or a path to its
            ``.keras`` file). None builds an untrained one (``weights=None``) of
            ``crop_size`` and ``num_static``.
        sequence_length: frames per sample ``T`` (40), or None for any length.
        crop_size: side ``S`` of the hand crops; None = the detector's (224 when
            building one). A value that differs from the detector's is an error.
            ``image_size``, its old name, is accepted too (models saved before the rename
            hold it).
        num_static: static classes; None = the detector's (10 when building one).
        other arguments: as :class:`StaDNetHead` (same layers, same names).

    Inputs ``left_hand``, ``right_hand`` ``(B, T, S, S, 3)`` float in ``[0, 1]``
    (all-zero crop = absent hand) and ``pose`` ``(B, T, pose_dim)``; outputs a dict
    ``{"dynamic_gesture": (B, n), "static_left": (B, T, n_static), "static_right": (B, T, n_static)}``.

    Example:
    ```python
    head = keras.saving.load_model("RUN/head.keras", safe_mode=True)
    detector = keras.saving.load_model("RUN/static_detector.keras", safe_mode=True)
    full = StaDNet.from_head(head, detector)
    ```

    Reference:
    - Mazhar et al., Sensors 2021, §7 (Eqs. 8–9, Fig. 10).
    """

    def __init__(
        self,
        num_classes,
        static_detector=None,
        sequence_length=SEQUENCE_LENGTH,
        crop_size=None,
        pose_dim=POSE_DIM,
        pose_units=POSE_UNITS,
        fusion_units=FUSION_UNITS,
        rnn_units=RNN_UNITS,
        cell=CELL,
        dynamic_units=DYNAMIC_UNITS,
        fusion_dropout=FUSION_DROPOUT,
        dropout=DROPOUT,
        use_mask=False,
        num_static=None,
        pose_mean=None,
        pose_std=None,
        name="stadnet",
        **kwargs,
    ):
        arguments = {key: value for key, value in locals().items() if key in DYNAMIC_ARGUMENTS}
        rnn_units = _check_arguments(num_classes, rnn_units, cell, sequence_length)
        arguments["rnn_units"] = rnn_units
        static_detector = _resolve_detector(static_detector, kwargs.pop("image_size", crop_size), num_static)
        detector_size = static_detector.input_shape[1]
        steps = None if sequence_length is None else int(sequence_length)
        left_hand = keras.Input(shape=(steps, detector_size, detector_size, 3), name="left_hand")
        right_hand = keras.Input(shape=(steps, detector_size, detector_size, 3), name="right_hand")
        pose = keras.Input(shape=(steps, int(pose_dim)), name="pose")

        per_frame = FrameDistributed(static_detector, name="static_detector")
        left_outputs = per_frame(left_hand)
        right_outputs = per_frame(right_hand)
        left_present = FramePresence(name="left_presence")(left_hand)
        right_present = FramePresence(name="right_presence")(right_hand)
        left_embedding = keras.layers.Multiply(name="left_embedding")([left_outputs["embedding"], left_present])
        right_embedding = keras.layers.Multiply(name="right_embedding")([right_outputs["embedding"], right_present])
        static_left = keras.layers.Multiply(name="static_left")([left_outputs["static_gesture"], left_present])
        static_right = keras.layers.Multiply(name="static_right")([right_outputs["static_gesture"], right_present])

        mask = FrameMask(name="frame_mask")([pose, left_hand, right_hand]) if use_mask else None
        dynamic_gesture = _dynamic_layers((left_embedding, right_embedding, pose), mask, arguments, rnn_units)
        inputs = {"left_hand": left_hand, "right_hand": right_hand, "pose": pose}
        outputs = {"dynamic_gesture": dynamic_gesture, "static_left": static_left, "static_right": static_right}
        super().__init__(inputs=inputs, outputs=outputs, name=name, **kwargs)
        self._store_dynamic_arguments(arguments)
        self.crop_size = int(detector_size)
        self.num_static = int(static_detector.get_layer("static_gesture").units)

    @property
    def image_size(self):
        """The old name of ``crop_size``."""
        return self.crop_size

    @property
    def static_detector(self):
        """The static detector inside the ``static_detector`` layer."""
        return self.get_layer("static_detector").layer

    def to_head(self) -> StaDNetHead:
        """The :class:`StaDNetHead` of this model: same arguments, its dynamic layers' weights (copied by name).

        What :meth:`from_head` started from: ``StaDNet.from_head(full.to_head(), full.static_detector)``
        computes what ``full`` does.
        """
        head = StaDNetHead(embedding_dim=int(self.static_detector.get_layer("embedding").units), **self.dynamic_config())
        load_weights_by_name(head, self, exclude=("static_detector",))
        return head

    def get_config(self):
        return {"name": self.name, "trainable": self.trainable,
                "static_detector": keras.saving.serialize_keras_object(self.static_detector),
                "crop_size": self.crop_size, "num_static": self.num_static, **self.dynamic_config()}

    @classmethod
    def from_head(cls, head, static_detector, **overrides):
        """The full model with ``head``'s architecture and weights around ``static_detector``.

        Args:
            head: a :class:`StaDNetHead` (or a path to its ``.keras`` file).
            static_detector: the detector whose embeddings the head was trained on (a
                model or a path).
            **overrides: constructor arguments to change (e.g. ``sequence_length=None``).

        Returns:
            A :class:`StaDNet` whose dynamic layers hold the head's weights (copied by
            name), with the head's flags (``use_mask``, ``cell``, widths) unchanged.
        """
        if isinstance(head, (str, os.PathLike)):
            head = keras.saving.load_model(os.fspath(head), safe_mode=True, compile=False)
        if not isinstance(head, StaDNetHead):
            raise ValueError(
                f"StaDNet.from_head: expected a StaDNetHead (a head saved by this package). "
                f"Received: {type(head).__name__} {getattr(head, 'name', '')!r}"
            )
        if isinstance(static_detector, (str, os.PathLike)):
            static_detector = keras.saving.load_model(os.fspath(static_detector), safe_mode=True, compile=False)
        embedding = int(static_detector.get_layer("embedding").units)
        if embedding != head.embedding_dim:
            raise ValueError(
                f"StaDNet.from_head: the head was trained on {head.embedding_dim}-d embeddings, the static detector "
                f"{static_detector.name!r} makes {embedding}-d ones. Received: embedding widths {head.embedding_dim} vs {embedding}"
            )
        arguments = {**head.dynamic_config(), **overrides}
        model = cls(static_detector=static_detector, **arguments)
        load_weights_by_name(model, head)
        return model


def _resolve_detector(static_detector, crop_size, num_static):
    if isinstance(static_detector, (str, os.PathLike)):
        static_detector = keras.saving.load_model(os.fspath(static_detector), safe_mode=True)
    elif isinstance(static_detector, dict):
        static_detector = keras.saving.deserialize_keras_object(static_detector)
    if static_detector is None:
        static_detector = build_static_detector(
            crop_size=CROP_SIZE if crop_size is None else crop_size,
            num_classes=len(STATIC_CLASSES) if num_static is None else num_static,
            weights=None,
        )
    detector_size = static_detector.input_shape[1]
    detector_classes = static_detector.get_layer("static_gesture").units
    if crop_size is not None and int(crop_size) != detector_size:
        raise ValueError(
            f"`crop_size` must match the static detector's crop size {detector_size}. "
            f"Received: crop_size={crop_size}"
        )
    if num_static is not None and int(num_static) != detector_classes:
        raise ValueError(
            f"`num_static` must match the static detector's {detector_classes} classes. "
            f"Received: num_static={num_static}"
        )
    return static_detector


def build_stadnet_head(num_classes, **kwargs):
    """Builds a :class:`StaDNetHead` (same arguments); kept as the functional-style entry point.

    Example:
    ```python
    head = build_stadnet_head(num_classes=249, cell="gru")
    ```
    """
    return StaDNetHead(num_classes, **kwargs)


def build_stadnet(num_classes, static_detector=None, **kwargs):
    """Builds a :class:`StaDNet` (same arguments); kept as the functional-style entry point.

    Example:
    ```python
    full = build_stadnet(num_classes=249, static_detector=build_static_detector(weights=None))
    ```
    """
    return StaDNet(num_classes, static_detector=static_detector, **kwargs)


# ---------------------------------------------------------------------------------------
# Weight transfer
# ---------------------------------------------------------------------------------------


def load_weights_by_name(target, source, exclude=(), skip_mismatch=False, verbose=False):
    """Copies the weights of every layer of ``source`` into the layer of ``target``
    with the same name (head → full model, pre-trained → transfer model).

    Only top-level layers that hold weights are considered; shapes must be equal.

    Args:
        target: the ``keras.Model`` that receives weights.
        source: a ``keras.Model``, or a path to a ``.keras`` file (loaded with
            ``safe_mode=True``).
        exclude: layer names not to copy.
        skip_mismatch: if True, layers whose weight shapes differ are skipped and
            reported; if False (default) they raise ``ValueError``.
        verbose: log the report (INFO, logger ``stadnet_keras.models.stadnet``).

    Returns:
        dict with ``copied`` (layer names copied), ``missing`` (source layers with
        weights absent from the target), ``mismatched`` (``{name: (source shapes,
        target shapes)}``), ``not_loaded`` (target layers with weights that received
        nothing).

    Example:
    ```python
    report = load_weights_by_name(full_model, head)
    report["copied"]  # ['pose_normalization', 'pose_fc', ..., 'dynamic_gesture']
    ```
    """
    if isinstance(source, (str, os.PathLike)):
        source = keras.saving.load_model(os.fspath(source), safe_mode=True)
    exclude = set(exclude)
    target_layers = {layer.name: layer for layer in target.layers}
    report = {"copied": [], "missing": [], "mismatched": {}, "not_loaded": []}
    for layer in source.layers:
        if not layer.weights or layer.name in exclude:
            continue
        target_layer = target_layers.get(layer.name)
        if target_layer is None:
            report["missing"].append(layer.name)
            continue
        source_shapes = [tuple(weight.shape) for weight in layer.weights]
        target_shapes = [tuple(weight.shape) for weight in target_layer.weights]
        if source_shapes != target_shapes:
            report["mismatched"][layer.name] = (source_shapes, target_shapes)
            continue
        target_layer.set_weights(layer.get_weights())
        report["copied"].append(layer.name)
    copied = set(report["copied"])
    report["not_loaded"] = [layer.name for layer in target.layers if layer.weights and layer.name not in copied]
    if report["mismatched"] and not skip_mismatch:
        details = "; ".join(f"{name}: {shapes[0]} vs {shapes[1]}" for name, shapes in report["mismatched"].items())
        raise ValueError(
            f"load_weights_by_name: weight shapes differ between {source.name!r} and {target.name!r} "
            f"(source vs target). Received: {details}"
        )
    if verbose:
        logger.info(
            f"load_weights_by_name: copied {len(report['copied'])} layers {report['copied']}; "
            f"missing in target {report['missing']}; mismatched {list(report['mismatched'])}; "
            f"not loaded in target {report['not_loaded']}"
        )
    return report


def replace_classifier(model, num_classes, dynamic_units=None):
    """Returns a copy of ``model`` with new ``dynamic_fc`` and ``dynamic_gesture`` layers
    (freshly initialised, ``num_classes`` outputs); every other weight is copied.

    This is the transfer step of the paper's training (§9): the 47-class pre-trained
    network gets a new classifier for 249 classes. The copy is built from the model's
    config with ``num_classes`` (and ``dynamic_units``) changed, so it is the same class
    with the same flags, independent of ``model`` (no shared layers). Works on
    :class:`StaDNetHead` and :class:`StaDNet`.

    Args:
        model: a :class:`StaDNetHead` or :class:`StaDNet`.
        num_classes: number of classes of the new ``dynamic_gesture`` layer.
        dynamic_units: width of the new ``dynamic_fc``; None keeps the old width.

    Returns:
        A new model of the same class.

    Example:
    ```python
    transfer = replace_classifier(pretrained_head, num_classes=249)
    ```
    """
    if int(num_classes) < 1:
        raise ValueError(f"`num_classes` must be at least 1. Received: num_classes={num_classes}")
    if not isinstance(model, _DynamicModel):
        raise ValueError(
            f"replace_classifier: expected a StaDNetHead or StaDNet. Received: {type(model).__name__} {model.name!r}"
        )
    config = model.get_config()
    config["num_classes"] = int(num_classes)
    if dynamic_units is not None:
        config["dynamic_units"] = int(dynamic_units)
    new_model = type(model).from_config(config)
    load_weights_by_name(new_model, model, exclude=("dynamic_fc", "dynamic_gesture"))
    return new_model
