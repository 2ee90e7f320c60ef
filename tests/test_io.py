"""The names of unfinished outputs: one scheme, and leftover cleanup finds every temporary the package makes."""

from pathlib import Path

import numpy as np
import pytest

from stadnet_keras.io import (
    atomic_directory,
    atomic_path,
    leftover_temporaries,
    partial_path,
    remove_directory,
    temporary_beside,
    temporary_directory_beside,
)


def test_temporary_names_follow_the_scheme(tmp_path):
    output = tmp_path / "out" / "features.h5"
    temporary = temporary_beside(output)
    assert temporary.parent == output.parent and temporary.is_file()
    assert temporary.name.startswith(".features.") and temporary.name.endswith(".tmp.h5") and len(temporary.name) == 25
    folder = temporary_directory_beside(tmp_path / "head.savedmodel")
    old = temporary_directory_beside(tmp_path / "head.savedmodel", ".old")
    assert folder.is_dir() and folder.name.startswith(".head.savedmodel.") and folder.name.endswith(".tmp")
    assert old.is_dir() and old.name.endswith(".old")
    with pytest.raises(ValueError, match="Received: suffix='.bak'"):
        temporary_directory_beside(tmp_path / "head.savedmodel", ".bak")
    assert partial_path(output) == output.parent / "features.h5.partial"


def test_leftovers_are_every_temporary_of_the_output_and_never_its_journal(tmp_path):
    from stadnet_keras.video import VideoWriter

    output = tmp_path / "features.h5"
    made = [temporary_beside(output), temporary_directory_beside(output), temporary_directory_beside(output, ".old")]
    partial_path(output).write_bytes(b"journal")  # continued by the next run, not a leftover
    temporary_beside(tmp_path / "features.shard-1-of-2.h5")  # another output's
    (tmp_path / ".features.h5.notes").write_bytes(b"a user's file")
    assert leftover_temporaries(output) == sorted(made)
    writer = VideoWriter(tmp_path / "overlay.mp4", fps=5)  # a video being written (killed before close)
    assert leftover_temporaries(tmp_path / "overlay.mp4") == [Path(writer.temporary)]
    writer.close(keep=False)
    assert leftover_temporaries(tmp_path / "overlay.mp4") == []


def test_atomic_writers_leave_nothing_and_remove_directory_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "metrics.json") as temporary:
            temporary.write_text("half")
            raise RuntimeError("killed")
    with atomic_directory(tmp_path / "model") as folder:
        (folder / "weights.bin").write_bytes(np.arange(4, dtype=np.uint8).tobytes())
    with atomic_directory(tmp_path / "model") as folder:  # replaces the old folder: both renames leave no trace
        (folder / "weights.bin").write_bytes(b"new")
    assert (tmp_path / "model" / "weights.bin").read_bytes() == b"new"
    remove_directory(tmp_path / "model")
    assert sorted(path.name for path in tmp_path.iterdir()) == []
