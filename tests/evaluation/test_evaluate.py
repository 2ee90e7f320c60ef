"""evaluate_run on a tiny run directory built here; metrics equal those from model.predict.

The run is written through ``RunDirectory``'s write side and the embeddings through the
schema's one writer (``embeddings_writer``) with explicit provenance attributes, which
decide the paper table, the synthetic note and the split named in the results.
"""

import argparse
import csv
import json

import h5py
import numpy as np
import pytest

from stadnet_keras.commands import evaluate as evaluate_command
from stadnet_keras.data.hdf5 import base_attributes, embeddings_writer
from stadnet_keras.evaluation import evaluate
from stadnet_keras.models.stadnet import build_stadnet_head
from stadnet_keras.training.run_directory import RunDirectory

T, DIM, NUM_CLASSES, NUM_STATIC = 4, 8, 6, 10
INPUTS = ("left_embedding", "right_embedding", "pose")
# Interleaved splits, so the rows of a split are not one contiguous block.
SPLITS = ["train", "valid", "test", "test", "valid", "train", "test"] * 6  # 42 videos, 18 test
CLASS_NAMES = [f"gesture_{index}" for index in range(NUM_CLASSES)]
HISTORY = [("head", 3), ("last_rnn", 2), ("all_rnn", 2), ("all", 3)]
#: how the fixture's embeddings were made (its provenance attributes)
PROVENANCE = {"dataset": "chalearn", "synthetic": True, "split_scheme": "paper"}


def _tiny_head():
    """A real StaDNetHead (pose z-scored inside) whose classifier gives confident, varied outputs."""
    head = build_stadnet_head(NUM_CLASSES, sequence_length=T, embedding_dim=DIM, pose_dim=DIM, pose_units=4,
                              fusion_units=8, rnn_units=(4,), dynamic_units=4, pose_mean=np.full(DIM, 0.1),
                              pose_std=np.full(DIM, 2.0))
    classifier = head.get_layer("dynamic_gesture")
    classifier.kernel.assign(np.random.default_rng(1).normal(scale=3.0, size=tuple(classifier.kernel.shape)))
    return head


def write_embeddings(path, arrays, labels, splits=SPLITS, **origin):
    """An embeddings file through ``embeddings_writer`` with the provenance ``origin``."""
    count = len(splits)
    features_attrs = {**base_attributes("features", T, 75, "paper", CLASS_NAMES, fps=10.0, **{**PROVENANCE, **origin}),
                      "pose_mean": np.zeros(DIM, np.float32), "pose_std": np.ones(DIM, np.float32)}
    writer = embeddings_writer(path, count, features_attrs, embedding_dim=DIM, detector="/runs/static.keras",
                               source_features="/data/features.h5")
    rng = np.random.default_rng(2)
    writer.write_block(
        0, **arrays, static_left=rng.random((count, T, NUM_STATIC)).astype(np.float16),
        static_right=rng.random((count, T, NUM_STATIC)).astype(np.float16), hand_present=np.ones((count, T, 2), np.uint8),
        label=labels, length=np.full(count, T, np.int16), video=[f"videos/{i:03d}.avi" for i in range(count)],
        split=list(splits), fps=np.full(count, 10.0, np.float32),
    )
    return writer.close(pose_statistics=False)


def _embeddings_arrays(model, rng):
    count = len(SPLITS)
    arrays = {
        "left_embedding": rng.normal(size=(count, T, DIM)).astype(np.float16),
        "right_embedding": rng.normal(size=(count, T, DIM)).astype(np.float16),
        "pose": rng.normal(size=(count, T, DIM)).astype(np.float32),
    }
    predicted = np.argmax(model.predict({k: v.astype(np.float32) for k, v in arrays.items()}, verbose=0), axis=1)
    # about 60% of the labels agree with the model, so metrics are neither 0 nor 1
    labels = np.where(rng.random(count) < 0.6, predicted, rng.integers(0, NUM_CLASSES, size=count)).astype(np.int32)
    return arrays, labels


def _write_history(path):
    epoch, lines = 0, ["epoch,phase,loss,accuracy,val_loss,val_accuracy,lr"]
    for phase, count in HISTORY:
        for _ in range(count):
            lines.append(f"{epoch},{phase},{2.0 / (epoch + 1):.4f},{epoch / 12:.4f},{2.1 / (epoch + 1):.4f},{epoch / 13:.4f},0.001")
            epoch += 1
    path.write_text("\n".join(lines) + "\n")


def make_run(run_dir, model, embeddings=None, names=CLASS_NAMES, model_file=RunDirectory.HEAD):
    """A run directory through RunDirectory's write side (as the trainer writes it)."""
    run = RunDirectory(run_dir).create()
    run.save_model(model, model_file)
    run.write_class_names(names)
    run.write_data({"embeddings": [str(embeddings)] if embeddings else [], "static_detector": None, "layout": "paper"})
    return run


