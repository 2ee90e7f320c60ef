"""Multi-worker training for real: two `stadnet train` workers (`TF_CONFIG` on loopback ports)
against one process with the same global batch and seed.

The two workers train the tiny head of `test_trainer` through pre-training, the transfer and
two phases (three `fit` calls, each recompiled in the strategy's scope) with the global
batch 6 (3 a worker). Worker 1 is stopped, then killed (SIGKILL), once the chief has
committed two epochs; the chief must stop with one line, and both workers restarted with
`--resume` must end where the single process ends.

Tolerance: weights `atol=1e-6` (they are O(0.1)), logged losses `rtol=1e-5`, the logged
accuracies and learning rates exactly. The two runs add the same float32 numbers in
another order (each worker's mean over its 3 samples, then the all-reduced sum of the two
halves; BatchNorm's variance as E[x^2] - E[x]^2 of all-reduced sums against TensorFlow's
two-pass moments), about 1e-7 relative per operation; after the 11 Adam updates the largest
weight difference measured was 6e-8 (3e-7 after 17 updates of the whole test_trainer schedule). Any real mistake moves far more: a sample in the
wrong worker or step, the replicas' shared dropout mask, per-replica BatchNorm statistics
or a shifted shuffle epoch moved the first epoch's loss by 2e-2 and weights by 4e-5 to 2e-2.
"""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import keras
import numpy as np
import pytest

from stadnet_keras.config import load_config
from stadnet_keras.training.run_directory import read_history
from stadnet_keras.training.trainer import train
from tests.conftest import PROJECT_ROOT
from tests.training.test_trainer import TINY, write_embeddings

pytestmark = [pytest.mark.slow, pytest.mark.multi_worker]  # `make test-multi-worker`, not `make test`: about 80 s of CPU

GLOBAL_BATCH = 6  # 18 training and 6 validation samples (pre-training: 12 and 3): full batches, 3 per worker
OVERRIDES = [item for item in TINY if not item.startswith(("training.batch_size", "training.run_eagerly",
                                                              "training.phases."))] + [
    f"training.batch_size={GLOBAL_BATCH}", "training.run_eagerly=false",  # graph steps: the collective ops
    "training.phases.head=2", "training.phases.last_rnn=0", "training.phases.all_rnn=0", "training.phases.all=1",
]
#: the run's epochs: pre-training, the two `head` epochs, `all`
EPOCHS = [(0, "pretrain"), (1, "head"), (2, "head"), (3, "all")]
KILL_AFTER = 2  # committed epochs: the kill lands inside the `head` phase
WEIGHT_ATOL, LOSS_RTOL = 1e-6, 1e-5
#: seconds the survivor may take to notice the lost worker (heartbeats stop: about 10 s) and exit
DETECTION_LIMIT = 60
#: seconds a whole worker run may take before the test gives up (not a hang)
RUN_LIMIT = 300


def free_ports(count):
    """`count` loopback ports free at the time of the call."""
    sockets = [socket.socket() for _ in range(count)]
    try:
        for item in sockets:
            item.bind(("127.0.0.1", 0))
        return [item.getsockname()[1] for item in sockets]
    finally:
        for item in sockets:
            item.close()


class Workers:
    """Two `stadnet train` processes of one cluster; killed when the test ends."""

    def __init__(self, logs):
        self.logs = logs
        self.processes = []

    def start(self, run_dirs, arguments, program=("-m", "stadnet_keras.cli")):
        cluster = {"worker": [f"127.0.0.1:{port}" for port in free_ports(len(run_dirs))]}
        self.processes = []
        for index, run_dir in enumerate(run_dirs):
            environment = dict(os.environ, TF_CONFIG=json.dumps({"cluster": cluster, "task": {"type": "worker", "index": index}}))
            environment.pop("TF_CPP_MIN_LOG_LEVEL", None)  # the CLI's own quiet default, as in a terminal
            argv = [sys.executable, *program, "train", "--run", str(run_dir)] + arguments
            with open(self.logs / f"worker{index}.out", "w") as out, open(self.logs / f"worker{index}.err", "w") as err:
                self.processes.append(subprocess.Popen(argv, stdout=out, stderr=err, env=environment, cwd=PROJECT_ROOT))
        return self

    def wait(self, index, limit=RUN_LIMIT):
        try:
            return self.processes[index].wait(timeout=limit)
        except subprocess.TimeoutExpired:
            self.kill()
            pytest.fail(f"worker {index} still running after {limit} s: {self.stderr(index)[-2000:]}")

    def stderr(self, index):
        return (self.logs / f"worker{index}.err").read_text()

    def kill(self):
        for process in self.processes:
            if process.poll() is None:
                process.kill()
                process.wait()


