"""The learned depth estimators f_n, f_l, f_r (§5.1.3, §5.2.2) as Keras models.

Each estimator is a 9-layer MLP (8 hidden ``Dense`` layers and one linear output) that
maps an augmented pose vector computed in the 1080-row reference frame (pixels) to a
depth in metres: ``x_n`` (97-d) -> Neck depth, ``x_l`` / ``x_r`` (54-d) -> left /
right hand depth. The input standardisation (a ``keras.layers.Normalization`` with fixed
mean and variance, layer ``input_normalization``) is part of the model, so a saved
``.keras`` file maps raw vectors to metres with nothing else to carry along.

:class:`DepthEstimators` bundles the three models with the descriptor layout used to
train ``f_n`` and turns a skeleton sequence into three depth series with one batched
call per model.

Missing joints (the rule used both here and in :mod:`stadnet_keras.training.depth`, so
the models never have to extrapolate to inputs they were not trained on):

* ``f_n`` needs the Neck and at least two of Nose, RShoulder, LShoulder;
* ``f_l`` / ``f_r`` need the Neck and that side's Shoulder, Elbow and Wrist.

A frame that lacks them takes the estimate of the nearest frame (in time) where that
estimator was valid (the earlier one on ties). A hand with no valid frame in the whole
sequence takes the Neck depth of each frame; a Neck with no valid frame takes the mean
of the valid hand estimates of the frame, and ``default_depth`` (the training-target
median of the shipped weights) when nothing is valid at all. Every output is clipped
to ``depth_range`` (default 0.5-8 m) so downstream box sizes stay finite: the result
never holds NaN.

Reference:
    Mazhar, Ramdani, Cherubini, *A Deep Learning Framework for Recognizing both Static
    and Dynamic Gestures*, Sensors 21(6), 2021, §5.1.3, §5.2.2.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import keras
import numpy as np

from stadnet_keras.batching import bucket_rows, pad_rows
from stadnet_keras.io import atomic_path, atomic_write_json
from stadnet_keras.pose.keypoints import NUM_BODY_JOINTS

#: 8 hidden widths; with 97 inputs the Neck model has ~82 k parameters (~0.35 MB saved).
DEFAULT_HIDDEN_UNITS = (128, 128, 128, 128, 64, 64, 64, 64)
#: File names inside an estimator directory.
MODEL_FILES = {"neck": "neck.keras", "left": "left_hand.keras", "right": "right_hand.keras"}
CONFIG_FILE = "depth_estimators.json"
#: Environment variable naming the weights root (the folder that holds ``depth/``).
WEIGHTS_ENV = "STADNET_WEIGHTS"

# indices into the UPPER_BODY order (Neck, Nose, RShoulder, RElbow, RWrist, LShoulder, LElbow, LWrist)
_U_NECK, _U_NOSE, _U_RSH, _U_REL, _U_RWR, _U_LSH, _U_LEL, _U_LWR = range(8)


def build_depth_estimator(
    input_dim: int,
    mean=None,
    std=None,
    hidden_units=DEFAULT_HIDDEN_UNITS,
    dropout: float = 0.0,
    activation: str = "relu",
    output_bias: float | None = None,
    name: str = "depth_estimator",
) -> keras.Model:
    """A depth regressor: raw pose vector ``(B, input_dim)`` -> depth in metres ``(B, 1)``.

    Args:
        input_dim: length of the pose vector (97 for ``x_n``, 54 for ``x_l`` / ``x_r``).
        mean: ``(input_dim,)`` feature means for the built-in standardisation
            (``None``: 0).
        std: ``(input_dim,)`` feature standard deviations (``None``: 1). Values below
            ``1e-6`` (constant features) are replaced by 1.
        hidden_units: widths of the hidden ``Dense`` layers; 8 widths give the paper's
            9-layer network.
        dropout: dropout rate after each hidden layer (0 disables; no layer is added).
        activation: hidden activation.
        output_bias: initial bias of the output unit (e.g. the mean training depth, so
            training starts at the right scale); ``None``: 0.
        name: model name.

    Returns:
        A functional ``keras.Model`` with input ``pose_vector``, layers
        ``input_normalization``, ``dense_1`` ... ``dense_8`` (and ``dropout_k``), and the
        linear output ``depth``.

    Example:
    >>> import numpy as np
    >>> model = build_depth_estimator(54, hidden_units=(8,) * 8)
    >>> model(np.zeros((3, 54), "float32")).shape
    (3, 1)
    """
    input_dim = int(input_dim)
    if input_dim <= 0:
        raise ValueError(f"build_depth_estimator: `input_dim` must be positive. Received: {input_dim}")
    hidden_units = tuple(int(units) for units in hidden_units)
    if not hidden_units or min(hidden_units) <= 0:
        raise ValueError(
            f"build_depth_estimator: `hidden_units` must be positive widths. Received: {hidden_units}"
        )
    if not 0.0 <= float(dropout) < 1.0:
        raise ValueError(f"build_depth_estimator: `dropout` must be in [0, 1). Received: {dropout}")
    mean = np.zeros(input_dim, np.float32) if mean is None else np.asarray(mean, np.float32).reshape(-1)
    std = np.ones(input_dim, np.float32) if std is None else np.asarray(std, np.float32).reshape(-1)
    if mean.shape != (input_dim,) or std.shape != (input_dim,):
        raise ValueError(
            f"build_depth_estimator: `mean` and `std` must have shape ({input_dim},). "
            f"Received: {mean.shape} and {std.shape}"
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std))):
        raise ValueError("build_depth_estimator: `mean` and `std` must be finite. Received: NaN or inf")
    std = np.where(std < 1e-6, 1.0, std).astype(np.float32)

    inputs = keras.Input(shape=(input_dim,), name="pose_vector")
    x = keras.layers.Normalization(mean=mean, variance=np.square(std), name="input_normalization")(inputs)
    for index, units in enumerate(hidden_units, start=1):
        x = keras.layers.Dense(units, activation=activation, kernel_initializer="he_normal", name=f"dense_{index}")(x)
        if dropout > 0:
            x = keras.layers.Dropout(dropout, name=f"dropout_{index}")(x)
    bias = "zeros" if output_bias is None else keras.initializers.Constant(float(output_bias))
    outputs = keras.layers.Dense(1, activation=None, bias_initializer=bias, name="depth")(x)
    return keras.Model(inputs, outputs, name=name)


# --------------------------------------------------------------------------- validity
def valid_frames(present: np.ndarray) -> dict[str, np.ndarray]:
    """Frames where each estimator has what it needs, from ``present`` ``(T, 8)`` (UPPER_BODY order).

    Returns:
        ``{"neck": (T,), "left": (T,), "right": (T,)}`` boolean masks (see the module
        docstring for the rule).
    """
    present = np.asarray(present, bool)
    neck = present[:, _U_NECK] & (present[:, [_U_NOSE, _U_RSH, _U_LSH]].sum(axis=1) >= 2)
    right = present[:, [_U_NECK, _U_RSH, _U_REL, _U_RWR]].all(axis=1)
    left = present[:, [_U_NECK, _U_LSH, _U_LEL, _U_LWR]].all(axis=1)
    return {"neck": neck, "left": left, "right": right}


def pose_vectors(body_ref, layout: str = "paper", threshold: float = 0.0) -> dict[str, np.ndarray]:
    """Inputs of the three estimators from BODY_25 keypoints in the 1080-row reference frame.

    Args:
        body_ref: ``(T, 25, 3)`` keypoints (reference-frame pixels, confidence).
        layout: the 97-d layout of ``x_n`` (``"paper"`` or ``"released"``).
        threshold: confidence threshold for a joint to count as present.

    Returns:
        dict with ``x_n`` ``(T, 97)``, ``x_l``, ``x_r`` ``(T, 54)`` float32 and the
        ``valid`` masks of :func:`valid_frames`.
    """
    from stadnet_keras.pose import descriptors

    xy, present = descriptors.upper_body(body_ref, threshold=threshold)
    return {
        "x_n": np.asarray(descriptors.body_pose_vector(xy, present, layout=layout), np.float32),
        "x_l": np.asarray(descriptors.hand_pose_vector(xy, present, side="left"), np.float32),
        "x_r": np.asarray(descriptors.hand_pose_vector(xy, present, side="right"), np.float32),
        "valid": valid_frames(present),
    }


def fill_from_nearest(values: np.ndarray, valid: np.ndarray) -> np.ndarray | None:
    """Each invalid entry of ``values`` ``(T,)`` takes the nearest valid one (earlier on ties).

    Returns ``None`` when no entry is valid.

    Example:
    >>> fill_from_nearest(np.array([1.0, 9.0, 9.0, 4.0]), np.array([True, False, False, True]))
    array([1., 1., 4., 4.])
    """
    values = np.asarray(values)
    valid = np.asarray(valid, bool)
    if not valid.any():
        return None
    if valid.all():
        return values.copy()
    frames = np.arange(values.shape[0])
    valid_index = np.flatnonzero(valid)
    position = np.searchsorted(valid_index, frames)  # first valid index >= frame
    after = valid_index[np.minimum(position, valid_index.size - 1)]
    before = valid_index[np.maximum(position - 1, 0)]
    use_before = (np.abs(frames - before) <= np.abs(after - frames)) & (before <= frames)
    use_before |= after < frames  # no valid frame after
    nearest = np.where(use_before, before, after)
    return values[nearest]


# --------------------------------------------------------------------------- the bundle
def _without_optimizer(model: keras.Model) -> keras.Model:
    """An uncompiled copy with the same weights (a saved file then holds no optimizer state)."""
    if getattr(model, "optimizer", None) is None:
        return model
    clone = keras.Model.from_config(model.get_config())  # clone_model would keep the compile state
    clone.set_weights(model.get_weights())
    return clone


def _atomic_save_model(model: keras.Model, path: Path) -> None:
    """Save ``model`` (inference only, no optimizer state) to ``path`` atomically."""
    with atomic_path(path) as temporary:
        _without_optimizer(model).save(temporary)


class DepthEstimators:
    """The three depth estimators and the way to apply them to a skeleton sequence.

    Args:
        neck: ``f_n``, a model ``(B, 97)`` -> ``(B, 1)`` metres.
        left: ``f_l``, ``(B, 54)`` -> ``(B, 1)``.
        right: ``f_r``, ``(B, 54)`` -> ``(B, 1)``.
        layout: the 97-d layout ``f_n`` was trained with (``"paper"`` or ``"released"``);
            this is a property of the weights, independent of the layout used for
            ``x_dyn`` downstream.
        default_depth: metres used when a sequence has no frame any estimator can use.
        depth_range: ``(low, high)`` metres every estimate is clipped to.
        threshold: confidence threshold for a joint to count as present.

    Example:
    >>> estimators = load_depth_estimators()            # doctest: +SKIP
    >>> depth = estimators.predict(sequence.to_reference_frame().body)  # doctest: +SKIP
    >>> depth["neck"].shape                              # doctest: +SKIP
    (40,)
    """

    def __init__(self, neck, left, right, layout: str = "paper", default_depth: float = 2.75,
                 depth_range=(0.5, 8.0), threshold: float = 0.0):
        if layout not in ("paper", "released"):
            raise ValueError(f"DepthEstimators: `layout` must be 'paper' or 'released'. Received: {layout!r}")
        low, high = float(depth_range[0]), float(depth_range[1])
        if not 0.0 < low < high:
            raise ValueError(f"DepthEstimators: `depth_range` must be 0 < low < high. Received: {depth_range}")
        self.neck, self.left, self.right = neck, left, right
        self.layout = layout
        self.default_depth = float(np.clip(default_depth, low, high))
        self.depth_range = (low, high)
        self.threshold = float(threshold)

    @property
    def models(self) -> dict[str, keras.Model]:
        return {"neck": self.neck, "left": self.left, "right": self.right}

    def get_config(self) -> dict:
        return {
            "layout": self.layout,
            "default_depth": self.default_depth,
            "depth_range": list(self.depth_range),
            "threshold": self.threshold,
        }

    @staticmethod
    def _run(model, x: np.ndarray) -> np.ndarray:
        if x.shape[0] == 0:
            return np.zeros((0,), np.float32)
        # predict_on_batch runs one compiled function; an eager ``model(x)`` call is ~15x
        # slower for these small MLPs. Its trace is specialised to the batch size, so rows
        # are padded to the next power of two (at least 8): videos of any length reuse a
        # handful of traces instead of retracing for every new T.
        rows = x.shape[0]
        output = model.predict_on_batch(pad_rows(x, bucket_rows(rows)))
        return np.asarray(keras.ops.convert_to_numpy(output), np.float32).reshape(-1)[:rows]

    def predict_vectors(self, x_n, x_l, x_r) -> dict[str, np.ndarray]:
        """Raw estimates for precomputed pose vectors, one batched call per model (no fallback)."""
        return {
            "neck": self._run(self.neck, np.asarray(x_n, np.float32)),
            "left": self._run(self.left, np.asarray(x_l, np.float32)),
            "right": self._run(self.right, np.asarray(x_r, np.float32)),
        }

    def predict(self, body_ref, return_valid: bool = False) -> dict[str, np.ndarray]:
        """Neck and hand depths of a sequence, metres.

        Args:
            body_ref: ``(T, 25, 3)`` BODY_25 keypoints in the 1080-row reference frame.
            return_valid: also return ``neck_valid``, ``left_valid``, ``right_valid``
                ``(T,)`` masks of the frames that were estimated rather than filled in.

        Returns:
            ``{"neck": (T,), "left": (T,), "right": (T,)}`` float32 metres, finite, with
            the missing-joint fallback of the module docstring.
        """
        body_ref = np.asarray(body_ref, np.float32)
        if body_ref.ndim != 3 or body_ref.shape[1:] != (NUM_BODY_JOINTS, 3):
            raise ValueError(
                "DepthEstimators.predict: `body_ref` must have shape (T, 25, 3) in the 1080-row "
                f"reference frame. Received: shape {body_ref.shape}"
            )
        if not np.all(np.isfinite(body_ref)):
            frame = int(np.argwhere(~np.isfinite(body_ref))[0][0])
            raise ValueError(
                f"DepthEstimators.predict: `body_ref` must be finite; frame {frame} has NaN or inf. "
                f"Received: {body_ref[frame, :8].tolist()}"
            )
        frames = body_ref.shape[0]
        if frames == 0:
            empty = np.zeros((0,), np.float32)
            out = {"neck": empty, "left": empty.copy(), "right": empty.copy()}
            if return_valid:
                out.update({f"{key}_valid": np.zeros((0,), bool) for key in ("neck", "left", "right")})
            return out
        vectors = pose_vectors(body_ref, layout=self.layout, threshold=self.threshold)
        raw = self.predict_vectors(vectors["x_n"], vectors["x_l"], vectors["x_r"])
        valid = vectors["valid"]
        low, high = self.depth_range
        raw = {key: np.clip(value, low, high) for key, value in raw.items()}
        # valid entries must be finite to be used
        valid = {key: valid[key] & np.isfinite(raw[key]) for key in raw}

        hands = {key: fill_from_nearest(raw[key], valid[key]) for key in ("left", "right")}
        neck = fill_from_nearest(raw["neck"], valid["neck"])
        if neck is None:
            available = [value for value in hands.values() if value is not None]
            neck = np.mean(available, axis=0) if available else np.full(frames, self.default_depth)
        out = {"neck": np.asarray(neck, np.float32)}
        for key, value in hands.items():
            out[key] = np.asarray(out["neck"] if value is None else value, np.float32).copy()
        if return_valid:
            out.update({f"{key}_valid": valid[key].copy() for key in ("neck", "left", "right")})
        return out

    # ------------------------------------------------------------------ persistence
    def save(self, directory) -> Path:
        """Write ``neck.keras``, ``left_hand.keras``, ``right_hand.keras`` and ``depth_estimators.json``.

        Every file is written to a temporary name first and moved into place.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        for key, filename in MODEL_FILES.items():
            _atomic_save_model(self.models[key], directory / filename)
        config = dict(self.get_config(), files=MODEL_FILES, version=_version())
        atomic_write_json(directory / CONFIG_FILE, config, sort_keys=True)
        return directory

    @classmethod
    def load(cls, directory, compile: bool = False) -> "DepthEstimators":
        """Load the three models and their settings from a directory written by :meth:`save`."""
        directory = Path(directory)
        config_path = directory / CONFIG_FILE
        missing = [name for name in (CONFIG_FILE, *MODEL_FILES.values()) if not (directory / name).is_file()]
        if missing:
            raise FileNotFoundError(
                f"{directory}: not a depth-estimator directory (train one with `stadnet train-depth`). "
                f"Received: missing {', '.join(missing)}"
            )
        try:
            config = json.loads(config_path.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{config_path}: expected a JSON object. Received: {error}") from None
        models = {
            key: keras.saving.load_model(directory / filename, compile=compile)
            for key, filename in MODEL_FILES.items()
        }
        return cls(
            models["neck"], models["left"], models["right"],
            layout=config.get("layout", "paper"),
            default_depth=config.get("default_depth", 2.75),
            depth_range=tuple(config.get("depth_range", (0.5, 8.0))),
            threshold=config.get("threshold", 0.0),
        )


def _version() -> str:
    from stadnet_keras import __version__

    return __version__


def default_weights_directory() -> Path:
    """Where the shipped depth estimators are, in this order of preference:

    1. ``$STADNET_WEIGHTS/depth`` when the variable is set (``$STADNET_WEIGHTS`` itself
       when it holds the estimator files);
    2. ``stadnet_keras/_weights/depth`` inside an installed wheel (``setup.py`` copies
       the repository's ``weights/`` there at build time);
    3. ``<repository>/weights/depth`` in a checkout or an editable install.
    """
    root = os.environ.get(WEIGHTS_ENV)
    if root:
        root = Path(root).expanduser()
        if (root / CONFIG_FILE).is_file():
            return root
        return root / "depth"
    package = Path(__file__).resolve().parents[1]
    installed = package / "_weights" / "depth"
    if (installed / CONFIG_FILE).is_file():
        return installed
    return package.parent / "weights" / "depth"


@functools.lru_cache(maxsize=4)
def _load_cached(directory: str, stamp: tuple) -> DepthEstimators:
    return DepthEstimators.load(directory)


def load_depth_estimators(directory=None, cache: bool = True) -> DepthEstimators:
    """The depth estimators in ``directory`` (default: the shipped ``weights/depth``).

    Args:
        directory: a folder written by :meth:`DepthEstimators.save` or ``stadnet
            train-depth``; ``None`` uses :func:`default_weights_directory`.
        cache: reuse an already loaded copy of the same, unchanged files.

    Returns:
        :class:`DepthEstimators`.
    """
    directory = Path(directory) if directory is not None else default_weights_directory()
    directory = directory.expanduser().resolve()
    if not cache:
        return DepthEstimators.load(directory)
    files = [directory / name for name in (CONFIG_FILE, *MODEL_FILES.values())]
    stamp = tuple(path.stat().st_mtime_ns if path.is_file() else -1 for path in files)
    return _load_cached(str(directory), stamp)
