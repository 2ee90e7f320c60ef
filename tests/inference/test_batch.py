"""Batch prediction (:mod:`stadnet_keras.inference.batch`) on a tiny real run.

Three synthetic clips of different lengths (two padded to T = 40, one exactly 40) are
predicted in batches of two; every line must equal the single-video
:meth:`Recognizer.predict_video` of the same clip. The detector calls for frames outside
the window (fixed-size chunks) are checked against a NumPy stand-in, and the results
file's resume rules on hand-written files.

Tracing a Keras predict function costs seconds per new input shape on 2 cores, so one
tiny run, recognizer and set of single-video results (:func:`batch_setup`) serve this
module and ``tests/commands/test_predict_batch.py`` in the same process, and every batch
here has two rows.
"""

import json

import numpy as np
import pytest

keras = pytest.importorskip("keras")

from stadnet_keras.data.synthetic import make_subjects, make_video  # noqa: E402
from stadnet_keras.inference import Recognizer  # noqa: E402
from stadnet_keras.inference.batch import (  # noqa: E402
    BatchItem,
    BatchPredictor,
    FixedBatchDetector,
    ResultsFile,
    items_from_paths,
    one_line,
)
from stadnet_keras.pose.openpose import write_openpose_dir  # noqa: E402
from stadnet_keras.video import write_video  # noqa: E402

from tests.run_helpers import CLASS_NAMES, make_tiny_run  # noqa: E402

#: (file name, trajectory, hand shape, frames) of the clips
CLIPS = (("a_circle.avi", "circle", "5", 30), ("b_swipe.avi", "swipe", "A", 40), ("c_circle.avi", "circle", "A", 36))
#: videos per model call in every batch test (one traced shape)
VIDEO_BATCH = 2
_SHARED = {}


def write_clip_folder(root, clips=CLIPS, seed=3):
    """Write ``root/clips/<name>`` (10 fps synthetic videos) and ``root/pose/<stem>/`` (their OpenPose JSON).

    Returns:
        ``(clip folder, pose root, [video paths])``.
    """
    folder, pose_root = root / "clips", root / "pose"
    rng = np.random.default_rng(seed)
    subject = make_subjects(1, seed=seed)[0]
    videos = []
    for name, trajectory, shape, frames in clips:
        images, observed, _, _ = make_video(subject, trajectory, shape, frames, rng)
        videos.append(write_video(folder / name, images, fps=10))
        stem = name.rsplit(".", 1)[0]
        write_openpose_dir(observed, pose_root / stem, stem)
    return folder, pose_root, videos


def assert_same_prediction(line, single):
    """A batch line equals the single-video result: same top class and frames, every probability within 1e-5."""
    assert line["status"] == "ok" and line["frames"] == single["frames"]
    assert [item["label"] for item in line["dynamic"]] == [item["label"] for item in single["dynamic"]]
    np.testing.assert_allclose([item["probability"] for item in line["dynamic"]],
                               [item["probability"] for item in single["dynamic"]], atol=1e-5)
    for batch_frame, single_frame in zip(line["static"], single["static"]):
        for side in ("left", "right"):
            assert (batch_frame[side] is None) == (single_frame[side] is None)
            if single_frame[side] is not None:
                assert abs(batch_frame[side]["probability"] - single_frame[side]["probability"]) < 1e-5


def batch_setup(tmp_path_factory) -> dict:
    """The tiny run, the clips, a recognizer on the run's in-memory models and each clip's single-video
    result, built once per process (read-only for the tests)."""
    if not _SHARED:
        from stadnet_keras.models.stadnet import StaDNet
        from stadnet_keras.models.static_detector import static_class_names

        root = tmp_path_factory.mktemp("batch")
        run = make_tiny_run(root)
        folder, pose_root, videos = write_clip_folder(root)
        model = StaDNet.from_head(run["head"], run["detector"], sequence_length=40)
        recognizer = Recognizer(model, CLASS_NAMES, static_class_names(run["detector"]), depth_estimators=run["depth"],
                                static_detector=run["detector"])
        singles = {str(video): recognizer.predict_video(video, pose_dir=pose_root / video.stem, top_k=4) for video in videos}
        _SHARED.update(root=root, run=run, folder=folder, pose_root=pose_root, videos=videos, recognizer=recognizer,
                       singles=singles)
    return _SHARED


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    return batch_setup(tmp_path_factory)


def test_batch_lines_equal_single_video_predictions_with_one_model_call_per_batch(setup):
    items = items_from_paths([setup["folder"]], pose_root=setup["pose_root"])
    assert [item.video for item in items] == [str(video) for video in setup["videos"]]  # sorted folder listing
    predictor = BatchPredictor(setup["recognizer"], video_batch=VIDEO_BATCH, top_k=4)
    lines = list(predictor.predict(items))
    assert predictor.model_calls == 2  # 3 videos in batches of 2: [a, b], [c + a zero row]
    assert [line["video"] for line in lines] == [str(video) for video in setup["videos"]]
    for line in lines:
        assert_same_prediction(line, setup["singles"][line["video"]])
        assert set(line["timing_ms"]) == {"features", "model", "total"}
    json.dumps(lines)  # serialisable


