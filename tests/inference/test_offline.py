"""Offline end-to-end prediction (Recognizer, ``stadnet predict``) on a tiny real run.

The run directory holds real Keras models at tiny sizes (tests/run_helpers.py); the clip
is a synthetic video written to disk with OpenCV, and its OpenPose JSON is written with
``write_openpose_dir``, so the whole path (decode, JSON, filter, depth, crops, full model)
is the one users run.
"""

import json

import numpy as np
import pytest

keras = pytest.importorskip("keras")

from stadnet_keras.cli import main as cli_main  # noqa: E402
from stadnet_keras.data.sequences import pad_or_trim  # noqa: E402
from stadnet_keras.data.synthetic import make_subjects, make_video  # noqa: E402
from stadnet_keras.inference import Recognizer, load_run  # noqa: E402
from stadnet_keras.data.embed import embed_frames  # noqa: E402
from stadnet_keras.pose.openpose import write_openpose_dir  # noqa: E402
from stadnet_keras.video import read_video, write_video  # noqa: E402

from tests.run_helpers import CLASS_NAMES, make_tiny_run  # noqa: E402


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("inference")
    run = make_tiny_run(root)
    rng = np.random.default_rng(3)
    subject = make_subjects(1, seed=3)[0]
    frames, observed, _, _ = make_video(subject, "circle", "5", 46, rng)  # longer than T=40: trimmed
    video = write_video(root / "clip.avi", frames, fps=10)
    pose_dir = root / "pose"
    write_openpose_dir(observed, pose_dir, "clip")
    recognizer = Recognizer.from_run(run["run"], depth_estimators=run["depth"])
    return {"root": root, "run": run, "video": video, "pose_dir": pose_dir, "recognizer": recognizer}


def test_full_model_is_rebuilt_from_the_head_and_gives_the_heads_predictions(setup):
    """Full model on crops == head on the detector's embeddings of the same crops (weights by name)."""
    recognizer, run = setup["recognizer"], setup["run"]
    features = recognizer.features(setup["video"], setup["pose_dir"])
    outputs = recognizer.predict_arrays(features.left, features.right, features.x_dyn)
    embeddings = {
        side: embed_frames(run["detector"], getattr(features, side).astype(np.float32) / 255.0,
                           present=features.hand_present[:, column].astype(bool))
        for column, side in enumerate(("left", "right"))
    }
    inputs = {
        "left_embedding": pad_or_trim(np.asarray(embeddings["left"][0]), 40)[None],
        "right_embedding": pad_or_trim(np.asarray(embeddings["right"][0]), 40)[None],
        "pose": pad_or_trim(features.x_dyn, 40)[None],
    }
    expected = np.asarray(run["head"].predict_on_batch(inputs))[0]
    np.testing.assert_allclose(outputs["dynamic"], expected, atol=1e-5)
    assert outputs["static_left"].shape == (features.num_frames, 10)


def test_predict_video_reports_top_k_and_a_static_gesture_per_frame(setup):
    result = setup["recognizer"].predict_video(setup["video"], pose_dir=setup["pose_dir"], top_k=3)
    json.dumps(result)  # serialisable
    assert result["frames"] == 46 and len(result["static"]) == 46
    probabilities = [item["probability"] for item in result["dynamic"]]
    assert len(probabilities) == 3 and probabilities == sorted(probabilities, reverse=True)
    assert {item["label"] for item in result["dynamic"]} <= set(CLASS_NAMES)
    # frames outside the 40-frame window (trimmed 3 + 3) still get static gestures from the detector
    present = [item for item in result["static"] if item["right"] is not None]
    assert present and present[0]["right"]["label"] in setup["recognizer"].static_class_names
    assert result["static"][0]["right"] is not None and result["static"][-1]["right"] is not None


def test_predict_command_prints_json_and_renders_an_overlay(setup, capsys):
    out = setup["root"] / "overlay.avi"
    code = cli_main(["predict", str(setup["video"]), "--run", str(setup["run"]["run"]), "--pose-dir",
                     str(setup["pose_dir"]), "--render", str(out), "--top-k", "2", "--depth-weights",
                     str(setup["run"]["depth_dir"])])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["dynamic"]) == 2 and result["render"] == str(out)
    rendered, _ = read_video(out)
    original, _ = read_video(setup["video"])
    assert rendered.shape == original.shape
    assert np.abs(rendered.astype(int) - original.astype(int)).mean() > 0.5  # something was drawn


def test_predict_with_the_true_label_records_it_draws_it_and_writes_json_only_to_output(setup, tmp_path, capsys):
    manifest = tmp_path / "labels.csv"
    true_label = CLASS_NAMES[1]
    manifest.write_text(f"video,label\n{setup['video']},{true_label}\nother.avi,{CLASS_NAMES[0]}\n")
    output, overlay = tmp_path / "result.json", tmp_path / "overlay.png"
    assert cli_main(["predict", str(setup["video"]), "--run", str(setup["run"]["run"]), "--pose-dir",
                     str(setup["pose_dir"]), "--depth-weights", str(setup["run"]["depth_dir"]), "--labels-from",
                     str(manifest), "--output", str(output), "--render", str(overlay)]) == 0
    printed = capsys.readouterr()
    result = json.loads(output.read_text())
    assert printed.out == "" and result["true_label"] == true_label
    assert result["correct"] == (result["dynamic"][0]["label"] == true_label)
    assert f"true {true_label}: {'right' if result['correct'] else 'wrong'}" in printed.err
    plain = tmp_path / "plain.png"
    setup["recognizer"].predict_video(setup["video"], pose_dir=setup["pose_dir"], render=plain)
    import cv2

    drawn, without = cv2.imread(str(overlay)), cv2.imread(str(plain))
    assert drawn.shape == without.shape and np.any(drawn != without)  # the true label and the verdict are drawn
    assert cli_main(["predict", str(setup["video"]), "--run", str(setup["run"]["run"]), "--pose-dir",
                     str(setup["pose_dir"]), "--true-label", "no-such-class"]) == 2
    assert "is not a class of" in capsys.readouterr().err


def test_bad_inputs_are_one_line_errors(setup, tmp_path, capsys):
    assert cli_main(["predict", str(tmp_path / "missing.mp4"), "--run", str(setup["run"]["run"])]) == 2
    assert "missing.mp4" in capsys.readouterr().err
    with pytest.raises(ValueError, match="training run directory"):
        load_run(tmp_path / "no_run")
    with pytest.raises(ValueError, match="Received"):
        setup["recognizer"].predict_arrays(np.zeros((3, 75, 75, 3), np.uint8), np.zeros((2, 75, 75, 3), np.uint8),
                                           np.zeros((3, 129), np.float32))


def test_full_model_without_config_yaml_comes_from_the_head_config(setup, tmp_path):
    import shutil

    from stadnet_keras.inference import full_model_from_run

    run = tmp_path / "run"
    shutil.copytree(setup["run"]["run"], run)
    (run / "config.yaml").unlink()
    artifacts = load_run(run)
    full = full_model_from_run(artifacts)
    assert [layer.name for layer in full.layers if layer.name.startswith("rnn_")] == ["rnn_1"]
    assert full.get_layer("dynamic_fc").units == 8
