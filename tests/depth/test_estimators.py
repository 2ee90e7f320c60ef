"""Depth estimators: the Keras builder, the bundle and the shipped weights (training: tests/training/test_depth.py).

Bounds on the shipped weights (trained on physically generated pairs, see
weights/depth/README.md) and why:

* Neck, fresh poses (new seed), 1.0-4.5 m: RMSE < 30 cm and median relative error
  < 8 %. The generator varies segment lengths by about +/-10 % (1 sd), each loading 0.7 on
  a shared size factor, so a 2D skeleton cannot tell a small near person from a large far
  one better than about 7 % (1 sd) of the distance: ~0.19 m at the 2.75 m mean depth;
  torso yaw and pixel noise add to it. The held-out RMSE of the shipped model is 22.5 cm;
  30 cm leaves room for the sampling error of 3000 poses without accepting a broken
  model. A constant predictor (the mean depth) has RMSE ~101 cm (sd of U(1, 4.5)), so
  we also require RMSE < 0.35 x that.
* Hands: RMSE < 36 cm (held-out 26.8 / 27.1 cm); the hand's offset in depth from the body is
  only weakly visible in 2D (forearm foreshortening is sign-ambiguous).
* Monotonicity: the same pose placed at 1.5, 2.5, 3.5 m must give strictly increasing
  depths, each within 25 % of the truth.
"""

from pathlib import Path

import numpy as np
import pytest

keras = pytest.importorskip("keras")

from stadnet_keras.depth import estimators as estimators_module  # noqa: E402
from stadnet_keras.depth.estimators import (  # noqa: E402
    CONFIG_FILE,
    MODEL_FILES,
    DepthEstimators,
    build_depth_estimator,
    default_weights_directory,
    fill_from_nearest,
    load_depth_estimators,
    pose_vectors,
    valid_frames,
)
from stadnet_keras.depth.synthetic import build_pose, generate_depth_pairs, place_pose, project_upper_body  # noqa: E402
from stadnet_keras.pose.keypoints import L_WRIST, NECK, NOSE, R_SHOULDER, R_WRIST  # noqa: E402

TINY = (4,) * 8
PROJECT_ROOT = Path(__file__).resolve().parents[2]
SHIPPED = PROJECT_ROOT / "weights" / "depth"


def tiny_estimators(seed=0, default_depth=2.5):
    keras.utils.set_random_seed(seed)
    rng = np.random.default_rng(seed)
    models = []
    for dim, bias in ((97, 2.5), (54, 2.2), (54, 2.3)):
        mean, std = rng.normal(size=dim) * 50, rng.uniform(10, 100, dim)
        models.append(build_depth_estimator(dim, mean, std, hidden_units=TINY, output_bias=bias))
    return DepthEstimators(*models, layout="paper", default_depth=default_depth)


class CountingModel:
    """Wraps a model and records the batch size of every call, however it is called."""

    def __init__(self, model):
        self.model = model
        self.calls = []

    def __call__(self, x, training=False):
        self.calls.append(int(np.shape(x)[0]))
        return self.model(x, training=training)

    def predict_on_batch(self, x):
        self.calls.append(int(np.shape(x)[0]))
        return self.model.predict_on_batch(x)

    def predict(self, x, **kwargs):
        self.calls.append(int(np.shape(x)[0]))
        return self.model.predict(x, **kwargs)


# --------------------------------------------------------------------------- builder
def test_builder_structure_and_standardisation():
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=97), rng.uniform(0.5, 2.0, 97)
    model = build_depth_estimator(97, mean, std, hidden_units=(16,) * 8, dropout=0.1, name="f_n")
    assert model.name == "f_n"
    dense = [layer for layer in model.layers if isinstance(layer, keras.layers.Dense)]
    assert [layer.name for layer in dense] == [f"dense_{k}" for k in range(1, 9)] + ["depth"]
    assert len(dense) == 9 and dense[-1].units == 1 and dense[-1].activation is keras.activations.linear
    x = rng.normal(size=(5, 97)).astype("float32") * 3
    normalised = keras.Model(model.input, model.get_layer("input_normalization").output)(x)
    np.testing.assert_allclose(keras.ops.convert_to_numpy(normalised), (x - mean) / std, rtol=1e-5, atol=1e-5)
    assert model(x).shape == (5, 1)


