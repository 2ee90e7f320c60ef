"""Orphaned workers (issue 16): killing only the parent of ``prepare --workers 2`` ends its workers."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.faults.data_helpers import PROJECT, wait_until

PARENT = """
import sys
from pathlib import Path
from stadnet_keras.data.isogd import load_isogd
from tests.faults.data_helpers import prepare_config, tiny_set
from tests.faults.test_orphans import SlowDepth
from stadnet_keras.data.prepare import prepare_dataset
synth = tiny_set(Path(sys.argv[1]))
prepare_dataset(load_isogd(synth.root), sys.argv[2], synth.class_names, prepare_config(synth), workers=2,
                depth_estimators=SlowDepth(sys.argv[3]), progress=False)
"""


class SlowDepth:
    """Depth estimators that write ``<folder>/<pid>`` and then take a minute (a long video)."""

    def __init__(self, folder):
        self.folder = str(folder)

    def predict(self, body_ref):
        Path(self.folder, str(os.getpid())).touch()
        time.sleep(60)
        raise AssertionError("a worker outlived the test")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")


def test_workers_end_when_the_parent_is_killed(tmp_path):
    busy = tmp_path / "busy"
    busy.mkdir()
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(tmp_path / "set"), str(tmp_path / "features.h5"),
                               str(busy)], cwd=PROJECT, stderr=subprocess.PIPE)
    workers = []
    try:
        assert wait_until(lambda: len(list(busy.iterdir())) >= 2, timeout=90), parent.stderr.read1().decode()[-2000:]
        workers = [int(path.name) for path in busy.iterdir()]
        assert all(_alive(pid) for pid in workers)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        assert wait_until(lambda: not any(_alive(pid) for pid in workers), timeout=5), \
            f"workers {[pid for pid in workers if _alive(pid)]} still running 5 s after their parent was killed"
    finally:
        parent.kill()
        parent.wait()
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
