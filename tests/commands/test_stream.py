"""`stadnet stream` end to end: pipelined by default with the same records as ``--no-pipeline``, ``--drop
auto``, ``--show`` without a display, ``--queue-size``, ``--realtime`` with drops (the outputs themselves:
tests/inference/test_stream_outputs.py; the frame counter: tests/test_progress.py)."""

import json

import pytest

#: Timing fields of the JSONL records (wall-clock figures, never equal between two runs).
TIMING_KEYS = {"processing_ms", "delay_ms", "wall_delay_ms"}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A run directory with a stand-in detector (one convolution) and a synthetic clip with its pose."""
    pytest.importorskip("keras")
    from tests.run_helpers import make_tiny_stream_run

    return make_tiny_stream_run(tmp_path_factory.mktemp("stream_command"))


def _stream_command(small_run, path, *options):
    from stadnet_keras.cli import main as cli_main

    return cli_main(["stream", "--source", str(small_run["video"]), "--pose-dir", str(small_run["pose_dir"]),
                     "--run", str(small_run["run"]), "--depth-weights", str(small_run["depth_dir"]),
                     "--jsonl", str(path), "--no-progress", *options])


def _records(path):
    return [{key: value for key, value in json.loads(line).items() if key not in TIMING_KEYS}
            for line in path.read_text().splitlines()]


def test_pipelined_command_writes_what_the_one_thread_command_writes(small_run, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    one_thread, pipelined = tmp_path / "one.jsonl", tmp_path / "pipelined.jsonl"
    assert _stream_command(small_run, one_thread, "--no-pipeline") == 0
    first = capsys.readouterr()
    assert _stream_command(small_run, pipelined, "--show", "--queue-size", "3") == 0  # a file: no drops (auto)
    second = capsys.readouterr()

    records = _records(pipelined)
    assert records == _records(one_thread)
    assert sum(record["type"] == "frame" for record in records) == len(small_run["stream"])
    assert sum(record["type"] == "gesture" for record in records) == 1
    assert "one thread, drop off" in first.err and "pipelined (pose | recognition threads, queues of 3), drop off" in \
        second.err
    assert [line for line in second.err.splitlines() if "--show" in line] == ["stream: no display; --show ignored"]
    for printed in (first.out, second.out):
        assert "end to end per frame" in printed and "frames read / processed / dropped" in printed
    assert f"read / processed / dropped {len(small_run['stream'])} / {len(small_run['stream'])} / 0" in second.out
    assert "dropped)" not in second.err and not list(tmp_path.glob("*.partial"))


def test_a_bad_queue_size_is_a_one_line_error(small_run, tmp_path, capsys):
    assert _stream_command(small_run, tmp_path / "out.jsonl", "--queue-size", "0") == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "--queue-size must be >= 1" in lines[0] and "Received: 0" in lines[0], lines


def test_realtime_with_drops_counts_every_frame_as_recorded_or_dropped(small_run, tmp_path, capsys):
    import re

    path = tmp_path / "paced.jsonl"
    # 200 fps pacing: the 46-frame file is released in 0.23 s, faster than this machine may keep up with
    assert _stream_command(small_run, path, "--realtime", "--drop", "yes", "--fps", "200", "--queue-size", "1") == 0
    captured = capsys.readouterr()
    assert "drop on, paced at 200 fps" in captured.err
    frames = [record for record in _records(path) if record["type"] == "frame"]
    read, processed, dropped = map(int, re.search(r"read / processed / dropped (\d+) / (\d+) / (\d+)",
                                                  captured.out).groups())
    assert read == len(small_run["stream"]) and processed + dropped == read and len(frames) == processed
    sources = [record.get("source_frame", record["frame"]) for record in frames]
    assert sources == sorted(set(sources)) and sources[-1] == read - 1  # in order, the newest frame kept
    assert (f"({dropped} dropped)" in captured.err) == (dropped > 0)


def test_a_preset_streams_like_its_run_with_its_own_depth_estimators(small_run, tmp_path, capsys):
    """`--run PRESET` without `--depth-weights`: the preset's depth estimators (the run's tiny ones here)."""
    from stadnet_keras.cli import main as cli_main
    from stadnet_keras.depth.estimators import default_weights_directory
    from stadnet_keras.models.presets import save_preset
    from tests.run_helpers import CLASS_NAMES

    preset = save_preset(tmp_path / "tiny.preset", small_run["head"], static_detector=small_run["detector"],
                         class_names=CLASS_NAMES, depth_estimators=small_run["depth_dir"])
    from_run, from_preset = tmp_path / "run.jsonl", tmp_path / "preset.jsonl"
    assert _stream_command(small_run, from_run, "--no-pipeline") == 0
    assert cli_main(["stream", "--source", str(small_run["video"]), "--pose-dir", str(small_run["pose_dir"]),
                     "--run", str(preset), "--jsonl", str(from_preset), "--no-progress", "--no-pipeline"]) == 0
    records = _records(from_preset)
    assert records == _records(from_run) and sum(record["type"] == "gesture" for record in records) == 1
    shipped = tmp_path / "shipped.jsonl"  # not vacuous: other depth estimators give other records
    assert cli_main(["stream", "--source", str(small_run["video"]), "--pose-dir", str(small_run["pose_dir"]),
                     "--run", str(preset), "--depth-weights", str(default_weights_directory()), "--jsonl", str(shipped),
                     "--no-progress", "--no-pipeline"]) == 0
    capsys.readouterr()
    assert _records(shipped) != records
