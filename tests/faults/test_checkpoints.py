"""Crash-consistent checkpoints, and the temporary files a killed run leaves.

A kill is a ``KeyboardInterrupt`` raised from a named point of the save sequence
(``run_directory._reached``): after the model file, after the best link, after the random
state, after the state (before the rename that commits), after the commit, after the
readers' links, after the top-level state copy. Whatever the point, the run directory
holds one consistent checkpoint (model, best model, state, random state of the same
epoch). That a resume after such a kill ends exactly as the run never killed is
``test_resume_identical.py``'s. Also here: leftover temporaries, and the run's lock.
"""

import json
import socket
import subprocess
import sys
import zipfile

import pytest

from stadnet_keras.cli import main as stadnet_main
from stadnet_keras.training import run_directory as run_directory_module
from stadnet_keras.training.run_directory import RunDirectory
from stadnet_keras.training.trainer import train
from tests.conftest import PROJECT_ROOT
from tests.training.test_trainer import tiny_config

STEPS = ("model", "best", "random", "state", "commit", "links", "state copy")
#: points before the rename: the epoch is not committed
BEFORE_COMMIT = {"model", "best", "random", "state"}


def kill_at(monkeypatch, step, epoch=None):
    """Raise KeyboardInterrupt when the save sequence reaches `step` (of the commit of `epoch` completed epochs)."""
    original = RunDirectory.commit_checkpoint

    def commit(self, state, *args, **kwargs):
        if epoch is None or state["epoch"] == epoch:
            def reached(name):
                if name == step:
                    raise KeyboardInterrupt(f"killed at {step}")
            monkeypatch.setattr(run_directory_module, "_reached", reached)
        try:
            return original(self, state, *args, **kwargs)
        finally:
            monkeypatch.setattr(run_directory_module, "_reached", lambda name: None)

    monkeypatch.setattr(RunDirectory, "commit_checkpoint", commit)


class Marked:
    """A stand-in model for the save sequence: `save` writes a small zip naming the model."""

    def __init__(self, name):
        self.name = name

    def save(self, path):
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr("config.json", json.dumps({"model": self.name}))


def marker(path):
    with zipfile.ZipFile(path) as archive:
        return json.loads(archive.read("config.json"))["model"]


def random_document(value):
    return {"python": None, "numpy": None, "keras_global": None, "seed_generators": [[value, 0]]}


@pytest.mark.parametrize("step", STEPS)
def test_a_kill_at_each_point_of_the_save_sequence_leaves_one_consistent_checkpoint(step, tmp_path, monkeypatch):
    run = RunDirectory(tmp_path / "run").create()
    run.commit_checkpoint({"epoch": 1, "best": 0.5, "best_epoch": 0}, Marked("first"), improved=True,
                          random_state=random_document(1))
    kill_at(monkeypatch, step)
    with pytest.raises(KeyboardInterrupt):
        run.commit_checkpoint({"epoch": 2, "best": 0.75, "best_epoch": 1}, Marked("second"), improved=True,
                              random_state=random_document(2))
    committed = step not in BEFORE_COMMIT
    expected_model, expected_epoch = ("second", 2) if committed else ("first", 1)
    state = run.state()
    assert (state["epoch"], state["best"]) == ((2, 0.75) if committed else (1, 0.5))
    files = run.resume_files()
    assert marker(files["last"]) == marker(files["best"]) == expected_model
    assert run.random_state()["seed_generators"] == [[expected_epoch, 0]]
    # the readers' links hold a complete model: the committed one, or (killed before the
    # links were updated) the previous complete one
    reader_model = "second" if step in ("links", "state copy") else "first"
    assert marker(run.file(RunDirectory.LAST)) == marker(run.file(RunDirectory.BEST)) == reader_model
    assert [folder.name for folder in run.checkpoints()][-1] == f"epoch-{expected_epoch:04d}"
    assert run.temporary_files() == []  # an exception (not kill -9) removes the temporary folder
    # the next commit (the resumed run) succeeds and keeps only the newest checkpoint
    monkeypatch.undo()
    run.commit_checkpoint({"epoch": 3, "best": 0.75, "best_epoch": 1}, Marked("third"), improved=False,
                          random_state=random_document(3))
    assert [folder.name for folder in run.checkpoints()] == ["epoch-0003"]
    assert marker(run.resume_files()["best"]) == marker(run.file(RunDirectory.BEST)) == expected_model
    assert marker(run.file(RunDirectory.LAST)) == "third" and run.state()["epoch"] == 3


