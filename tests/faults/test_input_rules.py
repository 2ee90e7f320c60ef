"""``predict`` (one video and a batch), ``stream`` and ``prepare`` apply the same input rules
(:mod:`stadnet_keras.input_rules`) and name the rule a video breaks.

Real files: a synthetic clip written by OpenCV (MJPG AVI) with its real OpenPose JSON, and
variants of both: a video cut to half its bytes with ``truncate``, one frame, an AVI header
that states no frame rate; OpenPose JSON with ``"people": []``, without ``pose_keypoints_2d``,
with ``null`` keypoints, coordinates x 1e30, negated coordinates, a confidence of 1e9; and a
blank video on which MediaPipe finds nobody.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from stadnet_keras.cli import main
from tests.test_input_rules import _truncate, avi_without_rate

#: variant -> the failure code every command gives it
RULES = {
    "people_empty": "no_person",
    "keypoints_missing": "no_person",
    "keypoints_null": "no_person",
    "coordinates_huge": "pose_coordinates",
    "coordinates_negated": "pose_coordinates",
    "confidence_huge": "pose_confidence",
    "one_frame": "too_short",
    "truncated": "video_truncated",
    "fps_zero": "fps_implausible",
}
KEYS = ("pose_keypoints_2d", "hand_left_keypoints_2d", "hand_right_keypoints_2d")


def _edit_people(person: dict, variant: str) -> dict | None:
    """One OpenPose person of the good pose, changed as ``variant`` wants (None: leave the frame without people)."""
    if variant == "people_empty":
        return None
    if variant == "keypoints_missing":
        return {key: value for key, value in person.items() if key not in KEYS}
    if variant == "keypoints_null":
        return {**person, **{key: None for key in KEYS}}
    changed = dict(person)
    for key in KEYS:
        values = np.asarray(person.get(key) or [], np.float64).reshape(-1, 3)
        if variant == "coordinates_huge":
            values[:, :2] *= 1e30
        elif variant == "coordinates_negated":
            values[:, :2] *= -1
        elif variant == "confidence_huge" and key == "pose_keypoints_2d":
            values[values[:, 2] > 0, 2] = 1e9
        changed[key] = values.reshape(-1).tolist()
    return changed


def _pose_variant(good, folder, variant, frames=None):
    """A copy of the OpenPose folder ``good`` with the people of ``frames`` (all: None) edited."""
    shutil.copytree(good, folder)
    for index, path in enumerate(sorted(folder.glob("*_keypoints.json"))):
        if frames is not None and index not in frames:
            continue
        document = json.loads(path.read_text())
        people = [_edit_people(person, variant) for person in document["people"]]
        document["people"] = [person for person in people if person is not None]
        path.write_text(json.dumps(document))
    return folder


@pytest.fixture(scope="module")
def material(tmp_path_factory):
    """A tiny run, the good clip and every variant: ``clips/<variant>.avi`` with ``poses/<variant>/``."""
    pytest.importorskip("keras")
    from stadnet_keras.video import write_video
    from tests.run_helpers import make_tiny_stream_run

    root = tmp_path_factory.mktemp("input_rules")
    run = make_tiny_stream_run(root, "good")  # root/good.avi and root/good_pose/
    stream = run["stream"]
    clips, poses = root / "clips", root / "poses"
    clips.mkdir()
    poses.mkdir()
    shutil.copy(run["video"], clips / "good.avi")
    shutil.copytree(run["pose_dir"], poses / "good")
    for variant in RULES:
        video = clips / f"{variant}.avi"
        if variant == "one_frame":
            write_video(video, stream.frames[:1], stream.fps)
        else:
            shutil.copy(run["video"], video)
        if variant == "truncated":
            _truncate(video, 0.5)
        if variant == "fps_zero":
            avi_without_rate(video)
        if variant in ("one_frame", "truncated", "fps_zero"):
            shutil.copytree(run["pose_dir"], poses / variant)
        else:
            _pose_variant(run["pose_dir"], poses / variant, variant)
    segment = stream.segments[0]
    _pose_variant(run["pose_dir"], root / "gesture_without_person", "people_empty",
                  frames=set(range(segment.start, segment.end + 1)))
    return {**run, "root": root, "clips": clips, "poses": poses, "stream": stream, "segment": segment,
            "gesture_without_person": root / "gesture_without_person", "class_names": stream.class_names}


@pytest.fixture
def one_recognizer(material, monkeypatch):
    """``predict`` with one real recognizer of the tiny run, built once; each command line's input rules are used."""
    from stadnet_keras.inference import offline

    if "recognizer" not in material:
        material["recognizer"] = offline.Recognizer.from_run(material["run"], depth_estimators=material["depth"])

    def from_run(cls, run_dir, backend="mediapipe", depth_estimators=None, person=None, rules=None):
        recognizer = material["recognizer"]
        recognizer.rules, recognizer.backend_name = rules, backend
        return recognizer

    monkeypatch.setattr(offline.Recognizer, "from_run", classmethod(from_run))
    return material["recognizer"]


def _last_error_line(capsys) -> str:
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err, captured.err
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert lines, captured
    return lines[-1]


@pytest.mark.parametrize("variant", list(RULES))
def test_predict_fails_one_video_with_the_rule_on_one_line(variant, material, one_recognizer, capsys):
    video = material["clips"] / f"{variant}.avi"
    assert main(["predict", str(video), "--run", str(material["run"]),
                 "--pose-dir", str(material["poses"] / variant)]) == 1
    line = _last_error_line(capsys)
    assert line.startswith(f"stadnet predict: failed: {RULES[variant]}: {video}"), line
    assert "Received: " in line
    assert capsys.readouterr().out == ""


