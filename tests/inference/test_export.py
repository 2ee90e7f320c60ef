"""Exported models agree with Keras when run by their own runtimes (stadnet_keras.inference.export).

Each exported file is run with the runtime a deployment would use (TensorFlow's
SavedModel loader, the LiteRT / TFLite interpreter, onnxruntime) on the same seeded
inputs as Keras ``predict_on_batch`` (an absent-hand frame included; a padding frame for
the masked heads). Differences are :func:`~stadnet_keras.inference.export.parity`'s, i.e.
absolute for outputs within [-1, 1] (the probabilities), relative to the largest value
otherwise. Tolerances:

- float32 exports: 1e-5 on every output. The exported graph computes the same
  float32 operations as Keras, but with other kernels and summation orders (XNNPACK's
  fused LSTM in TFLite, ONNX Runtime's LSTM / GRU and convolution kernels), so outputs
  differ by float32 rounding: 1e-8 to 1e-7 measured on these tiny models (probabilities
  in [0, 1]); 1e-5 leaves 100x room for other CPUs and still fails any real mistake (a
  dropped padding mask, a wrong gate order, swapped inputs change outputs by > 1e-3).
- float16 / dynamic-int8 TFLite: 2e-2 absolute. Weights are rounded to float16 (relative
  error 2^-11) or to 8 bits per tensor (1/255 of the weight range, activations quantised
  per call), which moves a probability by 1e-5 (float16) to 1e-3 (int8) here; 2e-2 bounds
  both and would still catch a broken conversion (probabilities off by 0.1 or more).

The detector's signature (one ``image`` input, a dict of two outputs) is checked on a
small CNN: converting Inception V3 itself takes 20-80 s per format on 2 cores, so its
parity is measured by ``benchmarks/bench_export.py`` and by every ``stadnet export``
(the ``parity`` entry of the model card).
"""

import json

import numpy as np
import pytest

from stadnet_keras.inference.export import export_run, parity, sample_inputs
from stadnet_keras.inference.export_formats import export_model, input_specs, load_exported
from tests.keras_helpers import TINY_EMBEDDING_DIM, tiny_stadnet_kwargs

FLOAT32_ATOL = 1e-5
QUANTIZED_ATOL = 2e-2
BATCH = {"savedmodel": 3, "tflite": 1, "onnx": 3}


@pytest.fixture(scope="module")
def head():
    import keras

    from stadnet_keras.models.stadnet import StaDNetHead

    keras.utils.set_random_seed(3)
    return StaDNetHead(**tiny_stadnet_kwargs(embedding_dim=TINY_EMBEDDING_DIM))


def head_inputs(model, batch):
    inputs = sample_inputs(input_specs(model, batch))
    for name in inputs:  # the last frame is padding: zero pose, zero embeddings
        inputs[name][:, -1] = 0.0
    return inputs


def needs(format):
    if format == "onnx":
        pytest.importorskip("tf2onnx", reason="the `export` extra (tf2onnx, onnxruntime) is not installed")
        pytest.importorskip("onnxruntime", reason="the `export` extra (tf2onnx, onnxruntime) is not installed")


@pytest.mark.parametrize("format", ["savedmodel", "tflite", "onnx"])
def test_head_parity_per_format(tmp_path, head, format):
    needs(format)
    suffix = {"savedmodel": ".savedmodel", "tflite": ".tflite", "onnx": ".onnx"}[format]
    path = export_model(head, tmp_path / f"head{suffix}", format, batch_size=1 if format == "tflite" else None)
    exported = load_exported(path)
    batch = BATCH[format]
    expected_batch = 1 if format == "tflite" else None
    assert exported.inputs == {"left_embedding": ((expected_batch, 4, TINY_EMBEDDING_DIM), "float32"),
                               "right_embedding": ((expected_batch, 4, TINY_EMBEDDING_DIM), "float32"),
                               "pose": ((expected_batch, 4, 129), "float32")}
    assert exported.output_names == ["dynamic_gesture"]
    inputs = head_inputs(head, batch)
    differences = parity(head, exported, inputs)
    assert differences["dynamic_gesture"] <= FLOAT32_ATOL, differences
    # the comparison is not vacuous: another input changes the output by far more than the tolerance
    other = exported({**inputs, "pose": inputs["pose"][::-1].copy() + 1.0})["dynamic_gesture"]
    assert np.abs(other - exported(inputs)["dynamic_gesture"]).max() > 100 * FLOAT32_ATOL


@pytest.mark.parametrize("format", ["tflite", "onnx"])
def test_masked_gru_head_parity(tmp_path, format):
    needs(format)
    import keras

    from stadnet_keras.models.stadnet import StaDNetHead

    keras.utils.set_random_seed(4)
    model = StaDNetHead(**tiny_stadnet_kwargs(embedding_dim=TINY_EMBEDDING_DIM, cell="gru", use_mask=True))
    path = export_model(model, tmp_path / f"masked.{format}", format, batch_size=1 if format == "tflite" else None)
    differences = parity(model, load_exported(path), head_inputs(model, BATCH[format]))
    assert differences["dynamic_gesture"] <= FLOAT32_ATOL, differences


