"""The check of a run's exported head against chance and the first epochs (training/learning_check.py):
hand-worked binomial values, then a tiny real run that cannot learn (labels shuffled) and one that can."""

import json
import math

import numpy as np
import pytest

from stadnet_keras.training.learning_check import (
    binomial_tail,
    chance_accuracy,
    check_learning,
    schedule_epochs,
    significance_threshold,
)


def test_binomial_tail_and_threshold_by_hand():
    assert np.allclose(binomial_tail(4, 0.5), [1, 15 / 16, 11 / 16, 5 / 16, 1 / 16])
    # Binomial(20, 0.25): P(X >= 8) = 0.1018, P(X >= 9) = 0.0409
    tail = binomial_tail(20, 0.25)
    assert abs(tail[8] - 0.1018) < 1e-4 and abs(tail[9] - 0.0409) < 1e-4
    assert significance_threshold(20, 0.25) == 9 / 20
    assert significance_threshold(3, 0.5) == math.inf and significance_threshold(0, 0.5) == math.inf  # cannot show it
    assert significance_threshold(4, 0.25) == 1.0  # 4 of 4: P = 0.0039; 3 of 4: P = 0.0508
    large = significance_threshold(5784, 1 / 249)  # IsoGD's validation split: a few points above chance suffice
    assert 1 / 249 < large < 0.01


def test_chance_is_the_majority_share_at_least_one_over_classes():
    assert chance_accuracy([0, 1, 2, 3], 4) == 0.25
    assert chance_accuracy([0, 0, 0, 1, -1], 4) == 0.75  # unlabelled ignored
    assert chance_accuracy([0, 1], 10) == 0.5 and chance_accuracy([3], 10) == 1.0


def test_at_chance_and_first_epochs_as_defined():
    labels = [0, 1, 2, 3] * 5  # 20 samples, chance 0.25, learning shows from 0.45
    assert check_learning(0.40, labels, 4).at_chance and not check_learning(0.45, labels, 4).at_chance
    assert not check_learning(None, labels, 4).at_chance and not check_learning(0.2, [], 4).at_chance
    # the first tenth (at least the first epoch) of 49 epochs after a 15-epoch pre-training: epochs 15..19
    assert check_learning(0.9, labels, 4, epoch=19, first_epoch=15, epochs=49).early
    assert not check_learning(0.9, labels, 4, epoch=20, first_epoch=15, epochs=49).early
    assert not check_learning(1.0, labels, 4, epoch=15, first_epoch=15, epochs=49).early  # a perfect score: exempt
    assert not check_learning(0.9, labels, 4, epoch=0, first_epoch=0, epochs=9).early  # too short a schedule
    assert check_learning(0.9, labels, 4, epoch=0, first_epoch=0, epochs=10).early
    check = check_learning(0.25, labels, 4, epoch=0, first_epoch=0, epochs=12)
    warning = check.warning()
    assert warning.startswith("head.keras (epoch 0) is at chance: valid accuracy 0.250 on 20 samples, guessing scores "
                              "0.250 (learning shows from 0.450, binomial test at 5%) and is from the first epochs")
    assert "\n" not in warning and check_learning(0.9, labels, 4, epoch=5, epochs=12).warning() is None
    document = json.loads(json.dumps(check.to_json()))
    assert document["learned"] is False and document["threshold"] == 0.45 and document["epoch"] == 0
    assert json.loads(json.dumps(check_learning(0.0, [0, 1], 2).to_json()))["threshold"] is None
    assert schedule_epochs([["pretrain", 0, 15], ["head", 15, 23], ["all", 23, 64]]) == (15, 49)
    assert schedule_epochs([]) == (0, 0)


# --------------------------------------------------------------------------- real tiny runs
T, DIM, CLASSES = 4, 8, 4
TRAIN_PER_CLASS, VALID_PER_CLASS = 12, 6  # 24 validation samples: chance 0.25, learning shows from 11/24
SETTINGS = [
    f"model.sequence_length={T}", f"model.embedding_dim={DIM}", "model.pose_dim=129", "model.pose_units=8",
    "model.fusion_units=8", "model.rnn_units=[8]", "model.dynamic_units=8", "training.batch_size=8",
    "training.learning_rate=3e-3", "training.pretrain.enabled=false", "training.phases.head=3",
    "training.phases.last_rnn=2", "training.phases.all_rnn=2", "training.phases.all=5", "training.jit_compile=false",
    "training.run_eagerly=true", "training.verbose=0",
]


