"""Live recognition (StreamRecognizer, ``stadnet stream``) with tiny models.

One tiny run directory (Inception V3 at 75 px with ``weights=None``, a head with 8-unit
layers, depth MLPs with zero kernels: 1.4 m everywhere) is built once for the module, and one synthetic stream of
6 gestures is pushed through the recognizer once; several tests check that run:

- the streaming skeleton filter gives what the offline ``filter_pose`` gives;
- the static detector sees one batch of two crops per frame, nothing more;
- the spotter finds the true gestures (precision / recall floor, see
  ``SPOTTING_FLOOR``); spotting does not depend on the (untrained) classifier;
- each gesture is classified from the carried recurrent state, never by the
  Keras head, and equals the head run on the segment's frames.

The incremental-state equality for LSTM and GRU, with and without mask, runs on short
streams with a cheap detector stand-in (``HashDetector``) and 2-layer heads built in the
test, so it costs no CNN.

The depth of that run is a pinhole stand-in (``PinholeDepth``: shoulder width 0.4 m seen
with the reference camera's focal length), so the energy has its physical scale without
trained estimators. The head-input test and the command use real ``DepthEstimators``
objects (the tiny ones) and the offline pipeline (``video_features`` + ``embed_frames``).
"""

import json

import numpy as np
import pytest

keras = pytest.importorskip("keras")

from stadnet_keras.cli import main as cli_main  # noqa: E402
from stadnet_keras.data.sequences import pad_or_trim  # noqa: E402
from stadnet_keras.data.synthetic_stream import make_synthetic_stream  # noqa: E402
from stadnet_keras.pose.descriptors import dynamic_features, normalise_joints, upper_body  # noqa: E402
from stadnet_keras.pose.filter import filter_pose  # noqa: E402
from stadnet_keras.pose.keypoints import L_SHOULDER, R_SHOULDER  # noqa: E402
from stadnet_keras.spotting import Segment, SpottingConfig, match_segments, motion_energy, segment_scores  # noqa: E402
from stadnet_keras.inference.live import StreamRecognizer, scale_spotting  # noqa: E402

from tests.run_helpers import CLASS_NAMES, EMBEDDING_DIM, SIZE, make_tiny_run  # noqa: E402
#: Floor of precision and recall of the spotted segments (IoU >= 0.5) on the module's
#: 6-gesture stream. With the default SpottingConfig, streams of 16 gestures give 0.95-0.98
#: (the SpottingConfig docstring); one missed or one extra segment out of 6 is 0.83, so
#: 0.8 fails as soon as two gestures go wrong.
SPOTTING_FLOOR = 0.8


class PinholeDepth:
    """Depth stand-in: ``focal * 0.4 m / shoulder width`` (px in the reference frame), per frame."""

    def predict(self, body_ref, return_valid=False):
        body_ref = np.asarray(body_ref, np.float32)
        both = (body_ref[:, R_SHOULDER, 2] > 0) & (body_ref[:, L_SHOULDER, 2] > 0)
        width = np.linalg.norm(body_ref[:, R_SHOULDER, :2] - body_ref[:, L_SHOULDER, :2], axis=1)
        depth = np.where(both & (width > 1), 1060.0 * 0.4 / np.maximum(width, 1), 1.5).astype(np.float32)
        out = {"neck": depth, "left": depth.copy(), "right": depth.copy()}
        if return_valid:
            out.update({"neck_valid": both, "left_valid": both, "right_valid": both})
        return out


class CountingDetector:
    """Wraps the static detector and records the batch size of every call."""

    def __init__(self, detector):
        self.detector = detector
        self.input_shape = detector.input_shape
        self.batches = []

    def predict_on_batch(self, images):
        self.batches.append(int(np.asarray(images).shape[0]))
        return self.detector.predict_on_batch(images)


class RecordingRecognizer(StreamRecognizer):
    """Records, when a segment closes on the incremental path, the unpadded and padded inputs and the answer."""

    def reset(self):
        super().reset()
        self.closed_inputs = []

    def _close_state(self, segment):
        carried = super()._close_state(segment)
        if carried is not None:
            self.closed_inputs.append({"segment": segment, "frames": self.segment_frames(segment),
                                       "padded": self.segment_inputs(segment), "probabilities": carried[0]})
        return carried


