"""A scripted pose backend for the ``extract-pose`` worker tests: no model; the frame size says what happens.

The videos are real (tiny MJPG clips decoded by OpenCV through the person lock, as every
backend's frames are); :func:`write_videos` gives each kind of clip its own frame height,
and the backend acts on the height of the frames it is shown:

=============  ======  =====================================================================
clip name      rows    what the backend does
=============  ======  =====================================================================
``slow*``      40, 42  leaves ``<folder>/<pid>.busy`` and takes a minute
``crash*``     24, 26  its first frame kills the worker process (``crash1.tried`` marks it)
``bad*``       -       not a video: OpenCV cannot open it (a real ``video_unreadable``)
anything else  32      3 frames of nobody
=============  ======  =====================================================================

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

#: frame rows of each scripted clip
ROWS = {"slow1": 40, "slow2": 42, "crash1": 24, "crash2": 26}
FINE_ROWS = 32


def write_videos(folder, *names) -> Path:
    """Write the named clips into ``folder``: 3-frame 32-column MJPG clips (``bad*``: bytes that are no video)."""
    import cv2

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        path = folder / name
        if name.startswith("bad"):
            path.write_bytes(b"not a video" * 10)
            continue
        rows = ROWS.get(Path(name).stem, FINE_ROWS)
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, rows))
        for _ in range(3):
            writer.write(np.full((rows, 32, 3), 128, np.uint8))
        writer.release()
    return folder


class ScriptedBackend:
    """A :class:`~stadnet_keras.pose.backends.PoseBackend` that sees nobody and acts on the frame size (module docstring)."""

    name = "scripted"

    def __init__(self, **kwargs):
        self.kwargs = kwargs

    def get_config(self) -> dict:
        return dict(self.kwargs)

    def _act(self, image) -> None:
        rows = int(image.shape[0])
        folder = Path(os.environ.get(FOLDER, "."))
        names = {value: key for key, value in ROWS.items()}
        name = names.get(rows, "")
        if name.startswith("slow"):
            (folder / f"{os.getpid()}.busy").touch()
            time.sleep(60)
            raise AssertionError("a worker outlived the test")
        if name.startswith("crash") and not (folder / f"{name}.tried").exists():
            (folder / f"{name}.tried").touch()
            os._exit(1)  # as a segfault or the OOM killer would end it

    def track(self, image):
        from stadnet_keras.pose.keypoints import empty_person

        self._act(image)
        return empty_person()

    def detect(self, image):
        self._act(image)
        return None

    def reset(self) -> None:
        pass

    def close(self) -> None:
        pass


def register() -> None:
    """Make ``scripted`` a pose backend of this process."""
    from stadnet_keras.pose.backends import BACKENDS

    if "scripted" not in BACKENDS:
        BACKENDS.register("scripted", ScriptedBackend, help="test backend: sees nobody, acts on the frame size")
