"""RunDirectory: the trainer writes a run, and every reader finds the same head, detector and names.

Readers checked against one trained run: ``RunDirectory`` itself, ``inference.load_run``
(predict / stream), ``evaluation.evaluate_run``, the notebooks' ``find_run`` /
``run_class_names`` / ``run_summary`` and the benchmarks' ``resolve_run``. Then the one
model fallback order, the detector fallback, a one-line error for each missing piece and
the write side.
"""

import importlib.util
import sys

import keras
import numpy as np
import pytest

from stadnet_keras import __version__
from stadnet_keras.models.stadnet import StaDNetHead, build_stadnet_head
from stadnet_keras.training.run_directory import MODEL_ORDER, RunDirectory
from stadnet_keras.training.trainer import train
from tests.conftest import PROJECT_ROOT
from tests.training.test_trainer import CLASS_NAMES, T, tiny_config, write_embeddings

SCHEDULE = ["training.pretrain.enabled=false", "training.phases.head=1", "training.phases.last_rnn=0",
            "training.phases.all_rnn=0", "training.phases.all=1"]


def weights_of(model):
    return [np.asarray(keras.ops.convert_to_numpy(weight)) for weight in model.weights]


def assert_same_weights(first, second):
    a, b = weights_of(first), weights_of(second)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def stand_in_detector():
    """A small model with the static detector's interface (75-px crops in, embedding + probabilities out)."""
    images = keras.Input((75, 75, 3), name="image")
    pooled = keras.layers.GlobalAveragePooling2D()(images)
    embedding = keras.layers.Dense(16, name="embedding")(pooled)
    probabilities = keras.layers.Dense(4, activation="softmax", name="static_gesture")(embedding)
    return keras.Model(images, {"embedding": embedding, "static_gesture": probabilities}, name="detector")


def tiny_head(num_classes):
    return build_stadnet_head(num_classes, sequence_length=2, embedding_dim=4, pose_dim=3, pose_units=2,
                              fusion_units=2, rnn_units=(2,), dynamic_units=2)


