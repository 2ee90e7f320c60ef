"""stadnet_keras.locks: one run per output, a dead holder's lock taken over, --wait waits."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from stadnet_keras.locks import LockedError, OutputLock, holder_of, lock_file_of

HOLD = """
import sys, time
from stadnet_keras.locks import OutputLock
with OutputLock(sys.argv[1], command=sys.argv[2]):
    print("held", flush=True)
    time.sleep(float(sys.argv[3]))
"""


def _hold(output, command="prepare", seconds=60.0):
    """A subprocess holding ``output``'s lock for ``seconds``; returns once it holds it."""
    process = subprocess.Popen([sys.executable, "-c", HOLD, str(output), command, str(seconds)],
                               stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "held"
    return process


def test_lock_file_is_beside_the_output():
    assert str(lock_file_of("out/features.h5")) == os.path.join("out", "features.h5.lock")
    assert str(lock_file_of("runs/mine/")) == os.path.join("runs", "mine.lock")


def test_a_second_holder_gets_one_line_naming_the_first(tmp_path):
    output = tmp_path / "features.h5"
    holder = _hold(output, "prepare")
    try:
        record = holder_of(output)
        assert record["pid"] == holder.pid and record["command"] == "prepare"
        assert record["host"] == socket.gethostname()
        with pytest.raises(LockedError) as caught:
            OutputLock(output, command="prepare").acquire()
        message = str(caught.value)
        assert "\n" not in message
        assert message.startswith(f"{output} is locked by prepare (pid {holder.pid} on {socket.gethostname()}) since ")
        assert message.endswith("Received: a second run on the same output; wait for it, or pass --wait.")
        assert caught.value.holder["since"] == record["since"]
        assert isinstance(caught.value, ValueError)  # the CLI turns it into one line and exit 2
    finally:
        holder.kill()
        holder.wait()


def test_a_dead_holders_lock_is_taken_over_silently(tmp_path):
    output = tmp_path / "embeddings.h5"
    holder = _hold(output, "embed")
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    assert lock_file_of(output).exists()  # a kill -9 leaves the file ...
    assert holder_of(output) is None      # ... but no holder
    with OutputLock(output, command="merge"):
        record = json.loads(lock_file_of(output).read_text())
        assert record["pid"] == os.getpid() and record["command"] == "merge"
    assert not lock_file_of(output).exists()
    assert holder_of(output) is None


def test_wait_returns_once_the_holder_ends_and_timeout_raises(tmp_path):
    output = tmp_path / "merged.h5"
    holder = _hold(output, "merge", seconds=1.0)
    try:
        with pytest.raises(LockedError, match=r"after waiting 0 s"):
            OutputLock(output, wait=True, timeout=0.2).acquire()
        started = time.monotonic()
        with OutputLock(output, command="merge", wait=True, timeout=30):
            assert holder_of(output)["pid"] == os.getpid()
            assert holder.wait(timeout=10) == 0  # the first had finished its block
        assert 0.3 < time.monotonic() - started < 10
    finally:
        holder.kill()
        holder.wait()


def test_the_lock_is_reentrant_within_one_process(tmp_path):
    output = tmp_path / "out.h5"
    with OutputLock(output):
        with OutputLock(output, command="embed"):
            assert holder_of(output)["command"] == "prepare"
        assert lock_file_of(output).exists()  # the inner exit does not free it
    assert not lock_file_of(output).exists()
