"""Config dataclasses, YAML presets and `--set key=value` overrides."""

import dataclasses

import pytest
import yaml

from stadnet_keras import config as config_module
from stadnet_keras.config import (
    PRESETS,
    StaDNetConfig,
    apply_overrides,
    config_from_dict,
    detector_weights,
    load_config,
    parse_override,
    valid_keys,
)


@pytest.mark.parametrize("name", PRESETS)
def test_presets_load_and_round_trip(name):
    config = load_config(name)
    assert isinstance(config, StaDNetConfig)
    assert config.name == name
    # every key of the preset file is a real config key (no silently ignored typos) ...
    raw = yaml.safe_load((config_module.CONFIG_DIR / f"{name}.yaml").read_text())

    def leaves(mapping, prefix=""):
        for key, value in mapping.items():
            if isinstance(value, dict):
                yield from leaves(value, f"{prefix}{key}.")
            else:
                yield f"{prefix}{key}"

    assert set(leaves(raw)) == set(valid_keys())
    # ... and the resolved YAML loads back to the same config
    assert config_from_dict(yaml.safe_load(config.to_yaml())) == config


def test_chalearn_has_the_papers_hyper_parameters():
    config = load_config("chalearn")
    model, training = config.model, config.training
    assert model.rnn_units == (1024, 1024, 1024) and model.cell == "lstm"
    assert (model.fusion_units, model.fusion_dropout) == (1024, 0.85)
    assert (model.dynamic_units, model.pose_units) == (512, 256)
    assert (model.embedding_dim, model.pose_dim) == (1024, 129)
    # T is stated once, in the prepare section; the head takes it from the embeddings file
    assert model.sequence_length is None and config.prepare.sequence_length == 40
    assert isinstance(training.learning_rate, float) and training.learning_rate == pytest.approx(1e-3)
    assert training.decay == pytest.approx(1e-3)
    assert training.pretrain.enabled and training.pretrain.top_k == 47
    assert training.pretrain.learning_rate == pytest.approx(1e-5)
    assert training.train_cnn is False and training.strategy == "default"


def test_praxis_is_reduced_and_demo_is_tiny():
    chalearn, praxis, demo = (load_config(name) for name in ("chalearn", "praxis", "demo"))
    for small in (praxis, demo):
        assert small.model.fusion_units < chalearn.model.fusion_units
        assert max(small.model.rnn_units) < max(chalearn.model.rnn_units)
        assert small.model.dynamic_units < chalearn.model.dynamic_units
    # the paper: Praxis uses the same optimizer, learning rate and decay as ChaLearn
    assert praxis.training.learning_rate == chalearn.training.learning_rate
    assert praxis.training.decay == chalearn.training.decay
    # the demo trains a few dozen synthetic clips on a CPU: small, quick epochs
    demo_epochs = demo.training.pretrain.epochs + sum(dataclasses.astuple(demo.training.phases))
    assert demo_epochs <= 80 and demo.training.batch_size <= 16


def test_overrides_are_typed():
    config = load_config(
        "demo",
        [
            "training.batch_size=4",
            "training.decay=1e-2",  # PyYAML reads 1e-2 as a string: converted to float
            "training.learning_rate=1",  # int -> float
            "model.rnn_units=[8, 16]",
            "model.use_mask=true",
            "training.phases.all=0",
            "training.strategy=mirrored",
            "data.embeddings=/tmp/a.h5",
            "model.embedding_dim=16",
            "training.steps_per_epoch=null",
        ],
    )
    assert config.training.batch_size == 4 and isinstance(config.training.batch_size, int)
    assert config.training.decay == 0.01 and isinstance(config.training.decay, float)
    assert config.training.learning_rate == 1.0 and isinstance(config.training.learning_rate, float)
    assert config.model.rnn_units == (8, 16)
    assert config.model.use_mask is True
    assert config.training.phases.all == 0
    assert config.training.strategy == "mirrored"
    assert config.data.embeddings == "/tmp/a.h5"
    assert config.model.embedding_dim == 16
    assert config.training.steps_per_epoch is None
    # the preset itself is untouched
    raw = yaml.safe_load((config_module.CONFIG_DIR / "demo.yaml").read_text())
    assert load_config("demo").model.rnn_units == tuple(raw["model"]["rnn_units"])


def test_parse_override_reads_yaml_values():
    assert parse_override("a.b=3") == ("a.b", 3)
    assert parse_override("a.b=[1, 2]") == ("a.b", [1, 2])
    assert parse_override("a.b=x=y") == ("a.b", "x=y")
    with pytest.raises(ValueError, match="key=value"):
        parse_override("training.batch_size")