class HashDetector:
    """A static-detector stand-in without a CNN: embeddings are a fixed random projection of 4x4 block means."""

    def __init__(self, size=SIZE, embedding_dim=6, num_static=3, seed=0):
        self.input_shape = (None, size, size, 3)
        rng = np.random.default_rng(seed)
        self.projection = rng.normal(size=(4 * 4 * 3, embedding_dim)).astype(np.float32)
        self.static = rng.normal(size=(embedding_dim, num_static)).astype(np.float32)

    def predict_on_batch(self, images):
        images = np.asarray(images, np.float32)
        cut = images.shape[1] // 4 * 4
        blocks = images[:, :cut, :cut].reshape(len(images), 4, cut // 4, 4, cut // 4, 3).mean(axis=(2, 4))
        embedding = np.tanh(blocks.reshape(len(images), -1) @ self.projection * 4.0)
        logits = embedding @ self.static
        static = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
        return {"embedding": embedding.astype(np.float32), "static_gesture": static.astype(np.float32)}


class RecordingHead:
    """Wraps the head and records its inputs."""

    def __init__(self, head):
        self.head = head
        self.input_shape = head.input_shape
        self.calls = []

    def predict_on_batch(self, inputs):
        self.calls.append({key: np.array(value) for key, value in inputs.items()})
        return self.head.predict_on_batch(inputs)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A run directory with tiny models; returns a dict of paths and the in-memory models."""
    return make_tiny_run(tmp_path_factory.mktemp("stream_run"))


def _recognizer(tiny_run, depth, spotting=None, fps=10.0, height=240):
    """An incremental recognizer whose Keras head records every call it gets (none are expected)."""
    from stadnet_keras.models.static_detector import static_class_names

    recognizer = RecordingRecognizer(tiny_run["head"], CountingDetector(tiny_run["detector"]), CLASS_NAMES,
                                     static_class_names(tiny_run["detector"]), depth, fps=fps, frame_height=height,
                                     spotting=spotting)
    assert recognizer.incremental
    recognizer.head = RecordingHead(tiny_run["head"])  # the fast head already holds the weights
    return recognizer


def _variable_length(head):
    """The same head for any number of frames (``sequence_length=None``), same weights."""
    from stadnet_keras.models.stadnet import StaDNetHead

    variable = StaDNetHead.from_config({**head.get_config(), "sequence_length": None})
    variable.set_weights(head.get_weights())
    return variable


def _keras_probabilities(head, inputs):
    """The Keras head's answer, called eagerly (no tracing per sequence length)."""
    return np.asarray(head(inputs, training=False))[0]


@pytest.fixture(scope="module")
def streamed(tiny_run):
    """One 6-gesture synthetic stream pushed through the recognizer, frame by frame."""
    stream = make_synthetic_stream(clips=6, seed=5, rest_frames=(12, 16), max_frames=40)
    recognizer = _recognizer(tiny_run, PinholeDepth())
    results, events, outputs_per_push = [], [], []
    for rgb, person in zip(stream.frames, stream.keypoints()):
        frames, closed = recognizer.push(rgb, person)
        outputs_per_push.append(len(frames))
        results += frames
        events += closed
    frames, closed = recognizer.finish()
    results += frames
    events += closed
    return {"stream": stream, "recognizer": recognizer, "results": results, "events": events,
            "outputs_per_push": outputs_per_push}


# --------------------------------------------------------------------------- per frame
def test_streaming_filter_equals_offline_filter_pose(streamed):
    stream, results = streamed["stream"], streamed["results"]
    assert [result.frame for result in results] == list(range(len(stream)))
    delay = streamed["recognizer"].delay
    assert streamed["outputs_per_push"][:delay] == [0] * delay  # the filter's delay, then one frame per push
    assert set(streamed["outputs_per_push"][delay:]) == {1}
    offline = filter_pose(stream.sequence)
    for key, name in (("body", "body"), ("hand_left", "hand_left"), ("hand_right", "hand_right")):
        np.testing.assert_allclose(np.stack([result.keypoints[key] for result in results]), getattr(offline, name),
                                   atol=1e-5, err_msg=key)


def test_energy_is_motion_energy_of_the_offline_normalised_skeleton(streamed):
    stream, results = streamed["stream"], streamed["results"]
    reference = filter_pose(stream.sequence).to_reference_frame(1080)
    xy, present = upper_body(reference.body)
    neck = PinholeDepth().predict(reference.body)["neck"]
    expected = motion_energy(normalise_joints(xy, present, neck), present, stream.fps)
    np.testing.assert_allclose([result.energy for result in results], expected, rtol=1e-4, atol=1e-3)


def test_static_detector_runs_once_per_frame_on_two_crops(streamed):
    detector = streamed["recognizer"].static_detector
    frames = len(streamed["stream"])
    assert len(detector.batches) == frames and set(detector.batches) == {2}
    assert streamed["recognizer"].cnn_batch_sizes == detector.batches
    # each gesture comes from the carried recurrent state: the Keras head is never re-run on a window
    recognizer = streamed["recognizer"]
    assert recognizer.head.calls == [] and len(recognizer.closed_inputs) == len(streamed["events"]) >= 1
    summary = recognizer.latency_summary()
    assert summary["step_ms"]["count"] > 0 and summary["head_ms"]["count"] == len(streamed["events"])


def test_stream_classification_equals_the_head_on_the_segments_frames(tiny_run, streamed):
    """The carried state's answer == the (variable-length) Keras head on the segment's own frames."""
    variable = _variable_length(tiny_run["head"])
    for closed, event in zip(streamed["recognizer"].closed_inputs, streamed["events"]):
        segment = closed["segment"]
        assert (segment.start, segment.end) == (event.start, event.end)
        assert closed["frames"]["pose"].shape == (1, min(segment.length, 40), 129)
        expected = _keras_probabilities(variable, closed["frames"])
        np.testing.assert_allclose(closed["probabilities"], expected, atol=1e-5)
        assert event.index == int(np.argmax(expected)) and event.score == pytest.approx(float(expected.max()), abs=1e-5)


def test_static_gestures_are_reported_per_frame_for_each_present_hand(streamed):
    names = set(streamed["recognizer"].static_class_names)
    reported = [result.right for result in streamed["results"]]
    assert sum(entry is not None for entry in reported) > 0.8 * len(reported)
    for result in streamed["results"]:
        for entry, box in ((result.left, result.boxes[0]), (result.right, result.boxes[1])):
            if entry is not None:
                assert entry["label"] in names and 0.0 <= entry["probability"] <= 1.0
                assert box[2] > 0  # a reported hand has a box


# --------------------------------------------------------------------------- spotting
def test_spotting_finds_the_true_gestures_of_a_synthetic_stream(streamed):
    stream, events = streamed["stream"], streamed["events"]
    predicted = [Segment(event.start, event.end) for event in events]
    scores = segment_scores(predicted, stream.segments, min_iou=0.5)
    assert scores["precision"] >= SPOTTING_FLOOR and scores["recall"] >= SPOTTING_FLOOR, (scores, predicted, stream.segments)
    # reported after the end: the filter delay plus the stop frames, never before
    config = streamed["recognizer"].spotting
    for event in events:
        assert event.delay_frames >= streamed["recognizer"].delay
        assert event.reported_at == event.end + event.delay_frames
        assert event.label in CLASS_NAMES and 0.0 <= event.score <= 1.0
        assert event.delay_ms >= 1000.0 * event.delay_frames / stream.fps
    matched = match_segments(predicted, stream.segments)
    closed_by_stop = [events[i] for i, _, _ in matched if events[i].end - events[i].start + 1 < config.max_length]
    assert all(event.delay_frames == streamed["recognizer"].delay + config.stop_frames for event in closed_by_stop[:-1])


def test_latency_summary(streamed):
    summary = streamed["recognizer"].latency_summary()
    assert summary["frames"] == len(streamed["stream"]) and summary["gestures"] == len(streamed["events"])
    assert summary["frame_ms"]["count"] == len(streamed["stream"]) - streamed["recognizer"].delay + 1
    assert 0 < summary["cnn_ms"]["median"] <= summary["frame_ms"]["median"] <= summary["frame_ms"]["p95"]
    assert summary["report_delay_ms"]["count"] == len(streamed["events"])
    text = streamed["recognizer"].format_latency()
    assert "per frame" in text and "end-of-gesture->report" in text


# --------------------------------------------------------------------------- head input
def test_segment_input_equals_the_offline_pipeline_on_the_clip_alone(tiny_run):
    """An isolated clip streamed as one segment gives the head what prepare + embed give."""
    from stadnet_keras.data.synthetic import make_subjects, make_video
    from stadnet_keras.clip import video_features
    from stadnet_keras.data.embed import embed_frames

    rng = np.random.default_rng(11)
    subject = make_subjects(3, seed=4)[1]
    frames, observed, _, _ = make_video(subject, "circle", "5", 31, rng)
    depth = tiny_run["depth"]
    whole = SpottingConfig(start_threshold=-1.0, stop_threshold=-2.0, start_frames=1, stop_frames=1, min_length=1,
                           max_length=1000)
    recognizer = _recognizer(tiny_run, depth, spotting=whole)
    for index, rgb in enumerate(frames):
        person = {"body": observed.body[index], "hand_left": observed.hand_left[index], "hand_right": observed.hand_right[index]}
        _, events = recognizer.push(rgb, person)
        assert events == []
    _, events = recognizer.finish()
    assert [(event.start, event.end) for event in events] == [(0, len(frames) - 1)]

    features = video_features(frames, observed, depth, size=SIZE)
    filtered_reference = features.sequence.to_reference_frame(1080)
    valid = depth.predict(filtered_reference.body, return_valid=True)
    assert all(valid[f"{key}_valid"].all() for key in ("neck", "left", "right"))  # no look-ahead fill in play
    left, _ = embed_frames(tiny_run["detector"], features.left, features.hand_present[:, 0])
    right, _ = embed_frames(tiny_run["detector"], features.right, features.hand_present[:, 1])
    expected = {"pose": pad_or_trim(features.x_dyn, 40)[None], "left_embedding": pad_or_trim(left, 40)[None],
                "right_embedding": pad_or_trim(right, 40)[None]}
    actual = recognizer.segment_inputs(Segment(0, len(frames) - 1))
    np.testing.assert_allclose(actual["pose"], expected["pose"], rtol=1e-4, atol=1e-3)
    for key in ("left_embedding", "right_embedding"):
        np.testing.assert_allclose(actual[key], expected[key], rtol=1e-3, atol=1e-4, err_msg=key)
    assert np.abs(expected["left_embedding"]).sum() > 0 and np.abs(expected["right_embedding"]).sum() > 0
    # and the event is the head's answer on these frames, unpadded (the incremental path classifies them)
    unpadded = {"pose": features.x_dyn[None], "left_embedding": left[None], "right_embedding": right[None]}
    probabilities = _keras_probabilities(_variable_length(tiny_run["head"]), unpadded)
    assert events[0].index == int(np.argmax(probabilities))
    assert events[0].score == pytest.approx(float(probabilities.max()), rel=1e-3)


def test_warm_up_traces_the_head_so_the_first_gesture_costs_what_the_next_cost(tiny_run):
    """The first head call after warm_up is within 3x of the next ones; without warm_up it traces (> 3x)."""
    import time

    from stadnet_keras.inference.live import head_input_shapes
    from stadnet_keras.models.static_detector import static_class_names

    class ShapeOnlyDetector:  # the detector's own warm-up is a batch of two crops; its tracing is not timed here
        input_shape = (None, SIZE, SIZE, 3)

        def __init__(self):
            self.batches = []

        def predict_on_batch(self, images):
            self.batches.append(np.asarray(images).shape)

    rng = np.random.default_rng(2)
    inputs = {"left_embedding": rng.normal(size=(1, 40, EMBEDDING_DIM)).astype(np.float32),
              "right_embedding": rng.normal(size=(1, 40, EMBEDDING_DIM)).astype(np.float32),
              "pose": rng.normal(size=(1, 40, 129)).astype(np.float32)}  # what segment_inputs gives the head
    names = static_class_names(tiny_run["detector"])

    def first_over_next(warm: bool):
        head = keras.saving.load_model(tiny_run["run"] / "head.keras")  # a fresh model: nothing traced yet
        detector = ShapeOnlyDetector()
        recognizer = StreamRecognizer(head, detector, CLASS_NAMES, names, PinholeDepth(), fps=10.0, frame_height=240,
                                      incremental=False)  # the window re-run path: warm_up traces the Keras head
        if warm:
            recognizer.warm_up()
            assert detector.batches == [(2, SIZE, SIZE, 3)]
        seconds = []
        for _ in range(4):
            started = time.perf_counter()
            recognizer.head.predict_on_batch(inputs)
            seconds.append(time.perf_counter() - started)
        return seconds[0] / float(np.median(seconds[1:])), head

    # 1.5x measured warm (a second try absorbs a scheduling spike on a loaded machine), 80-280x cold
    assert any(first_over_next(warm=True)[0] < 3.0 for _ in range(2))
    cold, head = first_over_next(warm=False)
    assert cold > 3.0  # the check can fail: tracing costs far more than a call
    # the sequence length is the named pose input's, whatever the order Keras lists the inputs in
    assert isinstance(head.input_shape, list) and head_input_shapes(head)["pose"] == (40, 129)

    class NamedShapes:
        input_shape = {"left_embedding": (None, 40, EMBEDDING_DIM), "right_embedding": (None, 40, EMBEDDING_DIM),
                       "pose": (None, 30, 129)}

    recognizer = StreamRecognizer(NamedShapes(), ShapeOnlyDetector(), CLASS_NAMES, names, PinholeDepth(), fps=10.0,
                                  frame_height=240)
    assert recognizer.sequence_length == 30


def test_mid_stream_segment_pose_is_dynamic_features_of_the_segment_alone(streamed):
    stream, recognizer = streamed["stream"], streamed["recognizer"]
    reference = filter_pose(stream.sequence).to_reference_frame(1080)
    neck = PinholeDepth().predict(reference.body)["neck"]
    xy, present = upper_body(reference.body)
    checked = 0
    for event, closed in zip(streamed["events"], recognizer.closed_inputs):
        window = slice(event.start, event.end + 1)
        expected = dynamic_features(xy[window], present[window], neck[window], stream.fps)
        np.testing.assert_allclose(closed["padded"]["pose"][0], pad_or_trim(expected, 40), rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(closed["frames"]["pose"][0], expected[:40], rtol=1e-4, atol=1e-3)
        # not the stream's features cut at the segment: velocities restart at the segment's edges
        checked += 1
    assert checked == len(streamed["events"]) >= 1


@pytest.fixture(scope="module")
def short_stream():
    """3 gestures whose spotted segments are 19, 27 and 35 frames long (either side of T = 24), and noise frames
    (rendering is not needed: the hash detector gives non-zero embeddings of any non-zero crop)."""
    stream = make_synthetic_stream(clips=3, seed=6, rest_frames=(20, 24), min_frames=10, max_frames=30, render=False)
    frames = np.random.default_rng(0).integers(1, 255, size=(len(stream), 240, 320, 3), dtype=np.uint8)
    return stream, frames


@pytest.mark.parametrize("cell, use_mask", [("lstm", False), ("lstm", True), ("gru", False), ("gru", True)])
def test_incremental_state_equals_the_head_on_each_segment(short_stream, cell, use_mask):
    """LSTM and GRU, with and without mask: per-frame steps + classify at the close == the head on the
    segment's frames; segments longer than T are classified on their first T frames; with a mask, a segment of at
    most T frames also gives what the padded offline input gives."""
    from stadnet_keras.models.stadnet import build_stadnet_head

    steps = 24
    keras.utils.set_random_seed(3)
    head = build_stadnet_head(len(CLASS_NAMES), sequence_length=steps, embedding_dim=6, pose_units=5, fusion_units=7,
                              rnn_units=(6, 5), cell=cell, dynamic_units=4, use_mask=use_mask)
    stream, frames = short_stream
    recognizer = RecordingRecognizer(head, HashDetector(), CLASS_NAMES, ("a", "b", "c"), PinholeDepth(), fps=10.0,
                                     frame_height=240, keep_images=False)
    assert recognizer.incremental
    events = [event for rgb, person in zip(frames, stream.keypoints()) for event in recognizer.push(rgb, person)[1]]
    events += recognizer.finish()[1]
    closed = recognizer.closed_inputs
    assert len(closed) == len(events) >= 2
    assert any(item["segment"].length > steps for item in closed) and any(item["segment"].length <= steps for item in closed)
    variable = _variable_length(head)
    for item, event in zip(closed, events):
        expected = _keras_probabilities(variable, item["frames"])
        np.testing.assert_allclose(item["probabilities"], expected, atol=1e-5)
        assert event.index == int(np.argmax(expected))
        if use_mask and item["segment"].length <= steps:
            padded = _keras_probabilities(variable, item["padded"])  # the T-frame padded input, same weights
            np.testing.assert_allclose(item["probabilities"], padded, atol=1e-5)
    answers = np.stack([item["probabilities"] for item in closed])
    assert np.abs(answers - answers[0]).max() > 1e-4  # the segments are told apart: the check can fail


# --------------------------------------------------------------------------- helpers
def test_scale_spotting_keeps_durations_and_time_constant():
    config = SpottingConfig()
    assert scale_spotting(config, 10.0) == config and scale_spotting(config, 10.3) == config  # IsoGD's rates
    scaled = scale_spotting(config, 30.0)
    assert (scaled.start_frames, scaled.stop_frames, scaled.min_length, scaled.max_length) == (
        3 * config.start_frames, 3 * config.stop_frames, 3 * config.min_length, 3 * config.max_length)
    # three EMA steps at 30 fps decay as much as one at 10 fps
    assert (1 - scaled.smoothing) ** 3 == pytest.approx(1 - config.smoothing)
    assert scaled.start_threshold == config.start_threshold and scaled.stop_threshold == config.stop_threshold


def test_synthetic_stream_truth():
    stream = make_synthetic_stream(clips=5, seed=2, rest_frames=(12, 14), render=False)
    assert len(stream.segments) == len(stream.labels) == 5
    assert sorted(set(stream.labels)) == [0, 1, 2, 3]  # balanced: every class appears
    gaps = [b.start - a.end - 1 for a, b in zip(stream.segments, stream.segments[1:])]
    assert all(12 <= gap <= 14 for gap in gaps) and 12 <= stream.segments[0].start <= 14
    # between gestures the exact pose is still (after the arm's return) and the static labels are "none"
    inside = np.zeros(len(stream), bool)
    for segment in stream.segments:
        inside[segment.start : segment.end + 1] = True
    exact = stream.exact.body[:, :8, :2]
    for a, b in zip(stream.segments, stream.segments[1:]):
        still = exact[a.end + 1 + 4 : b.start]
        assert np.abs(np.diff(still, axis=0)).max() < 1e-4
    assert (stream.static[~inside] == "none").all()
    assert all(stream.static[s.start, 1] == stream.class_names[label].split("-")[1]
               for s, label in zip(stream.segments, stream.labels))


# --------------------------------------------------------------------------- command line
def test_stream_command_writes_jsonl_render_and_latency(tiny_run, tmp_path, capsys):
    from stadnet_keras.video import video_info

    stream = make_synthetic_stream(clips=2, seed=8, rest_frames=(12, 14), min_frames=22, max_frames=26)
    paths = stream.write(tmp_path, "clip")
    jsonl, render = tmp_path / "out.jsonl", tmp_path / "overlay.webm"
    code = cli_main(["stream", "--source", str(paths["video"]), "--pose-dir", str(paths["pose_dir"]), "--run",
                     str(tiny_run["run"]), "--depth-weights", str(tiny_run["depth_dir"]), "--jsonl", str(jsonl),
                     "--render", str(render)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    records = [json.loads(line) for line in jsonl.read_text().splitlines()]
    frames = [record for record in records if record["type"] == "frame"]
    gestures = [record for record in records if record["type"] == "gesture"]
    assert [record["frame"] for record in frames] == list(range(len(stream)))
    assert {"left", "right", "energy", "in_gesture", "processing_ms"} <= set(frames[0])
    # the default spotting finds the two gestures (constant 1.4 m depth: the energy keeps its physical scale)
    found = [Segment(record["start"], record["end"]) for record in gestures]
    assert segment_scores(found, stream.segments)["f1"] == 1.0, (found, stream.segments)
    for record in gestures:
        assert record["label"] in CLASS_NAMES and 0 <= record["start"] <= record["end"] < len(stream)
        assert {"score", "top_k", "reported_at", "delay_frames", "delay_ms"} <= set(record)
    printed = captured.out.splitlines()
    assert sum(line.startswith("gesture ") for line in printed) == len(gestures)
    assert "latency" in captured.out and "per frame" in captured.out and "end-of-gesture->report" in captured.out
    assert video_info(render).frame_count == len(stream)
    assert not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("source, expected", [("does/not/exist.avi", "not found"), ("57", "camera 57")])
def test_bad_source_is_a_one_line_error(source, expected, tmp_path, capfd):
    code = cli_main(["stream", "--source", source, "--run", str(tmp_path)])
    captured = capfd.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2
    assert len(lines) == 1 and expected in lines[0] and "Received:" in lines[0], captured.err


def test_bad_run_directory_is_a_one_line_error(tmp_path, capsys):
    stream = make_synthetic_stream(clips=1, seed=1, rest_frames=(3, 3), min_frames=5, max_frames=5, return_frames=2)
    paths = stream.write(tmp_path, "clip")
    code = cli_main(["stream", "--source", str(paths["video"]), "--pose-dir", str(paths["pose_dir"]),
                     "--run", str(tmp_path / "no_run")])
    captured = capsys.readouterr()
    assert code == 2 and "no_run" in captured.err and len(captured.err.strip().splitlines()) == 1, captured.err