@pytest.fixture(scope="module")
def fake_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("evaluate")
    model = _tiny_head()
    arrays, labels = _embeddings_arrays(model, np.random.default_rng(0))
    embeddings = write_embeddings(root / "embeddings.h5", arrays, labels)
    run = make_run(root / "run", model, embeddings)
    _write_history(run.file(RunDirectory.HISTORY))
    return run.path, embeddings, model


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
    assert "86.69" in text and "NOT a reproduction" in text  # chalearn + synthetic: the file's provenance
    assert report["dataset"] == "chalearn" and report["synthetic"] is True and report["split_scheme"] == "paper"
    assert report["provenance"] == {**PROVENANCE, "crop_size": 75, "layout": "paper", "version": report["provenance"]["version"],
                                    "detector": "/runs/static.keras", "source_features": "/data/features.h5"}
    assert report["model"].endswith("head.keras")
    methods = [timing["method"] for timing in report["timings"]]
    assert methods == ["head (precomputed embeddings, batch 1, predict)", "head (precomputed embeddings, batch 1, predict_on_batch)",
                       "head (precomputed embeddings, batch 1, fast)"]
    assert all(t["repeats"] == 3 and t["warmup"] == 1 and t["device"] == report["device"] for t in report["timings"])
    assert all(f"{t['median_ms']:.2f}" in text for t in report["timings"])
    assert report["device"] in text


def test_best_checkpoint_fallback_and_explicit_embeddings(fake_run, tmp_path):
    run_dir, embeddings, model = fake_run
    other = make_run(tmp_path / "run", model, model_file=RunDirectory.BEST)
    report = evaluate.evaluate_run(other.path, embeddings=embeddings, split="valid", out=tmp_path / "out", timing_repeats=0)
    assert report["model"].endswith("checkpoints/best.keras")
    probabilities, labels = _direct_predictions(model, embeddings, "valid")
    assert report["top1_accuracy"] == pytest.approx(np.mean(np.argmax(probabilities, 1) == labels))
    assert report["timings"] == [] and report["embeddings"] == [str(embeddings.resolve())]
    assert not (tmp_path / "out" / "training_curves.png").exists()  # no history.csv
    with open(tmp_path / "out" / "per_class.csv", newline="") as stream:
        assert [row["name"] for row in csv.DictReader(stream)] == CLASS_NAMES


def test_cli_run_and_dispatcher(fake_run, tmp_path, capsys):
    run_dir, embeddings, _ = fake_run
    parser = argparse.ArgumentParser()
    evaluate_command.configure_parser(parser)
    args = parser.parse_args(["--run", str(run_dir), "--split", "test", "--out", str(tmp_path / "a"),
                              "--dataset", "praxis", "--timing-repeats", "0"])
    assert evaluate_command.run(args) == 0
    assert "top-1" in capsys.readouterr().out
    assert "99.60" in (tmp_path / "a" / "results.md").read_text()  # --dataset wins over the file's chalearn

    from stadnet_keras.cli import main

    status = main(["evaluate", "--run", str(run_dir), "--embeddings", str(embeddings), "--out", str(tmp_path / "b"),
                   "--timing-repeats", "0"])
    assert status == 0 and (tmp_path / "b" / "metrics.json").is_file()
    assert main(["evaluate", "--run", str(tmp_path / "missing")]) == 2


def _one_line(error):
    message = str(error.value)
    assert "\n" not in message and "Received: " in message, message
    return message


def test_bad_inputs(fake_run, tmp_path):
    run_dir, embeddings, model = fake_run
    with pytest.raises(ValueError, match="not a training run directory") as error:
        evaluate.evaluate_run(tmp_path / "missing")
    _one_line(error)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no trained model; expected head.keras") as error:
        evaluate.evaluate_run(empty)
    _one_line(error)
    no_data = tmp_path / "no_data"
    (no_data / "checkpoints").mkdir(parents=True)
    (no_data / "head.keras").write_bytes((run_dir / "head.keras").read_bytes())
    with pytest.raises(ValueError, match="no data.json") as error:
        evaluate.evaluate_run(no_data, timing_repeats=0)
    _one_line(error)
    with pytest.raises(ValueError, match="no class_names.json") as error:
        evaluate.evaluate_run(no_data, embeddings=embeddings, out=tmp_path / "z", timing_repeats=0)
    _one_line(error)
    with pytest.raises(ValueError, match="no videos in split 'dev'"):
        evaluate.evaluate_run(run_dir, split="dev", out=tmp_path / "x", timing_repeats=0)
    broken = tmp_path / "broken.h5"
    with h5py.File(embeddings, "r") as source, h5py.File(broken, "w") as target:
        for name in ("left_embedding", "right_embedding", "label", "split"):
            source.copy(name, target)
        target.attrs.update(dict(source.attrs))
    with pytest.raises(ValueError, match=r"missing datasets \['pose'"):
        evaluate.evaluate_run(run_dir, embeddings=broken, out=tmp_path / "y", timing_repeats=0)
    with pytest.raises(ValueError, match="embeddings file not found"):
        evaluate.evaluate_run(run_dir, embeddings=tmp_path / "none.h5", out=tmp_path / "y", timing_repeats=0)
    with pytest.raises(ValueError, match="Received"):
        evaluate.evaluate_run(run_dir, dataset="imagenet")


