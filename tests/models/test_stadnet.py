"""StaDNet full model and head (docs/architecture.md#stadnet): names, shapes, masks, weight transfer, saving."""

import inspect
import json
import zipfile

import keras
import numpy as np
import pytest

from stadnet_keras.models import (
    FrameDistributed,
    FrameMask,
    FramePresence,
    PoseNormalization,
    StaDNet,
    StaDNetHead,
    build_stadnet,
    build_stadnet_head,
    load_weights_by_name,
    replace_classifier,
)
from stadnet_keras import parameters
from stadnet_keras.config import ModelConfig
from stadnet_keras.data.embed import embed_frames
from tests.keras_helpers import (
    TINY_EMBEDDING_DIM,
    TINY_IMAGE_SIZE,
    TINY_NUM_STATIC,
    assert_config_round_trip,
    assert_outputs_equal,
    assert_save_load_round_trip,
    predict,
    random_videos,
    tiny_static_detector,
    tiny_stadnet_kwargs,
)

STEPS = 4
POSE_MEAN = np.linspace(-1.0, 1.0, 129).astype("float32")
POSE_STD = np.linspace(0.5, 2.0, 129).astype("float32")
HEAD_LAYERS_WITH_WEIGHTS = [
    "pose_normalization", "pose_fc", "fusion_fc", "fusion_norm", "rnn_1", "rnn_2", "dynamic_fc", "dynamic_gesture",
]


@pytest.fixture(scope="module")
def detector():
    keras.utils.set_random_seed(2)
    return tiny_static_detector()


def full_model(detector, **overrides):
    arguments = tiny_stadnet_kwargs(use_mask=True, pose_mean=POSE_MEAN, pose_std=POSE_STD)
    arguments.update(overrides)
    return build_stadnet(static_detector=detector, **arguments)


def head_model(**overrides):
    arguments = tiny_stadnet_kwargs(use_mask=True, pose_mean=POSE_MEAN, pose_std=POSE_STD)
    arguments.update(overrides)
    return build_stadnet_head(embedding_dim=TINY_EMBEDDING_DIM, **arguments)


def randomise(model, seed):
    """Gives every trainable weight and the batch-norm statistics new random values."""
    rng = np.random.default_rng(seed)
    for layer in model.layers:
        if layer.name in ("static_detector", "pose_normalization"):
            continue
        layer.set_weights([rng.normal(0.0, 0.3, weight.shape).astype("float32") for weight in layer.get_weights()])
    norm = model.get_layer("fusion_norm")
    gamma, beta, mean, variance = norm.get_weights()
    norm.set_weights([gamma, beta, mean, np.abs(variance) + 0.5])


def head_inputs(batch, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "left_embedding": np.abs(rng.normal(size=(batch, STEPS, TINY_EMBEDDING_DIM))).astype("float32"),
        "right_embedding": np.abs(rng.normal(size=(batch, STEPS, TINY_EMBEDDING_DIM))).astype("float32"),
        "pose": rng.normal(size=(batch, STEPS, 129)).astype("float32"),
    }


# ------------------------------------------------------------------------- custom layers


def test_pose_normalization_hand_worked():
    layer = PoseNormalization(mean=[1.0, 2.0, 3.0], std=[2.0, 4.0, 0.0])
    outputs = keras.ops.convert_to_numpy(layer(np.array([[[3.0, 6.0, 5.0], [1.0, 2.0, 3.0]]], "float32")))
    # (3-1)/2, (6-2)/4, constant feature (std 0 -> 1): 5-3
    np.testing.assert_allclose(outputs, [[[1.0, 1.0, 2.0], [0.0, 0.0, 0.0]]])
    identity = PoseNormalization()
    values = np.random.default_rng(0).normal(size=(2, 3, 5)).astype("float32")
    np.testing.assert_array_equal(keras.ops.convert_to_numpy(identity(values)), values)
    assert [weight.trainable for weight in layer.weights] == [False, False]
    rebuilt = assert_config_round_trip(layer)
    np.testing.assert_allclose(keras.ops.convert_to_numpy(rebuilt(values[..., :3])), keras.ops.convert_to_numpy(layer(values[..., :3])))
    with pytest.raises(ValueError, match="Received"):
        PoseNormalization(mean=[0.0, 1.0])(np.zeros((1, 2, 3), "float32"))


