"""evaluate_run on a tiny fake run directory built here; metrics equal those from model.predict."""

import argparse
import csv
import json

import h5py
import keras
import numpy as np
import pytest

from stadnet_keras.evaluation import cli as evaluate_cli
from stadnet_keras.evaluation import evaluate

T, DIM, NUM_CLASSES, NUM_STATIC = 4, 8, 6, 10
INPUTS = ("left_embedding", "right_embedding", "pose")
# Interleaved splits, so the rows of a split are not one contiguous block.
SPLITS = ["train", "valid", "test", "test", "valid", "train", "test"] * 6  # 42 videos, 18 test
CLASS_NAMES = [f"gesture_{index}" for index in range(NUM_CLASSES)]
HISTORY = [("head", 3), ("last_rnn", 2), ("all_rnn", 2), ("all", 3)]


def _tiny_head():
    inputs = {name: keras.Input(shape=(T, DIM), name=name) for name in INPUTS}
    fused = keras.layers.Concatenate(name="fusion")([inputs[name] for name in INPUTS])
    pooled = keras.layers.GlobalAveragePooling1D(name="pool")(fused)
    outputs = keras.layers.Dense(
        NUM_CLASSES, activation="softmax", name="dynamic_gesture",
        kernel_initializer=keras.initializers.RandomNormal(stddev=2.0, seed=1),
    )(pooled)
    return keras.Model([inputs[name] for name in INPUTS], outputs, name="tiny_head")


def _write_embeddings(path, model, rng):
    count = len(SPLITS)
    arrays = {
        "left_embedding": rng.normal(size=(count, T, DIM)).astype(np.float16),
        "right_embedding": rng.normal(size=(count, T, DIM)).astype(np.float16),
        "pose": rng.normal(size=(count, T, DIM)).astype(np.float32),
    }
    predicted = np.argmax(model.predict({k: v.astype(np.float32) for k, v in arrays.items()}, verbose=0), axis=1)
    # about 60% of the labels agree with the model, so metrics are neither 0 nor 1
    labels = np.where(rng.random(count) < 0.6, predicted, rng.integers(0, NUM_CLASSES, size=count)).astype(np.int32)
    with h5py.File(path, "w") as handle:
        for name, values in arrays.items():
            handle.create_dataset(name, data=values, chunks=(1,) + values.shape[1:])
        handle.create_dataset("static_left", data=rng.random((count, T, NUM_STATIC)).astype(np.float16))
        handle.create_dataset("static_right", data=rng.random((count, T, NUM_STATIC)).astype(np.float16))
        handle.create_dataset("hand_present", data=np.ones((count, T, 2), np.uint8))
        handle.create_dataset("label", data=labels)
        handle.create_dataset("length", data=np.full(count, T, np.int16))
        handle.create_dataset("video", data=[f"videos/{i:03d}.avi" for i in range(count)], dtype=h5py.string_dtype())
        handle.create_dataset("split", data=SPLITS, dtype=h5py.string_dtype())
        handle.attrs.update(
            fps=10.0, T=T, S=75, layout="paper", version="0.1.0", config=json.dumps({"source": "test"}),
            class_names=json.dumps(CLASS_NAMES), pose_mean=np.zeros(DIM), pose_std=np.ones(DIM),
        )


def _write_history(path):
    epoch, lines = 0, ["epoch,phase,loss,accuracy,val_loss,val_accuracy,lr"]
    for phase, count in HISTORY:
        for _ in range(count):
            lines.append(f"{epoch},{phase},{2.0 / (epoch + 1):.4f},{epoch / 12:.4f},{2.1 / (epoch + 1):.4f},{epoch / 13:.4f},0.001")
            epoch += 1
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def fake_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("evaluate")
    run_dir = root / "run"
    (run_dir / "checkpoints").mkdir(parents=True)
    model = _tiny_head()
    model.save(run_dir / "head.keras")
    embeddings = root / "embeddings.h5"
    _write_embeddings(embeddings, model, np.random.default_rng(0))
    _write_history(run_dir / "history.csv")
    (run_dir / "class_names.json").write_text(json.dumps(CLASS_NAMES))
    # as the trainer writes it: a list of absolute paths (+ descriptive flags here)
    (run_dir / "data.json").write_text(
        json.dumps({"embeddings": [str(embeddings)], "split_scheme": "paper", "dataset": "isogd", "synthetic": True})
    )
    return run_dir, embeddings, model