def test_a_broken_video_gives_a_failed_line_and_the_others_are_unaffected(setup, tmp_path):
    broken = tmp_path / "broken.avi"
    broken.write_bytes(b"this is not a video")
    items = [BatchItem(str(setup["videos"][0]), pose=str(setup["pose_root"] / "a_circle")),
             BatchItem(str(broken), pose=str(setup["pose_root"] / "a_circle"), label="circle-5"),
             BatchItem(str(tmp_path / "missing.avi")),
             BatchItem(str(setup["videos"][2]), pose=str(setup["pose_root"] / "c_circle"))]
    predictor = BatchPredictor(setup["recognizer"], video_batch=VIDEO_BATCH, top_k=4, static=False)
    lines = list(predictor.predict(items))
    assert [line["status"] for line in lines] == ["ok", "failed", "failed", "ok"]
    assert predictor.model_calls == 1  # the two good videos make one batch
    assert lines[1]["video"] == str(broken) and "broken.avi" in lines[1]["error"] and "\n" not in lines[1]["error"]
    assert lines[1]["true_label"] == "circle-5" and "missing.avi: video file not found" in lines[2]["error"]
    assert "static" not in lines[0]
    for line in (lines[0], lines[3]):
        assert_same_prediction({**line, "static": []}, setup["singles"][line["video"]])


class RecordingDetector:
    """NumPy stand-in for the static detector: row-wise outputs, and the batch size of every call."""

    def __init__(self):
        self.batches = []

    def predict_on_batch(self, images):
        self.batches.append(len(images))
        means = images.reshape(len(images), -1).mean(axis=1)
        return {"static_gesture": np.stack([means, 2 * means], axis=1), "embedding": means[:, None]}


def test_the_detector_for_frames_outside_the_window_sees_one_batch_size_and_gives_the_same_rows():
    images = np.random.default_rng(0).uniform(size=(70, 4, 4, 3)).astype(np.float32)
    recording = RecordingDetector()
    outputs = FixedBatchDetector(recording, chunk=32).predict_on_batch(images)
    expected = RecordingDetector().predict_on_batch(images)
    assert recording.batches == [32, 32, 32]  # 70 crops in 3 padded chunks
    np.testing.assert_allclose(outputs["static_gesture"], expected["static_gesture"], rtol=1e-6)
    assert outputs["embedding"].shape == (70, 1)


def test_items_from_a_folder_find_each_pose_under_the_pose_root_and_mark_missing_ones(setup, tmp_path):
    items = items_from_paths([setup["folder"], setup["videos"][0]], pose_root=setup["pose_root"])
    assert len(items) == 3  # the file given again is not a second item
    assert items[1].pose == str(setup["pose_root"] / "b_swipe") and items[1].pose_missing is None
    (tmp_path / "new.avi").write_bytes(b"")
    (extra,) = items_from_paths([tmp_path / "new.avi"], pose_root=setup["pose_root"])
    assert extra.pose is None and extra.pose_missing == str(setup["pose_root"] / "new")
    with pytest.raises(ValueError, match="no video files"):
        items_from_paths([setup["pose_root"]])
    with pytest.raises(ValueError, match="not found"):
        items_from_paths([tmp_path / "nothing"])


def test_resume_drops_a_truncated_last_line_and_failed_lines_atomically(tmp_path):
    path = tmp_path / "results.jsonl"
    ok = {"video": "clips/a.avi", "status": "ok", "dynamic": [{"label": "x", "index": 0, "probability": 0.9}]}
    failed = {"video": "clips/b.avi", "status": "failed", "error": "ValueError: bad"}
    complete = json.dumps(ok) + "\n" + json.dumps(failed) + "\n"
    path.write_text(complete + json.dumps(ok)[:20])  # killed in the middle of the third line
    results = ResultsFile(path)
    done = results.resume(retry_failed=False)
    assert results.dropped_truncated and results.dropped_failed == 0
    assert path.read_text() == complete  # rewritten without the cut line
    assert sorted(line["status"] for line in done.values()) == ["failed", "ok"]
    done = ResultsFile(path).resume(retry_failed=True)
    assert path.read_text() == json.dumps(ok) + "\n" and len(done) == 1 and done.popitem()[1]["status"] == "ok"
    with ResultsFile(path) as appended:
        appended.append(failed)
    assert [json.loads(row)["status"] for row in path.read_text().splitlines()] == ["ok", "failed"]
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary file left behind


def test_a_bad_line_that_is_not_the_last_is_an_error_naming_the_line(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text('{"video": "a.avi", "status": "ok"}\nnot json\n{"video": "b.avi", "status": "ok"}\n')
    with pytest.raises(ValueError, match=r"results.jsonl:2: not a result line.*Received: 'not json'"):
        ResultsFile(path).resume()


def test_one_line_reasons_are_single_lines_of_bounded_length():
    assert one_line(ValueError("a\nb   c")) == "ValueError: a b c"
    assert len(one_line(RuntimeError("x" * 1000))) == 400