def _import(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A real (tiny) run written by the trainer in the `make demo` layout: ROOT/train."""
    root = tmp_path_factory.mktemp("run_directory")
    embeddings = write_embeddings(root / "embeddings.h5")
    detector = stand_in_detector()
    detector.save(root / "static_detector.keras")
    config = tiny_config(*SCHEDULE, f"data.static_detector={root / 'static_detector.keras'}")
    train(config, root / "train", embeddings=embeddings, command="pytest run directory")
    return root, embeddings, detector, config


def test_every_reader_finds_what_the_trainer_wrote(trained, tmp_path):
    from stadnet_keras.evaluation.evaluate import evaluate_run
    from stadnet_keras.inference import load_run

    root, embeddings, detector, config = trained
    run = RunDirectory.find(root)  # the make-demo layout: ROOT/train
    assert run.path == root / "train" and RunDirectory.find(root / "train").path == run.path
    assert run.model_path() == run.file("head.keras")
    head = run.load_head()
    assert isinstance(head, StaDNetHead) and head.num_classes == len(CLASS_NAMES)
    assert_same_weights(head, keras.saving.load_model(run.file("checkpoints/best.keras"), compile=False))  # export: best
    assert run.class_names() == CLASS_NAMES and run.layout() == "paper"
    assert run.embeddings() == [embeddings.resolve()]
    assert run.static_detector_path() == run.file("static_detector.keras")
    assert run.config().model.rnn_units == config.model.rnn_units
    assert run.config(["training.batch_size=3"]).training.batch_size == 3 != config.training.batch_size  # --resume --set
    provenance = run.provenance()
    assert (provenance["seed"], provenance["version"], provenance["command"]) == (config.training.seed, __version__,
                                                                                  "pytest run directory")
    assert [row["phase"] for row in run.history()] == ["head", "all"]
    assert run.state()["finished"]

    artifacts = load_run(run.path)  # stadnet predict / stream
    assert artifacts.class_names == CLASS_NAMES and artifacts.layout == "paper" and artifacts.sequence_length == T
    assert_same_weights(artifacts.head, head)
    assert_same_weights(artifacts.static_detector, detector)
    assert artifacts.crop_size == 75 and artifacts.static_class_names == ("0", "1", "2", "3")

    report = evaluate_run(run.path, split="valid", out=tmp_path / "evaluation", timing_repeats=0)  # stadnet evaluate
    assert report["model"] == str(run.model_path()) and report["embeddings"] == [str(embeddings.resolve())]
    assert report["provenance"]["detector"] == "static.keras" and report["dataset"] == "custom"
    assert all(name in (tmp_path / "evaluation" / "per_class.csv").read_text() for name in CLASS_NAMES)

    notebooks = _import(PROJECT_ROOT / "notebooks" / "notebook_utils.py", "notebook_utils_under_test")
    assert notebooks.find_run(root) == run.path and notebooks.run_class_names(run.path) == CLASS_NAMES
    summary = notebooks.run_summary(run.path)
    assert summary["epochs_per_phase"] == {"head": 1, "all": 1} and summary["seed"] == config.training.seed

    runner = _import(PROJECT_ROOT / "benchmarks" / "run_all.py", "run_all_under_test")
    assert runner.resolve_run(run.path) == run.path.resolve()


def test_one_model_fallback_order(tmp_path):
    """head.keras, then checkpoints/best.keras, then checkpoints/last.keras; never pretrain.keras."""
    run = RunDirectory(tmp_path / "run").create()
    for name, classes in (("checkpoints/pretrain.keras", 2), (RunDirectory.LAST, 3), (RunDirectory.BEST, 4),
                          (RunDirectory.HEAD, 5)):
        run.save_model(tiny_head(classes), name)
    assert MODEL_ORDER == ("head.keras", "checkpoints/best.keras", "checkpoints/last.keras")
    for name, classes in zip(MODEL_ORDER, (5, 4, 3)):
        assert run.model_path() == run.file(name) and run.load_head().num_classes == classes
        run.file(name).unlink()
    assert not run.has_model()
    with pytest.raises(ValueError, match="no trained model; expected head.keras, checkpoints/best.keras, checkpoints/last.keras"):
        run.model_path()


def test_static_detector_fallback(tmp_path):
    run = RunDirectory(tmp_path / "run").create()
    elsewhere = tmp_path / "detector.keras"
    elsewhere.write_bytes(b"detector")
    run.write_data({"embeddings": [], "static_detector": str(elsewhere), "layout": "paper"})
    assert run.static_detector_path() == elsewhere  # no copy in the run: the recorded file
    run.copy_static_detector(elsewhere)
    assert run.static_detector_path() == run.file("static_detector.keras")  # the copy first
    elsewhere.write_bytes(b"changed")
    run.copy_static_detector(elsewhere)
    assert run.file("static_detector.keras").read_bytes() == b"detector"  # copied once
    run.file("static_detector.keras").unlink()
    elsewhere.unlink()
    with pytest.raises(ValueError, match=r"no static detector .*names '.*detector.keras', which does not exist"):
        run.static_detector_path()


def _one_line(call, pattern, run_path):
    with pytest.raises(ValueError, match=pattern) as error:
        call()
    message = str(error.value)
    assert "\n" not in message and "Received: " in message and str(run_path) in message, message


def test_one_line_errors_name_the_run_and_what_is_missing(tmp_path):
    missing = RunDirectory(tmp_path / "nowhere")
    for call in (missing.model_path, missing.class_names, missing.data, missing.provenance, missing.config_path,
                 missing.static_detector_path):
        _one_line(call, "not a training run directory", missing.path)
    _one_line(lambda: RunDirectory.find(tmp_path), "not a training run", tmp_path)

    run = RunDirectory(tmp_path / "run").create()
    _one_line(run.model_path, "no trained model", run.path)
    _one_line(run.class_names, r"no class_names.json \(the dynamic class names", run.path)
    _one_line(run.layout, "no data.json", run.path)
    _one_line(run.provenance, r"no run.json \(the run's seed, version and git commit", run.path)
    _one_line(run.config_path, "no config.yaml", run.path)
    _one_line(run.static_detector_path, "no static detector.*names no detector", run.path)
    run.write_class_names(["a", "b"])
    _one_line(lambda: run.class_names(num_classes=3), "expected a list of 3 class names.*Received: 2", run.path)
    run.file("data.json").write_text('{"embeddings": []}')
    _one_line(run.layout, "no 'layout' entry", run.path)
    _one_line(run.embeddings, "'embeddings' must list the embeddings files", run.path)
    _one_line(lambda: run.write_data({"embeddings": []}), r"needs the keys \['static_detector', 'layout'\]", run.path)
    keras.Sequential([keras.Input((3,)), keras.layers.Dense(2)], name="other").save(run.file("head.keras"))
    _one_line(run.load_head, "expected the StaDNetHead.*Received: Sequential 'other'", run.path)


def test_write_side_round_trips(tmp_path):
    run = RunDirectory(tmp_path / "run").create()
    rows = [{"epoch": 0, "phase": "head", "loss": 1.5, "accuracy": 0.25, "val_loss": None, "val_accuracy": None,
             "lr": 1e-3}, {"epoch": 1, "phase": "all", "loss": 1.0, "accuracy": 0.5, "val_loss": 1.2,
                           "val_accuracy": 0.4, "lr": 5e-4}]
    run.write_history(rows)
    assert run.history() == rows
    first = run.write_provenance(7, "stadnet train a", "mirrored", 2)
    assert (first["seed"], first["strategy"], first["replicas"], first["resumed"]) == (7, "mirrored", 2, [])
    run.write_provenance(8, "stadnet train --resume", resume_epoch=3)
    info = run.provenance()
    assert info["seed"] == 7 and [(item["epoch"], item["command"]) for item in info["resumed"]] == [(3, "stadnet train --resume")]
    run.write_state({"epoch": 2, "finished": False})
    assert run.state() == {"epoch": 2, "finished": False}
    run.write_data({"embeddings": ["../e.h5"], "static_detector": None, "layout": "released",
                    "pose_mean": np.float32([1.5, 2.0]), "attributes": {"T": np.int64(4)}})
    assert run.layout() == "released" and run.data()["pose_mean"] == [1.5, 2.0] and run.data()["attributes"] == {"T": 4}
    best = run.save_model(tiny_head(3), RunDirectory.BEST)
    assert run.export_head().read_bytes() == best.read_bytes()
    assert run.evaluation_dir("valid") == run.path / "evaluation" / "valid"
    assert sorted(item.name for item in run.path.iterdir() if item.name.startswith(".")) == []  # no temporary left


def test_a_run_tells_a_preset_where_it_came_from_and_how_it_scored(trained):
    from stadnet_keras.evaluation.evaluate import evaluate_run
    from stadnet_keras.training.run_directory import open_run

    root, embeddings, detector, config = trained
    run = open_run(root / "train")
    assert isinstance(run, RunDirectory)
    report = evaluate_run(run.path, split="valid", out=run.evaluation_dir("valid"), timing_repeats=0)
    about = run.model_metadata()
    assert about["source"] == run.source() == {
        "path": str(run.path.resolve()), "seed": config.training.seed, "git_commit": run.provenance()["git_commit"],
        "trained_with": __version__, "started": run.provenance()["started"], "command": "pytest run directory"}
    data = run.data()
    assert about["training_data"]["embeddings"] == [str(embeddings)] and about["training_data"]["dataset"] == "custom"
    assert about["training_data"]["train_samples"] == data["train_samples"] > 0
    assert about["metrics"]["evaluation"]["valid"]["top1_accuracy"] == report["top1_accuracy"]
    assert about["metrics"]["evaluation"]["valid"]["num_samples"] == report["num_samples"]
    assert about["metrics"]["last_epoch"] == run.history()[-1]
    assert run.model_files() == {"head": run.file("head.keras"), "static_detector": run.file("static_detector.keras")}
    assert run.depth_weights() is None and run.depth_estimators() is None  # prepared with the shipped estimators


def test_the_depth_weights_a_run_was_prepared_with(tmp_path):
    run = RunDirectory(tmp_path / "run").create()
    folder = tmp_path / "my_depth"
    folder.mkdir()
    run.write_data({"embeddings": [], "static_detector": None, "layout": "paper",
                    "attributes": {"config": {"prepare": {"depth_weights": str(folder)}}}})
    assert run.depth_weights() == folder
    folder.rmdir()
    _one_line(run.depth_weights, "prepared with the depth estimators in .*my_depth, which no longer exists", run.path)