@pytest.mark.filterwarnings("ignore:.*tf.lite.Interpreter is deprecated")
@pytest.mark.parametrize("quantize, weight_dtype", [("float16", np.float16), ("dynamic-int8", np.int8)])
def test_quantized_tflite_head(tmp_path, head, quantize, weight_dtype):
    import tensorflow as tf

    path = export_model(head, tmp_path / f"head.{quantize}.tflite", "tflite", batch_size=1, quantize=quantize)
    differences = parity(head, load_exported(path), head_inputs(head, 1))
    assert differences["dynamic_gesture"] <= QUANTIZED_ATOL, differences
    dtypes = {detail["dtype"] for detail in tf.lite.Interpreter(model_path=str(path)).get_tensor_details()}
    assert weight_dtype in dtypes  # the weights really are stored quantised


def test_export_options_are_checked(tmp_path, head):
    with pytest.raises(ValueError, match="`format` must be one of savedmodel, tflite, onnx, preset. Received: format='pt'"):
        export_model(head, tmp_path / "x", "pt")
    with pytest.raises(ValueError, match="quantisation is a TFLite option"):
        export_model(head, tmp_path / "x.onnx", "onnx", quantize="float16")
    with pytest.raises(ValueError, match="`batch_size` must be a positive integer"):
        export_model(head, tmp_path / "x.tflite", "tflite", batch_size=0)
    assert not list(tmp_path.iterdir())


def test_a_model_alone_exports_as_a_preset(tmp_path, head):
    import keras

    path = export_model(head, tmp_path / "head.preset", "preset", metadata={"class_names": list("abcde")})
    exported = load_exported(path)
    assert exported.format == "preset" and exported.output_names == ["dynamic_gesture"]
    assert parity(head, exported, head_inputs(head, 2))["dynamic_gesture"] <= 1e-6
    assert json.loads((path / "class_names.json").read_text()) == list("abcde")
    assert not (path / "static_detector.json").exists()  # a head-only preset
    with pytest.raises(ValueError, match="expected a StaDNetHead or a StaDNet"):
        export_model(keras.Sequential([keras.Input((3,)), keras.layers.Dense(2)]), tmp_path / "x.preset", "preset")


@pytest.fixture(scope="module")
def small_cnn():
    """A small CNN with the detector's signature: one input ``image`` in [0, 1], a dict of
    ``embedding`` and ``static_gesture`` (convolution, batch norm, pooling, dense)."""
    import keras

    keras.utils.set_random_seed(5)
    image = keras.Input((32, 32, 3), name="image")
    features = keras.layers.Rescaling(2.0, offset=-1.0)(image)
    features = keras.layers.Conv2D(8, 3, strides=2, activation="relu")(features)
    features = keras.layers.BatchNormalization()(features)
    features = keras.layers.GlobalAveragePooling2D()(features)
    embedding = keras.layers.Dense(16, activation="relu", name="embedding")(features)
    probabilities = keras.layers.Dense(4, activation="softmax", name="static_gesture")(embedding)
    return keras.Model(image, {"embedding": embedding, "static_gesture": probabilities}, name="small_cnn")


@pytest.mark.parametrize("format", ["savedmodel", "tflite", "onnx"])
def test_single_input_model_with_dict_outputs(tmp_path, small_cnn, format):
    """The detector's signature (Inception V3 itself is exported and compared by benchmarks/bench_export.py)."""
    needs(format)
    batch = 2
    suffix = {"savedmodel": ".savedmodel", "tflite": ".tflite", "onnx": ".onnx"}[format]
    path = export_model(small_cnn, tmp_path / f"cnn{suffix}", format, batch_size=batch if format == "tflite" else None)
    exported = load_exported(path)
    assert list(exported.inputs) == ["image"] and exported.output_names == ["embedding", "static_gesture"]
    inputs = sample_inputs(input_specs(small_cnn, batch))
    inputs["image"][1] = 0.0  # an absent hand's all-zero crop
    differences = parity(small_cnn, exported, inputs)
    assert max(differences.values()) <= FLOAT32_ATOL, differences


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from stadnet_keras.inference import load_run
    from tests.run_helpers import make_tiny_run

    made = make_tiny_run(tmp_path_factory.mktemp("export_run"))
    (made["run"] / "run.json").write_text(json.dumps({"seed": 7, "git_commit": "abc123", "version": "0.1.0"}))
    return made, load_run(made["run"])


