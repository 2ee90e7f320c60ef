"""``extract-pose --workers N`` on the worker runtime: workers end with their parent, a crashed worker is replaced."""

import os
import subprocess
import sys
from pathlib import Path

from stadnet_keras.failures import read_failures
from stadnet_keras.pose.extract import DONE_MARKER, FAILURES_FILE
from tests.faults.data_helpers import PROJECT, check_workers_end_with_parent
from tests.pose.extract_helpers import FOLDER, PARENT, write_videos


def _videos(folder, *names):
    return write_videos(folder, *names)


def _parent(tmp_path, videos, out, workers, folder):
    script = tmp_path / "extract_parent.py"
    script.write_text(PARENT)
    environment = {**os.environ, FOLDER: str(folder),
                   "PYTHONPATH": os.pathsep.join(filter(None, [str(PROJECT), os.environ.get("PYTHONPATH")]))}
    return subprocess.Popen([sys.executable, str(script), str(videos), str(out), str(workers)], cwd=PROJECT,
                            env=environment, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_extract_pose_workers_end_when_the_parent_is_killed(tmp_path):
    busy = tmp_path / "busy"
    busy.mkdir()
    videos = _videos(tmp_path / "videos", "slow1.avi", "slow2.avi")
    parent = _parent(tmp_path, videos, tmp_path / "out", 2, busy)
    check_workers_end_with_parent(parent, busy)


def test_a_crashed_extract_pose_worker_is_replaced_and_its_videos_redone(tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    videos = _videos(tmp_path / "videos", "crash1.avi", "crash2.avi", "fine.avi", "bad.avi")
    out = tmp_path / "out"
    parent = _parent(tmp_path, videos, out, 2, markers)
    stdout, stderr = parent.communicate(timeout=300)
    assert parent.returncode == 0, stderr[-2000:]
    # before: every video in flight when a worker died failed with BrokenProcessPool; now the pool is rebuilt
    assert "3 done, 0 skipped (already done), 1 failed" in stdout, stdout + stderr[-2000:]
    assert all((out / name / DONE_MARKER).is_file() for name in ("crash1", "crash2", "fine"))
    assert sorted(path.name for path in markers.iterdir()) == ["crash1.tried", "crash2.tried"]
    rows = read_failures(out / FAILURES_FILE)
    assert [(row["video"], row["reason"]) for row in rows] == [(str(videos / "bad.avi"), "video_unreadable")]
    assert rows[0]["message"].startswith(f"{videos / 'bad.avi'}: OpenCV cannot open")
    assert Path(out / "crash1" / "crash1_000000000002_keypoints.json").is_file()  # the 3 frames, once redone
