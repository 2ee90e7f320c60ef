"""Presets (stadnet_keras.models.presets): save_to_preset / from_preset round trips and one-line errors.

Real Keras models at tiny sizes (T = 4, 16-d embeddings, a 75-px Inception V3 with random
weights); a round trip must give the same predictions (1e-6; the same float32 weights give
the same numbers) and the same class with the same arguments.
"""

import json
import zipfile

import numpy as np
import pytest

keras = pytest.importorskip("keras")

from stadnet_keras.models.presets import PRESET_VERSION, Preset, is_preset, save_preset  # noqa: E402
from stadnet_keras.models.stadnet import StaDNet, StaDNetHead  # noqa: E402
from tests.keras_helpers import (  # noqa: E402
    TINY_EMBEDDING_DIM,
    predict,
    random_videos,
    tiny_stadnet_kwargs,
    tiny_static_detector,
)
from tests.run_helpers import tiny_depth_estimators  # noqa: E402

NAMES = ["circle", "swipe", "wave", "push", "pull"]
POSE_MEAN = np.linspace(-1.0, 1.0, 129).astype("float32")
POSE_STD = np.linspace(0.5, 2.0, 129).astype("float32")


@pytest.fixture(scope="module")
def detector():
    keras.utils.set_random_seed(4)
    return tiny_static_detector()


@pytest.fixture(scope="module")
def head():
    keras.utils.set_random_seed(5)
    return StaDNetHead(**tiny_stadnet_kwargs(embedding_dim=TINY_EMBEDDING_DIM, use_mask=True, pose_mean=POSE_MEAN,
                                             pose_std=POSE_STD))


@pytest.fixture(scope="module")
def preset(head, detector, tmp_path_factory):
    path = tmp_path_factory.mktemp("presets") / "mine.preset"
    head.save_to_preset(path, static_detector=detector, class_names=NAMES, layout="released",
                        depth_estimators=tiny_depth_estimators(), metadata={"metrics": {"top1": 0.5}})
    return path


def head_inputs(batch=2, seed=0):
    rng = np.random.default_rng(seed)
    inputs = {name: np.abs(rng.normal(size=(batch, 4, TINY_EMBEDDING_DIM))).astype("float32")
              for name in ("left_embedding", "right_embedding")}
    inputs["pose"] = rng.normal(size=(batch, 4, 129)).astype("float32")
    for name in inputs:
        inputs[name][:, -1] = 0.0  # a padding frame: the mask matters
    return inputs


def test_head_round_trip_keeps_class_arguments_and_predictions(head, preset):
    loaded = StaDNetHead.from_preset(preset)
    assert type(loaded) is StaDNetHead and loaded.get_config() == head.get_config()
    np.testing.assert_allclose(predict(loaded, head_inputs()), predict(head, head_inputs()), atol=1e-6, rtol=0)
    # not vacuous: other inputs move the output by far more than the tolerance
    assert np.abs(predict(loaded, head_inputs(seed=1)) - predict(head, head_inputs())).max() > 1e-3


def test_the_preset_holds_the_documented_files_and_settings(preset, detector):
    assert sorted(item.name for item in preset.iterdir()) == [
        "class_names.json", "config.json", "depth", "metadata.json", "model.weights.h5", "preprocessing.json",
        "static_detector.json", "static_detector.weights.h5"]
    assert sorted(item.name for item in (preset / "depth").iterdir()) == [
        "depth_estimators.json", "left_hand.keras", "neck.keras", "right_hand.keras"]
    metadata = json.loads((preset / "metadata.json").read_text())
    assert metadata["format"] == "stadnet-keras preset" and metadata["preset_version"] == PRESET_VERSION
    assert metadata["model_class"] == "StaDNetHead" and metadata["metrics"] == {"top1": 0.5}
    assert metadata["parameter_count"]["static_detector"] == detector.count_params()
    settings = json.loads((preset / "preprocessing.json").read_text())
    assert {key: settings[key] for key in ("sequence_length", "crop_size", "layout", "pose_dim", "embedding_dim", "depth")} \
        == {"sequence_length": 4, "crop_size": 75, "layout": "released", "pose_dim": 129, "embedding_dim": 16,
            "depth": "depth"}
    assert settings["static_class_names"] == ["0", "1", "2", "3"]
    reader = Preset(preset)
    assert reader.class_names(5) == NAMES and reader.layout() == "released"
    config = json.loads((preset / "config.json").read_text())
    assert config["registered_name"] == "stadnet_keras>StaDNetHead" and config["config"]["pose_mean"][0] == -1.0


def test_full_model_from_the_preset_predicts_what_the_original_does(head, detector, preset):
    original = StaDNet.from_head(head, detector)
    loaded = StaDNet.from_preset(preset)
    assert type(loaded) is StaDNet and loaded.get_config() == original.get_config()
    videos = random_videos(2, 4, absent=[(0, 1, "left"), (1, 3, "pad")])
    expected, actual = predict(original, videos), predict(loaded, videos)
    for name in ("dynamic_gesture", "static_left", "static_right"):
        np.testing.assert_allclose(actual[name], expected[name], atol=1e-6, rtol=0)