def test_frame_presence_and_mask_hand_worked():
    images = np.zeros((1, 3, 2, 2, 3), "float32")
    images[0, 1, 1, 0, 2] = 0.5
    pose = np.zeros((1, 3, 4), "float32")
    pose[0, 2, 3] = -1.0
    presence = keras.ops.convert_to_numpy(FramePresence()(images))
    np.testing.assert_array_equal(presence, [[[0.0], [1.0], [0.0]]])
    mask = keras.ops.convert_to_numpy(FrameMask()([pose, images, np.zeros_like(images)]))
    np.testing.assert_array_equal(mask, [[False, True, True]])
    assert_config_round_trip(FramePresence(name="p"))
    assert_config_round_trip(FrameMask(name="m"))


def test_frame_distributed_equals_per_frame_application():
    frame = keras.Input((3,))
    inner = keras.Model(frame, {"a": keras.layers.Dense(2)(frame), "b": keras.layers.Dense(1)(frame)})
    wrapper = FrameDistributed(inner)
    values = np.random.default_rng(1).normal(size=(2, 5, 3)).astype("float32")
    outputs = keras.tree.map_structure(keras.ops.convert_to_numpy, wrapper(values))
    for time_index in range(5):
        expected = keras.tree.map_structure(keras.ops.convert_to_numpy, inner(values[:, time_index]))
        np.testing.assert_allclose(outputs["a"][:, time_index], expected["a"], atol=1e-6)
        np.testing.assert_allclose(outputs["b"][:, time_index], expected["b"], atol=1e-6)
    rebuilt = assert_config_round_trip(wrapper)
    assert isinstance(rebuilt, FrameDistributed)


# ------------------------------------------------------------------------- full model


def test_full_model_names_shapes_and_static_outputs(detector):
    model = full_model(detector)
    assert sorted(model.input) == ["left_hand", "pose", "right_hand"]
    assert model.input["left_hand"].shape == (None, STEPS, TINY_IMAGE_SIZE, TINY_IMAGE_SIZE, 3)
    for name in ("static_detector", "left_presence", "right_presence", "left_embedding", "right_embedding",
                 "frame_mask", "pose_normalization", "pose_fc", "fusion", "fusion_fc", "fusion_dropout",
                 "fusion_norm", "rnn_1", "rnn_2", "dynamic_fc", "dynamic_dropout", "dynamic_gesture"):
        model.get_layer(name)
    assert isinstance(model.get_layer("pose_fc"), keras.layers.TimeDistributed)
    assert isinstance(model.get_layer("rnn_1"), keras.layers.LSTM)
    assert model.get_layer("fusion_dropout").rate == 0.85
    assert model.get_layer("rnn_1").return_sequences and not model.get_layer("rnn_2").return_sequences

    inputs = random_videos(2, STEPS, absent=[(0, 1, "left"), (1, 3, "pad")])
    outputs = predict(model, inputs)
    assert set(outputs) == {"dynamic_gesture", "static_left", "static_right"}
    assert outputs["dynamic_gesture"].shape == (2, 5)
    assert outputs["static_left"].shape == (2, STEPS, TINY_NUM_STATIC)
    np.testing.assert_allclose(outputs["dynamic_gesture"].sum(-1), 1.0, rtol=1e-5)
    # Static outputs = the detector on each frame; zero where the crop is all zero.
    for side in ("left", "right"):
        frames = inputs[f"{side}_hand"].reshape(-1, TINY_IMAGE_SIZE, TINY_IMAGE_SIZE, 3)
        expected = predict(detector, frames)["static_gesture"].reshape(2, STEPS, -1)
        absent = ~frames.reshape(2, STEPS, -1).any(-1)
        expected[absent] = 0.0
        np.testing.assert_allclose(outputs[f"static_{side}"], expected, atol=1e-5)
    assert not outputs["static_left"][0, 1].any() and outputs["static_right"][0, 1].any()


def test_head_weights_load_into_full_model(detector):
    """Same dynamic predictions when the head gets the embeddings of the full model's images."""
    full = full_model(detector, use_mask=True)
    head = head_model(use_mask=True)
    randomise(head, seed=3)
    report = load_weights_by_name(full, head)
    assert report["copied"] == HEAD_LAYERS_WITH_WEIGHTS
    assert report["missing"] == [] and report["mismatched"] == {}
    assert report["not_loaded"] == ["static_detector"]

    inputs = random_videos(2, STEPS, seed=4, absent=[(0, 0, "left"), (0, 2, "right"), (1, 0, "pad"), (1, 3, "pad")])
    head_feed = {"pose": inputs["pose"]}
    for side in ("left", "right"):
        frames = inputs[f"{side}_hand"].reshape(-1, TINY_IMAGE_SIZE, TINY_IMAGE_SIZE, 3)
        embeddings, _ = embed_frames(detector, frames, batch_size=3)
        head_feed[f"{side}_embedding"] = embeddings.reshape(2, STEPS, -1)
    assert not head_feed["left_embedding"][0, 0].any() and head_feed["left_embedding"][0, 1].any()
    expected = predict(head, head_feed)
    actual = predict(full, inputs)["dynamic_gesture"]
    np.testing.assert_allclose(actual, expected, atol=1e-5)
    assert np.abs(expected[0] - expected[1]).max() > 1e-3  # the comparison is not trivial


