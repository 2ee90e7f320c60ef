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


def test_predict_with_a_preset_equals_predict_with_its_run(setup, tmp_path, capsys):
    """`stadnet export --format preset`, then `predict --run PRESET`: the same JSON as `--run RUN` (the run
    is read with the shipped depth estimators, the preset carries a copy of them)."""
    import shutil

    arguments = [str(setup["video"]), "--pose-dir", str(setup["pose_dir"]), "--top-k", "4"]
    assert cli_main(["export", "--run", str(setup["run"]["run"]), "--format", "preset", "--out", str(tmp_path),
                     "--no-verify"]) == 0
    preset = tmp_path / "head.preset"
    assert str(preset) in capsys.readouterr().out
    results = {}
    for name, run in (("run", setup["run"]["run"]), ("preset", preset)):
        assert cli_main(["predict", *arguments, "--run", str(run)]) == 0
        results[name] = json.loads(capsys.readouterr().out)
        assert results[name].pop("timing_ms")["total"] > 0  # wall-clock times: never equal
    assert results["preset"] == results["run"] and len(results["run"]["dynamic"]) == 4
    (preset / "static_detector.weights.h5").unlink()  # a damaged preset: one line, exit 2
    assert cli_main(["predict", *arguments, "--run", str(preset)]) == 2
    error = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(error) == 1 and "no static_detector.weights.h5" in error[0] and "Received:" in error[0], error
    shutil.rmtree(preset)


# ----------------------------------------------------------------------------- whom to follow
WIDE = (800, 240)  # person A on x 0..320, person B on 320..640: B is nearer the centre (x = 400)


def people_frames(*sequences):
    """Per frame, the people of ``sequences`` as person dicts, listed right to left (not in the rule's order)."""
    return [[{"body": s.body[t], "hand_left": s.hand_left[t], "hand_right": s.hand_right[t]} for s in sequences[::-1]]
            for t in range(len(sequences[0]))]


def write_openpose_people(folder, frames, face=False):
    from stadnet_keras.pose.openpose import openpose_document

    folder.mkdir(parents=True)
    documents = {}
    for t, people in enumerate(frames):
        document = openpose_document(people)
        for person in document["people"]:
            person["face_keypoints_2d"] = [0.0] * 210 if face else []  # pose-format needs the 70 face points
        documents[t] = document
        (folder / f"{folder.name}_{t:012d}_keypoints.json").write_text(json.dumps(document))
    return documents


def write_mmpose_people(path, frames):
    from stadnet_keras.pose.wholebody import BODY25_FROM_WHOLEBODY, WHOLEBODY_HAND_START

    entries = []
    for t, people in enumerate(frames):
        instances = []
        for person in people:
            points, scores = np.zeros((133, 2)), np.zeros(133)
            for body_index, wholebody_index in BODY25_FROM_WHOLEBODY.items():
                points[wholebody_index], scores[wholebody_index] = person["body"][body_index, :2], person["body"][body_index, 2]
            for name, start in WHOLEBODY_HAND_START.items():
                points[start : start + 21], scores[start : start + 21] = person[name][:, :2], person[name][:, 2]
            instances.append({"keypoints": points.tolist(), "keypoint_scores": scores.tolist(), "bbox": [[0, 0, 1, 1]],
                              "bbox_score": 0.9})
        entries.append({"frame_id": t, "instances": instances})
    path.write_text(json.dumps(entries))
    return path


def write_pose_file_people(path, frames):
    import io

    from pose_format.utils.openpose import load_openpose

    documents = write_openpose_people(path.with_suffix(""), frames, face=True)
    pose = load_openpose(documents, fps=10, width=WIDE[0], height=WIDE[1])
    buffer = io.BytesIO()
    pose.write(buffer)
    path.write_bytes(buffer.getvalue())
    return path


WRITERS = {
    "openpose": lambda root, name, frames: (write_openpose_people(root / name, frames), root / name)[1],
    "mmpose": lambda root, name, frames: write_mmpose_people(root / f"{name}.json", frames),
    "pose-format": lambda root, name, frames: write_pose_file_people(root / f"{name}.pose", frames),
}


