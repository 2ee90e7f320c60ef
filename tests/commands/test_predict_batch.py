"""``stadnet predict`` on a batch: a folder, a manifest, JSON lines, failures, resume.

The command runs as users run it (``stadnet_keras.cli.main``) on the synthetic clips and
tiny run of ``tests/inference/test_batch.py`` (:func:`batch_setup`, shared in-process so
the model is traced once); only loading the run is replaced by that in-memory recognizer,
and :meth:`BatchPredictor.features` is wrapped to count which videos are processed.
"""

import json
import os

import pytest

keras = pytest.importorskip("keras")

from stadnet_keras.cli import main as cli_main  # noqa: E402
from stadnet_keras.commands import predict as predict_command  # noqa: E402
from stadnet_keras.inference.batch import BatchPredictor  # noqa: E402

from tests.inference.test_batch import VIDEO_BATCH, assert_same_prediction, batch_setup  # noqa: E402
from tests.run_helpers import CLASS_NAMES  # noqa: E402


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    return batch_setup(tmp_path_factory)


@pytest.fixture
def predict(setup, monkeypatch):
    """``predict(*argv) -> exit code`` with ``--run RUN --video-batch 2``; ``predict.processed`` lists the videos featurised."""
    run = setup["run"]["run"]

    def load_recognizer(args, config):
        assert os.path.samefile(args.run, run)
        return setup["recognizer"]

    processed = []
    features = BatchPredictor.features

    def counting(self, item):
        processed.append(item.video)
        return features(self, item)

    monkeypatch.setattr(predict_command, "load_recognizer", load_recognizer)
    monkeypatch.setattr(BatchPredictor, "features", counting)

    def invoke(*argv):
        return cli_main(["predict", *map(str, argv), "--run", str(run), "--video-batch", str(VIDEO_BATCH)])

    invoke.processed = processed
    return invoke


def read_lines(path):
    return [json.loads(row) for row in path.read_text().splitlines()]


def test_a_folder_gives_one_line_per_video_and_resumes_after_a_kill_without_repeating_work(setup, predict, tmp_path, capsys):
    out = tmp_path / "results.jsonl"
    assert predict(setup["folder"], "--pose-root", setup["pose_root"], "--out", out, "--top-k", 4) == 0
    lines = read_lines(out)
    assert [line["video"] for line in lines] == [str(video) for video in setup["videos"]]
    for line in lines:
        assert_same_prediction(line, setup["singles"][line["video"]])
    assert "3 ok, 0 failed, 0 skipped" in capsys.readouterr().err
    # killed while writing the second line: line 1 complete, half of line 2
    rows = out.read_text().splitlines(keepends=True)
    out.write_text(rows[0] + rows[1][: len(rows[1]) // 2])
    predict.processed.clear()
    assert predict(setup["folder"], "--pose-root", setup["pose_root"], "--out", out, "--top-k", 4) == 0
    assert predict.processed == [str(video) for video in setup["videos"][1:]]  # the first is not done again
    err = capsys.readouterr().err
    assert "dropped a last line cut short" in err and "1 of 3 videos already there, skipped" in err
    assert "2 ok, 0 failed, 1 skipped" in err
    resumed = read_lines(out)
    assert sorted(line["video"] for line in resumed) == sorted(str(video) for video in setup["videos"])
    assert resumed[0] == lines[0]
    for line in resumed:
        assert_same_prediction(line, setup["singles"][line["video"]])


def test_a_broken_video_is_a_failed_line_with_its_reason_retried_on_a_rerun(setup, predict, tmp_path, capsys):
    folder = tmp_path / "clips"
    folder.mkdir()
    for video in setup["videos"][:2]:
        (folder / video.name).symlink_to(video)
    (folder / "a_zbroken.avi").write_bytes(b"not a video")
    out = tmp_path / "results.jsonl"
    assert predict(folder, "--pose-root", setup["pose_root"], "--out", out, "--no-static") == 1  # 1: a video failed
    lines = read_lines(out)
    assert [line["status"] for line in lines] == ["ok", "failed", "ok"]
    assert lines[1]["video"] == str(folder / "a_zbroken.avi") and "a_zbroken" in lines[1]["error"]
    err = capsys.readouterr().err
    assert "2 ok, 1 failed, 0 skipped" in err and f"failed {folder / 'a_zbroken.avi'}: " in err
    predict.processed.clear()
    assert predict(folder, "--pose-root", setup["pose_root"], "--out", out, "--no-static") == 1
    assert predict.processed == [str(folder / "a_zbroken.avi")]  # only the failed one is tried again
    assert [line["status"] for line in read_lines(out)] == ["ok", "ok", "failed"]  # still one line per video
    predict.processed.clear()
    assert predict(folder, "--pose-root", setup["pose_root"], "--out", out, "--no-retry-failed") == 1
    assert predict.processed == [] and "0 ok, 1 failed, 3 skipped" in capsys.readouterr().err


def test_a_manifest_gives_true_labels_and_lines_go_to_stdout_without_out(setup, predict, tmp_path, capsys):
    first, second = setup["videos"][0], setup["videos"][2]
    manifest = tmp_path / "manifest.csv"
    manifest.write_text("video,label,pose_dir\n"
                        f"{first},{CLASS_NAMES[0]},{setup['pose_root'] / first.stem}\n"
                        f"{second},{CLASS_NAMES[3]},{setup['pose_root'] / second.stem}\n")
    assert predict("--manifest", manifest, "--top-k", 4) == 0
    captured = capsys.readouterr()
    lines = [json.loads(row) for row in captured.out.splitlines()]
    assert [line["true_label"] for line in lines] == [CLASS_NAMES[0], CLASS_NAMES[3]]
    for line in lines:
        assert line["correct"] == (line["dynamic"][0]["label"] == line["true_label"])
        assert_same_prediction(line, setup["singles"][line["video"]])
    assert "2 ok, 0 failed, 0 skipped" in captured.err


def test_batch_usage_errors_stop_before_any_work(setup, predict, tmp_path, capsys):
    manifest = tmp_path / "manifest.csv"
    manifest.write_text(f"video,label\n{setup['videos'][0]},no-such-class\n")
    assert predict("--manifest", manifest, "--out", tmp_path / "r.jsonl") == 2
    assert "not classes of" in capsys.readouterr().err
    assert predict(setup["folder"], "--render", tmp_path / "x.webm") == 2
    assert "--render is for one video" in capsys.readouterr().err
    assert predict(tmp_path, "--out", tmp_path / "r.jsonl") == 2  # a folder without videos
    assert "no video files" in capsys.readouterr().err
    assert predict.processed == []
