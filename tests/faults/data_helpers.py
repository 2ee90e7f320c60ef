"""Helpers of the data-pipeline fault tests: a tiny synthetic set, its prepare settings, a toy detector."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[2]
SIZE = 75

HOLD_LOCK = """
import sys, time
from stadnet_keras.locks import OutputLock
with OutputLock(sys.argv[1], command=sys.argv[2]):
    print("held", flush=True)
    time.sleep(float(sys.argv[3]))
"""


def tiny_set(root, videos_per_class=1):
    """A 2x2 synthetic IsoGD-format set of ``4 * videos_per_class`` training videos (12-14 frames)."""
    from stadnet_keras.data.synthetic import write_synthetic_dataset

    return write_synthetic_dataset(root, classes="2x2", videos_per_class=videos_per_class, valid_per_class=0,
                                   test_per_class=0, min_frames=12, max_frames=14, seed=3)


def prepare_config(synth):
    from stadnet_keras.config import PreparationConfig

    return PreparationConfig(crop_size=SIZE, sequence_length=8, pose_root=synth.root / "pose")


def prepare_arguments(synth, out, *extra):
    """``stadnet prepare`` arguments for the set (OpenPose JSON, 75-px crops, 8 frames)."""
    return ["prepare", "--isogd", str(synth.root), "--pose-root", str(synth.root / "pose"), "--out", str(out),
            "--size", str(SIZE), "--sequence-length", "8", "--no-progress", *extra]


def hold_lock(output, command="prepare", seconds=60.0):
    """A subprocess holding ``output``'s lock for ``seconds``; returns it once it holds the lock."""
    process = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(output), command, str(seconds)],
                               stdout=subprocess.PIPE, text=True, cwd=PROJECT)
    assert process.stdout.readline().strip() == "held"
    return process


def toy_detector(size=8, seed=0):
    """A Keras model with the static detector's outputs (``embedding`` 4-d, ``static_gesture`` 3 classes)."""
    import keras

    keras.utils.set_random_seed(seed)
    inputs = keras.Input((size, size, 3))
    flat = keras.layers.Flatten()(inputs)
    embedding = keras.layers.Dense(4, name="embedding")(flat)
    static = keras.layers.Dense(3, activation="softmax", name="static_gesture")(embedding)
    return keras.Model(inputs, {"embedding": embedding, "static_gesture": static}, name="toy")  # one name: a retrained file


def is_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie or a missing process does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")


def check_workers_end_with_parent(parent, busy: Path, count: int = 2, timeout: float = 90.0) -> None:
    """Once ``count`` workers of ``parent`` each left a file ``busy/<pid>[.suffix]``, ``kill -9`` the
    parent: its workers must be gone 5 s later. The parent and any survivor are killed in the end."""
    import os
    import signal

    workers = []
    try:
        if not wait_until(lambda: len(list(busy.iterdir())) >= count, timeout=timeout):
            parent.kill()
            error = parent.communicate()[1] or b""
            raise AssertionError(f"no {count} busy workers after {timeout} s: "
                                 f"{error.decode() if isinstance(error, bytes) else error}"[-2000:])
        workers = [int(path.name.split(".")[0]) for path in busy.iterdir()]
        assert all(is_alive(pid) for pid in workers)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        assert wait_until(lambda: not any(is_alive(pid) for pid in workers), timeout=5), \
            f"workers {[pid for pid in workers if is_alive(pid)]} still running 5 s after their parent was killed"
    finally:
        parent.kill()
        parent.wait()
        for pid in workers:
            if is_alive(pid):
                os.kill(pid, signal.SIGKILL)


def wait_until(condition, timeout=60.0, interval=0.05):
    """Poll ``condition()`` until true; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(interval)