@pytest.mark.slow
def test_full_model_save_load_round_trip(detector):
    # Loading rebuilds the model from its config (FrameDistributed -> StaticDetector), so
    # this is also the full model's get_config / from_config round trip (configs compared).
    model = full_model(detector, cell="gru")
    randomise(model, seed=5)
    inputs = random_videos(1, STEPS, seed=6, absent=[(0, 3, "pad")])
    reloaded = assert_save_load_round_trip(model, inputs)
    assert isinstance(reloaded.get_layer("rnn_1"), keras.layers.GRU)
    assert reloaded.get_layer("static_detector").layer.class_names is None


@pytest.mark.slow
def test_a_full_model_saved_before_crop_size_had_its_name_still_loads(detector, tmp_path):
    """``.keras`` files written before the rename hold ``image_size`` (StaDNet) and ``input_size``
    (its detector); the same file with those keys loads and predicts the same."""
    model = full_model(detector, sequence_length=2)
    randomise(model, seed=8)
    model.save(tmp_path / "new.keras")
    old = tmp_path / "old.keras"
    with zipfile.ZipFile(tmp_path / "new.keras") as source, zipfile.ZipFile(old, "w") as target:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "config.json":
                document = json.loads(data)
                outer = document["config"]
                outer["image_size"] = outer.pop("crop_size")
                inner = outer["static_detector"]["config"]
                inner["input_size"] = inner.pop("crop_size")
                data = json.dumps(document).encode()
            target.writestr(item, data)
    reloaded = keras.saving.load_model(old, safe_mode=True)
    assert isinstance(reloaded, StaDNet) and reloaded.crop_size == reloaded.static_detector.crop_size == TINY_IMAGE_SIZE
    assert reloaded.image_size == reloaded.static_detector.input_size == TINY_IMAGE_SIZE  # the old attribute names
    assert "crop_size" in reloaded.get_config() and "image_size" not in reloaded.get_config()
    inputs = random_videos(1, 2, seed=9)
    assert_outputs_equal(predict(model, inputs), predict(reloaded, inputs))


def test_head_and_full_model_defaults_are_the_configs(detector):
    """One source of defaults: ``stadnet_keras.parameters``, read by both constructors and ``ModelConfig``."""
    defaults = ModelConfig()
    for cls in (StaDNetHead, StaDNet):
        signature = inspect.signature(cls.__init__).parameters
        for name in ("sequence_length", "embedding_dim", "pose_dim", "pose_units", "fusion_units", "rnn_units", "cell",
                     "dynamic_units", "fusion_dropout", "dropout", "use_mask"):
            if name in signature:
                assert signature[name].default == getattr(defaults, name), (cls.__name__, name)
    assert (defaults.sequence_length, defaults.embedding_dim, defaults.rnn_units) == (40, 1024, (1024, 1024, 1024))
    assert parameters.POSE_DIM == defaults.pose_dim == 129
    head = build_stadnet_head(num_classes=3, sequence_length=None, rnn_units=(4,), embedding_dim=8, pose_units=4,
                              fusion_units=4, dynamic_units=4)
    assert head.get_config()["fusion_dropout"] == 0.85 and head.get_config()["cell"] == "lstm"


