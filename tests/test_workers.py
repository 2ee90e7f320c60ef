"""The worker runtime (``stadnet_keras.workers``): worker count, thread limits, order, restarts, die-with-parent."""

import ctypes
import os
import signal
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from stadnet_keras.workers import (
    MAX_POOL_RESTARTS, WORKER_CORES, WORKER_MEMORY, longest_first, resolve_workers, run_in_workers, threads_per_worker,
)


# --------------------------------------------------------------------------- work run in spawned workers
def thread_settings(name):
    """What a worker process runs under: its thread variables, OpenCV's threads, its parent-death signal."""
    import cv2

    signal_number = ctypes.c_int(0)
    ctypes.CDLL(None, use_errno=True).prctl(2, ctypes.byref(signal_number), 0, 0, 0)  # 2 = PR_GET_PDEATHSIG
    return {"item": name, "variables": [os.environ.get(variable) for variable in
                                        ("TF_NUM_INTRAOP_THREADS", "TF_NUM_INTEROP_THREADS", "OMP_NUM_THREADS")],
            "opencv": cv2.getNumThreads(), "parent_death_signal": signal_number.value,
            "setup": os.environ.get("STADNET_TEST_SETUP")}


def mark_setup(value):
    os.environ["STADNET_TEST_SETUP"] = value


def die_once(item, folder):
    """The first call for ``item`` kills its worker (as a crash or the OOM killer would); later calls succeed."""
    marker = Path(folder) / f"{item}.tried"
    if not marker.exists():
        marker.touch()
        os._exit(1)
    (Path(folder) / f"{item}.done").touch()
    return None


def always_die(item):
    os._exit(1)


# --------------------------------------------------------------------------- tests
def test_worker_count_and_threads():
    """--workers auto from cores, measured CPU per worker and memory; threads so workers x threads <= cores."""
    assert WORKER_CORES == 1.15
    assert resolve_workers("auto", 100, cores=2, memory=64e9) == 2  # round(2 / 1.15) = round(1.74)
    assert resolve_workers("auto", 100, cores=16, memory=64e9) == 14  # round(13.9)
    assert resolve_workers("auto", 100, cores=16, memory=3.5 * WORKER_MEMORY) == 3  # memory-bound
    assert resolve_workers("auto", 5, cores=16, memory=64e9) == 5 and resolve_workers("AUTO", 100, cores=1, memory=None) == 1
    assert resolve_workers(4, 2) == 2 and resolve_workers("3", 10) == 3 and resolve_workers(8, 0) == 1
    with pytest.raises(ValueError, match="Received: 'many'"):
        resolve_workers("many", 3)
    with pytest.raises(ValueError, match="Received: 0"):
        resolve_workers(0, 3)
    assert [threads_per_worker(count, cores=16) for count in (1, 2, 3, 14, 32)] == [16, 8, 5, 1, 1]
    assert all(count * threads_per_worker(count, cores=cores) <= cores
               for cores in (1, 2, 3, 8, 16) for count in range(1, cores + 1))


def test_longest_videos_first(tmp_path):
    from stadnet_keras.video import video_info, write_video

    # unreadable files by size, equal ones in the given order, missing ones last
    for name, size in (("a.avi", 10), ("b.avi", 30), ("c.avi", 20), ("d.avi", 30)):
        (tmp_path / name).write_bytes(b"x" * size)
    names = ["a.avi", "b.avi", "c.avi", "d.avi", "missing.avi"]
    assert longest_first(names, path=lambda name: tmp_path / name) == ["b.avi", "d.avi", "c.avi", "a.avi", "missing.avi"]
    # real videos by their frame count (a pair (video, folder) as extract-pose hands out), sizes beyond the limit
    rng = np.random.default_rng(0)
    items = []
    for index, frames in enumerate((3, 9, 5, 7)):
        video = write_video(tmp_path / f"v{index}.avi", list(rng.integers(0, 256, (frames, 24, 32, 3), dtype=np.uint8)), 10)
        items.append((video, f"out/v{index}"))
    ordered = longest_first(items, path=lambda item: item[0])
    assert [video_info(video).frame_count for video, _ in ordered] == [9, 7, 5, 3]
    by_size = sorted(items, key=lambda item: -item[0].stat().st_size)
    assert longest_first(items, path=lambda item: item[0], probe_limit=0) == by_size


def test_a_worker_is_tied_to_its_parent_limits_its_threads_and_runs_its_setup():
    seen = {}
    run_in_workers(["x", "y", "z"], thread_settings, 2, lambda item, result: seen.setdefault(item, result), threads=3,
                   setup=mark_setup, setup_args=("built",))
    assert sorted(seen) == ["x", "y", "z"] and all(seen[item]["item"] == item for item in seen)
    for result in seen.values():
        assert result["variables"] == ["3", "1", "3"] and result["opencv"] == 3
        assert result["parent_death_signal"] == signal.SIGTERM  # the kernel ends it when the parent dies
        assert result["setup"] == "built"


def test_a_dead_worker_is_replaced_and_its_items_redone(tmp_path):
    results = []
    run_in_workers(["a", "b", "c"], partial(die_once, folder=str(tmp_path)), 2,
                   lambda item, failure: results.append((item, failure)))
    assert sorted(results) == [("a", None), ("b", None), ("c", None)]  # each reported once, none failed
    assert all((tmp_path / f"{item}.done").is_file() for item in "abc")


def test_an_item_finished_before_the_pool_broke_is_not_redone(tmp_path):
    (tmp_path / "b.tried").touch()
    (tmp_path / "c.tried").touch()
    (tmp_path / "c.done").touch()  # c's output is complete: after the crash it counts as done, without a rerun
    results = []
    run_in_workers(["a", "b", "c"], partial(die_once, folder=str(tmp_path)), 1,
                   lambda item, failure: results.append((item, failure)),
                   finished=lambda item: (tmp_path / f"{item}.done").is_file())
    assert sorted(results) == [("a", None), ("b", None), ("c", None)]


def test_workers_that_keep_dying_fail_their_items_after_the_restarts():
    results = []
    run_in_workers(["a", "b"], always_die, 1, lambda item, failure: results.append((item, failure)))
    assert sorted(item for item, _ in results) == ["a", "b"]
    for _, failure in results:
        assert failure["reason"] == "error"
        assert f"died (BrokenProcessPool) {MAX_POOL_RESTARTS + 1} times" in failure["message"]
