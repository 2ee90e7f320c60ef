"""The pipelined stream (reader, pose and recognition threads with bounded queues).

- with nothing dropped, the records equal those of the unpipelined
  ``StreamRecognizer.run`` on the same synthetic stream (tiny real models; the pose comes
  from a fake pose function in the pose thread, which returns the stream's keypoints);
- with the drop policy, a slow stage and a fast source, every frame read is either
  processed or counted as dropped, the frames processed are exactly those the slow stage
  saw, and the lag stays bounded (without drops it grows with the stream);
- an exception in any stage reaches the caller with its stage and source frame, and no
  stage thread survives; ``stop()`` drains and finishes; realtime pacing holds the rate.

The fakes stand for the layer above (the pose backend, the recognizer): sleeps make a
stage slow, so the figures asserted are counts and orderings, not timings of this machine.
"""

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from stadnet_keras.inference.pipelined import PipelinedStream, StageError, StageValueError, collect, drop_policy

FRAME = np.zeros((8, 8, 3), np.uint8)
#: Timing fields of the records (wall-clock figures, never equal between two runs).
TIMING_KEYS = {"processing_ms", "delay_ms", "wall_delay_ms"}


class FakeRecognizer:
    """A recognizer whose filter holds one frame back; ``push`` sleeps ``delay`` s and records the keypoints."""

    def __init__(self, delay: float = 0.0, fail_at: int | None = None):
        self.delay, self.fail_at = delay, fail_at
        self.seen, self.finished = [], False

    def push(self, rgb, keypoints):
        if self.fail_at is not None and keypoints["index"] == self.fail_at:
            raise RuntimeError("the head broke")
        time.sleep(self.delay)
        self.seen.append(keypoints["index"])
        pushed = len(self.seen)
        return ([SimpleNamespace(frame=pushed - 2)] if pushed > 1 else []), []

    def finish(self):
        self.finished = True
        return ([SimpleNamespace(frame=len(self.seen) - 1)] if self.seen else []), []

    def latency_summary(self):
        return {"frames": len(self.seen)}

    def format_latency(self):
        return "latency: fake"


def _pose(delay: float = 0.0, fail_at: int | None = None, calls=None):
    def pose(rgb, index):
        if fail_at is not None and index == fail_at:
            raise ValueError(f"frame {index}: not a person. Received: noise")
        time.sleep(delay)
        if calls is not None:
            calls.append(index)
        return {"index": index}

    return pose


def _stage_threads():
    return [thread for thread in threading.enumerate() if thread.name.startswith("stadnet-stream-")]


# --------------------------------------------------------------------------- equality with StreamRecognizer.run
def tiny_detector(size: int, embedding_dim: int, classes: int = 10):
    """A stand-in static detector (one convolution, outputs ``embedding`` and ``static_gesture``):
    the stream's bookkeeping does not depend on Inception, and this one builds and runs in milliseconds."""
    import keras

    image = keras.Input((size, size, 3), name="image")
    features = keras.layers.GlobalAveragePooling2D()(keras.layers.Conv2D(4, 5, strides=4, activation="relu")(image))
    embedding = keras.layers.Dense(embedding_dim, activation="relu", name="embedding")(features)
    static = keras.layers.Dense(classes, activation="softmax", name="static_gesture")(embedding)
    return keras.Model(image, {"embedding": embedding, "static_gesture": static})


@pytest.fixture(scope="module")
def tiny_models():
    """A stand-in detector at 75 px and a tiny head (8-unit layers), in memory (nothing saved)."""
    pytest.importorskip("keras")
    import keras

    from stadnet_keras.models.stadnet import build_stadnet_head
    from stadnet_keras.models.static_detector import static_class_names
    from tests.run_helpers import CLASS_NAMES, EMBEDDING_DIM, SIZE, tiny_depth_estimators

    keras.utils.set_random_seed(0)
    detector = tiny_detector(SIZE, EMBEDDING_DIM)
    head = build_stadnet_head(len(CLASS_NAMES), sequence_length=40, embedding_dim=EMBEDDING_DIM, pose_units=8,
                              fusion_units=8, rnn_units=(8,), dynamic_units=8)
    return {"detector": detector, "head": head, "static_names": static_class_names(detector),
            "classes": CLASS_NAMES, "depth": tiny_depth_estimators()}


