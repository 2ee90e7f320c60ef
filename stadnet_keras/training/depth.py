"""Train the depth estimators f_n, f_l, f_r (:mod:`stadnet_keras.depth.estimators`): ``stadnet train-depth``.

Two sources of (skeleton, depth) pairs:

* ``--synthetic N``: ``N`` physically generated pairs from
  :func:`stadnet_keras.depth.synthetic.generate_depth_pairs` (seeded by ``--seed``);
* ``--pairs FILE.h5``: your own RGB-D recordings (e.g. Kinect), an HDF5 file with

  ====================  ============  ===================================================
  dataset               shape         meaning
  ====================  ============  ===================================================
  ``body``              ``(N,25,3)``  BODY_25 keypoints ``(x, y, confidence)`` in the
                                      1080-row reference frame (pixels scaled by
                                      ``1080 / H``), missing joints ``0, 0, 0``
  *or* ``x_n``          ``(N,97)``    precomputed augmented vectors (reference frame),
  ``x_l``, ``x_r``      ``(N,54)``    instead of ``body``; attribute ``layout``
                                      (``"paper"`` default) names the ``x_n`` layout
  ``neck_depth``        ``(N,)``      ground-truth depth (camera ``Z``) of the Neck, m
  ``left_hand_depth``   ``(N,)``      depth of the left / right hand centre, m
  ``right_hand_depth``  ``(N,)``
  ``group`` (optional)  ``(N,)``      recording / subject id: the split keeps groups
                                      together (frames of one video are correlated)
  ====================  ============  ===================================================

  A target that is NaN or ``<= 0`` is unknown and that row is left out for that
  estimator. With ``body``, rows where an estimator lacks its joints (see
  :mod:`stadnet_keras.depth.estimators`) are left out of its training too, because at
  inference those frames are filled in from neighbours instead of being estimated.

Rows are split at random (seeded) into train / validation / held-out test (80 / 10 /
10 % by default). Each model is trained with Adam on the MSE (m²) with early stopping
on the validation loss (best weights restored) and learning-rate halving on plateaus.

Outputs in ``--out``: ``neck.keras``, ``left_hand.keras``, ``right_hand.keras``,
``depth_estimators.json`` (settings read by :meth:`DepthEstimators.load`) and
``metrics.json`` (per estimator: held-out ``mse_m2``, ``rmse_cm``, ``mae_cm``, median
relative error, the RMSE of a constant-mean predictor, RMSE per 1 m depth bin, sizes,
epochs; plus the command, seed and settings). Files are written atomically; rerunning
the same command skips estimators already finished with the same settings, so an
interrupted run resumes (``--overwrite`` retrains).

Example:
    stadnet train-depth --synthetic 120000 --out weights/depth --seed 0
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

ESTIMATORS = ("neck", "left", "right")
TARGETS = {"neck": "neck_depth", "left": "left_hand_depth", "right": "right_hand_depth"}
INPUTS = {"neck": "x_n", "left": "x_l", "right": "x_r"}


# --------------------------------------------------------------------------- data
def _read_pairs_file(path: Path) -> dict:
    from stadnet_keras.data.hdf5 import open_hdf5, read_errors

    if not path.is_file():
        raise FileNotFoundError(f"{path}: pairs file not found. Received: {path}")
    out = {}
    with open_hdf5(path, what="pairs file") as handle:
        for key in ("body", "x_n", "x_l", "x_r", *TARGETS.values(), "group"):
            if key in handle:
                with read_errors(path, key, "every row"):
                    out[key] = handle[key][()]
        out["layout"] = str(handle.attrs.get("layout", "paper"))
    return out


def load_pairs(pairs, layout: str = "paper", source: str = "<pairs>") -> dict:
    """Pose vectors, targets and validity masks from a pairs file / dict (format in the module doc).

    Returns:
        dict with ``x_n``, ``x_l``, ``x_r`` float32, ``neck_depth``,
        ``left_hand_depth``, ``right_hand_depth`` float32 (NaN = unknown), ``valid``
        dict of masks, optional ``group``, and ``layout``.
    """
    from stadnet_keras.depth.estimators import pose_vectors

    if isinstance(pairs, (str, Path)):
        source = str(pairs)
        pairs = _read_pairs_file(Path(pairs))
    data = dict(pairs)
    for key in TARGETS.values():
        if key not in data:
            raise ValueError(f"{source}: missing dataset `{key}` (N,) metres. Received: keys {sorted(data)}")
    if "body" in data:
        body = np.asarray(data["body"], np.float32)
        if body.ndim != 3 or body.shape[1:] != (25, 3):
            raise ValueError(f"{source}: `body` must have shape (N, 25, 3). Received: shape {body.shape}")
        vectors = pose_vectors(body, layout=layout)  # x_n is computed here, in the requested layout
    elif all(key in data for key in INPUTS.values()):
        vectors = {key: np.asarray(data[key], np.float32) for key in INPUTS.values()}
        layout = str(data.get("layout", layout))
        n = vectors["x_n"].shape[0]
        vectors["valid"] = {key: np.ones(n, bool) for key in ESTIMATORS}
        expected = {"x_n": 97, "x_l": 54, "x_r": 54}
        for key, dim in expected.items():
            if vectors[key].ndim != 2 or vectors[key].shape != (n, dim):
                raise ValueError(f"{source}: `{key}` must have shape (N, {dim}). Received: {vectors[key].shape}")
    else:
        raise ValueError(
            f"{source}: expected `body` (N,25,3) or all of `x_n`, `x_l`, `x_r`. Received: keys {sorted(data)}"
        )
    n = vectors["x_n"].shape[0]
    out = {"layout": layout, "valid": {}}
    for estimator in ESTIMATORS:
        out[INPUTS[estimator]] = vectors[INPUTS[estimator]]
        target = np.asarray(data[TARGETS[estimator]], np.float32).reshape(-1)
        if target.shape[0] != n:
            raise ValueError(
                f"{source}: `{TARGETS[estimator]}` must have {n} rows like the poses. Received: {target.shape[0]}"
            )
        known = np.isfinite(target) & (target > 0)
        out[TARGETS[estimator]] = np.where(known, target, np.nan).astype(np.float32)
        finite_input = np.all(np.isfinite(out[INPUTS[estimator]]), axis=1)
        out["valid"][estimator] = vectors["valid"][estimator] & known & finite_input
    if "group" in data:
        group = np.asarray(data["group"]).reshape(-1)
        if group.shape[0] != n:
            raise ValueError(f"{source}: `group` must have {n} rows. Received: {group.shape[0]}")
        out["group"] = group
    return out


def split_rows(n: int, seed: int, validation_fraction: float, test_fraction: float, group=None) -> dict:
    """Seeded random split of ``n`` rows (or of groups of rows) -> ``{"train","valid","test"}`` masks."""
    if not (0 < validation_fraction < 1 and 0 < test_fraction < 1 and validation_fraction + test_fraction < 1):
        raise ValueError(
            "split_rows: fractions must be in (0, 1) and sum below 1. "
            f"Received: validation={validation_fraction}, test={test_fraction}"
        )
    rng = np.random.default_rng(seed)
    if group is None:
        units, inverse = np.arange(n), np.arange(n)
    else:
        units, inverse = np.unique(np.asarray(group).astype(str), return_inverse=True)
        units = np.arange(units.size)
    order = rng.permutation(units.size)
    n_test = max(1, int(round(test_fraction * units.size)))
    n_valid = max(1, int(round(validation_fraction * units.size)))
    role = np.zeros(units.size, np.int8)  # 0 train, 1 valid, 2 test
    role[order[:n_test]] = 2
    role[order[n_test:n_test + n_valid]] = 1
    row_role = role[inverse]
    return {"train": row_role == 0, "valid": row_role == 1, "test": row_role == 2}


# --------------------------------------------------------------------------- metrics
def regression_metrics(target: np.ndarray, prediction: np.ndarray, baseline: float) -> dict:
    """Held-out errors in the units the README reports (m², cm, relative)."""
    target = np.asarray(target, np.float64)
    prediction = np.asarray(prediction, np.float64)
    error = prediction - target
    mse = float(np.mean(error**2))
    by_depth = {}
    for low in range(int(np.floor(target.min())), int(np.ceil(target.max()))):
        selected = (target >= low) & (target < low + 1)
        if selected.sum() >= 10:
            by_depth[f"{low}-{low + 1} m"] = round(float(np.sqrt(np.mean(error[selected] ** 2)) * 100), 2)
    return {
        "mse_m2": mse,
        "rmse_cm": float(np.sqrt(mse) * 100),
        "mae_cm": float(np.mean(np.abs(error)) * 100),
        "median_abs_cm": float(np.median(np.abs(error)) * 100),
        "p95_abs_cm": float(np.percentile(np.abs(error), 95) * 100),
        "median_relative_error": float(np.median(np.abs(error) / target)),
        "constant_mean_rmse_cm": float(np.sqrt(np.mean((target - baseline) ** 2)) * 100),
        "rmse_cm_by_depth": by_depth,
    }


# --------------------------------------------------------------------------- training
def _time_limit_callback(seconds):
    import keras

    class TimeLimit(keras.callbacks.Callback):
        """Stop after the epoch during which ``seconds`` have elapsed."""

        def on_train_begin(self, logs=None):
            self.start = time.monotonic()
            self.stopped = False

        def on_epoch_end(self, epoch, logs=None):
            if time.monotonic() - self.start > seconds:
                self.stopped = True
                self.model.stop_training = True

    return TimeLimit()


def _best_weights_callback():
    import keras

    class BestWeights(keras.callbacks.Callback):
        """Keep the weights of the best validation epoch (restored at the end whatever stopped training)."""

        def on_train_begin(self, logs=None):
            self.best, self.best_epoch, self.weights = np.inf, -1, None

        def on_epoch_end(self, epoch, logs=None):
            value = (logs or {}).get("val_loss", np.inf)
            if value < self.best:
                self.best, self.best_epoch = float(value), epoch
                self.weights = self.model.get_weights()

        def on_train_end(self, logs=None):
            if self.weights is not None:
                self.model.set_weights(self.weights)

    return BestWeights()


def _fit_one(name, x, y, masks, settings, seed, verbose):
    import keras

    from stadnet_keras.depth.estimators import build_depth_estimator

    keras.utils.set_random_seed(seed)
    train, valid = masks["train"], masks["valid"]
    mean = x[train].mean(axis=0)
    std = x[train].std(axis=0)
    model = build_depth_estimator(
        x.shape[1], mean, std,
        hidden_units=settings["hidden_units"], dropout=settings["dropout"],
        output_bias=float(np.mean(y[train])), name=f"depth_{name}",
    )
    model.compile(optimizer=keras.optimizers.Adam(settings["learning_rate"]), loss="mse")
    best = _best_weights_callback()
    callbacks = [
        best,
        keras.callbacks.EarlyStopping(monitor="val_loss", patience=settings["patience"]),
        keras.callbacks.ReduceLROnPlateau(
            monitor="val_loss", factor=0.5, patience=max(1, settings["patience"] // 3), min_lr=1e-5
        ),
    ]
    if settings.get("max_seconds"):
        callbacks.append(_time_limit_callback(settings["max_seconds"]))
    start = time.monotonic()
    history = model.fit(
        x[train], y[train],
        validation_data=(x[valid], y[valid]),
        epochs=settings["epochs"], batch_size=settings["batch_size"],
        shuffle=True, callbacks=callbacks, verbose=verbose,
    )
    return model, {
        "epochs_run": len(history.history.get("loss", [])),
        "best_epoch": int(best.best_epoch) + 1,
        "best_val_mse_m2": float(best.best),
        "train_seconds": round(time.monotonic() - start, 1),
    }


def _settings_fingerprint(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def train_depth_estimators(
    out_dir,
    pairs=None,
    synthetic: int | None = None,
    seed: int = 0,
    epochs: int = 60,
    batch_size: int = 256,
    hidden_units=None,
    dropout: float = 0.0,
    learning_rate: float = 1e-3,
    patience: int = 6,
    validation_fraction: float = 0.1,
    test_fraction: float = 0.1,
    layout: str = "paper",
    max_minutes: float | None = None,
    overwrite: bool = False,
    verbose: int = 2,
    command: str | None = None,
) -> dict:
    """Train f_n, f_l, f_r and write them with ``metrics.json`` into ``out_dir``.

    Args:
        out_dir: output directory (created).
        pairs: HDF5 pairs file (format in the module docstring) or a dict of arrays.
        synthetic: number of generated pairs instead of ``pairs``.
        seed: seed of the generator, the split and the weight initialisation.
        epochs: maximum epochs per estimator (early stopping usually ends sooner).
        batch_size: mini-batch size.
        hidden_units: 8 hidden widths (default
            :data:`~stadnet_keras.depth.estimators.DEFAULT_HIDDEN_UNITS`).
        dropout: dropout after each hidden layer.
        learning_rate: initial Adam learning rate.
        patience: early-stopping patience in epochs (learning-rate halving after a third).
        validation_fraction: share of rows (or groups) for early stopping.
        test_fraction: share held out for the reported errors.
        layout: 97-d layout of ``x_n`` when computed from ``body``.
        max_minutes: optional wall-clock budget per estimator (stops after the epoch
            that crosses it; the best weights so far are kept).
        overwrite: retrain estimators already finished in ``out_dir``.
        verbose: Keras ``fit`` verbosity (2: one line per epoch).
        command: the command line to record (default: a Python-call description).

    Returns:
        The ``metrics.json`` document.
    """
    from stadnet_keras.depth.estimators import (
        CONFIG_FILE, DEFAULT_HIDDEN_UNITS, MODEL_FILES, DepthEstimators, _atomic_save_model,
        _version,
    )
    import keras

    from stadnet_keras.io import atomic_write_json

    if (pairs is None) == (synthetic is None):
        raise ValueError(
            "train_depth_estimators: give exactly one of `pairs` and `synthetic`. "
            f"Received: pairs={pairs!r}, synthetic={synthetic!r}"
        )
    if int(epochs) < 1 or int(batch_size) < 1 or int(patience) < 1:
        raise ValueError(
            "train_depth_estimators: `epochs`, `batch_size` and `patience` must be >= 1. "
            f"Received: epochs={epochs}, batch_size={batch_size}, patience={patience}"
        )
    hidden_units = tuple(int(u) for u in (hidden_units or DEFAULT_HIDDEN_UNITS))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()

    if synthetic is not None:
        from stadnet_keras.depth.synthetic import generate_depth_pairs

        if int(synthetic) < 100:
            raise ValueError(f"train_depth_estimators: `synthetic` needs >= 100 pairs. Received: {synthetic}")
        source = {"kind": "synthetic", "n": int(synthetic), "seed": int(seed)}
        raw = generate_depth_pairs(int(synthetic), seed=seed)
        data = load_pairs({key: raw[key] for key in ("body", *TARGETS.values())}, layout=layout, source="synthetic")
    else:
        source = {"kind": "pairs", "path": str(pairs) if isinstance(pairs, (str, Path)) else "<dict>"}
        data = load_pairs(pairs, layout=layout)
    layout = data["layout"]
    n = data["x_n"].shape[0]
    split = split_rows(n, seed, validation_fraction, test_fraction, data.get("group"))

    settings = {
        "source": source, "seed": int(seed), "epochs": int(epochs), "batch_size": int(batch_size),
        "hidden_units": list(hidden_units), "dropout": float(dropout), "learning_rate": float(learning_rate),
        "patience": int(patience), "validation_fraction": float(validation_fraction),
        "test_fraction": float(test_fraction), "layout": layout,
        "max_seconds": None if max_minutes is None else float(max_minutes) * 60.0,
    }
    fingerprint = _settings_fingerprint(settings)
    metrics_path = out_dir / "metrics.json"
    previous = {}
    if metrics_path.is_file() and not overwrite:
        try:
            previous = json.loads(metrics_path.read_text())
        except json.JSONDecodeError:
            previous = {}
        if previous.get("fingerprint") != fingerprint:
            previous = {}

    document = {
        "command": command or f"train_depth_estimators(out_dir={str(out_dir)!r}, ...)",
        "seed": int(seed), "settings": settings, "fingerprint": fingerprint, "version": _version(),
        "keras_version": keras.__version__, "rows": int(n),
        "split_rows": {key: int(mask.sum()) for key, mask in split.items()},
        "estimators": dict(previous.get("estimators", {})),
        "units": {"mse_m2": "m^2", "rmse_cm": "cm", "median_relative_error": "fraction of the true depth"},
    }
    neck_target = data[TARGETS["neck"]]
    default_depth = float(np.nanmedian(neck_target[split["train"] & data["valid"]["neck"]]))
    document["default_depth"] = default_depth
    models = {}
    for index, estimator in enumerate(ESTIMATORS):
        path = out_dir / MODEL_FILES[estimator]
        if estimator in document["estimators"] and path.is_file():
            models[estimator] = keras.saving.load_model(path, compile=False)
            if verbose:
                logger.info(f"{estimator} already trained in {out_dir}; skipping (use --overwrite)")
            continue
        x = data[INPUTS[estimator]]
        y = data[TARGETS[estimator]]
        valid = data["valid"][estimator]
        masks = {key: mask & valid for key, mask in split.items()}
        for key, mask in masks.items():
            if mask.sum() < 1:
                raise ValueError(
                    f"{source}: no usable rows for the {estimator} estimator in the {key} split. "
                    f"Received: {int(valid.sum())} usable rows of {n}"
                )
        if verbose:
            logger.info(f"{estimator} estimator on {int(masks['train'].sum())} rows "
                        f"(validation {int(masks['valid'].sum())}, test {int(masks['test'].sum())})")
        model, fit_info = _fit_one(estimator, x, y, masks, settings, seed + index, verbose)
        prediction = np.asarray(model.predict(x[masks["test"]], batch_size=4096, verbose=0)).reshape(-1)
        result = regression_metrics(y[masks["test"]], prediction, baseline=float(np.mean(y[masks["train"]])))
        result.update(fit_info)
        result.update({key: int(mask.sum()) for key, mask in (("n_train", masks["train"]),
                                                                 ("n_valid", masks["valid"]),
                                                                 ("n_test", masks["test"]))})
        result["parameters"] = int(model.count_params())
        _atomic_save_model(model, path)
        models[estimator] = model
        document["estimators"][estimator] = result
        document["elapsed_seconds"] = round(time.monotonic() - started, 1)
        atomic_write_json(metrics_path, document, sort_keys=True)
        if verbose:
            logger.info(f"{estimator}: held-out RMSE {result['rmse_cm']:.1f} cm "
                        f"(constant-mean predictor {result['constant_mean_rmse_cm']:.1f} cm), "
                        f"MSE {result['mse_m2']:.2e} m^2")
    bundle = DepthEstimators(models["neck"], models["left"], models["right"], layout=layout,
                             default_depth=default_depth)
    config = dict(bundle.get_config(), files=MODEL_FILES, version=_version(), trained_by=document["command"])
    atomic_write_json(out_dir / CONFIG_FILE, config, sort_keys=True)
    document["elapsed_seconds"] = round(time.monotonic() - started, 1)
    atomic_write_json(metrics_path, document, sort_keys=True)
    return document
