"""Training the depth estimators: ``stadnet train-depth``, the pairs file and the grouped split."""

import json

import numpy as np
import pytest

keras = pytest.importorskip("keras")

from stadnet_keras.depth.estimators import MODEL_FILES, DepthEstimators  # noqa: E402
from stadnet_keras.depth.synthetic import generate_depth_pairs  # noqa: E402

TINY = (4,) * 8


def test_train_command_writes_models_and_metrics_and_resumes(tmp_path, caplog):
    import argparse

    from stadnet_keras.commands import train_depth as train_command
    from stadnet_keras.training import depth as train_module

    parser = argparse.ArgumentParser()
    train_command.configure_parser(parser)
    out = tmp_path / "run"
    args = parser.parse_args(["--synthetic", "600", "--out", str(out), "--epochs", "2", "--batch-size", "64",
                              "--hidden-units", "4,4,4,4,4,4,4,4", "--seed", "2"])
    assert train_command.run(args) == 0
    document = json.loads((out / "metrics.json").read_text())
    assert document["command"] == (
        f"stadnet train-depth --synthetic 600 --out {out} --epochs 2 --seed 2 --batch-size 64 "
        "--hidden-units 4,4,4,4,4,4,4,4"
    )
    assert document["seed"] == 2 and document["settings"]["source"] == {"kind": "synthetic", "n": 600, "seed": 2}
    for key in ("neck", "left", "right"):
        metrics = document["estimators"][key]
        assert metrics["rmse_cm"] == pytest.approx(np.sqrt(metrics["mse_m2"]) * 100)
        assert metrics["n_train"] + metrics["n_valid"] + metrics["n_test"] <= 600
        assert metrics["n_test"] > 0 and metrics["constant_mean_rmse_cm"] > 0
    loaded = DepthEstimators.load(out)
    assert loaded.default_depth == pytest.approx(document["default_depth"])
    body = generate_depth_pairs(5, seed=4, missing_prob=0.0)["body"]
    assert np.all(np.isfinite(loaded.predict(body)["neck"]))
    # the same settings again skip the finished estimators (resume); files are untouched
    stamps = {name: (out / name).stat().st_mtime_ns for name in MODEL_FILES.values()}
    caplog.clear()
    with caplog.at_level("INFO", logger="stadnet_keras"):
        train_module.train_depth_estimators(out, synthetic=600, seed=2, epochs=2, batch_size=64, hidden_units=TINY, verbose=1)
    assert sum("skipping" in record.getMessage() for record in caplog.records) == 3
    assert stamps == {name: (out / name).stat().st_mtime_ns for name in MODEL_FILES.values()}
    with pytest.raises(SystemExit):
        parser.parse_args(["--synthetic", "10", "--pairs", "x.h5", "--out", "o"])
    with pytest.raises(ValueError, match="exactly one"):
        train_module.train_depth_estimators(out, verbose=0)


def test_pairs_file_formats_and_grouped_split(tmp_path):
    h5py = pytest.importorskip("h5py")
    from stadnet_keras.training.depth import load_pairs, split_rows

    pairs = generate_depth_pairs(50, seed=9)
    path = tmp_path / "pairs.h5"
    with h5py.File(path, "w") as handle:
        for key in ("body", "neck_depth", "left_hand_depth", "right_hand_depth"):
            handle[key] = pairs[key]
        handle["left_hand_depth"][0] = np.nan  # unknown target -> excluded
    from_body = load_pairs(path)
    assert from_body["x_n"].shape == (50, 97) and not from_body["valid"]["left"][0]
    vectors_path = tmp_path / "vectors.h5"
    with h5py.File(vectors_path, "w") as handle:
        for key in ("x_n", "x_l", "x_r"):
            handle[key] = from_body[key]
        for key in ("neck_depth", "left_hand_depth", "right_hand_depth"):
            handle[key] = pairs[key]
        handle["group"] = np.repeat(np.arange(10), 5)
    from_vectors = load_pairs(vectors_path)
    np.testing.assert_array_equal(from_vectors["x_r"], from_body["x_r"])
    group = from_vectors["group"]
    split = split_rows(50, 0, 0.2, 0.2, group=group)
    for role in split.values():  # every group lies in exactly one role
        assert set(group[role]).isdisjoint(set(group[~role]))
    assert split["test"].sum() == split["valid"].sum() == 10  # 2 of the 10 groups each
    assert sum(mask.sum() for mask in split.values()) == 50
    with pytest.raises(ValueError, match="Received"):
        load_pairs({"body": pairs["body"], "neck_depth": pairs["neck_depth"]})