def test_a_file_without_provenance_is_refused(fake_run, tmp_path):
    run_dir, embeddings, _ = fake_run
    old = tmp_path / "old.h5"
    old.write_bytes(embeddings.read_bytes())
    with h5py.File(old, "a") as handle:  # as written before the provenance attributes
        handle.attrs["format_version"] = 1
        for key in ("dataset", "synthetic", "split_scheme", "crop_size", "detector", "source_features"):
            del handle.attrs[key]
    with pytest.raises(ValueError, match=r"older stadnet-keras.*re-run `stadnet embed`.*Received: format_version=1") as error:
        evaluate.evaluate_run(run_dir, embeddings=old, out=tmp_path / "out", timing_repeats=0)
    _one_line(error)


def test_the_provenance_attributes_decide_table_split_and_note(fake_run, tmp_path):
    """Not names, folders or configs: the file's ``dataset`` / ``synthetic`` / ``split_scheme``."""
    run_dir, embeddings, model = fake_run
    arrays, labels = _embeddings_arrays(model, np.random.default_rng(0))
    praxis = write_embeddings(tmp_path / "chalearn_synth_named.h5", arrays, labels, dataset="praxis", synthetic=False,
                              split_scheme="official")
    report = evaluate.evaluate_run(run_dir, embeddings=praxis, out=tmp_path / "out", timing_repeats=0)
    assert (report["dataset"], report["synthetic"], report["split_scheme"]) == ("praxis", False, "official")
    text = (tmp_path / "out" / "results.md").read_text()
    assert "99.60" in text and "stadnet-keras (this run, split=official)" in text and "NOT a reproduction" not in text
    # the arguments still win
    forced = evaluate.evaluate_run(run_dir, embeddings=praxis, out=tmp_path / "forced", timing_repeats=0,
                                   dataset="custom", synthetic=True)
    assert (forced["dataset"], forced["synthetic"]) == ("custom", True)
    # pooled files must come from one data set
    with pytest.raises(ValueError, match="dataset='praxis' differs from"):
        evaluate.evaluate_run(run_dir, embeddings=[embeddings, praxis], out=tmp_path / "mixed", timing_repeats=0)


def test_the_split_really_used_is_named_also_for_a_file_written_before_it_was(fake_run, tmp_path):
    """A folder of own clips whose splits prepare drew per class: not ``official``, in metrics.json and results.md."""
    from stadnet_keras.data.provenance import source_provenance
    from stadnet_keras.data.records import VideoRecord, assign_splits

    run_dir, _, model = fake_run
    arrays, labels = _embeddings_arrays(model, np.random.default_rng(0))
    _, drawn = assign_splits([VideoRecord(f"{label}/{index}.mp4", label=label) for label in range(3) for index in range(6)],
                             "clip", (0.15, 0.15), seed=7)
    source = {"kind": "folder", "root": "/clips", "manifest": "/out/features.manifest.csv", "splits": drawn,
              "split": "official"}
    origin = {**source_provenance(source), "dataset": "custom", "synthetic": False}
    assert origin["split_scheme"] == "per-class seed 7"
    for name, scheme in (("now", origin["split_scheme"]), ("before", "official")):  # "before": as files were written
        embeddings = write_embeddings(tmp_path / f"{name}.h5", arrays, labels, **{**origin, "split_scheme": scheme},
                                      config={"source": source})
        report = evaluate.evaluate_run(run_dir, embeddings=embeddings, out=tmp_path / name, timing_repeats=0)
        assert report["split_scheme"] == "per-class seed 7", name
        assert json.loads((tmp_path / name / "metrics.json").read_text())["split_scheme"] == "per-class seed 7"
        text = (tmp_path / name / "results.md").read_text()
        assert "split=per-class seed 7" in text and "split=official" not in text, text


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


def test_embeddings_named_in_data_json_relative_to_the_run(fake_run, tmp_path):
    _, embeddings, model = fake_run
    (tmp_path / "emb.h5").write_bytes(embeddings.read_bytes())
    run = make_run(tmp_path / "run", model)
    run.write_data({"embeddings": ["../emb.h5"], "static_detector": None, "layout": "paper"})
    assert evaluate.embeddings_files(run) == [(tmp_path / "emb.h5").resolve()]
    run.write_data({"embeddings": ["../missing.h5"], "static_detector": None, "layout": "paper"})
    with pytest.raises(ValueError, match="embeddings file not found.*missing.h5"):
        evaluate.embeddings_files(run)
