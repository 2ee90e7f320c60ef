"""What a live stream writes: JSON lines published atomically, gesture lines, the overlay video, the frame
counter, the preview's rate and the display probe; the loop ends where the keypoints end.

The recognizer is a stand-in (the layer above the stream's bookkeeping) that reports real
:class:`FrameResult` / :class:`GestureEvent` records; the stream, the files and the video are real.
"""

import io
import json
from types import SimpleNamespace

import numpy as np
import pytest

from stadnet_keras.inference.pipelined import PipelinedStream
from stadnet_keras.inference.results import FrameResult, GestureEvent
from stadnet_keras.inference.stream_outputs import (
    JsonlSink,
    Preview,
    StreamOutputs,
    display_problem,
    event_line,
)
from stadnet_keras.io import leftover_temporaries
from stadnet_keras.progress import FrameCounter
from stadnet_keras.video import VideoSource

HEIGHT, WIDTH = 48, 64


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _result(frame: int, image=None) -> FrameResult:
    keypoints = {"body": np.zeros((25, 3), np.float32), "hand_left": np.zeros((21, 3), np.float32),
                 "hand_right": np.zeros((21, 3), np.float32)}
    return FrameResult(frame=frame, left={"label": "fist", "probability": 0.75}, right=None, energy=12.0,
                       in_gesture=False, boxes=np.zeros((2, 4), np.float32), keypoints=keypoints,
                       image=image, processing_ms=1.0)


def _event(start: int, end: int, reported_at: int) -> GestureEvent:
    return GestureEvent(start=start, end=end, label="wave", index=1, score=0.875, top_k=[], reported_at=reported_at,
                        delay_frames=reported_at - end, delay_ms=100.0, wall_delay_ms=5.0)


class _Recognizer:
    """Reports each frame as it is pushed, and gesture 1-2 when frame 3 comes in."""

    def __init__(self):
        self.pushed = 0

    def push(self, rgb, keypoints):
        frame, self.pushed = self.pushed, self.pushed + 1
        return [_result(frame, rgb)], ([_event(1, 2, 3)] if frame == 3 else [])

    def finish(self):
        return [], []


def _frames(count):
    return [np.full((HEIGHT, WIDTH, 3), 20 * index, np.uint8) for index in range(count)]


def _outputs(tmp_path, log, **options):
    stream = PipelinedStream(_Recognizer(), threaded=False)
    counter = FrameCounter(total=6, stream=log)
    return StreamOutputs(stream, 10.0, WIDTH, HEIGHT, jsonl=tmp_path / "out" / "live.jsonl",
                         overlay=tmp_path / "out" / "overlay.avi", counter=counter, **options)


def test_the_records_the_gesture_line_the_overlay_and_the_counter(tmp_path, capsys):
    log = io.StringIO()
    outputs = _outputs(tmp_path, log)
    keypoints = [{"index": index} for index in range(6)]
    assert outputs.run(_frames(6), keypoints) is False and not outputs.pose_ended
    assert not (tmp_path / "out" / "live.jsonl").exists()  # published when the stream ends
    outputs.close(keep=True)

    records = [json.loads(line) for line in (tmp_path / "out" / "live.jsonl").read_text().splitlines()]
    assert [(record["type"], record.get("frame", record.get("start"))) for record in records] == [
        ("frame", 0), ("frame", 1), ("frame", 2), ("frame", 3), ("gesture", 1), ("frame", 4), ("frame", 5)]
    assert not any("source_frame" in record or "source_start" in record for record in records)  # nothing dropped
    assert capsys.readouterr().out.splitlines() == [event_line(_event(1, 2, 3), 10.0)]
    assert event_line(_event(1, 2, 3), 10.0) == \
        "gesture wave (0.875) frames 1-2 [0.10-0.20 s], reported at frame 3 (+1 frames, 100 ms)"
    with VideoSource(tmp_path / "out" / "overlay.avi") as video:
        assert (video.frame_count, video.width, video.height) == (6, WIDTH, HEIGHT)
    assert log.getvalue().splitlines()[-1].startswith("stream: frame 6/6 (100 %)")
    assert log.getvalue().endswith(" (end)\n")
    assert not leftover_temporaries(tmp_path / "out" / "live.jsonl")
    assert not leftover_temporaries(tmp_path / "out" / "overlay.avi")


def test_the_stream_stops_where_the_keypoints_end_and_a_failed_stream_publishes_nothing(tmp_path, capsys):
    log = io.StringIO()
    outputs = _outputs(tmp_path, log, frame_records=False)
    assert outputs.run(_frames(6), [{"index": index} for index in range(4)]) is False
    assert outputs.pose_ended and outputs.stream.pipeline_summary()["frames_pushed"] == 4
    outputs.close(keep=False)
    assert list((tmp_path / "out").iterdir()) == []  # no file, no temporary
    assert "(end)" not in log.getvalue()


def test_records_name_the_source_frames_where_frames_were_dropped(tmp_path, capsys):
    stream = SimpleNamespace(source_frame=lambda frame: frame + 10 if frame >= 2 else frame)
    outputs = StreamOutputs(stream, 10.0, WIDTH, HEIGHT, jsonl=tmp_path / "live.jsonl")
    outputs.emit([_result(1), _result(2)], [_event(1, 2, 3)])
    outputs.close()
    records = [json.loads(line) for line in (tmp_path / "live.jsonl").read_text().splitlines()]
    assert "source_frame" not in records[0] and records[1]["source_frame"] == 12
    assert (records[2]["type"], records[2]["source_start"], records[2]["source_end"]) == ("gesture", 1, 12)
    assert outputs.last_event == _event(1, 2, 3)


def test_the_jsonl_sink_is_published_on_close_or_discarded(tmp_path):
    kept, dropped = JsonlSink(tmp_path / "a" / "kept.jsonl"), JsonlSink(tmp_path / "a" / "dropped.jsonl")
    for sink in (kept, dropped):
        sink.write({"type": "frame", "frame": 0})
        sink.flush()
    assert [path.name for path in (tmp_path / "a").iterdir() if not path.name.startswith(".")] == []  # not yet
    assert kept.close() == tmp_path / "a" / "kept.jsonl" and kept.close() is None  # idempotent
    assert dropped.close(keep=False) is None
    assert [path.name for path in (tmp_path / "a").iterdir()] == ["kept.jsonl"]
    assert (tmp_path / "a" / "kept.jsonl").read_text() == '{"type": "frame", "frame": 0}\n'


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
    clock = _Clock()
    preview = Preview(window=5, clock=clock)
    frame = np.zeros((60, 200, 3), np.uint8)
    for step in range(5):  # 4 frames per second
        clock.now = step * 0.25
        shown = preview.annotate(frame)
    assert preview.fps() == 4.0 and not frame.any()
    assert shown.shape == frame.shape and shown[:30, 100:].any() and not shown[30:].any()  # text top right only


def test_a_bad_overlay_suffix_leaves_no_records_file(tmp_path):
    with pytest.raises(ValueError, match="expected a video suffix"):
        StreamOutputs(SimpleNamespace(), 10.0, WIDTH, HEIGHT, jsonl=tmp_path / "live.jsonl",
                      overlay=tmp_path / "overlay.gif")
    assert list(tmp_path.iterdir()) == []