def test_builder_constant_features_and_bad_args():
    std = np.ones(54)
    std[3] = 0.0  # constant feature: must not blow up
    model = build_depth_estimator(54, np.zeros(54), std, hidden_units=TINY)
    x = np.full((2, 54), 7.0, "float32")
    assert np.all(np.isfinite(keras.ops.convert_to_numpy(model(x))))
    with pytest.raises(ValueError, match="Received"):
        build_depth_estimator(54, np.zeros(53), np.ones(54))
    with pytest.raises(ValueError, match="Received"):
        build_depth_estimator(54, hidden_units=(4, 0))
    with pytest.raises(ValueError, match="Received"):
        build_depth_estimator(54, dropout=1.0)


def test_output_bias_sets_initial_scale():
    model = build_depth_estimator(54, hidden_units=TINY, output_bias=3.0)
    assert float(model.get_layer("depth").bias.numpy()[0]) == pytest.approx(3.0)


def test_keras_round_trip_identical(tmp_path):
    rng = np.random.default_rng(1)
    model = build_depth_estimator(97, rng.normal(size=97), rng.uniform(1, 2, 97), hidden_units=TINY)
    model.compile(optimizer="adam", loss="mse")
    x = rng.normal(size=(64, 97)).astype("float32")
    model.fit(x, rng.uniform(1, 4, 64), epochs=1, verbose=0)  # a few steps so weights are not initial
    path = tmp_path / "f.keras"
    estimators_module._atomic_save_model(model, path)
    loaded = keras.saving.load_model(path)
    np.testing.assert_array_equal(keras.ops.convert_to_numpy(loaded(x)), keras.ops.convert_to_numpy(model(x)))
    assert oct(path.stat().st_mode & 0o777) == oct(0o644)


# --------------------------------------------------------------------------- fallback rules
def test_fill_from_nearest_hand_worked():
    values = np.array([10.0, 1.0, 2.0, 30.0, 40.0, 5.0, 60.0])
    valid = np.array([False, True, True, False, False, True, False])
    # frame 0 -> 1; frame 3 -> 2 (distance 1 vs 2); frame 4 -> 5; frame 6 -> 5
    np.testing.assert_array_equal(fill_from_nearest(values, valid), [1.0, 1.0, 2.0, 2.0, 5.0, 5.0, 5.0])
    # tie (frame 1 between 0 and 2) takes the earlier frame
    np.testing.assert_array_equal(fill_from_nearest(np.array([1.0, 9.0, 3.0]), np.array([True, False, True])), [1, 1, 3])
    assert fill_from_nearest(values, np.zeros(7, bool)) is None


def test_valid_frames_rule():
    present = np.ones((4, 8), bool)
    present[1, 0] = False  # Neck missing -> nothing valid
    present[2, [1, 2]] = False  # Nose and RShoulder missing -> neck invalid (1 of 3), right invalid
    present[3, 7] = False  # LWrist missing -> left invalid only
    valid = valid_frames(present)
    np.testing.assert_array_equal(valid["neck"], [True, False, False, True])
    np.testing.assert_array_equal(valid["right"], [True, False, False, True])
    np.testing.assert_array_equal(valid["left"], [True, False, True, False])


# --------------------------------------------------------------------------- the bundle
def _sequence(frames=40, seed=4):
    pairs = generate_depth_pairs(frames, seed=seed, missing_prob=0.0, distance_range=(2.0, 3.0))
    body = pairs["body"].copy()
    body[:, :8, 2] = np.maximum(body[:, :8, 2], 0.5)
    present = body[:, :8, 2] > 0
    body[:, :8][~present] = 0
    return body