def _direct_predictions(model, embeddings, split):
    with h5py.File(embeddings, "r") as handle:
        rows = np.array([s.decode() if isinstance(s, bytes) else s for s in handle["split"][...]]) == split
        inputs = {name: handle[name][...][rows].astype(np.float32) for name in INPUTS}
        labels = handle["label"][...][rows].astype(int)
    return model.predict(inputs, verbose=0), labels


def _hand_metrics(probabilities, labels):
    order = np.argsort(-probabilities, axis=1, kind="stable")
    predicted = order[:, 0]
    recalls = [np.mean(predicted[labels == c] == c) for c in np.unique(labels)]
    confident = [probabilities[i, labels[i]] > 0.65 and predicted[i] == labels[i] for i in range(len(labels))]
    counts = np.zeros((NUM_CLASSES, NUM_CLASSES))
    for label, prediction in zip(labels, predicted):
        counts[label, prediction] += 1
    sums = counts.sum(axis=1, keepdims=True)
    return {
        "top1_accuracy": np.mean(predicted == labels),
        "top5_accuracy": np.mean([labels[i] in order[i, :5] for i in range(len(labels))]),
        "mean_class_accuracy": np.mean(recalls),
        "thresholded_accuracy": np.mean(confident),
    }, np.divide(counts, sums, out=np.zeros_like(counts), where=sums > 0), counts


@pytest.fixture(scope="module")
def evaluated(fake_run, tmp_path_factory):
    run_dir, _, _ = fake_run
    out = tmp_path_factory.mktemp("out")
    return evaluate.evaluate_run(run_dir, split="test", out=out, batch_size=5, timing_repeats=3, timing_warmup=1), out