def test_predict_with_mediapipe_finding_nobody_fails_with_no_person(material, one_recognizer, capsys, tmp_path):
    pytest.importorskip("mediapipe")
    from stadnet_keras.video import write_video

    blank = write_video(tmp_path / "blank.avi", np.full((8, 240, 320, 3), 128, np.uint8), 10.0)
    assert main(["predict", str(blank), "--run", str(material["run"]), "--backend", "mediapipe"]) == 1
    line = _last_error_line(capsys)
    assert line.startswith(f"stadnet predict: failed: no_person: {blank}: no person found in any of 8 frames"), line


def test_predict_batch_gives_a_failed_line_per_rule_and_the_good_video_goes_on(material, one_recognizer, capsys,
                                                                              tmp_path):
    out = tmp_path / "results.jsonl"
    assert main(["predict", str(material["clips"]), "--run", str(material["run"]), "--pose-root",
                 str(material["poses"]), "--out", str(out), "--video-batch", "2"]) == 1
    lines = {json.loads(row)["video"]: json.loads(row) for row in out.read_text().splitlines()}
    assert len(lines) == len(RULES) + 1
    good = lines[str(material["clips"] / "good.avi")]
    assert good["status"] == "ok" and good["frames"] == len(material["stream"]) and good["fps"] == 10.0
    for variant, code in RULES.items():
        line = lines[str(material["clips"] / f"{variant}.avi")]
        assert (line["status"], line["reason"]) == ("failed", code), line
        assert line["error"].startswith(f"{code}: {material['clips'] / variant}.avi") and "Received: " in line["error"]
    summary = capsys.readouterr().err
    assert f"1 ok, {len(RULES)} failed" in summary
    assert f"failed {material['clips'] / 'coordinates_huge.avi'}: pose_coordinates: " in summary


def test_predict_fps_replaces_a_missing_rate_and_a_bad_one_is_an_option_error(material, one_recognizer, capsys,
                                                                              tmp_path):
    video, pose = material["clips"] / "fps_zero.avi", material["poses"] / "fps_zero"
    out = tmp_path / "result.json"
    assert main(["predict", str(video), "--run", str(material["run"]), "--pose-dir", str(pose), "--fps", "10",
                 "--output", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["fps"] == 10.0 and result["frames"] == len(material["stream"])
    capsys.readouterr()
    assert main(["predict", str(video), "--run", str(material["run"]), "--pose-dir", str(pose), "--fps", "0"]) == 2
    assert _last_error_line(capsys) == "stadnet predict: error: --fps must be a frame rate in [1, 240]. Received: 0"


def _stream(material, video, pose, *options):
    return main(["stream", "--source", str(video), "--pose-dir", str(pose), "--run", str(material["run"]),
                 "--depth-weights", str(material["depth_dir"]), "--no-progress", *options])


@pytest.mark.parametrize("variant", list(RULES))
def test_stream_refuses_a_video_or_pose_that_breaks_a_rule(variant, material, capsys, tmp_path):
    video = material["clips"] / f"{variant}.avi"
    assert _stream(material, video, material["poses"] / variant, "--jsonl", str(tmp_path / "events.jsonl")) == 1
    line = _last_error_line(capsys)
    assert line.startswith(f"stadnet stream: failed: {RULES[variant]}: {video}"), line
    assert "Received: " in line and not (tmp_path / "events.jsonl").exists()


def test_stream_reports_no_event_for_a_stretch_without_a_person(material, capsys, tmp_path):
    video, segment = material["clips"] / "good.avi", material["segment"]
    events = {}
    for name, pose in (("person", material["poses"] / "good"), ("nobody", material["gesture_without_person"])):
        out = tmp_path / f"{name}.jsonl"
        assert _stream(material, video, pose, "--jsonl", str(out), "--no-pipeline") == 0
        records = [json.loads(row) for row in out.read_text().splitlines()]
        assert sum(record["type"] == "frame" for record in records) == len(material["stream"])
        events[name] = [record for record in records if record["type"] == "gesture"]
    capsys.readouterr()
    assert len(events["person"]) == 1  # the gesture is spotted where the person makes it ...
    assert [event for event in events["nobody"]  # ... and nothing while nobody is there
            if event["start"] <= segment.end and event["end"] >= segment.start] == []


def test_prepare_refuses_the_same_videos_with_the_same_codes(material, tmp_path, capsys):
    from stadnet_keras.data.hdf5 import read_all
    from stadnet_keras.failures import read_failures

    rows = [f"{material['clips'] / 'good.avi'},{material['class_names'][0]},train,{material['poses'] / 'good'}"]
    rows += [f"{material['clips'] / variant}.avi,{material['class_names'][0]},train,{material['poses'] / variant}"
             for variant in RULES]
    manifest = tmp_path / "manifest.csv"
    manifest.write_text("video,label,split,pose_dir\n" + "\n".join(rows) + "\n")
    out = tmp_path / "features.h5"
    assert main(["prepare", "--manifest", str(manifest), "--classes", ",".join(material["class_names"]),
                 "--out", str(out), "--size", "75", "--depth-weights", str(material["depth_dir"]),
                 "--no-progress"]) == 1
    capsys.readouterr()
    failures = {row["video"]: row for row in read_failures(tmp_path / "features.failures.csv")}
    assert {video: row["reason"] for video, row in failures.items()} == {
        f"{material['clips'] / variant}.avi": code for variant, code in RULES.items()}
    for video, row in failures.items():
        assert row["message"].startswith(video) and "Received: " in row["message"], row
    assert read_all(out)["video"].tolist() == [str(material["clips"] / "good.avi")]