def test_predict_one_batched_call_per_model():
    bundle = tiny_estimators()
    body = _sequence(40)
    for key in ("neck", "left", "right"):
        setattr(bundle, key, CountingModel(getattr(bundle, key)))
    out = bundle.predict(body)
    for key in ("neck", "left", "right"):
        # one call per model, rows padded to the next power of two (bounded retracing)
        assert getattr(bundle, key).calls == [64], key
        assert out[key].shape == (40,) and out[key].dtype == np.float32


def test_predict_matches_direct_model_outputs_on_valid_frames():
    bundle = tiny_estimators()
    body = _sequence(12)
    vectors = pose_vectors(body)
    out = bundle.predict(body, return_valid=True)
    for key, x in (("neck", vectors["x_n"]), ("left", vectors["x_l"]), ("right", vectors["x_r"])):
        direct = np.clip(keras.ops.convert_to_numpy(bundle.models[key](x)).reshape(-1), 0.5, 8.0)
        valid = out[f"{key}_valid"]
        assert valid.any()
        np.testing.assert_allclose(out[key][valid], direct[valid], rtol=1e-6)


def test_missing_joints_fall_back_and_stay_finite():
    bundle = tiny_estimators(default_depth=2.75)
    body = _sequence(10)
    body[3, R_WRIST] = 0.0  # right hand invalid at frame 3 -> nearest valid right estimate
    body[7, NECK] = 0.0  # everything invalid at frame 7
    out = bundle.predict(body, return_valid=True)
    reference = bundle.predict(np.delete(body, [3, 7], axis=0))
    assert not out["right_valid"][3] and out["left_valid"][3]
    assert out["right"][3] == out["right"][2]  # tie between 2 and 4 -> the earlier frame
    for key in ("neck", "left", "right"):
        assert out[key][7] == out[key][6]
        assert np.all(np.isfinite(out[key]))
    np.testing.assert_allclose(np.delete(out["neck"], [3, 7]), reference["neck"], rtol=1e-6)

    # hands never valid -> the neck depth of each frame
    no_wrists = body.copy()
    no_wrists[:, [R_WRIST, L_WRIST]] = 0.0
    out = bundle.predict(no_wrists)
    np.testing.assert_array_equal(out["left"], out["neck"])
    np.testing.assert_array_equal(out["right"], out["neck"])

    # nothing detected at all -> default depth, no NaN
    out = bundle.predict(np.zeros((5, 25, 3), np.float32))
    for key in ("neck", "left", "right"):
        np.testing.assert_array_equal(out[key], np.full(5, 2.75, np.float32))

    # neck never valid but hands are -> mean of the hand estimates
    no_head = body.copy()
    no_head[:, [NOSE, R_SHOULDER]] = 0.0  # only LShoulder left of the three -> neck invalid; right invalid too
    out = bundle.predict(no_head, return_valid=True)
    assert not out["neck_valid"].any() and out["left_valid"].any()
    np.testing.assert_allclose(out["neck"], (out["left"] + out["right"]) / 2, rtol=1e-6)


def test_predict_empty_and_bad_input():
    bundle = tiny_estimators()
    out = bundle.predict(np.zeros((0, 25, 3), np.float32))
    assert all(out[key].shape == (0,) for key in ("neck", "left", "right"))
    with pytest.raises(ValueError, match="Received"):
        bundle.predict(np.zeros((3, 18, 3)))
    bad = _sequence(3)
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="frame 1"):
        bundle.predict(bad)
    with pytest.raises(ValueError, match="Received"):
        DepthEstimators(None, None, None, layout="other")