def test_files_written(evaluated):
    report, out = evaluated
    for name in ("metrics.json", "per_class.csv", "confusion.png", "confusion.csv", "training_curves.png", "results.md",
                 "predictions.csv", "confusion_counts.csv", "classification_report.json"):
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 0
    assert (out / "confusion.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "metrics.json").read_text()) == report
    assert not list(out.glob(".*"))  # no temporary files left


def test_metrics_equal_direct_model_predict(fake_run, evaluated):
    run_dir, embeddings, model = fake_run
    report, out = evaluated
    probabilities, labels = _direct_predictions(model, embeddings, "test")
    expected, normalised, counts = _hand_metrics(probabilities, labels)
    assert report["num_samples"] == SPLITS.count("test") == len(labels)
    assert 0.0 < report["top1_accuracy"] < 1.0
    for key, value in expected.items():
        assert report[key] == pytest.approx(value, abs=1e-12), key
    assert report["threshold"] == 0.65 and report["split"] == "test"
    with open(out / "confusion.csv", newline="") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["true\\predicted"] + CLASS_NAMES
    assert [row[0] for row in rows[1:]] == CLASS_NAMES
    np.testing.assert_allclose(np.array([row[1:] for row in rows[1:]], dtype=float), normalised, atol=1e-6)
    with open(out / "per_class.csv", newline="") as stream:
        per_class = list(csv.DictReader(stream))
    assert [int(row["support"]) for row in per_class] == list(np.bincount(labels, minlength=NUM_CLASSES))
    assert [int(row["correct"]) for row in per_class] == [int(counts[c, c]) for c in range(NUM_CLASSES)]
    assert [row["name"] for row in per_class] == CLASS_NAMES
    classification = json.loads((out / "classification_report.json").read_text())
    recall = [classification[name]["recall"] for name in CLASS_NAMES]
    support = np.bincount(labels, minlength=NUM_CLASSES)
    np.testing.assert_allclose(recall, [counts[c, c] / max(support[c], 1) for c in range(NUM_CLASSES)])
    # valid column of the table: top-1 on the valid rows
    valid_probabilities, valid_labels = _direct_predictions(model, embeddings, "valid")
    assert report["top1_by_split"]["valid"] == pytest.approx(np.mean(np.argmax(valid_probabilities, 1) == valid_labels))
    with open(out / "predictions.csv", newline="") as stream:
        predictions = list(csv.DictReader(stream))
    assert [int(row["predicted"]) for row in predictions] == list(np.argmax(probabilities, axis=1))


def test_results_and_provenance(evaluated):
    report, out = evaluated
    text = (out / "results.md").read_text()
    assert "stadnet-keras (this run, split=paper)" in text
    assert "86.69" in text and "NOT a reproduction" in text  # isogd + synthetic from data.json
    assert report["dataset"] == "chalearn" and report["synthetic"] is True and report["split_scheme"] == "paper"
    assert report["model"].endswith("head.keras")
    methods = [timing["method"] for timing in report["timings"]]
    assert methods == ["head (precomputed embeddings, batch 1, predict)", "head (precomputed embeddings, batch 1, predict_on_batch)"]
    assert all(t["repeats"] == 3 and t["warmup"] == 1 and t["device"] == report["device"] for t in report["timings"])
    assert all(f"{t['median_ms']:.2f}" in text for t in report["timings"])
    assert report["device"] in text


def test_best_checkpoint_fallback_and_explicit_embeddings(fake_run, tmp_path):
    run_dir, embeddings, model = fake_run
    other = tmp_path / "run"
    (other / "checkpoints").mkdir(parents=True)
    model.save(other / "checkpoints" / "best.keras")
    report = evaluate.evaluate_run(other, embeddings=embeddings, split="valid", out=tmp_path / "out", timing_repeats=0)
    assert report["model"].endswith("best.keras")
    probabilities, labels = _direct_predictions(model, embeddings, "valid")
    assert report["top1_accuracy"] == pytest.approx(np.mean(np.argmax(probabilities, 1) == labels))
    assert report["timings"] == [] and report["dataset"] == "custom" and report["synthetic"] is False
    assert not (tmp_path / "out" / "training_curves.png").exists()  # no history.csv
    # class names come from the file's attribute when the run has none
    with open(tmp_path / "out" / "per_class.csv", newline="") as stream:
        assert [row["name"] for row in csv.DictReader(stream)] == CLASS_NAMES


def test_cli_run_and_dispatcher(fake_run, tmp_path, capsys):
    run_dir, embeddings, _ = fake_run
    parser = argparse.ArgumentParser()
    evaluate_cli.configure_parser(parser)
    args = parser.parse_args(["--run", str(run_dir), "--split", "test", "--out", str(tmp_path / "a"),
                              "--dataset", "praxis", "--timing-repeats", "0"])
    assert evaluate_cli.run(args) == 0
    assert "top-1" in capsys.readouterr().out
    assert "99.60" in (tmp_path / "a" / "results.md").read_text()

    from stadnet_keras.cli import main

    status = main(["evaluate", "--run", str(run_dir), "--embeddings", str(embeddings), "--out", str(tmp_path / "b"),
                   "--timing-repeats", "0"])
    assert status == 0 and (tmp_path / "b" / "metrics.json").is_file()
    assert main(["evaluate", "--run", str(tmp_path / "missing")]) == 2


def test_bad_inputs(fake_run, tmp_path):
    run_dir, embeddings, _ = fake_run
    with pytest.raises(FileNotFoundError):
        evaluate.evaluate_run(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="head.keras"):
        evaluate.evaluate_run(empty)
    no_data = tmp_path / "no_data"
    no_data.mkdir()
    (no_data / "head.keras").write_bytes((run_dir / "head.keras").read_bytes())
    with pytest.raises(ValueError, match="Received"):
        evaluate.evaluate_run(no_data, timing_repeats=0)
    with pytest.raises(ValueError, match="no videos in split 'dev'"):
        evaluate.evaluate_run(run_dir, split="dev", out=tmp_path / "x", timing_repeats=0)
    broken = tmp_path / "broken.h5"
    with h5py.File(embeddings, "r") as source, h5py.File(broken, "w") as target:
        for name in ("left_embedding", "right_embedding", "label", "split"):
            source.copy(name, target)
    with pytest.raises(ValueError, match="no dataset 'pose'.*Received"):
        evaluate.evaluate_run(run_dir, embeddings=broken, out=tmp_path / "y", timing_repeats=0)
    with pytest.raises(ValueError, match="Received"):
        evaluate.evaluate_run(run_dir, dataset="imagenet")


def _copy_with_config(source, target, config):
    with h5py.File(source, "r") as original, h5py.File(target, "w") as copy:
        for name in original:
            original.copy(name, copy)
        copy.attrs.update(dict(original.attrs))
        copy.attrs["config"] = json.dumps(config)


def test_dataset_split_and_synthetic_detection(tmp_path):
    synth_root = tmp_path / "synth"
    synth_root.mkdir()
    (synth_root / "synth.json").write_text("{}")
    prepared = {"prepare": {"size": 75}, "source": {"kind": "isogd", "root": str(synth_root), "split": "paper"}}
    assert evaluate._describe_dataset(None, {"file": prepared}) == ("chalearn", True, "paper")
    real = {"prepare": {}, "source": {"kind": "isogd", "root": str(tmp_path / "IsoGD"), "split": "official"}}
    assert evaluate._describe_dataset(None, {"file": real}) == ("chalearn", False, "official")
    # a manifest source: the run config's name tells Praxis; a `synthetic:` section is not a flag
    manifest = {"file": {"source": {"kind": "manifest", "path": "/data/praxis.csv"}},
                "config": {"name": "praxis", "synthetic": {"num_classes": 5}}}
    assert evaluate._describe_dataset(None, manifest) == ("praxis", False, None)
    # explicit flags and arguments win
    assert evaluate._describe_dataset(None, {"data": {"synthetic": False}, "file": prepared}) == ("chalearn", False, "paper")
    assert evaluate._describe_dataset("custom", {"data": {"split_scheme": "mine"}}) == ("custom", False, "mine")
    assert evaluate._describe_dataset(None, {"config": {"name": "demo"}}) == ("custom", False, None)


def test_description_from_the_embeddings_file(fake_run, tmp_path):
    _, embeddings, model = fake_run
    other = tmp_path / "run"
    other.mkdir()
    model.save(other / "head.keras")
    (other / "config.yaml").write_text("name: chalearn\ndata:\n  valid_split: valid\n")
    copy = tmp_path / "prepared.h5"
    _copy_with_config(embeddings, copy, {"source": {"kind": "isogd", "root": str(tmp_path / "IsoGD"), "split": "official"}})
    report = evaluate.evaluate_run(other, embeddings=copy, out=tmp_path / "out", timing_repeats=0)
    assert report["dataset"] == "chalearn" and report["split_scheme"] == "official" and report["synthetic"] is False
    text = (tmp_path / "out" / "results.md").read_text()
    assert "stadnet-keras (this run, split=official)" in text and "NOT a reproduction" not in text


def test_pooled_files_give_the_same_metrics(fake_run, evaluated, tmp_path):
    run_dir, embeddings, _ = fake_run
    report, _ = evaluated
    halves = [tmp_path / "a.h5", tmp_path / "b.h5"]
    with h5py.File(embeddings, "r") as source:
        count = source["label"].shape[0]
        for path, rows in zip(halves, (slice(0, count // 2), slice(count // 2, count))):
            with h5py.File(path, "w") as target:
                for name in source:
                    values = source[name][rows]
                    dtype = h5py.string_dtype() if source[name].dtype.kind == "O" else None
                    target.create_dataset(name, data=values, dtype=dtype)
                target.attrs.update(dict(source.attrs))
    pooled = evaluate.evaluate_run(run_dir, embeddings=halves, out=tmp_path / "out", timing_repeats=0)
    for key in ("num_samples", "top1_accuracy", "top5_accuracy", "mean_class_accuracy", "thresholded_accuracy", "top1_by_split"):
        assert pooled[key] == pytest.approx(report[key]), key
    assert pooled["embeddings"] == [str(path.resolve()) for path in halves]


def test_relative_embeddings_path_in_data_json(fake_run, tmp_path):
    _, embeddings, _ = fake_run
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (tmp_path / "emb.h5").write_bytes(embeddings.read_bytes())
    (run_dir / "data.json").write_text(json.dumps({"embeddings": "../emb.h5"}))
    assert evaluate.resolve_embeddings(run_dir) == [(tmp_path / "emb.h5").resolve()]
    (run_dir / "data.json").write_text(json.dumps({"embeddings": {"test": "../emb.h5"}}))
    assert evaluate.resolve_embeddings(run_dir, split="test") == [(tmp_path / "emb.h5").resolve()]
    (run_dir / "data.json").write_text(json.dumps({"embeddings": ["../missing.h5"]}))
    with pytest.raises(FileNotFoundError, match="missing.h5"):
        evaluate.resolve_embeddings(run_dir)


def test_real_stadnet_head_round_trip(fake_run, tmp_path):
    """The package's own head (custom pose_normalization layer, dict inputs) loads and evaluates."""
    stadnet = pytest.importorskip("stadnet_keras.models.stadnet", reason="models module not written yet")
    _, embeddings, _ = fake_run
    head = stadnet.build_stadnet_head(
        NUM_CLASSES, sequence_length=T, embedding_dim=DIM, pose_dim=DIM, pose_units=4, fusion_units=8,
        rnn_units=(4,), dynamic_units=4, pose_mean=np.full(DIM, 0.1), pose_std=np.full(DIM, 2.0),
    )
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    head.save(run_dir / "head.keras")
    report = evaluate.evaluate_run(run_dir, embeddings=embeddings, out=tmp_path / "out", timing_repeats=0)
    probabilities, labels = _direct_predictions(head, embeddings, "test")
    expected, _, _ = _hand_metrics(probabilities, labels)
    for key, value in expected.items():
        assert report[key] == pytest.approx(value, abs=1e-12), key