def new_run_arguments(embeddings, overrides=OVERRIDES):
    arguments = ["--config", "demo", "--embeddings", str(embeddings), "--set", "training.strategy=multi_worker"]
    for item in overrides:
        arguments += ["--set", item]
    return arguments


def weights_of(path):
    model = keras.saving.load_model(path, compile=False)
    return {f"{layer.name}/{index}": np.asarray(keras.ops.convert_to_numpy(weight))
            for layer in model.layers for index, weight in enumerate(layer.weights)}


def assert_same_rows(rows, expected):
    assert [(row["epoch"], row["phase"]) for row in rows] == [(row["epoch"], row["phase"]) for row in expected]
    for row, reference in zip(rows, expected):
        for key in ("loss", "val_loss"):
            assert row[key] == pytest.approx(reference[key], rel=LOSS_RTOL), (row["epoch"], key)
        for key in ("accuracy", "val_accuracy", "lr"):
            assert row[key] == reference[key], (row["epoch"], key)


def largest_difference(first, second):
    assert first.keys() == second.keys()
    return max(float(np.max(np.abs(first[name] - second[name]), initial=0.0)) for name in first)


def run_files(run_dir):
    return sorted(str(path.relative_to(run_dir)) for path in run_dir.rglob("*"))


@pytest.fixture(scope="module")
def embeddings(tmp_path_factory):
    return write_embeddings(tmp_path_factory.mktemp("data") / "embeddings.h5")


@pytest.fixture(scope="module")
def single(embeddings, tmp_path_factory):
    """The reference: one process, no distribution, the same config and seed."""
    run_dir = tmp_path_factory.mktemp("single") / "run"
    train(load_config("demo", OVERRIDES), run_dir, embeddings=embeddings, command="pytest single process")
    return run_dir


@pytest.fixture(scope="module")
def interrupted(embeddings, tmp_path_factory):
    """Two workers; worker 1 (its `--run` a directory that must stay absent) stopped then
    SIGKILLed once the chief has committed `KILL_AFTER` epochs."""
    root = tmp_path_factory.mktemp("multi_worker")
    run_dir, worker_dir = root / "run", root / "worker1-run"
    workers = Workers(root).start([run_dir, worker_dir], new_run_arguments(embeddings))
    try:
        committed = run_dir / "checkpoints" / f"epoch-{KILL_AFTER:04d}"
        deadline = time.monotonic() + RUN_LIMIT
        while not committed.is_dir():
            if time.monotonic() > deadline or any(process.poll() is not None for process in workers.processes):
                pytest.fail(f"no {committed.name} committed: {workers.stderr(0)[-2000:]}")
            time.sleep(0.05)
        victim = workers.processes[1]
        victim.send_signal(signal.SIGSTOP)  # the chief cannot finish the schedule without it
        victim.kill()
        killed = time.monotonic()
        code = workers.wait(0, DETECTION_LIMIT)
        detected = time.monotonic() - killed
    finally:
        workers.kill()
    return {"root": root, "run_dir": run_dir, "worker_dir": worker_dir, "code": code, "seconds": detected,
            "stderr": workers.stderr(0)}


@pytest.fixture(scope="module")
def resumed(interrupted):
    """Both workers restarted with `--resume` on the chief's run directory."""
    run_dir = interrupted["run_dir"]
    logs = interrupted["root"] / "resume"
    logs.mkdir()
    workers = Workers(logs).start([run_dir, run_dir], ["--resume"])
    try:
        codes = [workers.wait(0), workers.wait(1)]
    finally:
        workers.kill()
    assert codes == [0, 0], workers.stderr(0)[-2000:] + workers.stderr(1)[-2000:]
    return run_dir


