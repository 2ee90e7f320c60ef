"""`stadnet stream`'s frame counter (frame i/N and the current rate, rewritten in a terminal, a line now and
then in a log) and its pipeline options: pipelined by default with the same records as ``--no-pipeline``,
``--drop auto``, ``--show`` without a display, ``--queue-size``."""

import io
import json

import pytest

from stadnet_keras.commands.stream import FrameCounter, Preview, display_problem, drop_policy


class _Terminal(io.StringIO):
    def isatty(self):
        return True


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_counter_in_a_log_writes_a_line_every_interval_with_the_windowed_rate():
    clock, log = _Clock(), io.StringIO()
    counter = FrameCounter(total=100, stream=log, log_interval=10.0, window=11, clock=clock)
    for frame in range(60):  # 5 frames per second for 12 s
        clock.now = frame * 0.2
        counter.update()
    assert log.getvalue().splitlines() == ["stream: frame 51/100 (51 %), 5.0 fps"]  # first due at 10 s (frame 51)
    counter.close()
    assert log.getvalue().splitlines()[-1] == "stream: frame 60/100 (60 %), 5.0 fps (end)"


def test_counter_in_a_terminal_rewrites_one_line_and_clears_it_for_other_output():
    clock, terminal = _Clock(), _Terminal()
    counter = FrameCounter(total=None, stream=terminal, interval=0.5, window=30, clock=clock)
    for frame in range(4):  # 2 frames per second, camera: no total
        clock.now = frame * 0.5
        counter.update()
    text = terminal.getvalue()
    assert "\n" not in text and text.endswith("\r\033[Kstream: frame 4, 2.0 fps")
    counter.clear()
    assert terminal.getvalue().endswith("\r\033[K") and not counter.on_screen
    assert FrameCounter(total=0).total is None and FrameCounter().fps() == 0.0


# --------------------------------------------------------------------------- pipeline options (issue 15)
#: Timing fields of the JSONL records (wall-clock figures, never equal between two runs).
TIMING_KEYS = {"processing_ms", "delay_ms", "wall_delay_ms"}


def test_drop_auto_drops_from_a_camera_and_never_from_a_file():
    assert [drop_policy(choice, camera) for choice in ("auto", "yes", "no") for camera in (True, False)] == [
        True, False, True, True, False, False]
    with pytest.raises(ValueError, match="Received: 'maybe'"):
        drop_policy("maybe", True)


def test_show_without_a_display_is_one_line_and_the_window_is_never_opened_here():
    def probe():
        raise AssertionError("no window may be tried without a display")

    assert display_problem({}, "linux", probe) == "no display; --show ignored"
    assert display_problem({"WAYLAND_DISPLAY": "wayland-0"}, "linux", lambda: None) is None  # Qt 5 build: a GUI
    assert display_problem({"DISPLAY": ":9"}, "linux", lambda: "cannot connect to :9") == \
        "no display (cannot connect to :9); --show ignored"


def test_an_unreachable_display_is_found_by_a_probe_process_and_this_process_survives(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":97")  # no X server there: Qt aborts the process that tries it
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    problem = display_problem()
    assert problem is not None and problem.startswith("no display") and problem.endswith("; --show ignored")


def test_preview_writes_the_current_rate_on_a_copy_of_the_frame():
    import numpy as np

    clock = _Clock()
    preview = Preview(window=5, clock=clock)
    frame = np.zeros((60, 200, 3), np.uint8)
    for step in range(5):  # 4 frames per second
        clock.now = step * 0.25
        shown = preview.annotate(frame)
    assert preview.fps() == 4.0 and not frame.any()
    assert shown.shape == frame.shape and shown[:30, 100:].any() and not shown[30:].any()  # text top right only


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A run directory with a stand-in detector (one convolution) and a synthetic clip with its pose."""
    pytest.importorskip("keras")
    import stadnet_keras.models.static_detector as static_detector
    from stadnet_keras.data.synthetic_stream import make_synthetic_stream
    from tests.inference.test_pipelined import tiny_detector
    from tests.run_helpers import make_tiny_run

    root = tmp_path_factory.mktemp("stream_command")
    original = static_detector.build_static_detector
    static_detector.build_static_detector = lambda input_size, weights, embedding_dim: tiny_detector(input_size,
                                                                                                   embedding_dim)
    try:
        run = make_tiny_run(root)
    finally:
        static_detector.build_static_detector = original
    stream = make_synthetic_stream(clips=1, seed=8, rest_frames=(12, 12), min_frames=22, max_frames=22)
    return {**run, "stream": stream, **stream.write(root, "clip")}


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
