"""A scripted pose backend for the ``extract-pose`` worker tests: no model, the video's name says what happens.

Spawned workers learn of the backend because the parent runs :data:`PARENT`, a script
file: a ``spawn`` worker imports its parent's main file (as ``__mp_main__``), and that
registers the backend in the worker too.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

#: environment variable naming the folder where the backend leaves pid files and markers
FOLDER = "STADNET_TEST_EXTRACT_FOLDER"

PARENT = """
import sys
from tests.pose.extract_helpers import register
register()  # at import: the spawned workers import this file too
if __name__ == "__main__":
    from stadnet_keras.pose.extract import extract_videos
    result = extract_videos(sys.argv[1], sys.argv[2], backend="scripted", workers=int(sys.argv[3]), progress=False)
    print(result.summary(), flush=True)
"""


class ScriptedBackend:
    """``slow*``: leaves ``<folder>/<pid>.busy`` and takes a minute; ``crash*``: its first try kills the
    worker process; ``bad*``: a ``ValueError`` (an unreadable video); anything else: 3 frames of nobody."""

    def __init__(self, **kwargs):
        self.kwargs = kwargs

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def get_config(self) -> dict:
        return dict(self.kwargs)

    def extract_video(self, path, max_frames=None):
        from stadnet_keras.pose.keypoints import PoseSequence

        name, folder = Path(path).stem, Path(os.environ.get(FOLDER, "."))
        if name.startswith("slow"):
            (folder / f"{os.getpid()}.busy").touch()
            time.sleep(60)
            raise AssertionError("a worker outlived the test")
        if name.startswith("crash") and not (folder / f"{name}.tried").exists():
            (folder / f"{name}.tried").touch()
            os._exit(1)  # as a segfault or the OOM killer would end it
        if name.startswith("bad"):
            raise ValueError(f"{path}: OpenCV cannot open this video. Received: an unreadable or unsupported file")
        return PoseSequence(np.zeros((3, 25, 3), np.float32), fps=10.0, width=32, height=24, source=str(path))


def register() -> None:
    """Make ``scripted`` a pose backend of this process."""
    from stadnet_keras.pose.backends import BACKENDS

    BACKENDS["scripted"] = ScriptedBackend