def test_full_model_argument_checks(detector):
    model = build_stadnet(num_classes=3, static_detector=detector, sequence_length=2, rnn_units=8,
                          pose_units=4, fusion_units=8, dynamic_units=4)
    assert model.input["left_hand"].shape[2] == TINY_IMAGE_SIZE  # crop size from the detector
    assert model.output["static_left"].shape[-1] == TINY_NUM_STATIC
    with pytest.raises(ValueError, match="crop_size.*Received"):
        build_stadnet(num_classes=3, static_detector=detector, crop_size=224)
    with pytest.raises(ValueError, match="crop_size.*Received: crop_size=224"):  # the old name, checked the same way
        build_stadnet(num_classes=3, static_detector=detector, image_size=224)
    assert build_stadnet(num_classes=3, static_detector=detector, sequence_length=2, rnn_units=8, pose_units=4,
                         fusion_units=8, dynamic_units=4, image_size=TINY_IMAGE_SIZE).crop_size == TINY_IMAGE_SIZE
    with pytest.raises(ValueError, match="num_static.*Received"):
        build_stadnet(num_classes=3, static_detector=detector, num_static=10)
    with pytest.raises(ValueError, match="cell.*Received"):
        build_stadnet(num_classes=3, static_detector=detector, cell="rnn")


# ------------------------------------------------------------------------- head


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_head_shapes_names_and_round_trips(cell):
    head = head_model(cell=cell)
    assert sorted(head.input) == ["left_embedding", "pose", "right_embedding"]
    assert head.output_shape == (None, 5)
    assert head.layers[-1].name == "dynamic_gesture"
    expected_class = keras.layers.LSTM if cell == "lstm" else keras.layers.GRU
    assert [type(head.get_layer(f"rnn_{i}")) for i in (1, 2)] == [expected_class] * 2
    assert (head.get_layer("rnn_1").units, head.get_layer("rnn_2").units) == (16, 8)
    randomise(head, seed=7)
    inputs = head_inputs(2)
    inputs["pose"][0, 0] = 0
    assert_save_load_round_trip(head, inputs)
    assert_config_round_trip(head)
    np.testing.assert_allclose(head.get_layer("pose_normalization").mean.numpy(), POSE_MEAN)


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_mask_skips_padding_frames(cell):
    """A masked T=4 sequence with 2 real frames equals a T=2 head on those 2 frames."""
    head = head_model(cell=cell, use_mask=True)
    randomise(head, seed=8)
    short = head_model(cell=cell, use_mask=False, sequence_length=2)
    load_weights_by_name(short, head)
    unmasked = head_model(cell=cell, use_mask=False)
    load_weights_by_name(unmasked, head)

    real = head_inputs(1, seed=9)
    padded_front = {name: np.zeros_like(value) for name, value in real.items()}
    padded_back = {name: np.zeros_like(value) for name, value in real.items()}
    for name, value in real.items():
        padded_front[name][:, 2:] = value[:, :2]  # pad, pad, a, b
        padded_back[name][:, :2] = value[:, :2]  # a, b, pad, pad
    reference = predict(short, {name: value[:, :2] for name, value in real.items()})
    np.testing.assert_allclose(predict(head, padded_front), reference, atol=1e-6)
    np.testing.assert_allclose(predict(head, padded_back), reference, atol=1e-6)
    # Without the mask, padding frames change the prediction.
    assert np.abs(predict(unmasked, padded_front) - reference).max() > 1e-4


def test_variable_sequence_length():
    head = head_model(sequence_length=None)
    for steps in (2, 5):
        inputs = {name: value[:, :2].repeat(3, axis=1)[:, :steps] for name, value in head_inputs(1).items()}
        assert predict(head, inputs).shape == (1, 5)


# ------------------------------------------------------------------------- weight transfer


def test_load_weights_by_name_reports_and_checks_shapes(tmp_path):
    head = head_model()
    randomise(head, seed=10)
    other = head_model(num_classes=7)
    with pytest.raises(ValueError, match="Received.*dynamic_gesture"):
        load_weights_by_name(other, head)
    report = load_weights_by_name(other, head, skip_mismatch=True)
    assert "dynamic_gesture" in report["mismatched"]
    assert report["not_loaded"] == ["dynamic_gesture"]
    assert report["copied"] == HEAD_LAYERS_WITH_WEIGHTS[:-1]
    np.testing.assert_array_equal(other.get_layer("rnn_2").get_weights()[1], head.get_layer("rnn_2").get_weights()[1])
    smaller = head_model(rnn_units=(16,))
    report = load_weights_by_name(smaller, head, skip_mismatch=True)
    assert report["missing"] == ["rnn_2"]
    # From a saved file.
    path = tmp_path / "head.keras"
    head.save(path)
    fresh = head_model()
    assert load_weights_by_name(fresh, path)["copied"] == HEAD_LAYERS_WITH_WEIGHTS
    assert_outputs_equal(predict(head, head_inputs(1)), predict(fresh, head_inputs(1)))