def _recognizer(models):
    from stadnet_keras.inference.live import StreamRecognizer

    return StreamRecognizer(models["head"], models["detector"], models["classes"], models["static_names"],
                            models["depth"], fps=10.0, frame_height=240, keep_images=False).warm_up()


def _untimed(records):
    return [{key: value for key, value in record.items() if key not in TIMING_KEYS} for record in records]


def test_pipelined_records_equal_the_unpipelined_run_when_nothing_is_dropped(tiny_models):
    from stadnet_keras.data.synthetic_stream import make_synthetic_stream

    stream = make_synthetic_stream(clips=1, seed=8, rest_frames=(12, 12), min_frames=22, max_frames=22)
    keypoints = list(stream.keypoints())
    expected = list(_recognizer(tiny_models).run(stream.frames, keypoints))
    calls = []
    pipelined = PipelinedStream(_recognizer(tiny_models), queue_size=2, drop=False,
                                pose=lambda rgb, index: calls.append(index) or keypoints[index])
    records = list(pipelined.run(stream.frames))
    serial = PipelinedStream(_recognizer(tiny_models), threaded=False, pose=lambda rgb, index: keypoints[index])
    serial_records = list(serial.run(stream.frames))

    gestures = [record for record in expected if record["type"] == "gesture"]
    assert len(gestures) == 1 and sum(record["type"] == "frame" for record in expected) == len(stream)
    assert _untimed(records) == _untimed(expected)  # same frames, static labels, events, scores, in the same order
    assert _untimed(serial_records) == _untimed(expected)
    assert calls == list(range(len(stream)))  # the pose thread ran once per frame, in order
    summary = pipelined.latency_summary()
    figures = summary["stream"]
    assert summary["frames"] == len(stream) and figures["frames_dropped"] == 0
    assert figures["frames_read"] == figures["frames_pushed"] == len(stream)
    assert figures["end_to_end_ms"]["count"] == len(stream) and figures["gesture_delay_ms"]["count"] == 1
    # a frame's result needs the filter's look-ahead: it cannot come before its own push ends
    assert figures["end_to_end_ms"]["median"] >= figures["pipeline_delay_ms"]["median"] > 0
    assert [pipelined.source_frame(frame) for frame in range(len(stream))] == list(range(len(stream)))
    assert "end to end per frame" in pipelined.format_latency() and not _stage_threads()


# --------------------------------------------------------------------------- drops
@pytest.mark.parametrize("slow", ["pose", "recognition"])
def test_drops_are_counted_and_the_lag_stays_bounded(slow):
    frames, delay = [FRAME] * 60, 0.01
    calls = []
    recognizer = FakeRecognizer(delay if slow == "recognition" else 0.0)
    # a source at 500 fps (a frame every 2 ms) outruns the slow stage, not the fast one
    stream = PipelinedStream(recognizer, queue_size=2, drop=True, realtime_fps=500.0,
                             pose=_pose(delay if slow == "pose" else 0.0, calls=calls))
    with stream.start(frames):
        results, _ = collect(stream)
    figures = stream.pipeline_summary()
    assert figures["frames_read"] == 60 and figures["frames_dropped"] > 0
    assert figures["frames_pushed"] + figures["frames_dropped"] == 60  # every frame read is processed or counted
    assert figures[f"dropped_before_{slow}"] > 0
    processed = [stream.source_frame(frame) for frame in range(figures["frames_pushed"])]
    assert processed == recognizer.seen and processed == sorted(set(processed))  # in order, each once
    assert set(calls) >= set(processed) and processed[-1] == 59  # the newest frames are kept, the oldest dropped
    assert [result.frame for result in results] == list(range(figures["frames_pushed"])) and recognizer.finished

    waiting = PipelinedStream(FakeRecognizer(delay if slow == "recognition" else 0.0), queue_size=2, drop=False,
                              realtime_fps=500.0, pose=_pose(delay if slow == "pose" else 0.0))
    with waiting.start(frames):
        collect(waiting)
    kept = waiting.pipeline_summary()
    assert kept["frames_dropped"] == 0 and kept["frames_pushed"] == 60
    # without drops the last frame waits for the whole backlog; with drops for at most a few queued frames
    assert figures["pipeline_delay_ms"]["p95"] < 0.5 * kept["pipeline_delay_ms"]["p95"]
    assert not _stage_threads()