def test_export_run_writes_a_model_card(tmp_path, tiny_run):
    needs("onnx")
    import hashlib

    import onnx

    made, artifacts = tiny_run
    card = export_run(made["run"], tmp_path, format="onnx", part="head", artifacts=artifacts)
    written = json.loads((tmp_path / "head.onnx.card.json").read_text())
    assert written == card
    assert (card["part"], card["format"], card["file"], card["batch_size"]) == ("head", "onnx", "head.onnx", None)
    assert card["inputs"] == [{"name": "left_embedding", "shape": [None, 40, 16], "dtype": "float32"},
                              {"name": "right_embedding", "shape": [None, 40, 16], "dtype": "float32"},
                              {"name": "pose", "shape": [None, 40, 129], "dtype": "float32"}]
    assert card["outputs"][0]["name"] == "dynamic_gesture" and card["outputs"][0]["shape"] == [None, 4]
    assert card["class_names"] == ["circle-5", "circle-A", "swipe-5", "swipe-A"]
    assert set(card["preprocessing"]) == {"left_embedding", "right_embedding", "pose", "sequence"}
    source = card["source_run"]
    assert (source["seed"], source["git_commit"]) == (7, "abc123")
    head_file = made["run"] / "head.keras"
    assert source["models"]["head"] == {"file": str(head_file.resolve()),
                                        "sha256": hashlib.sha256(head_file.read_bytes()).hexdigest()}
    assert card["versions"]["tf2onnx"] and card["versions"]["opset"] == 17
    assert card["parity"]["max_scaled_difference"]["dynamic_gesture"] <= card["parity"]["tolerance"] == 1e-4
    properties = {item.key: json.loads(item.value) for item in onnx.load(str(tmp_path / "head.onnx")).metadata_props}
    assert properties["class_names"] == card["class_names"] and properties["part"] == "head"


def test_a_preset_export_holds_the_run_and_predicts_what_it_predicts(tmp_path, tiny_run, part="full"):
    from stadnet_keras.depth.estimators import default_weights_directory
    from stadnet_keras.inference import full_model_from_run, load_run
    from stadnet_keras.models.presets import Preset
    from stadnet_keras.models.stadnet import StaDNet, StaDNetHead

    made, artifacts = tiny_run
    card = export_run(made["run"], tmp_path, format="preset", part=part, artifacts=artifacts)
    path = tmp_path / f"{part}.preset"
    assert json.loads((tmp_path / f"{part}.preset.card.json").read_text()) == card
    assert card["file"] == f"{part}.preset" and card["versions"]["preset_version"] == 1
    assert card["source_run"]["models"]["head"]["file"] == str((made["run"] / "head.keras").resolve())
    # the parity check ran the preset's part (loaded from the folder) against the run's: the same weights
    assert max(card["parity"]["max_scaled_difference"].values()) <= 1e-6
    assert load_exported(path).format == "preset" and sorted(load_exported(path).inputs) == ["left_hand", "pose",
                                                                                            "right_hand"]
    preset = Preset(path)
    metadata = preset.metadata
    assert metadata["part"] == part and metadata["source"]["seed"] == 7 and metadata["source"]["git_commit"] == "abc123"
    assert preset.class_names() == artifacts.class_names and preset.layout() == artifacts.layout
    assert sorted(item.name for item in (path / "depth").iterdir()) == sorted(
        item.name for item in default_weights_directory().iterdir() if item.suffix in (".json", ".keras"))
    # what predict / stream load from it: the run's models, names and settings, and its depth estimators
    loaded = load_run(path)
    assert (loaded.class_names, loaded.static_class_names, loaded.sequence_length, loaded.crop_size, loaded.layout) == (
        artifacts.class_names, artifacts.static_class_names, artifacts.sequence_length, artifacts.crop_size,
        artifacts.layout)
    assert loaded.run_dir == path and loaded.depth_estimators is not None and artifacts.depth_estimators is None
    inputs = sample_inputs(input_specs(artifacts.head, 2))
    np.testing.assert_allclose(StaDNetHead.from_preset(path).predict_on_batch(inputs),
                               artifacts.head.predict_on_batch(inputs), atol=1e-6, rtol=0)
    videos = sample_inputs(input_specs(full_model_from_run(artifacts), 1))
    expected = full_model_from_run(artifacts).predict_on_batch(videos)
    for name, value in StaDNet.from_preset(path).predict_on_batch(videos).items():
        np.testing.assert_allclose(value, expected[name], atol=1e-6, rtol=0)


def test_exports_read_back_from_a_preset(tmp_path, tiny_run):
    """`stadnet export --run PRESET`: the preset is a run for every format; the card names its source."""
    made, artifacts = tiny_run
    export_run(made["run"], tmp_path / "presets", format="preset", artifacts=artifacts)
    assert sorted(load_exported(tmp_path / "presets" / "head.preset").inputs) == ["left_embedding", "pose", "right_embedding"]
    card = export_run(tmp_path / "presets" / "head.preset", tmp_path / "again", format="tflite")
    assert card["source_run"]["preset"] == str((tmp_path / "presets" / "head.preset").resolve())
    assert card["source_run"]["seed"] == 7 and card["parity"]["max_scaled_difference"]["dynamic_gesture"] <= 1e-4
    assert set(card["source_run"]["models"]) == {"head", "static_detector"}
