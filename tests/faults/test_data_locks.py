"""Two runs, one output: a second prepare / embed / merge on a locked output stops, touching nothing."""

import socket

import pytest

from stadnet_keras.cli import main
from stadnet_keras.locks import LockedError
from tests.faults.data_helpers import hold_lock, prepare_arguments, tiny_set


def _assert_locked_line(err, output, holder, command):
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"stadnet {command}: error: {output} is locked by {command} (pid {holder.pid} on "
                           f"{socket.gethostname()}) since "), line
    assert line.endswith("Received: a second run on the same output; wait for it, or pass --wait.")


def test_second_prepare_stops_and_leaves_the_first_ones_work_alone(tmp_path, capsys):
    synth = tiny_set(tmp_path / "set")
    out = tmp_path / "features.h5"
    parts = tmp_path / "features.h5.parts"
    parts.mkdir()
    in_flight = parts / ".M_00001.abcd1234.tmp.h5"   # a part the first run is writing
    finished = parts / "M_00002.h5"
    store = tmp_path / "features.h5.partial"
    for path, content in ((in_flight, b"half"), (finished, b"part"), (store, b"store")):
        path.write_bytes(content)
    holder = hold_lock(out, "prepare")
    try:
        for extra in ((), ("--restart",)):
            assert main(prepare_arguments(synth, out, *extra)) == 2
            _assert_locked_line(capsys.readouterr().err, out, holder, "prepare")
            assert (in_flight.read_bytes(), finished.read_bytes(), store.read_bytes()) == (b"half", b"part", b"store")
            assert not out.exists()
    finally:
        holder.kill()
        holder.wait()


def test_second_embed_stops_before_touching_the_partial(tmp_path):
    from stadnet_keras.data.embed import embed_features
    from tests.data.helpers import random_features

    random_features(tmp_path / "features.h5", num_samples=2)
    out = tmp_path / "embeddings.h5"
    partial = tmp_path / "embeddings.h5.partial"
    partial.write_bytes(b"journal of the first run")
    holder = hold_lock(out, "embed")
    try:
        with pytest.raises(LockedError, match=rf"is locked by embed \(pid {holder.pid} on "):
            embed_features(tmp_path / "features.h5", object(), out, overwrite=True, progress=False)
        assert partial.read_bytes() == b"journal of the first run" and not out.exists()
    finally:
        holder.kill()
        holder.wait()


def test_second_merge_stops_and_wait_waits(tmp_path, capsys):
    from tests.data.helpers import random_features

    inputs = [tmp_path / "a.h5", tmp_path / "b.h5"]
    random_features(inputs[0], num_samples=2, video_prefix="a")
    random_features(inputs[1], num_samples=2, video_prefix="b")
    out = tmp_path / "merged.h5"
    holder = hold_lock(out, "merge", seconds=60.0)
    try:
        assert main(["merge", "--out", str(out), *map(str, inputs)]) == 2
        _assert_locked_line(capsys.readouterr().err, out, holder, "merge")
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    holder = hold_lock(out, "merge", seconds=1.0)
    try:
        assert main(["merge", "--wait", "--out", str(out), *map(str, inputs)]) == 0  # waits, then merges
        assert holder.wait(timeout=10) == 0 and out.is_file()
    finally:
        holder.kill()
        holder.wait()
