"""``stadnet export`` on a tiny real run: the exported model, its card, and one-line errors."""

import json

import numpy as np
import pytest

from stadnet_keras.cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from tests.run_helpers import make_tiny_run

    return make_tiny_run(tmp_path_factory.mktemp("export_cli"))["run"]


def test_export_tflite_head_from_the_command_line(tmp_path, run_dir, capsys):
    from stadnet_keras.inference.export_formats import load_exported

    out = tmp_path / "exports"
    assert main(["export", "--run", str(run_dir), "--format", "tflite", "--part", "head", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"{out / 'head.tflite'}" in printed and "largest difference from Keras" in printed
    card = json.loads((out / "head.tflite.card.json").read_text())
    assert card["batch_size"] == 1 and card["inputs"][2] == {"name": "pose", "shape": [1, 40, 129], "dtype": "float32"}
    assert card["parity"]["max_scaled_difference"]["dynamic_gesture"] <= 1e-4
    model = load_exported(out / "head.tflite")
    probabilities = model({"left_embedding": np.zeros((1, 40, 16), np.float32), "right_embedding": np.ones((1, 40, 16), np.float32),
                           "pose": np.zeros((1, 40, 129), np.float32)})["dynamic_gesture"]
    assert probabilities.shape == (1, 4) and probabilities.sum() == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--format", "onnx", "--quantize", "float16"], "quantisation is a TFLite option"),
        (["--format", "tflite", "--batch-size", "0"], "`batch_size` must be a positive integer"),
    ],
)
def test_bad_options_exit_2_with_one_line(tmp_path, run_dir, capsys, arguments, message):
    code = main(["export", "--run", str(run_dir), "--out", str(tmp_path), *arguments])
    error = capsys.readouterr().err.strip()
    assert code == 2 and len(error.splitlines()) == 1 and message in error and "Received:" in error
    assert not list(tmp_path.iterdir())


def test_missing_run_exits_2(tmp_path, capsys):
    code = main(["export", "--run", str(tmp_path / "nope"), "--format", "savedmodel", "--out", str(tmp_path / "x")])
    assert code == 2 and "not a training run directory" in capsys.readouterr().err


def test_export_a_preset_from_the_command_line(tmp_path, run_dir, capsys):
    from stadnet_keras.models.stadnet import StaDNetHead

    out = tmp_path / "presets"
    assert main(["export", "--run", str(run_dir), "--format", "preset", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"{out / 'head.preset'}" in printed and "largest difference from Keras 0.00e+00" in printed
    card = json.loads((out / "head.preset.card.json").read_text())
    assert card["format"] == "preset" and card["parity"]["max_scaled_difference"] == {"dynamic_gesture": 0.0}
    assert StaDNetHead.from_preset(out / "head.preset").num_classes == 4