def test_bundle_save_load_round_trip(tmp_path, monkeypatch):
    bundle = tiny_estimators(seed=3, default_depth=3.1)
    bundle.save(tmp_path / "d")
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == sorted([CONFIG_FILE, *MODEL_FILES.values()])
    loaded = DepthEstimators.load(tmp_path / "d")
    assert loaded.get_config() == bundle.get_config()
    body = _sequence(8)
    first, second = bundle.predict(body), loaded.predict(body)
    for key in first:
        np.testing.assert_array_equal(first[key], second[key])
    # load_depth_estimators: explicit folder, cache, and the STADNET_WEIGHTS override
    assert load_depth_estimators(tmp_path / "d") is load_depth_estimators(tmp_path / "d")
    monkeypatch.setenv("STADNET_WEIGHTS", str(tmp_path))
    (tmp_path / "depth").mkdir()
    assert default_weights_directory() == tmp_path / "depth"
    monkeypatch.setenv("STADNET_WEIGHTS", str(tmp_path / "d"))
    assert default_weights_directory() == tmp_path / "d"
    np.testing.assert_array_equal(load_depth_estimators().predict(body)["neck"], first["neck"])
    monkeypatch.delenv("STADNET_WEIGHTS")
    assert default_weights_directory() == SHIPPED
    with pytest.raises(FileNotFoundError, match="train-depth"):
        DepthEstimators.load(tmp_path / "depth")


# --------------------------------------------------------------------------- shipped weights
@pytest.fixture(scope="module")
def shipped():
    if not (SHIPPED / CONFIG_FILE).is_file():
        pytest.fail(f"shipped depth weights missing in {SHIPPED}")
    return load_depth_estimators(SHIPPED)


def test_shipped_weights_small():
    total = sum(path.stat().st_size for path in SHIPPED.iterdir() if path.is_file())
    assert total < 2 * 1024 * 1024


def test_shipped_estimators_recover_depth_on_fresh_poses(shipped):
    pairs = generate_depth_pairs(3000, seed=20240601)  # a seed not used for training
    vectors = pose_vectors(pairs["body"], layout=shipped.layout)
    raw = shipped.predict_vectors(vectors["x_n"], vectors["x_l"], vectors["x_r"])
    for key, target_name, bound in (("neck", "neck_depth", 0.30), ("left", "left_hand_depth", 0.36),
                                    ("right", "right_hand_depth", 0.36)):
        valid = vectors["valid"][key]
        target = pairs[target_name][valid].astype(np.float64)
        error = raw[key][valid] - target
        rmse = float(np.sqrt(np.mean(error**2)))
        constant = float(np.sqrt(np.mean((target - target.mean()) ** 2)))
        assert rmse < bound, f"{key}: RMSE {rmse:.3f} m"
        assert rmse < 0.35 * constant, f"{key}: RMSE {rmse:.3f} m vs constant {constant:.3f} m"
        if key == "neck":
            assert np.median(np.abs(error) / target) < 0.08


@pytest.mark.parametrize(
    "arms",
    [
        ((5, 10, 10, 0), (5, 10, 10, 0)),  # arms down
        ((160, 10, 20, 0), (100, 0, 30, 0)),  # arms raised
        ((40, 90, 130, 0), (30, 80, 140, 0)),  # hands near the face
        ((80, 135, 40, 0), (70, 130, 50, 0)),  # arms crossing the body
    ],
)
def test_shipped_depth_grows_with_distance(shipped, arms):
    pose = build_pose(right_arm=arms[0], left_arm=arms[1], torso=(15.0, 5.0, 0.0))
    distances = np.array([1.5, 2.5, 3.5])
    points = place_pose(np.broadcast_to(pose["points"], (3, 8, 3)), distances)
    body = project_upper_body(points)
    out = shipped.predict(body, return_valid=True)
    assert out["neck_valid"].all()
    neck = out["neck"]
    assert np.all(np.diff(neck) > 0), neck
    np.testing.assert_allclose(neck, distances, rtol=0.25)
    for side in ("left", "right"):
        if out[f"{side}_valid"].all():
            assert np.all(np.diff(out[side]) > 0), (side, out[side])


def test_shipped_missing_joints_no_nan(shipped):
    body = project_upper_body(place_pose(np.broadcast_to(build_pose()["points"], (6, 8, 3)), np.linspace(1.2, 4.2, 6)))
    body[1, [R_WRIST, L_WRIST]] = 0
    body[2, NECK] = 0
    body[4, :8] = 0
    out = shipped.predict(body)
    for key in ("neck", "left", "right"):
        assert np.all(np.isfinite(out[key])) and np.all(out[key] > 0)
