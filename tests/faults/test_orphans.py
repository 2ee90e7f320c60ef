"""Orphaned workers: killing only the parent of ``prepare --workers 2`` ends its workers."""

import os
import subprocess
import sys
import time
from pathlib import Path

from tests.faults.data_helpers import PROJECT, check_workers_end_with_parent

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


def test_workers_end_when_the_parent_is_killed(tmp_path):
    busy = tmp_path / "busy"
    busy.mkdir()
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(tmp_path / "set"), str(tmp_path / "features.h5"),
                               str(busy)], cwd=PROJECT, stderr=subprocess.PIPE)
    check_workers_end_with_parent(parent, busy)