def test_one_thread_with_pacing_and_drops_skips_the_frames_a_camera_would_replace():
    stream = PipelinedStream(FakeRecognizer(0.02), threaded=False, drop=True, realtime_fps=100.0, pose=_pose())
    with stream.start([FRAME] * 20):
        collect(stream)
    figures = stream.pipeline_summary()
    assert 0 < figures["frames_dropped"] < 20 and figures["frames_pushed"] + figures["frames_dropped"] == 20
    assert figures["frames_read"] == 20 and figures["threaded"] is False


def test_realtime_pacing_releases_frames_at_the_given_rate():
    stream = PipelinedStream(FakeRecognizer(), realtime_fps=100.0, pose=_pose())
    started = time.perf_counter()
    with stream.start([FRAME] * 11):
        collect(stream)
    assert time.perf_counter() - started >= 0.1  # frame 10 is due 10 / 100 s after frame 0
    assert stream.pipeline_summary()["fps_in"] == pytest.approx(100.0, rel=0.3)
    assert stream.frames_dropped == 0


# --------------------------------------------------------------------------- shutdown
def _broken_source(count: int, fail_at: int):
    for index in range(count):
        if index == fail_at:
            raise OSError("camera unplugged")
        yield FRAME


@pytest.mark.parametrize("threaded", [True, False])
@pytest.mark.parametrize("stage, frame", [("reader", 3), ("pose", 7), ("recognition", 5)])
def test_an_exception_in_a_stage_reaches_the_caller_with_its_frame_and_no_thread_survives(stage, frame, threaded):
    source = _broken_source(40, frame) if stage == "reader" else [FRAME] * 40
    recognizer = FakeRecognizer(fail_at=frame if stage == "recognition" else None)
    stream = PipelinedStream(recognizer, threaded=threaded, pose=_pose(fail_at=frame if stage == "pose" else None))
    with pytest.raises(StageError) as caught:
        with stream.start(source):
            collect(stream)
    assert (caught.value.stage, caught.value.frame) == (stage, frame)
    assert f"{stage} stage, frame {frame}:" in str(caught.value)
    assert isinstance(caught.value, ValueError) == (stage == "pose")  # bad input stays a ValueError
    if stage == "pose":
        assert isinstance(caught.value, StageValueError) and str(caught.value).endswith("Received: noise")
    assert not stream.alive_threads() and not _stage_threads() and not recognizer.finished


def test_stop_drains_the_frames_in_flight_and_finishes_an_endless_source():
    def camera():
        while True:
            time.sleep(0.002)
            yield FRAME

    recognizer = FakeRecognizer()
    stream = PipelinedStream(recognizer, drop=True, pose=_pose())
    outputs = 0
    with stream.start(camera()):
        for _ in stream:
            outputs += 1
            if outputs == 5:
                stream.stop()  # what the command does on Ctrl-C
    assert recognizer.finished and outputs >= 6 and not _stage_threads()


def test_close_ends_every_thread_while_the_caller_stops_reading():
    def endless():
        while True:
            yield FRAME

    stream = PipelinedStream(FakeRecognizer(), drop=False, pose=_pose())
    with stream.start(endless()):  # never drained
        next(iter(stream))
        assert len(stream.alive_threads()) == 3
    assert not stream.alive_threads() and not _stage_threads()


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(ValueError, match="queue_size.*Received: queue_size=0"):
        PipelinedStream(FakeRecognizer(), queue_size=0)
    with pytest.raises(ValueError, match="realtime_fps.*Received: -1"):
        PipelinedStream(FakeRecognizer(), realtime_fps=-1)
    with pytest.raises(ValueError, match="not both"):
        PipelinedStream(FakeRecognizer(), pose=_pose(), pose_factory=_pose)


def test_drop_auto_drops_from_a_camera_and_never_from_a_file():
    assert [drop_policy(choice, camera) for choice in ("auto", "yes", "no") for camera in (True, False)] == [
        True, False, True, True, False, False]
    with pytest.raises(ValueError, match="Received: 'maybe'"):
        drop_policy("maybe", True)