def test_a_killed_worker_stops_the_survivor_with_one_line_and_a_resumable_run(interrupted):
    lines = [line for line in interrupted["stderr"].splitlines() if line.strip()]
    assert interrupted["code"] == 3, interrupted["stderr"][-2000:]
    assert interrupted["seconds"] < DETECTION_LIMIT
    assert all(line.startswith("stadnet train: ") for line in lines), lines  # no traceback, no native log lines
    # the reset connection or the stopped heartbeats, whichever TensorFlow notices first
    assert re.fullmatch(
        re.escape(f"stadnet train: error: {interrupted['run_dir']}: multi-worker training stopped: worker /job:worker/task:1 is lost ")
        + r"\((its connection was reset|it stopped sending heartbeats|its connection was closed)\); "
        + re.escape(f"epochs 0-{KILL_AFTER - 1} are committed: start every worker again with --resume. Received: ")
        + r"(Unavailable|Aborted|Cancelled)Error on /job:worker/task:0", lines[-1]), interrupted["stderr"][-2000:]
    state = json.loads((interrupted["run_dir"] / "state.json").read_text())
    assert (state["epoch"], state["phase"], state["finished"]) == (KILL_AFTER, "head", False)
    assert [row["epoch"] for row in read_history(interrupted["run_dir"] / "history.csv")] == list(range(KILL_AFTER))


def test_only_the_chief_writes(interrupted, single):
    assert not interrupted["worker_dir"].exists()  # worker 1 wrote nothing, not even its run directory
    files = run_files(interrupted["run_dir"])
    assert "state.json" in files and f"checkpoints/epoch-{KILL_AFTER:04d}/last.keras" in files
    assert not [name for name in files if name.split("/")[-1].startswith(".")]  # no temporary left behind
    run_info = json.loads((interrupted["run_dir"] / "run.json").read_text())
    assert (run_info["strategy"], run_info["replicas"]) == ("multi_worker", 2)


def test_the_resumed_two_worker_run_equals_one_process(resumed, single, interrupted):
    rows, expected = read_history(resumed / "history.csv"), read_history(single / "history.csv")
    assert [(row["epoch"], row["phase"]) for row in expected] == EPOCHS
    assert_same_rows(rows, expected)
    state = json.loads((resumed / "state.json").read_text())
    assert state["finished"] and state["epoch"] == len(EPOCHS)
    assert [item["epoch"] for item in json.loads((resumed / "run.json").read_text())["resumed"]] == [KILL_AFTER]
    for name in ("checkpoints/last.keras", "checkpoints/pretrain.keras", "head.keras"):
        difference = largest_difference(weights_of(resumed / name), weights_of(single / name))
        print(f"{name}: largest weight difference {difference:.1e}")
        assert difference <= WEIGHT_ATOL, (name, difference)
    assert run_files(resumed) == run_files(single)  # the same run directory, written once


#: a worker whose process is alive (its heartbeats go on) but which never joins the step after
#: epoch 0 on worker 1: a hung file system or a deadlock, which only `training.peer_timeout` ends
STALLED_WORKER = r"""
import json, os, sys, time
from stadnet_keras.cli import main
from stadnet_keras.commands import train as train_command

run = train_command.run


def stalled_run(args):
    from stadnet_keras.training.trainer import RunRecorder  # TensorFlow after the command's quiet logs, as stadnet's

    record = RunRecorder.on_epoch_end

    def stalled(self, epoch, logs=None):
        record(self, epoch, logs)
        time.sleep(600)

    if json.loads(os.environ["TF_CONFIG"])["task"]["index"] == 1:
        RunRecorder.on_epoch_end = stalled
    return run(args)


train_command.run = stalled_run
sys.exit(main(sys.argv[1:]))
"""


def test_a_stuck_worker_stops_the_others_after_the_peer_timeout(embeddings, tmp_path):
    overrides = OVERRIDES + ["training.pretrain.enabled=false", "training.phases.head=0", "training.phases.all=3",
                             "training.peer_timeout=5"]
    run_dir = tmp_path / "run"
    workers = Workers(tmp_path).start([run_dir, tmp_path / "worker1-run"], new_run_arguments(embeddings, overrides),
                                      program=("-c", STALLED_WORKER))
    try:
        code = workers.wait(0, RUN_LIMIT)
    finally:
        workers.kill()
    lines = [line for line in workers.stderr(0).splitlines() if line.strip()]
    assert code == 3 and all(line.startswith("stadnet train: ") for line in lines), workers.stderr(0)[-2000:]
    assert lines[-1] == (f"stadnet train: error: {run_dir}: multi-worker training stopped: a collective step waited "
                         "training.peer_timeout=5 s for the other workers; epochs 0-0 are committed: start every "
                         "worker again with --resume. Received: DeadlineExceededError on /job:worker/task:0")