def test_unknown_key_error_lists_valid_keys():
    with pytest.raises(ValueError) as info:
        load_config("demo", ["training.learnin_rate=0.1"])
    message = str(info.value)
    assert "training.learnin_rate" in message
    assert "training.learning_rate" in message and "training.phases.all_rnn" in message
    assert "Received:" in message
    # an unknown key inside a YAML file is rejected the same way
    with pytest.raises(ValueError, match="model.rnn_unit"):
        config_from_dict({"model": {"rnn_unit": [8]}})
    # a section is not a leaf key
    with pytest.raises(ValueError, match="unknown config key 'training.pretrain'"):
        apply_overrides({}, ["training.pretrain=1"])


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("training.batch_size=abc", "training.batch_size"),
        ("training.batch_size=2.5", "integer"),
        ("model.use_mask=maybe", "true or false"),
        ("training.strategy=horovod", "default, mirrored, multi_worker"),
        ("model.cell=rnn", "lstm, gru"),
        ("training.phases.head=-1", ">= 0"),
        ("model.rnn_units=[]", "at least one"),
        ("prepare.crop_size=64", "prepare.crop_size must be an integer >= 75"),
        ("static_detector.input_size=32", "static_detector.input_size must be an integer >= 75"),
        ("prepare.layout=mine", "paper, released"),
        ("prepare.workers=0", "prepare.workers must be an integer >= 1"),
        ("static_detector.epochs=-1", "static_detector.epochs must be an integer >= 0"),
        ("static_detector.learning_rate=0", "must be a finite number > 0"),
    ],
)
def test_bad_values_raise(override, fragment):
    with pytest.raises(ValueError, match=fragment):
        load_config("demo", [override])


def test_load_from_path(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("name: mine\nmodel:\n  rnn_units: [4]\ntraining:\n  pretrain:\n    enabled: false\n")
    config = load_config(str(path))
    assert config.name == "mine" and config.model.rnn_units == (4,)
    assert config.training.pretrain.enabled is False
    # defaults fill what the file leaves out
    assert config.training.learning_rate == StaDNetConfig().training.learning_rate
    with pytest.raises(ValueError, match="neither a preset"):
        load_config(str(tmp_path / "missing.yaml"))


def test_checkpoint_export_is_best_by_default_and_validated():
    assert load_config("chalearn").training.checkpoint.export == "best"
    assert load_config("demo", overrides=["training.checkpoint.export=last"]).training.checkpoint.export == "last"
    with pytest.raises(ValueError, match="export"):
        load_config("demo", overrides=["training.checkpoint.export=first"])


def test_pipeline_sections_state_crops_frames_backend_and_weights_once():
    chalearn, praxis, demo = (load_config(name) for name in ("chalearn", "praxis", "demo"))
    for config in (chalearn, praxis):
        assert (config.prepare.crop_size, config.prepare.sequence_length, config.prepare.layout) == (224, 40, "paper")
        assert config.static_detector.weights == "imagenet" and config.static_detector.input_size is None
    assert demo.prepare.crop_size == 75 and detector_weights(demo.static_detector.weights) is None
    assert demo.static_detector.epochs == 1 and demo.static_detector.batch_size == 32
    assert demo.static_detector.frame_stride == 2 and demo.static_detector.bn_recalibration_batches == 0
    assert (demo.static_detector.batch_norm_momentum, demo.static_detector.graph_optimizer) == (0.9, False)
    assert (chalearn.static_detector.frame_stride, chalearn.static_detector.bn_recalibration_batches) == (1, 50)
    assert (chalearn.static_detector.batch_norm_momentum, chalearn.static_detector.graph_optimizer) == (None, True)
    for config in (chalearn, praxis, demo):
        assert config.prepare.backend == "mediapipe" and config.depth.weights is None
    # without --config: the dataclass defaults, which are the commands' old defaults
    defaults = load_config(None)
    assert defaults == StaDNetConfig() and defaults.prepare.crop_size == 224 and defaults.prepare.workers == 1
    assert load_config(None, ["prepare.crop_size=96"]).prepare.crop_size == 96
    assert [detector_weights(value) for value in ("none", "None", None, "imagenet", "w.h5")] == [None, None, None, "imagenet", "w.h5"]


@pytest.mark.parametrize("name", PRESETS)
def test_every_pipeline_value_of_a_preset_says_where_it_comes_from_or_is_the_demo(name):
    """The new sections of the paper presets comment each value (paper section, released code or ours)."""
    lines = (config_module.CONFIG_DIR / f"{name}.yaml").read_text().splitlines()
    section, uncommented = None, []
    for line in lines:
        if line and not line.startswith((" ", "#")):
            section = line.split(":", 1)[0]
        elif section in ("prepare", "static_detector", "depth") and line.startswith("  ") and "#" not in line:
            uncommented.append(f"{section}.{line.split(':', 1)[0].strip()}")
    if name == "chalearn":
        assert uncommented == []
    else:  # the other presets comment what differs from ChaLearn
        assert set(uncommented) <= {f"prepare.{key}" for key in ("layout", "min_frames", "workers")} | {
            f"static_detector.{key}" for key in ("batch_size", "learning_rate", "run_eagerly", "embed_batch_size")}


def test_prepare_workers_takes_a_count_or_auto():
    from stadnet_keras.config import load_config

    assert load_config("demo", ["prepare.workers=auto"]).prepare.workers == "auto"
    assert load_config("demo", ["prepare.workers=3"]).prepare.workers == 3
    with pytest.raises(ValueError, match=r"prepare.workers must be an integer >= 1 or auto. Received: 'many'"):
        load_config("demo", ["prepare.workers=many"])
    with pytest.raises(ValueError, match=r"prepare.workers must be an integer >= 1 .*Received: 0"):
        load_config("demo", ["prepare.workers=0"])
