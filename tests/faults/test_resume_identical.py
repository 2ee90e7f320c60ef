"""A run killed in phase 2 and resumed ends bit-identical to one never killed (dropout on).

The checkpoint carries the random state (Python, NumPy, Keras' global seed generator and
every dropout ``SeedGenerator``, which a ``.keras`` file does not hold) besides the
optimizer, and the data order is a function of (seed, epoch); so the resumed run draws
the same dropout masks, sees the same batches and makes the same updates.
"""

import json

import keras
import numpy as np
import pytest

from stadnet_keras.training.trainer import train
from tests.training.test_trainer import InterruptAt, tiny_config, write_embeddings

#: pretrain 1 epoch, then `head` 1 and `last_rnn` 2 (phase 2 of the transfer); dropout 0.3 / 0.3
SCHEDULE = ["training.pretrain.epochs=1", "training.phases.head=1", "training.phases.last_rnn=2",
            "training.phases.all_rnn=0", "training.phases.all=0", "model.fusion_dropout=0.3", "model.dropout=0.3"]
EPOCHS = 4


def all_weights(path):
    model = keras.saving.load_model(path, compile=False)
    return [np.asarray(keras.ops.convert_to_numpy(weight)) for weight in model.weights]


def assert_bit_identical(first, second):
    a, b = all_weights(first), all_weights(second)
    assert len(a) == len(b)
    for index, (x, y) in enumerate(zip(a, b)):
        assert x.dtype == y.dtype and np.array_equal(x, y), f"weight {index} differs"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run."""
    root = tmp_path_factory.mktemp("identical")
    embeddings = write_embeddings(root / "embeddings.h5")
    result = train(tiny_config(*SCHEDULE), root / "uninterrupted", embeddings=embeddings)
    assert result["finished"] and result["epoch"] == EPOCHS
    return root, embeddings, result


def test_killed_in_phase_two_and_resumed_is_bit_identical(reference):
    root, embeddings, uninterrupted = reference
    run_dir = root / "killed"
    config = tiny_config(*SCHEDULE)
    # killed after epoch 2 committed: the first of the two `last_rnn` epochs (inside phase 2)
    with pytest.raises(KeyboardInterrupt):
        train(config, run_dir, embeddings=embeddings, callbacks=[InterruptAt(2)])
    state = json.loads((run_dir / "state.json").read_text())
    assert (state["epoch"], state["phase"]) == (3, "last_rnn")
    resumed = train(config, run_dir, resume=True, embeddings=embeddings)
    assert resumed["finished"] and resumed["epoch"] == EPOCHS
    # same history, every value exactly (loss, accuracy, val_*, lr of every epoch)
    assert resumed["history"] == uninterrupted["history"]
    # and the same weights, bit for bit: final head, last checkpoint, best checkpoint
    for name in ("head.keras", "checkpoints/last.keras", "checkpoints/best.keras"):
        assert_bit_identical(root / "uninterrupted" / name, run_dir / name)


def test_killed_while_the_first_checkpoint_after_pretraining_is_written(reference, monkeypatch):
    """The issue's window: last.keras written, state.json not, in the first epoch after the
    pre-training. Before: resume repeated the epoch on the transferred model, ended one
    epoch ahead and overwrote pretrain.keras with the transferred head."""
    from tests.faults.test_checkpoints import kill_at

    root, embeddings, uninterrupted = reference
    run_dir = root / "killed-while-saving"
    config = tiny_config(*SCHEDULE)
    kill_at(monkeypatch, "model", epoch=2)
    with pytest.raises(KeyboardInterrupt):
        train(config, run_dir, embeddings=embeddings)
    monkeypatch.undo()
    state = json.loads((run_dir / "state.json").read_text())
    assert (state["epoch"], state["phase"], state["transferred"]) == (1, "pretrain", False)
    resumed = train(config, run_dir, resume=True, embeddings=embeddings)
    assert resumed["epoch"] == EPOCHS and resumed["history"] == uninterrupted["history"]
    for name in ("checkpoints/pretrain.keras", "head.keras"):
        assert_bit_identical(root / "uninterrupted" / name, run_dir / name)
    pretrained = keras.saving.load_model(run_dir / "checkpoints" / "pretrain.keras", compile=False)
    assert pretrained.num_classes == 3  # the pre-training classes, never the transferred head