def test_a_run_of_the_older_layout_still_resumes_from_its_files(tmp_path):
    """state.json + checkpoints/last.keras written directly (before versioned checkpoints)."""
    run = RunDirectory(tmp_path / "run").create()
    Marked("old").save(run.file(RunDirectory.LAST))
    run.write_state({"epoch": 4, "phase": "head"})
    assert run.latest_checkpoint() is None and run.state()["epoch"] == 4
    assert run.resume_files() == {"last": run.file(RunDirectory.LAST), "best": None, "random": None}


def test_leftover_temporaries_are_removed_by_the_next_train_and_only_those(tmp_path, capsys):
    run = RunDirectory(tmp_path / "run").create()
    run.write_config(tiny_config())  # no embeddings: the command stops after the clean-up
    run.write_state({"epoch": 0, "phase": None, "finished": False})
    checkpoints = run.path / "checkpoints"
    ours = [checkpoints / ".last.k2j4_x9a.tmp.keras", checkpoints / ".best.abcdefgh.tmp.keras",
            checkpoints / ".pretrain.a1b2c3d4.tmp.keras", run.path / ".state.zz_9zz9z.tmp.json",
            run.path / ".history.q1w2e3r4.tmp.csv", run.path / ".head.mnbvcxzl.tmp.keras"]
    folders = [checkpoints / ".epoch-0003.poiuytre.tmp", checkpoints / ".epoch-0001.lkjhgfds.old"]
    foreign = [checkpoints / "notes.txt", checkpoints / ".last.keras.backup", run.path / ".other.k2j4_x9a.tmp.json",
               run.path / ".state.short.tmp.json", checkpoints / ".epoch-0003.poiuytre.tmp.keep",
               tmp_path / ".run.k2j4_x9a.tmp"]
    for path in ours + foreign:
        path.write_bytes(b"partial")
    for folder in folders:
        folder.mkdir()
        (folder / "last.keras").write_bytes(b"partial")
    assert run.temporary_files() == sorted(ours + folders)
    assert stadnet_main(["train", "--run", str(run.path), "--resume"]) == 2
    assert "no embeddings file" in capsys.readouterr().err
    assert [path for path in ours + folders if path.exists()] == []
    assert all(path.exists() for path in foreign)
    # a fresh `train` on a directory that a run killed before its first commit left
    fresh = RunDirectory(tmp_path / "fresh")
    leftover = fresh.path / "checkpoints" / ".epoch-0001.abcdefgh.tmp"
    leftover.mkdir(parents=True)
    with pytest.raises(ValueError, match="no embeddings file"):
        train(tiny_config(), fresh.path)
    assert not leftover.exists() and fresh.temporary_files() == []


def test_a_second_train_on_a_locked_run_directory_stops_with_the_holder(tmp_path, capsys):
    """Another process holds RUN.lock: `stadnet train` on that run exits 2 naming its pid, host and start time."""
    run_dir = tmp_path / "run"
    holder_code = ("import sys, time; from stadnet_keras.locks import OutputLock; "
                   "lock = OutputLock(sys.argv[1], command='train').acquire(); print('locked', flush=True); "
                   "sys.stdin.read()")
    holder = subprocess.Popen([sys.executable, "-c", holder_code, str(run_dir)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, cwd=PROJECT_ROOT)
    try:
        assert holder.stdout.readline().strip() == "locked"
        record = json.loads((tmp_path / "run.lock").read_text())
        argv = ["train", "--config", "demo", "--run", str(run_dir), "--embeddings", str(tmp_path / "missing.h5")]
        assert stadnet_main(argv) == 2
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1
        assert (f"{run_dir} is locked by train (pid {holder.pid} on {socket.gethostname()}) since {record['since']}"
                in error[0])
        assert not (run_dir / "state.json").exists()
    finally:
        holder.communicate("", timeout=30)
    # the holder has finished: the same command now runs (and fails on the missing file instead)
    assert stadnet_main(argv) == 2 and "embeddings file not found" in capsys.readouterr().err
