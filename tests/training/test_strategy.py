"""strategy.py: a fit on two replicas takes the single process's steps; a lost peer is one line.

Two replicas on this machine are two logical CPU devices of a `MirroredStrategy`, set up in
a fresh process (devices are fixed once TensorFlow starts). Two real workers over loopback
are `test_multi_worker.py`'s.
"""

import json
import subprocess
import sys

import pytest
import tensorflow as tf

from stadnet_keras.config import load_config
from stadnet_keras.training.strategy import PeerLostError, make_strategy, peer_failure, replica_consistent_fit
from tests.conftest import PROJECT_ROOT

#: trains the tiny head of test_trainer with one process, then with two mirrored CPU replicas
#: (the trainer's strategy swapped for them), and prints what the test compares. Without
#: replica_consistent_fit the two-replica run's weights moved 7e-2 from the single process's
#: (per-replica BatchNorm statistics, one dropout mask shared by the replicas), or Keras' symbolic
#: build failed on the uneven 3-sample validation batch (it all-reduces the first batch itself)
TWO_REPLICAS = r"""
import json, sys
import tensorflow as tf
cpu = tf.config.list_physical_devices("CPU")[0]
tf.config.set_logical_device_configuration(cpu, [tf.config.LogicalDeviceConfiguration()] * 2)
import keras
import numpy as np
from stadnet_keras.config import load_config
from stadnet_keras.training import trainer
from tests.training.test_trainer import TINY, write_embeddings

root = sys.argv[1]
embeddings = write_embeddings(root + "/embeddings.h5")
overrides = [item for item in TINY if not item.startswith(("training.batch_size", "training.run_eagerly", "training.phases."))]
overrides += ["training.batch_size=6", "training.run_eagerly=false", "model.fusion_dropout=0.5", "model.dropout=0.5",
              "training.phases.head=1", "training.phases.last_rnn=0", "training.phases.all_rnn=0", "training.phases.all=1"]

def weights(model):
    return [np.asarray(keras.ops.convert_to_numpy(weight)) for weight in model.weights]

def run(name, strategy=None):
    if strategy is not None:
        trainer.make_strategy = lambda *args, **kwargs: strategy
    result = trainer.train(load_config("demo", overrides), root + "/" + name, embeddings=embeddings)
    norm, dropout = result["model"].get_layer("fusion_norm"), result["model"].get_layer("fusion_dropout")
    restored = not norm.synchronized and "call" not in vars(dropout) and "_maybe_symbolic_build" not in vars(result["model"])
    return weights(result["model"]), result["history"], restored

single, single_rows, _ = run("single")
mirrored = tf.distribute.MirroredStrategy(["/cpu:0", "/cpu:1"])
two, two_rows, restored = run("two", mirrored)
print(json.dumps({
    "replicas": mirrored.num_replicas_in_sync, "restored": restored,
    "difference": max(float(np.max(np.abs(a - b), initial=0)) for a, b in zip(single, two)),
    "rows": [single_rows, two_rows],
}))
"""


@pytest.mark.slow
def test_two_mirrored_replicas_take_the_single_process_steps(tmp_path):
    completed = subprocess.run([sys.executable, "-c", TWO_REPLICAS, str(tmp_path)], capture_output=True, text=True,
                               cwd=PROJECT_ROOT, timeout=600)
    assert completed.returncode == 0, completed.stderr[-3000:]
    result = json.loads(completed.stdout.strip().splitlines()[-1])
    assert result["replicas"] == 2 and result["restored"]
    single, two = result["rows"]
    assert [row["phase"] for row in single] == ["pretrain", "head", "all"]
    # the same steps: float32 sums in another order (each replica's half, then the all-reduce)
    assert result["difference"] < 1e-6
    for row, reference in zip(two, single):
        assert row["loss"] == pytest.approx(reference["loss"], rel=1e-5)
        assert row["val_loss"] == pytest.approx(reference["val_loss"], rel=1e-5)
        assert (row["accuracy"], row["val_accuracy"], row["lr"]) == (reference["accuracy"], reference["val_accuracy"],
                                                                    reference["lr"])


def test_one_process_fit_is_left_alone():
    import keras

    model = keras.Sequential([keras.Input((3,)), keras.layers.Dropout(0.5), keras.layers.BatchNormalization()])
    for strategy in (None, tf.distribute.get_strategy()):
        with replica_consistent_fit(model, strategy) as inside:
            assert inside is model and "_maybe_symbolic_build" not in vars(model)
            assert "call" not in vars(model.layers[0]) and not model.layers[1].synchronized


class FakeResolver:
    task_type, task_id = "worker", 0


class FakeStrategy:
    """What `peer_failure` reads of a MultiWorkerMirroredStrategy."""

    class extended:  # noqa: N801 - the attribute name of tf.distribute strategies
        @staticmethod
        def _in_multi_worker_mode():
            return True

    cluster_resolver = FakeResolver()


def test_peer_failures_become_one_line():
    reset = tf.errors.UnavailableError(None, None, (
        "{{function_node __wrapped__CollectiveReduceV2_device_/job:worker/replica:0/task:0/device:CPU:0}} Collective "
        "ops is aborted by: Connection reset by peer\nAdditional GRPC error information from remote target "
        "/job:worker/replica:0/task:1 while calling /tensorflow.WorkerService/RecvBuf"))
    lost = peer_failure(reset, FakeStrategy(), "runs/x", committed=3)
    assert isinstance(lost, PeerLostError) and "\n" not in str(lost)
    assert str(lost) == ("runs/x: multi-worker training stopped: worker /job:worker/task:1 is lost (its connection was reset); "
                         "epochs 0-2 are committed: start every worker again with --resume. "
                         "Received: UnavailableError on /job:worker/task:0")
    stopped = tf.errors.UnavailableError(None, None, (
        "Collective ops is aborted by: Error reported from /job:worker/task:1: The following tasks are unhealthy "
        "(stopped sending heartbeats):\n/job:worker/replica:0/task:1\nThe tasks have crashed."))
    assert "stopped: worker /job:worker/task:1 is lost (it stopped sending heartbeats);" in str(
        peer_failure(stopped, FakeStrategy(), "runs/x", committed=1))
    timeout = tf.errors.DeadlineExceededError(None, None, "Collective has timed out during execution.")
    assert str(peer_failure(timeout, FakeStrategy(), "runs/x", committed=lambda: 0, peer_timeout=30)) == (
        "runs/x: multi-worker training stopped: a collective step waited training.peer_timeout=30 s for the other workers; "
        "no epoch was committed: start every worker again. Received: DeadlineExceededError on /job:worker/task:0")
    # other errors, and any error of a single process, stay what they are
    assert peer_failure(ValueError("bad"), FakeStrategy(), "runs/x", committed=lambda: 1 / 0) is None  # not read
    assert peer_failure(reset, tf.distribute.get_strategy(), "runs/x", committed=1) is None


def test_peer_timeout_reaches_the_collective_ops(monkeypatch):
    created = {}

    def strategy(communication_options=None):
        created["options"] = communication_options
        return "strategy"

    monkeypatch.setattr(tf.distribute, "MultiWorkerMirroredStrategy", strategy)
    assert make_strategy("multi_worker", peer_timeout=7) == "strategy"
    assert created["options"].timeout_seconds == 7.0
    make_strategy("multi_worker", peer_timeout=None)
    assert created["options"].timeout_seconds is None
    assert load_config("demo").training.peer_timeout == 300
    with pytest.raises(ValueError, match="training.peer_timeout"):
        load_config("demo", ["training.peer_timeout=0"])