def test_full_model_round_trip_and_to_head(head, detector, tmp_path):
    full = StaDNet.from_head(head, detector)
    np.testing.assert_allclose(predict(full.to_head(), head_inputs()), predict(head, head_inputs()), atol=1e-6, rtol=0)
    path = full.save_to_preset(tmp_path / "full.preset", class_names=NAMES)
    assert json.loads((path / "preprocessing.json").read_text())["depth"] is None
    assert Preset(path).depth_estimators() is None  # readers then use the shipped estimators
    videos = random_videos(1, 4, seed=2)
    for name, value in predict(StaDNet.from_preset(path), videos).items():
        np.testing.assert_allclose(value, predict(full, videos)[name], atol=1e-6, rtol=0)


def test_a_zip_archive_is_a_preset_too(head, preset, tmp_path):
    archive = tmp_path / "mine.zip"
    with zipfile.ZipFile(archive, "w") as handle:  # the folder inside, as `zip -r mine.zip mine.preset` makes it
        for item in sorted(preset.rglob("*")):
            if item.is_file():
                handle.write(item, f"mine.preset/{item.relative_to(preset).as_posix()}")
    assert is_preset(archive)
    np.testing.assert_allclose(predict(StaDNetHead.from_preset(archive), head_inputs()), predict(head, head_inputs()),
                               atol=1e-6, rtol=0)
    written = head.save_to_preset(tmp_path / "written.zip", class_names=NAMES)
    assert "metadata.json" in zipfile.ZipFile(written).namelist()
    assert Preset(written).class_names() == NAMES


def test_depth_estimators_travel_with_the_preset(preset):
    loaded, saved = Preset(preset).depth_estimators(), tiny_depth_estimators()
    assert loaded.get_config() == saved.get_config()
    for key, model in saved.models.items():
        for expected, actual in zip(model.get_weights(), loaded.models[key].get_weights(), strict=True):
            np.testing.assert_array_equal(actual, expected)


def test_a_head_only_preset_loads_the_head_and_refuses_the_full_model(head, tmp_path):
    path = head.save_to_preset(tmp_path / "head_only")
    assert Preset(path).class_names() == ["0", "1", "2", "3", "4"]
    assert StaDNetHead.from_preset(path).num_classes == 5
    with pytest.raises(ValueError, match="head-only preset.*Received:"):
        StaDNet.from_preset(path)


def one_line(error) -> str:
    message = str(error.value)
    assert "\n" not in message and "Received:" in message, message
    return message


@pytest.mark.parametrize("damage, expected", [
    ("missing weights", "not a complete stadnet-keras preset: no model.weights.h5"),
    ("missing metadata", "no metadata.json"),
    ("newer version", f"preset_version 2 is newer than this stadnet-keras reads ({PRESET_VERSION})"),
    ("other format", "not the metadata of a stadnet-keras preset"),
    ("corrupt weights", "the head's weights do not load"),
    ("foreign config", "the head cannot be built from its config"),
    ("bad JSON", "is not valid JSON"),
])
def test_a_damaged_preset_is_a_one_line_error(preset, tmp_path, damage, expected):
    import shutil

    copy = tmp_path / "damaged"
    shutil.copytree(preset, copy)
    metadata = json.loads((copy / "metadata.json").read_text())
    if damage == "missing weights":
        (copy / "model.weights.h5").unlink()
    elif damage == "missing metadata":
        (copy / "metadata.json").unlink()
    elif damage in ("newer version", "other format"):
        metadata.update({"preset_version": 2} if damage == "newer version" else {"format": "keras-hub"})
        (copy / "metadata.json").write_text(json.dumps(metadata))
    elif damage == "corrupt weights":
        (copy / "model.weights.h5").write_bytes(b"not hdf5")
    elif damage == "foreign config":
        (copy / "config.json").write_text(json.dumps({"class_name": "NoSuchModel", "config": {}}))
    else:
        (copy / "config.json").write_text("{")
    with pytest.raises(ValueError) as error:
        StaDNetHead.from_preset(copy)
    assert expected in one_line(error) and str(copy) in str(error.value)


def test_save_preset_refuses_what_it_cannot_describe(head, detector, tmp_path):
    with pytest.raises(ValueError) as error:
        save_preset(tmp_path / "x", head, class_names=["only one"])
    assert "expected 5 class names" in one_line(error)
    with pytest.raises(ValueError) as error:
        save_preset(tmp_path / "x", head, layout="openpose")
    assert "`layout` must be one of paper, released" in one_line(error)
    with pytest.raises(ValueError) as error:
        save_preset(tmp_path / "x", detector)
    assert "expected a StaDNetHead or a StaDNet" in one_line(error)
    with pytest.raises(ValueError) as error:
        StaDNetHead.from_preset(tmp_path / "nowhere")
    assert "preset not found" in one_line(error)
    assert is_preset(tmp_path / "missing.preset") and is_preset(tmp_path / "missing.zip")  # `--run` says: not found
    assert not is_preset(tmp_path / "run") and not is_preset(tmp_path)
    assert not (tmp_path / "x").exists()
