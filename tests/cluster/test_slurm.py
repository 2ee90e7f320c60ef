"""tools/slurm on a real Slurm (a one-node cluster started here): shards, the merge, a cancel, a failing shard.

The repository's recipe runs as a user runs it: ``tools/slurm/submit_isogd.sh N`` submits
the array of ``prepare_isogd.sbatch`` tasks and the ``merge_isogd.sbatch`` job queued
after it. The only departures from a production submission are the sbatch options (the
recipe asks 16 CPUs and 32 GB per task; this node has 2 CPUs: ``--cpus-per-task=1``), the
paths (``ISOGD``, ``OUT_DIR``) and small settings from the environment (``CONFIG=demo``:
75-px crops; ``WORKERS=1``; ``SPLIT=official``).

Clips: the first real IsoGD clips of ``../shared/data/isogd_sample`` (MediaPipe pose), or,
where that folder is absent (a fresh clone, CI), a synthetic set of the same layout with
its OpenPose JSON (``POSE_ROOT``). The reference is one unsharded ``stadnet prepare`` of the
same clips with the same options; the merged file must equal it in every dataset and every
attribute (none is excluded: the provenance attributes, ``config`` included, name the same
source and settings in both runs, and ``merge`` drops the ``shard`` attribute).

Needs root and Debian's ``slurm-wlm`` + ``munge`` (``make test-cluster`` installs them);
skipped otherwise.
"""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from stadnet_keras.data.hdf5 import partial_path, read_all
from tests.cluster.local_slurm import LocalSlurm, missing_programs
from tests.conftest import PROJECT_ROOT, SHARED_DATA

pytestmark = [pytest.mark.cluster, pytest.mark.slow]

RECIPE = PROJECT_ROOT / "tools" / "slurm"
#: the node has 2 CPUs; the recipe's #SBATCH lines ask 16 CPUs, 32 GB, 4 h per task
SBATCH_OPTIONS = ("--cpus-per-task=1", "--mem=2G", "--time=20")
CLIPS = 6
SUBMITTED = re.compile(r"prepare array job (\d+) .* merge job (\d+)")


@pytest.fixture(scope="module")
def slurm():
    if os.geteuid() != 0:
        pytest.skip("a local Slurm cluster needs root (SlurmUser=root)")
    missing = missing_programs()
    if missing:
        pytest.skip(f"Slurm is not installed ({', '.join(missing)} missing): apt-get install slurm-wlm munge, "
                    f"or make test-cluster")
    with LocalSlurm(cpus=2) as cluster:
        yield cluster


def _isogd_root(root: Path, source: Path, lines: list[str], corrupt: tuple[str, ...] = ()) -> Path:
    """An IsoGD root with the given list lines, its videos linked to ``source`` (``corrupt``: bytes, not a video)."""
    for line in lines:
        video = line.split()[0]
        target = root / video
        target.parent.mkdir(parents=True, exist_ok=True)
        if video in corrupt:
            target.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
        else:
            target.symlink_to(source / video)
    (root / "train_list.txt").write_text("".join(f"{line}\n" for line in lines))
    return root


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """``(source folder, its first CLIPS list lines, environment for the recipe: POSE_ROOT or not)``."""
    sample = SHARED_DATA / "isogd_sample"
    if (sample / "train_list.txt").is_file():
        lines = (sample / "train_list.txt").read_text().splitlines()[:CLIPS]
        return sample, lines, {}
    from stadnet_keras.data.synthetic import write_synthetic_dataset

    synth = write_synthetic_dataset(tmp_path_factory.mktemp("synth"), classes="2x2", videos_per_class=2,
                                    valid_per_class=0, test_per_class=0, min_frames=60, max_frames=80, seed=3)
    lines = (synth.root / "train_list.txt").read_text().splitlines()[:CLIPS]
    return synth.root, lines, {"POSE_ROOT": str(synth.root / "pose")}


