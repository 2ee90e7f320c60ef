"""Every numeric config field is range-checked when the config is loaded.

One table (``config.FIELD_RANGES``) declares the range of every numeric field; a field
added without one fails :func:`test_every_numeric_field_has_a_declared_range`. Each bad
value below is rejected with one line naming the field and its allowed range, through the
Python API and the CLI (exit 2). Before: ``training.steps_per_epoch=0`` hung, and
``learning_rate=nan``, ``model.dropout=1.5``, ``rnn_units=[0]`` trained.
"""

import math

import pytest
import yaml

from stadnet_keras.cli import main as stadnet_main
from stadnet_keras.config import FIELD_RANGES, load_config, numeric_keys

#: one value outside the range of every numeric field, and the message it must give
BAD_VALUES = {
    "prepare.crop_size": ("74", "an integer >= 75"),
    "prepare.sequence_length": ("0", "an integer >= 1"),
    "prepare.min_frames": ("0", "an integer >= 1"),
    "prepare.workers": ("0", "an integer >= 1"),
    "prepare.jpeg_quality": ("101", "an integer in [1, 100]"),
    "static_detector.input_size": ("0", "an integer >= 75"),
    "static_detector.epochs": ("-1", "an integer >= 0"),
    "static_detector.batch_size": ("0", "an integer >= 1"),
    "static_detector.learning_rate": (".inf", "a finite number > 0"),
    "static_detector.embed_batch_size": ("0", "an integer >= 1"),
    "static_detector.frame_stride": ("0", "an integer >= 1"),
    "static_detector.bn_recalibration_batches": ("-1", "an integer >= 0"),
    "static_detector.batch_norm_momentum": ("1.0", "a finite number in [0, 1)"),
    "data.validation_fraction": ("1.0", "a finite number in [0, 1)"),
    "data.shuffle_buffer": ("0", "an integer >= 1"),
    "model.sequence_length": ("0", "an integer >= 1"),
    "model.embedding_dim": ("-4", "an integer >= 1"),
    "model.pose_dim": ("0", "an integer >= 1"),
    "model.pose_units": ("0", "an integer >= 1"),
    "model.fusion_units": ("0", "an integer >= 1"),
    "model.rnn_units": ("[8, 0]", "an integer >= 1"),
    "model.dynamic_units": ("0", "an integer >= 1"),
    "model.fusion_dropout": ("-0.1", "a finite number in [0, 1)"),
    "model.dropout": ("1.5", "a finite number in [0, 1)"),
    "training.seed": ("-1", "an integer in [0, 4294967295]"),
    "training.batch_size": ("0", "an integer >= 1"),
    "training.learning_rate": ("nan", "a finite number > 0"),
    "training.decay": ("-1e-3", "a finite number >= 0"),
    "training.steps_per_epoch": ("0", "an integer >= 1"),
    "training.validation_steps": ("0", "an integer >= 1"),
    "training.pretrain.top_k": ("0", "an integer >= 1"),
    "training.pretrain.learning_rate": ("0", "a finite number > 0"),
    "training.pretrain.decay": ("-.inf", "a finite number >= 0"),
    "training.pretrain.epochs": ("-1", "an integer >= 0"),
    "training.phases.head": ("-1", "an integer >= 0"),
    "training.phases.last_rnn": ("-1", "an integer >= 0"),
    "training.phases.all_rnn": ("-1", "an integer >= 0"),
    "training.phases.all": ("-1", "an integer >= 0"),
    "training.verbose": ("3", "an integer in [0, 2]"),
    "training.peer_timeout": ("0", "a finite number > 0"),
}


def test_every_numeric_field_has_a_declared_range():
    assert sorted(FIELD_RANGES) == sorted(numeric_keys())
    assert sorted(BAD_VALUES) == sorted(numeric_keys())  # and a bad value in this test
    load_config("demo")
    load_config("chalearn")
    load_config("praxis")  # the presets are inside every range


@pytest.mark.parametrize("key", sorted(BAD_VALUES))
def test_a_value_out_of_range_is_one_line_naming_the_field_and_the_range(key):
    text, allowed = BAD_VALUES[key]
    with pytest.raises(ValueError) as caught:
        load_config("demo", [f"{key}={text}"])
    message = str(caught.value)
    field = f"{key}[1]" if key == "model.rnn_units" else key
    assert message.startswith(f"{field} must be {allowed}") and "\n" not in message
    given = yaml.safe_load(text)
    given = float(given[-1] if isinstance(given, list) else given)  # "nan" is a string to YAML
    received = float(message.split(". Received: ")[-1])
    assert received == given or (math.isnan(received) and math.isnan(given))


def test_the_issue_examples_through_the_cli(tmp_path, capsys):
    for item, line in (
        ("training.learning_rate=nan", "training.learning_rate must be a finite number > 0. Received: nan"),
        ("training.steps_per_epoch=0", "training.steps_per_epoch must be an integer >= 1 (or null: one pass over "
                                       "the training split). Received: 0"),
        ("model.dropout=1.5", "model.dropout must be a finite number in [0, 1). Received: 1.5"),
        ("model.rnn_units=[0]", "model.rnn_units[0] must be an integer >= 1. Received: 0"),
    ):
        argv = ["train", "--config", "demo", "--run", str(tmp_path / "run"), "--set", item]
        assert stadnet_main(argv) == 2
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1 and line in error[0], error
    assert not (tmp_path / "run").exists()
    assert load_config("demo", ["training.steps_per_epoch=null"]).training.steps_per_epoch is None


def test_a_config_file_that_is_not_utf8_is_named(tmp_path, capsys):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("name: café\n".encode("latin-1"))
    assert stadnet_main(["train", "--config", str(path), "--run", str(tmp_path / "run")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and f"{path}:1: this config is not UTF-8 text (byte 0xe9 at column 10)" in error[0], error