def _embeddings(path, shuffled: bool, seed=0):
    """Class-coded left-hand embeddings (learnable), or the same with the labels shuffled (nothing to learn)."""
    from stadnet_keras.data.hdf5 import base_attributes, embeddings_writer

    rng = np.random.default_rng(seed)
    splits = ["train"] * (TRAIN_PER_CLASS * CLASSES) + ["valid"] * (VALID_PER_CLASS * CLASSES)
    labels = np.array([label for per_class in (TRAIN_PER_CLASS, VALID_PER_CLASS) for label in range(CLASSES)
                       for _ in range(per_class)], np.int32)
    count = labels.size
    centres = rng.normal(size=(CLASSES, DIM)) * 2.0
    left = centres[labels][:, None, :] + 0.3 * rng.normal(size=(count, T, DIM))
    if shuffled:  # within each split, so each keeps its balanced classes (chance stays 0.25)
        train = np.asarray(splits) == "train"
        labels[train], labels[~train] = rng.permutation(labels[train]), rng.permutation(labels[~train])
    attrs = {**base_attributes("features", T, 75, "paper", [f"g{index}" for index in range(CLASSES)], fps=10.0),
             "pose_mean": np.zeros(129, np.float32), "pose_std": np.ones(129, np.float32)}
    writer = embeddings_writer(path, count, attrs, embedding_dim=DIM, num_static=3, detector="d.keras",
                               source_features="f.h5")
    writer.write_block(
        0, left_embedding=left.astype("f2"), right_embedding=np.zeros((count, T, DIM), "f2"),
        static_left=np.zeros((count, T, 3), "f2"), static_right=np.zeros((count, T, 3), "f2"),
        pose=np.zeros((count, T, 129), "f4"), hand_present=np.ones((count, T, 2), "u1"), label=labels,
        length=np.full(count, T, "i2"), video=[f"v/{index:03d}.avi" for index in range(count)], split=splits,
        fps=np.full(count, 10.0, "f4"))
    return writer.close(pose_statistics=False)


@pytest.mark.parametrize("shuffled", [True, False], ids=["labels-shuffled", "learnable"])
def test_a_run_that_cannot_learn_says_so_and_one_that_can_does_not(shuffled, tmp_path, capsys):
    pytest.importorskip("keras")
    from stadnet_keras.cli import main

    embeddings = _embeddings(tmp_path / "embeddings.h5", shuffled)
    run = tmp_path / "run"
    arguments = ["train", "--config", "demo", "--run", str(run), "--embeddings", str(embeddings)]
    assert main(arguments + [item for setting in SETTINGS for item in ("--set", setting)]) == 0
    trained = capsys.readouterr()
    learning = json.loads((run / "run.json").read_text())["learning"]
    state = json.loads((run / "state.json").read_text())
    assert (learning["samples"], learning["chance"], learning["epochs"], learning["epoch"]) == (
        VALID_PER_CLASS * CLASSES, 0.25, 12, state["best_epoch"])
    assert learning["threshold"] == 11 / 24
    assert main(["evaluate", "--run", str(run), "--split", "valid", "--out", str(tmp_path / "eval"),
                 "--timing-repeats", "0"]) == 0
    evaluated = capsys.readouterr()
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    results = (tmp_path / "eval" / "results.md").read_text()
    assert metrics["learning"]["epoch"] == learning["epoch"] and metrics["learning"]["samples"] == 24
    if shuffled:
        assert learning["at_chance"] and not learning["learned"] and learning["accuracy"] < 11 / 24, learning
        assert "stadnet train: head.keras (epoch " in trained.err and "is at chance: validation accuracy" in trained.err
        assert metrics["learning"]["at_chance"] and metrics["top1_accuracy"] < 11 / 24
        assert "stadnet evaluate: head.keras (epoch " in evaluated.err and "is at chance: valid accuracy" in evaluated.err
        assert "is at chance" in results
    else:
        assert learning["learned"] and learning["accuracy"] >= 11 / 24, learning
        assert "is at chance" not in trained.err + evaluated.err and "first epochs" not in trained.err + evaluated.err
        assert metrics["learning"]["learned"] and "is at chance" not in results