def test_replace_classifier_keeps_other_weights():
    head = head_model()
    randomise(head, seed=11)
    before = {layer.name: [weight.copy() for weight in layer.get_weights()] for layer in head.layers}
    transfer = replace_classifier(head, num_classes=9, dynamic_units=6)
    assert transfer.output_shape == (None, 9)
    assert transfer.get_layer("dynamic_fc").units == 6
    assert [layer.name for layer in transfer.layers] == [layer.name for layer in head.layers]
    for layer in transfer.layers:
        if layer.name in ("dynamic_fc", "dynamic_gesture") or not layer.weights:
            continue
        for expected, actual in zip(before[layer.name], layer.get_weights()):
            np.testing.assert_array_equal(expected, actual)
    # New, freshly initialised classifier; the original model is untouched and independent.
    assert transfer.get_layer("dynamic_fc") is not head.get_layer("dynamic_fc")
    assert transfer.get_layer("rnn_1") is not head.get_layer("rnn_1")
    same_size = replace_classifier(head, num_classes=5)
    for name in ("dynamic_fc", "dynamic_gesture"):
        kernel = same_size.get_layer(name).get_weights()[0]
        assert kernel.shape == before[name][0].shape and not np.allclose(kernel, before[name][0])
    transfer.get_layer("rnn_1").set_weights([np.zeros_like(w) for w in transfer.get_layer("rnn_1").get_weights()])
    for expected, actual in zip(before["rnn_1"], head.get_layer("rnn_1").get_weights()):
        np.testing.assert_array_equal(expected, actual)
    assert predict(transfer, head_inputs(2)).shape == (2, 9)
    # Same width when dynamic_units is not given.
    assert replace_classifier(head, num_classes=3).get_layer("dynamic_fc").units == 8


@pytest.mark.slow
def test_replace_classifier_on_full_model(detector):
    model = full_model(detector, use_mask=False)
    transfer = replace_classifier(model, num_classes=2)
    assert transfer.output["dynamic_gesture"].shape == (None, 2)
    copied = transfer.get_layer("static_detector").get_weights()
    assert len(copied) == len(detector.get_weights())
    for expected, actual in zip(detector.get_weights(), copied):
        np.testing.assert_array_equal(expected, actual)
    inputs = random_videos(1, STEPS, seed=12)
    original, replaced = predict(model, inputs), predict(transfer, inputs)
    np.testing.assert_allclose(original["static_left"], replaced["static_left"], atol=1e-6)


# ------------------------------------------------------------------------- model classes
@pytest.mark.parametrize(
    "overrides",
    [
        {"use_mask": True},
        {"use_mask": False, "cell": "gru"},
        {"rnn_units": (6,), "pose_units": 5, "fusion_units": 7, "dynamic_units": 3},
        {"sequence_length": None, "cell": "gru", "use_mask": True},
    ],
    ids=["mask", "gru", "widths", "any-length"],
)
def test_head_class_keeps_every_flag_through_a_safe_mode_round_trip(overrides, tmp_path):
    from stadnet_keras.models.stadnet import StaDNetHead

    keras.utils.set_random_seed(5)
    head = head_model(**overrides)
    assert isinstance(head, StaDNetHead)
    inputs = head_inputs(2, seed=1)
    for name in inputs:
        inputs[name][:, 0] = 0  # one padding frame
    reloaded = assert_save_load_round_trip(head, inputs, directory=tmp_path)
    assert isinstance(reloaded, StaDNetHead)
    for key, value in overrides.items():
        expected = tuple(value) if isinstance(value, tuple) else value
        assert getattr(reloaded, key) == expected, key
    assert ("frame_mask" in [layer.name for layer in reloaded.layers]) == reloaded.use_mask
    np.testing.assert_allclose(reloaded.pose_mean, POSE_MEAN, rtol=1e-6)
    assert_config_round_trip(head)


def test_masked_head_becomes_a_masked_full_model_with_the_same_predictions(detector, tmp_path):
    """The reported bug: a masked head used to become a full model without `frame_mask`."""
    from stadnet_keras.models.stadnet import StaDNet

    keras.utils.set_random_seed(6)
    head = head_model(use_mask=True, cell="gru")
    randomise(head, seed=3)
    head.save(tmp_path / "head.keras")
    full = StaDNet.from_head(tmp_path / "head.keras", detector)
    assert isinstance(full, StaDNet) and full.use_mask and full.cell == "gru"
    assert "frame_mask" in [layer.name for layer in full.layers]
    videos = random_videos(2, STEPS, seed=4, absent=[(0, 0, "pad"), (1, 3, "pad"), (1, 1, "left")])
    embedded = {"pose": videos["pose"]}
    for side in ("left", "right"):
        frames = videos[f"{side}_hand"].reshape(-1, TINY_IMAGE_SIZE, TINY_IMAGE_SIZE, 3)
        embedded[f"{side}_embedding"] = embed_frames(detector, frames, batch_size=3)[0].reshape(2, STEPS, -1)
    expected = predict(head, embedded)
    actual = predict(full, videos)["dynamic_gesture"]
    np.testing.assert_allclose(actual, expected, atol=1e-5)
    assert_save_load_round_trip(full, videos, directory=tmp_path)


