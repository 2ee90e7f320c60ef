"""Per-video timing: call pattern (warm-up, batch 1, cycling), statistics, device labels."""

import logging
import time

import keras
import numpy as np
import pytest

from stadnet_keras.evaluation import timing


class RecordingModel:
    """Stands in for a Keras model: records the batches it is given."""

    def __init__(self, delay=0.0):
        self.calls = []
        self.delay = delay

    def predict(self, inputs, verbose=0):
        self.calls.append(("predict", {name: np.array(value) for name, value in inputs.items()}))
        time.sleep(self.delay)
        return np.zeros((1, 3))

    def predict_on_batch(self, inputs):
        self.calls.append(("predict_on_batch", inputs))
        return np.zeros((1, 3))

    def __call__(self, inputs, training=False):
        self.calls.append(("call", inputs))
        return np.zeros((1, 3))


def test_head_timing_calls_batch_one_cycling_after_warmup():
    model = RecordingModel()
    inputs = {"pose": np.arange(3 * 2 * 4, dtype=np.float32).reshape(3, 2, 4), "left_embedding": np.zeros((3, 2, 5))}
    result = timing.time_head_per_video(model, inputs, repeats=7, warmup=2, device="test device")
    assert len(model.calls) == 9
    assert all(kind == "predict" for kind, _ in model.calls)
    assert all(batch["pose"].shape == (1, 2, 4) and batch["left_embedding"].shape == (1, 2, 5) for _, batch in model.calls)
    # warm-up on videos 0, 1; then the timed calls continue from video 0 and cycle
    used = [int(batch["pose"][0, 0, 0]) // 8 for _, batch in model.calls]
    assert used == [0, 1, 0, 1, 2, 0, 1, 2, 0]
    assert result.repeats == 7 and result.warmup == 2 and result.num_videos == 3 and result.device == "test device"
    assert len(result.times_ms) == 7
    assert result.median_ms == pytest.approx(float(np.median(result.times_ms)))
    assert result.min_ms <= result.p10_ms <= result.median_ms <= result.p90_ms
    assert "test device" in result.label() and "median of 7" in result.label()
    assert "times_ms" not in result.to_dict() and len(result.to_dict(include_times=True)["times_ms"]) == 7


@pytest.mark.parametrize("mode", ["predict_on_batch", "call"])
def test_head_timing_modes(mode):
    model = RecordingModel()
    result = timing.time_head_per_video(model, {"pose": np.zeros((2, 1))}, repeats=2, warmup=1, mode=mode, device="d")
    assert [kind for kind, _ in model.calls] == [mode] * 3
    assert result.method.endswith(f"{mode})")


def test_head_timing_measures_the_call():
    model = RecordingModel(delay=0.02)
    result = timing.time_head_per_video(model, {"pose": np.zeros((1, 1))}, repeats=3, warmup=0, device="d")
    assert result.median_ms >= 19.0


def test_head_timing_on_a_keras_model():
    inputs = keras.Input(shape=(4, 8), name="pose")
    model = keras.Model(inputs, keras.layers.Dense(3, activation="softmax", name="dynamic_gesture")(keras.layers.Flatten()(inputs)))
    result = timing.time_head_per_video(model, {"pose": np.zeros((2, 4, 8), np.float32)}, repeats=3, warmup=1, mode="predict_on_batch")
    assert result.repeats == 3 and result.median_ms > 0
    assert result.device == timing.device_description()


def test_head_timing_fast_runs_the_fast_head_and_falls_back_loudly_only_in_debug(caplog):
    from stadnet_keras.models import build_stadnet_head

    head = build_stadnet_head(3, sequence_length=4, embedding_dim=5, pose_units=4, fusion_units=4, rnn_units=(4,),
                              dynamic_units=4)
    rng = np.random.default_rng(0)
    inputs = {"left_embedding": rng.normal(size=(2, 4, 5)), "right_embedding": rng.normal(size=(2, 4, 5)),
              "pose": rng.normal(size=(2, 4, 129))}
    result = timing.time_head_per_video(head, inputs, repeats=3, warmup=1, mode="fast", device="d")
    assert result.method == "head (precomputed embeddings, batch 1, fast)" and result.repeats == 3
    model = RecordingModel()  # not a head FastHead reads: timed through predict_on_batch, said in the method
    with caplog.at_level(logging.DEBUG, logger="stadnet_keras"):
        result = timing.time_head_per_video(model, {"pose": np.zeros((2, 1))}, repeats=2, warmup=1, mode="fast")
    assert [kind for kind, _ in model.calls] == ["predict_on_batch"] * 3
    assert result.method.endswith("(precomputed embeddings, batch 1, fast unavailable: predict_on_batch)")
    assert "FastHead" in caplog.text


def test_end_to_end_timing():
    seen = []

    def predict_video(video):
        seen.append(video)
        time.sleep(0.005)
        return {"label": 0}

    result = timing.time_end_to_end(predict_video, ["a.avi", "b.avi"], repeats=2, warmup=1, device="d")
    assert seen == ["a.avi", "a.avi", "a.avi", "b.avi", "b.avi"]
    assert result.repeats == 4 and result.num_videos == 2 and result.median_ms >= 4.5
    assert result.method == "end to end (pose, crops, CNN, head)"


def test_device_description_names_the_cpu_or_gpu():
    description = timing.device_description()
    assert description.startswith(("CPU: ", "GPU: "))
    assert timing.cpu_model() in description
    if timing.accelerator_names():
        assert description.startswith("GPU: ")


@pytest.mark.parametrize(
    "call",
    [
        lambda: timing.time_head_per_video(RecordingModel(), {"pose": np.zeros((2, 1))}, repeats=0),
        lambda: timing.time_head_per_video(RecordingModel(), {"pose": np.zeros((2, 1))}, warmup=-1),
        lambda: timing.time_head_per_video(RecordingModel(), {"pose": np.zeros((2, 1)), "x": np.zeros((3, 1))}),
        lambda: timing.time_head_per_video(RecordingModel(), {}),
        lambda: timing.time_head_per_video(RecordingModel(), {"pose": np.zeros((2, 1))}, mode="fit"),
        lambda: timing.time_end_to_end(lambda v: v, []),
        lambda: timing.time_end_to_end("not callable", ["a"]),
    ],
)
def test_bad_arguments(call):
    with pytest.raises(ValueError, match="Received"):
        call()
