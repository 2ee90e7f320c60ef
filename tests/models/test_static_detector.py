"""The static hand gesture detector g_sta (docs/architecture.md#static-detector)."""

import keras
import numpy as np
import pytest

from stadnet_keras.models import STATIC_CLASSES, StaticDetector, build_static_detector, static_class_names
from tests.keras_helpers import (
    TINY_EMBEDDING_DIM,
    TINY_IMAGE_SIZE,
    assert_outputs_equal,
    assert_save_load_round_trip,
    predict,
    tiny_static_detector,
)

CLASS_NAMES = ("fist", "palm", "peace", "none")


@pytest.fixture(scope="module")
def detector():
    keras.utils.set_random_seed(1)
    return tiny_static_detector(class_names=CLASS_NAMES)


@pytest.fixture(scope="module")
def images():
    return np.random.default_rng(0).random((3, TINY_IMAGE_SIZE, TINY_IMAGE_SIZE, 3), dtype=np.float32)


def test_outputs_names_and_shapes(detector, images):
    outputs = predict(detector, images)
    assert set(outputs) == {"embedding", "static_gesture"}
    assert outputs["embedding"].shape == (3, TINY_EMBEDDING_DIM)
    assert outputs["static_gesture"].shape == (3, len(CLASS_NAMES))
    np.testing.assert_allclose(outputs["static_gesture"].sum(axis=-1), 1.0, rtol=1e-5)
    assert (outputs["embedding"] >= 0).all()  # relu
    assert detector.get_layer("embedding").units == TINY_EMBEDDING_DIM
    assert detector.get_layer("static_gesture").activation.__name__ == "softmax"
    assert detector.class_names == CLASS_NAMES
    assert static_class_names(detector) == CLASS_NAMES


def test_input_in_unit_range_is_rescaled_to_minus_one_one(detector, images):
    # Independent computation: Inception V3 on 2x-1, then the two dense layers.
    backbone = detector.get_layer("inception_v3")
    features = backbone(2.0 * images - 1.0, training=False)
    embedding = detector.get_layer("embedding")(features)
    probabilities = detector.get_layer("static_gesture")(embedding)
    outputs = predict(detector, images)
    np.testing.assert_allclose(outputs["embedding"], keras.ops.convert_to_numpy(embedding), atol=1e-5)
    np.testing.assert_allclose(outputs["static_gesture"], keras.ops.convert_to_numpy(probabilities), atol=1e-6)


def test_dropout_only_in_training(detector, images):
    first = predict(detector, images)
    second = predict(detector, images)
    assert_outputs_equal(first, second)
    trained = keras.ops.convert_to_numpy(detector(images, training=True)["static_gesture"])
    assert not np.allclose(trained, first["static_gesture"])


@pytest.mark.slow
def test_save_load_round_trip(detector, images):
    reloaded = assert_save_load_round_trip(detector, images)
    assert isinstance(reloaded, StaticDetector)
    assert reloaded.class_names == CLASS_NAMES
    assert reloaded.crop_size == TINY_IMAGE_SIZE


@pytest.mark.slow
def test_default_classes_and_config():
    # The get_config / from_config round trip of the detector is exercised (configs compared)
    # by test_save_load_round_trip: loading a .keras file rebuilds it with from_config.
    default = build_static_detector(crop_size=TINY_IMAGE_SIZE, weights=None, embedding_dim=8)
    assert len(STATIC_CLASSES) == 10 and STATIC_CLASSES[-1] == "none"
    assert default.get_layer("static_gesture").units == 10
    assert static_class_names(default) == STATIC_CLASSES
    config = default.get_config()
    assert "weights" not in config  # reloading never downloads
    assert config == {"crop_size": TINY_IMAGE_SIZE, "num_classes": 10, "embedding_dim": 8, "dropout": 0.5,
                      "class_names": None, "name": "static_detector", "trainable": True}
    serialized = keras.saving.serialize_keras_object(default)
    assert serialized["registered_name"] == "stadnet_keras>StaticDetector"


@pytest.mark.slow
def test_weights_path_loads_detector_or_backbone_weights(detector, images, tmp_path):
    detector_weights = tmp_path / "detector.weights.h5"
    detector.save_weights(detector_weights)
    backbone_weights = tmp_path / "backbone.weights.h5"
    detector.get_layer("inception_v3").save_weights(backbone_weights)

    loaded = tiny_static_detector(class_names=CLASS_NAMES, weights=str(detector_weights))
    assert_outputs_equal(predict(detector, images), predict(loaded, images))

    # A backbone-only file fills the Inception V3 weights; the new dense layers stay random.
    backbone = loaded.get_layer("inception_v3")
    backbone.set_weights([np.zeros_like(weight) for weight in backbone.get_weights()])
    loaded._load_weights_file(str(backbone_weights), backbone)
    for expected, actual in zip(detector.get_layer("inception_v3").get_weights(), backbone.get_weights()):
        np.testing.assert_array_equal(expected, actual)


@pytest.mark.parametrize(
    "arguments, message",
    [
        (dict(crop_size=64), "at least 75"),
        (dict(input_size=64), "at least 75"),  # the old name of crop_size (detectors saved before the rename)
        (dict(num_classes=3, class_names=("a", "b")), "class_names"),
        (dict(weights="/nonexistent/weights.h5"), "weights"),
        (dict(weights=3), "weights"),
        (dict(dropout=1.5), "dropout"),
    ],
)
def test_bad_arguments(arguments, message):
    with pytest.raises(ValueError, match=message) as error:
        build_static_detector(**{"crop_size": TINY_IMAGE_SIZE, "weights": None, **arguments})
    assert "Received:" in str(error.value)