@pytest.fixture(scope="module")
def two_people(setup):
    """Two synthetic people side by side in one 800 x 240 video, their pose alone and together in each format."""
    rng = np.random.default_rng(11)
    subjects = make_subjects(2, seed=11)
    clips = [make_video(subject, trajectory, shape, 12, rng) for subject, trajectory, shape in
             zip(subjects, ("circle", "swipe"), ("5", "A"))]
    canvas = np.zeros((12, WIDE[1], WIDE[0], 3), np.uint8)
    canvas[:, :, :320], canvas[:, :, 320:640] = clips[0][0], clips[1][0]
    left, right = clips[0][1].replace(width=WIDE[0]), clips[1][1].replace(width=WIDE[0])
    arrays = {}
    for name in ("body", "hand_left", "hand_right"):
        shifted = getattr(right, name).copy()
        shifted[..., 0] += np.where(shifted[..., 2] > 0, 320.0, 0.0)
        arrays[name] = shifted
    right = right.replace(**arrays)
    root = setup["root"] / "two_people"
    inputs = {}
    for format, write in WRITERS.items():
        if format == "pose-format":
            pytest.importorskip("pose_format", reason="the `formats` extra (pose-format) is not installed")
        folder = root / format
        folder.mkdir(parents=True)
        inputs[format] = {"both": write(folder, "both", people_frames(left, right)),
                          "left": write(folder, "left", people_frames(left)),
                          "right": write(folder, "right", people_frames(right))}
    recognizers = {person: Recognizer.from_run(setup["run"]["run"], depth_estimators=setup["run"]["depth"], person=person)
                   for person in (0, 1)}
    return {"video": write_video(root / "two.avi", canvas, fps=10), "inputs": inputs, "recognizers": recognizers}


def assert_same_pose(sequence, expected):
    for name in ("body", "hand_left", "hand_right"):
        np.testing.assert_array_equal(getattr(sequence, name), getattr(expected, name), err_msg=name)


@pytest.mark.parametrize("format", list(WRITERS))
def test_person_0_is_the_leftmost_through_every_pose_file_format(setup, two_people, format, capsys):
    from stadnet_keras.pose.formats import read_pose
    from stadnet_keras.pose.keypoints import NECK

    video, inputs = two_people["video"], two_people["inputs"][format]
    alone = {side: read_pose(inputs[side], format=format, fps=10, width=WIDE[0], height=WIDE[1]) for side in ("left", "right")}
    both_necks = (alone["left"].body[:, NECK, 2] > 0) & (alone["right"].body[:, NECK, 2] > 0)
    neck_x = np.stack([alone[side].body[:, NECK, 0] for side in ("left", "right")])
    assert both_necks.sum() >= 8 and (np.argmin(neck_x[:, both_necks], axis=0) == 0).all()  # "left" is the leftmost
    # the default rule follows the other one here, so a lost 0 (`0 or "center"`) shows
    assert_same_pose(setup["recognizer"].pose(video, inputs["both"], pose_format=format), alone["right"])
    for person, side in ((0, "left"), (1, "right")):
        assert_same_pose(two_people["recognizers"][person].pose(video, inputs["both"], pose_format=format), alone[side])

    # end to end: `stadnet predict --person 0 --pose-dir` predicts what the leftmost person alone gives
    assert cli_main(["predict", str(video), "--run", str(setup["run"]["run"]), "--pose-dir", str(inputs["both"]),
                     "--pose-format", format, "--person", "0", "--depth-weights", str(setup["run"]["depth_dir"])]) == 0
    printed = json.loads(capsys.readouterr().out)
    expected = {side: two_people["recognizers"][0].predict_video(video, pose_dir=inputs[side], pose_format=format)
                for side in ("left", "right")}
    assert (printed["dynamic"], printed["static"]) == (expected["left"]["dynamic"], expected["left"]["static"])
    assert printed["dynamic"] != expected["right"]["dynamic"]  # the two people give different predictions


@pytest.mark.mediapipe
@pytest.mark.slow
def test_person_0_is_the_leftmost_with_mediapipe_on_real_frames(setup, tmp_path, capsys):
    """Two real IsoGD signers in one 800 x 240 video (x 0..320 and 400..720): MediaPipe follows the leftmost."""
    pytest.importorskip("mediapipe", reason="the `mediapipe` extra is not installed")
    from stadnet_keras.pose.keypoints import NECK
    from tests.conftest import shared_data_path

    clips = [read_video(shared_data_path("isogd_sample", "train", "001", f"M_{number:05d}.avi"), max_frames=12)[0]
             for number in (23, 31)]
    count = min(len(clip) for clip in clips)
    canvas = np.zeros((count, WIDE[1], WIDE[0], 3), np.uint8)
    canvas[:, :, :320], canvas[:, :, 400:720] = clips[0][:count], clips[1][:count]
    video = write_video(tmp_path / "two.avi", canvas, fps=10)
    run, depth = str(setup["run"]["run"]), setup["run"]["depth"]
    for person, low, high in ((0, 0, 320), ("center", 400, 720)):  # where that person's Neck must be
        neck = Recognizer.from_run(run, depth_estimators=depth, person=person).pose(video).body[:, NECK]
        present = neck[:, 2] > 0
        assert present.sum() >= count - 2 and ((neck[present, 0] >= low) & (neck[present, 0] < high)).all(), (person, neck)
    assert cli_main(["predict", str(video), "--run", run, "--person", "0", "--depth-weights",
                     str(setup["run"]["depth_dir"])]) == 0
    printed = json.loads(capsys.readouterr().out)
    for person, same in ((0, True), ("center", False)):
        expected = Recognizer.from_run(run, depth_estimators=depth, person=person).predict_video(video)
        assert (printed["dynamic"] == expected["dynamic"]) is same, person