def test_copying_a_model_the_supported_way_keeps_its_class_and_predictions(detector):
    """README: `type(model).from_config(model.get_config())` + weights copies a head or a full model;
    `keras.models.clone_model` rebuilds any functional subclass as a plain `Functional` (Keras'
    behaviour, keras-hub's models too), losing the class and its attributes."""
    from stadnet_keras.models.stadnet import StaDNet

    keras.utils.set_random_seed(7)
    head = head_model(cell="gru")
    randomise(head, seed=5)
    full = StaDNet.from_head(head, detector)
    for model, inputs in ((head, head_inputs(2, seed=2)), (full, random_videos(1, STEPS, seed=5))):
        copy = type(model).from_config(model.get_config())
        copy.set_weights(model.get_weights())
        assert type(copy) is type(model) and copy.get_config() == model.get_config() and copy.cell == "gru"
        assert_outputs_equal(predict(model, inputs), predict(copy, inputs))
        assert all(a is not b for a, b in zip(copy.weights, model.weights))  # independent variables
    cloned = keras.models.clone_model(head)
    assert type(cloned).__name__ == "Functional" and not hasattr(cloned, "cell")


def test_from_head_refuses_a_detector_of_another_embedding_width(detector):
    from stadnet_keras.models.stadnet import StaDNet

    head = build_stadnet_head(embedding_dim=TINY_EMBEDDING_DIM + 1, **tiny_stadnet_kwargs())
    with pytest.raises(ValueError, match="embedding widths"):
        StaDNet.from_head(head, detector)


def test_replace_classifier_goes_through_the_config_and_keeps_the_class(detector):
    from stadnet_keras.models.stadnet import StaDNet, StaDNetHead

    head = head_model(use_mask=True, cell="gru")
    transfer = replace_classifier(head, num_classes=9, dynamic_units=6)
    assert isinstance(transfer, StaDNetHead) and transfer.num_classes == 9 and transfer.dynamic_units == 6
    assert transfer.use_mask and transfer.cell == "gru"
    assert transfer.get_config() == {**head.get_config(), "num_classes": 9, "dynamic_units": 6}
    full = full_model(detector)
    swapped = replace_classifier(full, num_classes=3)
    assert isinstance(swapped, StaDNet) and swapped.num_classes == 3
    assert swapped.static_detector is not full.static_detector
    with pytest.raises(ValueError, match="StaDNetHead or StaDNet"):
        replace_classifier(keras.Sequential([keras.Input((3,)), keras.layers.Dense(2, name="dynamic_gesture")]), 4)


def test_fit_phases_trains_the_full_model_with_per_output_metrics(detector):
    from stadnet_keras.training.phases import fit_phases

    keras.utils.set_random_seed(7)
    full = full_model(detector, use_mask=False)
    videos = random_videos(4, STEPS, seed=5)
    targets = {
        "dynamic_gesture": np.array([0, 1, 2, 3]),
        "static_left": np.zeros((4, STEPS), "int64"),
        "static_right": np.ones((4, STEPS), "int64"),
    }
    losses = {name: "sparse_categorical_crossentropy" for name in targets}
    metrics = {"dynamic_gesture": ["accuracy"], "static_left": ["accuracy"], "static_right": ["accuracy"]}
    before = full.get_layer("dynamic_gesture").get_weights()[0].copy()
    import tensorflow as tf

    dataset = tf.data.Dataset.from_tensor_slices((videos, targets)).batch(2)
    history = fit_phases(full, dataset, None, [("head", 1)], lambda phase: keras.optimizers.Adam(1e-2),
                         loss=losses, metrics=metrics)
    keys = set(history.records[0])
    assert {"dynamic_gesture_accuracy", "static_left_accuracy", "static_right_accuracy"} <= keys, keys
    assert not np.array_equal(before, full.get_layer("dynamic_gesture").get_weights()[0])