@pytest.fixture(scope="module")
def recipe_environment(tmp_path_factory, clips):
    """What the sbatch scripts read: ``stadnet`` on PATH (this project's copy), the clips, small settings."""
    source, lines, extra = clips
    bin_dir = tmp_path_factory.mktemp("bin")
    (bin_dir / "stadnet").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m stadnet_keras.cli "$@"\n')
    (bin_dir / "stadnet").chmod(0o755)
    root = _isogd_root(tmp_path_factory.mktemp("isogd"), source, lines)
    return {"PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
            "PYTHONPATH": os.pathsep.join([str(PROJECT_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
            "ISOGD": str(root), "CONFIG": "demo", "SPLIT": "official", "WORKERS": "1", **extra}


def _prepare_argv(environment: dict, out: Path) -> list[str]:
    """The recipe's ``stadnet prepare`` options without ``--shard`` (the reference run)."""
    argv = [sys.executable, "-m", "stadnet_keras.cli", "prepare", "--isogd", environment["ISOGD"], "--split",
            environment["SPLIT"], "--config", environment["CONFIG"], "--out", str(out), "--workers",
            environment["WORKERS"], "--no-progress", "--allow-failures"]
    return argv + (["--pose-root", environment["POSE_ROOT"]] if "POSE_ROOT" in environment else [])


@pytest.fixture(scope="module")
def reference(tmp_path_factory, recipe_environment):
    """One unsharded ``stadnet prepare`` of the clips, started at once beside the cluster's jobs; call it for the file."""
    out = tmp_path_factory.mktemp("reference") / "features.h5"
    process = subprocess.Popen(_prepare_argv(recipe_environment, out), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, env={**os.environ, **recipe_environment})

    def result() -> Path:
        output, _ = process.communicate(timeout=600)
        assert process.returncode == 0, output
        return out

    yield result
    if process.poll() is None:
        process.kill()
        process.communicate()


def submit(slurm: LocalSlurm, environment: dict, cwd: Path, shards: int, tasks: str | None = None) -> tuple[str, str]:
    """``submit_isogd.sh shards`` (``TASKS=tasks``) as a user runs it; ``(array job id, merge job id)``."""
    extra = {"TASKS": tasks} if tasks else {}
    output = slurm.run("bash", RECIPE / "submit_isogd.sh", shards, *SBATCH_OPTIONS, cwd=cwd,
                       env={**environment, **extra}).stdout
    print(f"$ {' '.join(f'{k}={v}' for k, v in extra.items())} tools/slurm/submit_isogd.sh {shards} "
          f"{' '.join(SBATCH_OPTIONS)}\n{output.strip()}")
    print(slurm.run("squeue", "-o", "%.10i %.9P %.16j %.8T %.10M %R").stdout.rstrip())
    found = SUBMITTED.search(output)
    assert found, output
    return found.group(1), found.group(2)


def states(records: dict) -> dict[str, tuple[str, str]]:
    """``{"<array>_<task>" or "<job>": (JobState, ExitCode)}``, printed as a table."""
    table = {}
    for job, tasks in records.items():
        for task in tasks:
            name = f"{task['ArrayJobId']}_{task['ArrayTaskId']}" if "ArrayTaskId" in task else job
            table[name] = (task["JobState"], task["ExitCode"])
    for name, (state, code) in sorted(table.items()):
        print(f"  job {name:<8} {state:<10} ExitCode={code}")
    return table


def log(cwd: Path, name: str) -> list[str]:
    """The lines of a job's Slurm log, without TensorFlow / MediaPipe chatter."""
    lines = (cwd / name).read_text().splitlines()
    return [line for line in lines if line.startswith(("prepare", "merge", "slurmstepd", "submit"))]


def differences(first: Path, second: Path) -> list[str]:
    """Every dataset and attribute in which two features files differ (empty: equal)."""
    a, b = read_all(first), read_all(second)
    found = [f"datasets {sorted(a)} vs {sorted(b)}"] if sorted(a) != sorted(b) else []
    for name in sorted(set(a) & set(b) - {"attrs"}):
        if a[name].dtype != b[name].dtype or a[name].shape != b[name].shape or not np.array_equal(a[name], b[name]):
            found.append(f"dataset {name}")
    if sorted(a["attrs"]) != sorted(b["attrs"]):
        found.append(f"attributes {sorted(a['attrs'])} vs {sorted(b['attrs'])}")
    for key in sorted(set(a["attrs"]) & set(b["attrs"])):
        value, other = a["attrs"][key], b["attrs"][key]
        same = (isinstance(other, np.ndarray) and value.dtype == other.dtype and np.array_equal(value, other)
                if isinstance(value, np.ndarray) else value == other)
        if not same:
            found.append(f"attribute {key}: {str(value)[:60]} vs {str(other)[:60]}")
    return found


def test_array_then_merge_equals_one_unsharded_prepare(slurm, recipe_environment, reference, tmp_path):
    out = tmp_path / "out"
    environment = {**recipe_environment, "OUT_DIR": str(out)}
    array, merge = submit(slurm, environment, tmp_path, 3)
    table = states(slurm.wait([array, merge]))
    assert table == {f"{array}_0": ("COMPLETED", "0:0"), f"{array}_1": ("COMPLETED", "0:0"),
                     f"{array}_2": ("COMPLETED", "0:0"), merge: ("COMPLETED", "0:0")}
    for index in (1, 2, 3):  # task k prepared shard k+1 of 3: 2 clips each
        assert (out / f"features.shard-{index}-of-3.exit").read_text() == "0\n"
        summary = log(tmp_path, f"stadnet-prepare-{array}_{index - 1}.out")[-1]
        assert summary.startswith("prepare: 2 done, 0 skipped, 0 failed") and f"shard-{index}-of-3.h5" in summary
    assert log(tmp_path, f"stadnet-merge-{merge}.out") == [f"merge: 3 files -> {out / 'features.h5'} ({CLIPS} samples)"]
    found = differences(out / "features.h5", reference())
    print(f"merged {out / 'features.h5'} vs unsharded {reference()}: {'equal' if not found else found}")
    assert found == []


def _rows_written(store: Path) -> int:
    """Rows a prepare has put in its store (read without the HDF5 lock; 0 while unreadable)."""
    import h5py

    try:
        with h5py.File(store, "r", locking=False) as handle:
            return int((handle["length"][...] > 0).sum())
    except (OSError, KeyError):
        return 0


def _process_states(slurm: LocalSlurm, task: str) -> list[str]:
    """The states (``/proc/<pid>/stat``: R, S, T ...) of the task's processes (``scontrol listpids``)."""
    states = []
    job_id = slurm.jobs(task)[0]["JobId"]  # listpids takes the task's own job id, not "<array>_<task>"
    for line in slurm.run("scontrol", "listpids", job_id).stdout.splitlines()[1:]:
        try:
            states.append(Path(f"/proc/{line.split()[0]}/stat").read_text().rsplit(")", 1)[1].split()[0])
        except (OSError, IndexError):
            pass  # ended meanwhile
    return states


def _signal(slurm: LocalSlurm, task: str, name: str, timeout: float = 60) -> None:
    """Sends SIGSTOP / SIGCONT to every process of the task and waits until they are all stopped / running."""
    slurm.run("scancel", f"--signal={name}", "--full", task)
    deadline = time.monotonic() + timeout
    while (name == "STOP") != all(state == "T" for state in _process_states(slurm, task) or ["?"]):
        assert time.monotonic() < deadline, f"{task}: SIG{name} not delivered in {timeout:.0f} s"
        time.sleep(0.02)


def _stop_after_first_video(slurm: LocalSlurm, task: str, store: Path, timeout: float = 300) -> int:
    """Stops ``task``'s processes (SIGSTOP) once its store holds a finished video; the rows then.

    The store appears with the first finished video; from then on it is read only while
    every process of the task is stopped (checked in ``/proc``), the task let run in 50 ms
    steps until a row is readable: a fast shard (synthetic clips) cannot finish between the
    look and the cancel. (Plain signals, not ``scontrol suspend``: Slurm cancels a
    suspended job with SIGKILL, while a stopped one gets scancel's usual SIGCONT, SIGTERM,
    then SIGKILL after ``KillWait``.)
    """
    deadline = time.monotonic() + timeout
    while not store.exists():
        assert time.monotonic() < deadline and slurm.jobs(task)[0]["JobState"] in ("PENDING", "CONFIGURING",
                                                                                   "RUNNING"), slurm.logs()
        time.sleep(0.1)
    while True:
        _signal(slurm, task, "STOP")
        rows = _rows_written(store)
        if rows:
            return rows
        assert time.monotonic() < deadline, slurm.logs()
        _signal(slurm, task, "CONT")
        time.sleep(0.05)


def test_cancelled_shard_resubmitted_resumes_and_the_merge_equals(slurm, recipe_environment, reference, tmp_path):
    out = tmp_path / "out"
    environment = {**recipe_environment, "OUT_DIR": str(out)}
    array, merge = submit(slurm, environment, tmp_path, 2)  # 3 clips a shard
    store = partial_path(out / "features.shard-2-of-2.h5")
    seen = _stop_after_first_video(slurm, f"{array}_1", store)
    assert slurm.jobs(f"{array}_1")[0]["JobState"] == "STOPPED"  # Slurm sees the SIGSTOP
    slurm.run("scancel", f"{array}_1")
    print(f"$ scancel {array}_1    # shard 2/2, with {seen} of its 3 videos in its store")
    table = states(slurm.wait([array, merge]))
    assert table == {f"{array}_0": ("COMPLETED", "0:0"), f"{array}_1": ("CANCELLED", "143:0"), merge: ("FAILED", "1:0")}
    assert (out / "features.shard-2-of-2.exit").read_text() == "143\n"
    refusal = (tmp_path / f"stadnet-merge-{merge}.out").read_text().splitlines()
    print(f"merge log: {refusal}")
    assert len(refusal) == 1 and refusal[0].startswith(
        "merge_isogd: refused, nothing merged: shard 2/2 (exit 143: ended by Slurm, scancel or time limit) did not "
        f"succeed (logs: stadnet-prepare-{array}_<task>.out); resubmit them with TASKS=1 tools/slurm/submit_isogd.sh 2.")
    assert not (out / "features.h5").exists()
    finished = _rows_written(store)  # the killed run's store, now closed
    assert finished == seen and 1 <= finished < 3

    again, merge_again = submit(slurm, environment, tmp_path, 2, tasks="1")
    table = states(slurm.wait([again, merge_again]))
    assert table == {f"{again}_1": ("COMPLETED", "0:0"), merge_again: ("COMPLETED", "0:0")}
    summary = log(tmp_path, f"stadnet-prepare-{again}_1.out")[-1]
    print(f"resubmitted shard: {summary}")
    assert summary.startswith(f"prepare: {3 - finished} done, {finished} skipped, 0 failed")  # the finished videos
    assert "features.shard-2-of-2.h5" in summary
    assert log(tmp_path, f"stadnet-merge-{merge_again}.out") == [
        f"merge: 2 files -> {out / 'features.h5'} ({CLIPS} samples)"]
    found = differences(out / "features.h5", reference())
    print(f"merged after the resubmit vs unsharded: {'equal' if not found else found}")
    assert found == []


def test_failing_shard_makes_the_merge_refuse_with_one_line(slurm, recipe_environment, clips, tmp_path):
    source, lines, _extra = clips
    broken = lines[1].split()[0]  # shard 2/2's only clip: bytes that are not a video
    root = _isogd_root(tmp_path / "isogd", source, lines[:2], corrupt=(broken,))
    out = tmp_path / "out"
    environment = {**recipe_environment, "ISOGD": str(root), "OUT_DIR": str(out), "ALLOW_FAILURES": "no"}
    array, merge = submit(slurm, environment, tmp_path, 2)
    table = states(slurm.wait([array, merge]))
    assert table == {f"{array}_0": ("COMPLETED", "0:0"), f"{array}_1": ("FAILED", "1:0"), merge: ("FAILED", "1:0")}
    with open(out / "features.shard-2-of-2.failures.csv", newline="") as handle:
        assert [row["reason"] for row in csv.DictReader(handle)] == ["video_unreadable"]
    assert (out / "features.shard-1-of-2.h5").is_file()  # a partial set that `stadnet merge` alone would take
    refusal = (tmp_path / f"stadnet-merge-{merge}.out").read_text().splitlines()
    print(f"merge log: {refusal}")
    assert len(refusal) == 1 and refusal[0].startswith(
        "merge_isogd: refused, nothing merged: shard 2/2 (exit 1) did not succeed")
    assert refusal[0].endswith("TASKS=1 tools/slurm/submit_isogd.sh 2. Received: exit statuses 0 1")
    assert not (out / "features.h5").exists()
