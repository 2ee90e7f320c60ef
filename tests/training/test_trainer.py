"""train(): run directory, pre-training -> transfer, history, checkpoints, resume, strategies."""

import csv
import json
import re

import h5py
import keras
import numpy as np
import pytest
import yaml

from stadnet_keras import __version__
from stadnet_keras.cli import main as stadnet_main
from stadnet_keras.config import config_from_dict, load_config
from stadnet_keras.data.hdf5 import base_attributes, embeddings_writer
from stadnet_keras.training.trainer import HISTORY_COLUMNS, load_training_data, make_dataset, read_history, train

T, EMBEDDING_DIM, POSE_DIM, NUM_STATIC = 4, 16, 129, 10
CLASS_NAMES = ["wave", "point", "clap", "stop", "come"]
# training samples per class: the 3 most frequent are 0, 1, 2 (ties impossible)
TRAIN_COUNTS = {0: 6, 1: 5, 2: 4, 3: 2, 4: 1}
VALID_COUNTS = {0: 2, 1: 1, 2: 1, 3: 1, 4: 1}
BATCH = 8
TRAIN_STEPS = -(-sum(TRAIN_COUNTS.values()) // BATCH)  # 18 samples -> 3 steps per epoch


def write_embeddings(path, seed=0):
    """A tiny embeddings HDF5 written through the schema's one writer (`embeddings_writer`)."""
    rng = np.random.default_rng(seed)
    labels, splits = [], []
    for split, counts in (("train", TRAIN_COUNTS), ("valid", VALID_COUNTS)):
        for label, count in counts.items():
            labels += [label] * count
            splits += [split] * count
    labels.append(-1)  # an unlabelled sample is never read for training
    splits.append("test")
    count = len(labels)
    labels = np.array(labels, "i4")
    # class-dependent embeddings so that the task is learnable
    centres = rng.normal(size=(len(CLASS_NAMES), EMBEDDING_DIM))
    left = centres[np.maximum(labels, 0)][:, None, :] + 0.3 * rng.normal(size=(count, T, EMBEDDING_DIM))
    right = rng.normal(size=(count, T, EMBEDDING_DIM))
    pose = rng.normal(loc=2.0, scale=3.0, size=(count, T, POSE_DIM)).astype("f4")
    train_pose = pose[np.array(splits) == "train"].reshape(-1, POSE_DIM)
    features_attrs = {
        **base_attributes("features", T, 75, "paper", CLASS_NAMES, fps=10.0,
                          static_class_names=[str(index) for index in range(NUM_STATIC)]),
        "pose_mean": train_pose.mean(axis=0).astype("f4"), "pose_std": train_pose.std(axis=0).astype("f4"),
    }
    writer = embeddings_writer(path, count, features_attrs, embedding_dim=EMBEDDING_DIM, detector="static.keras",
                               source_features="features.h5")
    writer.write_block(
        0, left_embedding=left.astype("f2"), right_embedding=right.astype("f2"),
        static_left=rng.random((count, T, NUM_STATIC)).astype("f2"),
        static_right=rng.random((count, T, NUM_STATIC)).astype("f2"), pose=pose,
        hand_present=np.ones((count, T, 2), "u1"), label=labels, length=np.full(count, T, "i2"),
        video=[f"train/{index:03d}.avi" for index in range(count)], split=splits, fps=np.full(count, 10.0, "f4"),
    )
    return writer.close(pose_statistics=False)


TINY = [
    "model.sequence_length=4",
    "model.embedding_dim=16",
    "model.pose_dim=129",
    "model.pose_units=8",
    "model.fusion_units=16",
    "model.rnn_units=[8, 8]",
    "model.dynamic_units=8",
    "model.fusion_dropout=0.2",
    "model.dropout=0.1",
    f"training.batch_size={BATCH}",
    "training.learning_rate=1e-3",
    "training.decay=1e-3",
    "training.pretrain.enabled=true",
    "training.pretrain.top_k=3",
    "training.pretrain.learning_rate=1e-5",
    "training.pretrain.decay=0",
    "training.pretrain.epochs=1",
    "training.phases.head=2",
    "training.phases.last_rnn=1",
    "training.phases.all_rnn=1",
    "training.phases.all=1",
    "training.jit_compile=false",
    "training.run_eagerly=true",  # no graph tracing: fast for tiny models (test_phases covers graphs)
    "training.verbose=0",
]
#: the phase of every global epoch, from the schedule above
EXPECTED_SEQUENCE = [(0, "pretrain"), (1, "head"), (2, "head"), (3, "last_rnn"), (4, "all_rnn"), (5, "all")]
CLASSIFIER = {"dynamic_fc", "dynamic_gesture"}


def tiny_config(*extra):
    return load_config("demo", TINY + list(extra))


def layer_weights(model):
    return {layer.name: [np.array(keras.ops.convert_to_numpy(w)) for w in layer.weights] for layer in model.layers if layer.weights}


class Watch(keras.callbacks.Callback):
    """Records the model and its weights when each phase's fit begins and ends."""

    def __init__(self):
        super().__init__()
        self.phase = None
        self.begin, self.end, self.models = {}, {}, {}

    def set_phase(self, phase, index):
        self.phase = phase

    def on_train_begin(self, logs=None):
        self.models[self.phase] = self.model
        self.begin[self.phase] = layer_weights(self.model)

    def on_train_end(self, logs=None):
        self.end[self.phase] = layer_weights(self.model)


class InterruptAt(keras.callbacks.Callback):
    def __init__(self, epoch):
        super().__init__()
        self.epoch = epoch

    def on_epoch_end(self, epoch, logs=None):
        if epoch == self.epoch:
            raise KeyboardInterrupt


@pytest.fixture(scope="module")
def embeddings(tmp_path_factory):
    return write_embeddings(tmp_path_factory.mktemp("data") / "embeddings.h5")


@pytest.fixture(scope="module")
def full_run(embeddings, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("runs") / "full"
    watch = Watch()
    result = train(tiny_config(), run_dir, embeddings=embeddings, callbacks=[watch], command="pytest full run")
    return run_dir, result, watch


def sequence(rows):
    return [(row["epoch"], row["phase"]) for row in rows]


def test_run_directory_contents(full_run, embeddings):
    run_dir, result, _ = full_run
    assert result["finished"] and result["epoch"] == len(EXPECTED_SEQUENCE)
    # resolved config: loads back to the config used (embeddings path filled in)
    saved = config_from_dict(yaml.safe_load((run_dir / "config.yaml").read_text()))
    assert saved.data.embeddings == [str(embeddings.resolve())]
    assert saved.model.rnn_units == (8, 8) and saved.training.pretrain.top_k == 3
    run_info = json.loads((run_dir / "run.json").read_text())
    assert run_info["seed"] == saved.training.seed and run_info["version"] == __version__
    assert run_info["command"] == "pytest full run" and run_info["started"]
    assert run_info["git_commit"] == "unknown" or re.fullmatch(r"[0-9a-f]{40}", run_info["git_commit"])
    assert json.loads((run_dir / "class_names.json").read_text()) == CLASS_NAMES
    data = json.loads((run_dir / "data.json").read_text())
    with h5py.File(embeddings, "r") as handle:
        np.testing.assert_array_equal(np.float32(data["pose_mean"]), handle.attrs["pose_mean"])
        np.testing.assert_array_equal(np.float32(data["pose_std"]), handle.attrs["pose_std"])
    assert data["embeddings"] == [str(embeddings.resolve())]
    assert data["layout"] == "paper" and data["attributes"]["T"] == T and data["attributes"]["S"] == 75
    assert data["train_samples"] == sum(TRAIN_COUNTS.values()) and data["valid_samples"] == sum(VALID_COUNTS.values())
    # pre-training subset: the 3 most frequent training classes, 0.2 held out per class
    ranked = sorted(TRAIN_COUNTS, key=lambda label: -TRAIN_COUNTS[label])[:3]
    assert data["pretrain"]["classes"] == sorted(ranked)
    assert data["pretrain"]["class_names"] == [CLASS_NAMES[label] for label in sorted(ranked)]
    subset = sum(TRAIN_COUNTS[label] for label in ranked)
    held_out = sum(max(1, round(TRAIN_COUNTS[label] * 0.2)) for label in ranked)
    assert (data["pretrain"]["train_samples"], data["pretrain"]["valid_samples"]) == (subset - held_out, held_out)
    for name in ("checkpoints/last.keras", "checkpoints/best.keras", "checkpoints/pretrain.keras", "head.keras"):
        assert (run_dir / name).is_file(), name
    state = json.loads((run_dir / "state.json").read_text())
    assert state["finished"] and state["epoch"] == 6 and state["phase"] == "all" and state["transferred"]
    assert state["schedule"] == [["pretrain", 0, 1], ["head", 1, 3], ["last_rnn", 3, 4], ["all_rnn", 4, 5], ["all", 5, 6]]
    assert state["phase_index"] == 4


def test_history_csv_names_the_phase(full_run):
    run_dir, _, _ = full_run
    with (run_dir / "history.csv").open(newline="") as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames) == HISTORY_COLUMNS
        rows = list(reader)
    assert [(int(row["epoch"]), row["phase"]) for row in rows] == EXPECTED_SEQUENCE
    for row in rows:
        for key in ("loss", "accuracy", "val_loss", "val_accuracy", "lr"):
            assert np.isfinite(float(row[key])), (row, key)
    rates = {int(row["epoch"]): float(row["lr"]) for row in rows}
    # pre-training: constant 1e-5; each transfer phase restarts the decay with a fresh Adam:
    # lr / (1 + decay * iterations), iterations = TRAIN_STEPS per epoch of that phase
    assert rates[0] == pytest.approx(1e-5, rel=1e-6)
    assert rates[1] == pytest.approx(1e-3 / (1 + 1e-3 * TRAIN_STEPS), rel=1e-6)
    assert rates[2] == pytest.approx(1e-3 / (1 + 1e-3 * 2 * TRAIN_STEPS), rel=1e-6)
    for epoch in (3, 4, 5):
        assert rates[epoch] == pytest.approx(1e-3 / (1 + 1e-3 * TRAIN_STEPS), rel=1e-6)
    # best.keras follows the best validation accuracy of the transfer phases
    state = json.loads((run_dir / "state.json").read_text())
    transfer = [row for row in read_history(run_dir / "history.csv") if row["phase"] != "pretrain"]
    assert state["best"] == pytest.approx(max(row["val_accuracy"] for row in transfer))


def test_pretrain_to_transfer_replaces_only_the_classifier(full_run):
    run_dir, result, watch = full_run
    pretrained = keras.saving.load_model(run_dir / "checkpoints" / "pretrain.keras", compile=False)
    assert pretrained.get_layer("dynamic_gesture").units == 3
    transferred = watch.models["head"]
    assert transferred.get_layer("dynamic_gesture").units == len(CLASS_NAMES)
    assert transferred is not watch.models["pretrain"]
    before = layer_weights(pretrained)
    after = watch.begin["head"]  # the transferred model before its first update
    assert set(before) == set(after)
    for name, weights in before.items():
        same = len(weights) == len(after[name]) and all(
            a.shape == b.shape and np.array_equal(a, b) for a, b in zip(weights, after[name])
        )
        assert same == (name not in CLASSIFIER), name
    # during the head phase only the classifier moved; everything else stayed bit-identical
    for name, weights in watch.begin["head"].items():
        moved = any(not np.array_equal(a, b) for a, b in zip(weights, watch.end["head"][name]))
        assert moved == (name in CLASSIFIER), name
    # the exported head is the best validation checkpoint (training.checkpoint.export=best)
    final = layer_weights(keras.saving.load_model(run_dir / "head.keras"))
    best = layer_weights(keras.saving.load_model(run_dir / "checkpoints" / "best.keras"))
    for name, weights in best.items():
        assert all(np.array_equal(a, b) for a, b in zip(weights, final[name])), name


def test_resume_continues_in_the_right_phase_and_epoch(embeddings, tmp_path):
    run_dir = tmp_path / "run"
    config = tiny_config()
    # 1st interruption: right after the pre-training epoch, before the transfer
    with pytest.raises(KeyboardInterrupt):
        train(config, run_dir, embeddings=embeddings, callbacks=[InterruptAt(0)])
    state = json.loads((run_dir / "state.json").read_text())
    assert (state["epoch"], state["phase"], state["transferred"]) == (1, "pretrain", False)
    with pytest.raises(ValueError, match="already holds a run"):
        train(config, run_dir, embeddings=embeddings)
    # 2nd interruption: after the first of the two `head` epochs (inside a phase)
    with pytest.raises(KeyboardInterrupt):
        train(config, run_dir, resume=True, embeddings=embeddings, callbacks=[InterruptAt(1)])
    state = json.loads((run_dir / "state.json").read_text())
    assert (state["epoch"], state["phase"], state["transferred"]) == (2, "head", True)
    assert sequence(read_history(run_dir / "history.csv")) == EXPECTED_SEQUENCE[:2]
    # resume to the end
    watch = Watch()
    result = train(config, run_dir, resume=True, embeddings=embeddings, callbacks=[watch])
    assert result["finished"] and result["epoch"] == 6
    rows = read_history(run_dir / "history.csv")
    assert sequence(rows) == EXPECTED_SEQUENCE
    assert [boundary for boundary in result["boundaries"]] == [("head", 2, 3), ("last_rnn", 3, 4), ("all_rnn", 4, 5), ("all", 5, 6)]
    # the interrupted phase continued with its restored optimizer (decay not restarted) ...
    assert rows[2]["lr"] == pytest.approx(1e-3 / (1 + 1e-3 * 2 * TRAIN_STEPS), rel=1e-6)
    # ... and the transfer happened once: 5 outputs, weights loaded from the checkpoint
    assert watch.models["head"].get_layer("dynamic_gesture").units == len(CLASS_NAMES)
    for name, weights in watch.begin["head"].items():
        moved = any(not np.array_equal(a, b) for a, b in zip(weights, watch.end["head"][name]))
        assert moved == (name in CLASSIFIER), name
    run_info = json.loads((run_dir / "run.json").read_text())
    assert [item["epoch"] for item in run_info["resumed"]] == [1, 2]
    assert json.loads((run_dir / "state.json").read_text())["finished"]


def test_mirrored_strategy_runs_through_the_cli(embeddings, tmp_path, capsys):
    run_dir = tmp_path / "mirrored"
    overrides = TINY + [
        "training.strategy=mirrored",
        "training.run_eagerly=false",
        "training.pretrain.enabled=false",
        "training.phases.head=0",
        "training.phases.last_rnn=0",
        "training.phases.all_rnn=0",
        "training.phases.all=1",
    ]
    detector = tmp_path / "detector.keras"
    keras.Sequential([keras.Input((3,)), keras.layers.Dense(2)], name="detector").save(detector)
    overrides += [f"data.static_detector={detector}", "training.steps_per_epoch=2"]
    argv = ["train", "--config", "demo", "--run", str(run_dir), "--embeddings", str(embeddings)]
    for item in overrides:
        argv += ["--set", item]
    assert stadnet_main(argv) == 0
    assert "1 epochs" in capsys.readouterr().out
    rows = read_history(run_dir / "history.csv")
    assert sequence(rows) == [(0, "all")]
    # steps_per_epoch=2 (repeating stream): 2 optimizer steps -> lr / (1 + decay * 2)
    assert rows[0]["lr"] == pytest.approx(1e-3 / (1 + 1e-3 * 2), rel=1e-6)
    run_info = json.loads((run_dir / "run.json").read_text())
    assert run_info["strategy"] == "mirrored" and run_info["replicas"] >= 1
    assert run_info["command"].startswith("stadnet train --config demo --run ")
    assert (run_dir / "static_detector.keras").read_bytes() == detector.read_bytes()
    head = keras.saving.load_model(run_dir / "head.keras")
    assert head.get_layer("dynamic_gesture").units == len(CLASS_NAMES)
    # no pre-training: no pretrain checkpoint, and the model started with all classes
    assert not (run_dir / "checkpoints" / "pretrain.keras").exists()
    # resuming a finished run does nothing more
    assert stadnet_main(["train", "--run", str(run_dir), "--resume", "--set", "training.verbose=0"]) == 0
    assert sequence(read_history(run_dir / "history.csv")) == [(0, "all")]
    (run_dir / "config.yaml").unlink()  # --resume reads the run's config through RunDirectory
    capsys.readouterr()
    assert stadnet_main(["train", "--run", str(run_dir), "--resume"]) == 2
    assert f"{run_dir}: no config.yaml (the resolved config" in capsys.readouterr().err


def test_bad_inputs_give_clear_errors(embeddings, tmp_path, capsys):
    with pytest.raises(ValueError, match="no embeddings file"):
        train(tiny_config(), tmp_path / "a")
    with pytest.raises(ValueError, match="model.embedding_dim=32"):
        train(tiny_config("model.embedding_dim=32"), tmp_path / "b", embeddings=embeddings)
    with pytest.raises(ValueError, match="nothing to resume"):
        train(tiny_config(), tmp_path / "c", resume=True, embeddings=embeddings)
    with pytest.raises(ValueError, match="static detector not found"):
        train(tiny_config(f"data.static_detector={tmp_path / 'none.keras'}"), tmp_path / "f", embeddings=embeddings)
    with pytest.raises(ValueError, match="embeddings file not found"):
        train(tiny_config(), tmp_path / "g", embeddings=tmp_path / "missing.h5")
    code = stadnet_main(["train", "--config", "demo", "--run", str(tmp_path / "d"), "--set", "training.bogus=1"])
    assert code == 2 and "unknown config key 'training.bogus'" in capsys.readouterr().err
    assert stadnet_main(["train", "--run", str(tmp_path / "e")]) == 2
    assert "--config is required" in capsys.readouterr().err


def test_null_dimensions_are_taken_from_the_file(embeddings):
    config = load_config("demo")  # sequence_length, embedding_dim, pose_dim: null
    assert config.model.embedding_dim is None
    data = load_training_data(config, embeddings)
    assert (data.sequence_length, data.embedding_dim, data.pose_dim) == (T, EMBEDDING_DIM, POSE_DIM)
    assert data.valid_source == "split 'valid'"


def test_several_embeddings_files_are_pooled(embeddings, tmp_path):
    second = write_embeddings(tmp_path / "second.h5", seed=1)
    config = tiny_config()
    data = load_training_data(config, [embeddings, second])
    assert [len(indices) for indices in data.train] == [sum(TRAIN_COUNTS.values())] * 2
    assert data.class_names == CLASS_NAMES and data.embedding_dim == EMBEDDING_DIM
    dataset = make_dataset(data.files, data.train, BATCH, seed=3)
    assert int(dataset.cardinality()) == 2 * TRAIN_STEPS
    labels = np.concatenate([np.asarray(batch_labels) for _, batch_labels in dataset])
    expected = np.repeat(list(TRAIN_COUNTS), list(TRAIN_COUNTS.values()))
    np.testing.assert_array_equal(np.sort(labels), np.sort(np.concatenate([expected, expected])))
    # pre-training subset over both files: same classes, labels renumbered 0..2
    subset = make_dataset(data.files, data.pretrain_train, BATCH, classes=data.pretrain_classes, shuffle=False)
    pretrain_labels = np.concatenate([np.asarray(batch_labels) for _, batch_labels in subset])
    assert set(pretrain_labels.tolist()) == {0, 1, 2}
    assert len(pretrain_labels) == sum(len(indices) for indices in data.pretrain_train)


def test_strategies_and_chief():
    import tensorflow as tf

    from stadnet_keras.training.trainer import is_chief, make_strategy

    assert make_strategy("default") is tf.distribute.get_strategy()
    with pytest.raises(ValueError, match="default, mirrored or multi_worker"):
        make_strategy("horovod")

    class Resolver:
        def __init__(self, task_type, task_id, cluster):
            self.task_type, self.task_id, self.cluster = task_type, task_id, cluster

        def cluster_spec(self):
            return tf.train.ClusterSpec(self.cluster)

    class Strategy:
        def __init__(self, resolver):
            self.cluster_resolver = resolver

    workers = {"worker": ["a:1", "b:1"]}
    with_chief = {"chief": ["c:1"], "worker": ["a:1", "b:1"]}
    assert is_chief(tf.distribute.get_strategy())
    assert is_chief(Strategy(Resolver("worker", 0, workers)))
    assert not is_chief(Strategy(Resolver("worker", 1, workers)))
    assert is_chief(Strategy(Resolver("chief", 0, with_chief)))
    assert not is_chief(Strategy(Resolver("worker", 0, with_chief)))
