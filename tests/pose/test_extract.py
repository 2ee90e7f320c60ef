"""``stadnet extract-pose``: outputs, resumability, failures.csv, exit codes, workers."""

import csv
import json
import shutil

import numpy as np
import pytest

from stadnet_keras.cli import main
from stadnet_keras.failures import FAILURE_COLUMNS, read_failures as read_failures_file
from stadnet_keras.pose.extract import DONE_MARKER, FAILURES_FILE, find_videos
from stadnet_keras.pose.openpose import list_openpose_frames, read_openpose_dir
from stadnet_keras.video import video_info, write_video

pytestmark = pytest.mark.mediapipe


def drawn_person(frames=6, width=160, height=120, seed=0):
    """A stick figure waving one arm on a grey background (enough for the command logic)."""
    import cv2

    rng = np.random.default_rng(seed)
    video = []
    for t in range(frames):
        image = np.full((height, width, 3), 128, np.uint8)
        cx, top = width // 2, height // 5
        cv2.circle(image, (cx, top), 10, (230, 200, 180), -1)
        cv2.line(image, (cx, top + 10), (cx, top + 50), (40, 40, 160), 6)
        cv2.line(image, (cx - 22, top + 18), (cx + 22, top + 18), (40, 40, 160), 6)
        angle = 0.4 * np.sin(t / 2.0)
        hand = (int(cx + 22 + 30 * np.cos(angle)), int(top + 18 - 30 * np.sin(angle)))
        cv2.line(image, (cx + 22, top + 18), hand, (230, 200, 180), 4)
        cv2.line(image, (cx - 22, top + 18), (cx - 30, top + 50), (230, 200, 180), 4)
        image = np.clip(image.astype(np.int16) + rng.integers(-3, 4, image.shape), 0, 255).astype(np.uint8)
        video.append(image)
    return video


@pytest.fixture
def videos(tmp_path):
    root = tmp_path / "videos"
    write_video(root / "a.avi", drawn_person(6), fps=10)
    write_video(root / "sub" / "b.mp4", drawn_person(5, seed=1), fps=12)
    (root / "sub" / "broken.avi").write_bytes(np.random.default_rng(2).bytes(3000))
    (root / "sub" / "notes.txt").write_text("not a video")
    return root


def run_cli(capsys, *argv):
    code = main(["extract-pose", *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def read_failures(out):
    """The rows of ``out/failures.csv``, in the one schema of every failures file."""
    with open(out / FAILURES_FILE, newline="", encoding="utf-8") as handle:
        assert next(csv.reader(handle)) == list(FAILURE_COLUMNS)
    return read_failures_file(out / FAILURES_FILE)


def snapshot(folder):
    return {path.name: path.stat().st_mtime_ns for path in sorted(folder.iterdir())}


def test_find_videos_keeps_sub_folders(videos):
    found = find_videos(videos)
    assert [(video.relative_to(videos).as_posix(), relative.as_posix()) for video, relative in found] == [
        ("a.avi", "a"),
        ("sub/b.mp4", "sub/b"),
        ("sub/broken.avi", "sub/broken"),
    ]


def test_run_failures_and_resume(videos, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, _ = run_cli(capsys, videos, "--out", out)
    assert code == 1  # one video failed
    assert "extract-pose: 2 done, 0 skipped (already done), 1 failed" in stdout
    for relative, stem, frames, fps in (("a", "a", 6, 10.0), ("sub/b", "b", 5, 12.0)):
        folder = out / relative
        listed = list_openpose_frames(folder)
        assert [index for index, _ in listed] == list(range(frames))
        assert all(path.name == f"{stem}_{index:012d}_keypoints.json" for index, path in listed)
        marker = json.loads((folder / DONE_MARKER).read_text())
        info = video_info(videos / f"{relative}{'.avi' if stem == 'a' else '.mp4'}")
        assert (marker["frames"], marker["width"], marker["height"]) == (frames, info.width, info.height)
        assert marker["fps"] == pytest.approx(fps) and marker["backend"] == "mediapipe"
        sequence = read_openpose_dir(folder, fps=marker["fps"], width=marker["width"], height=marker["height"])
        assert len(sequence) == frames
        present = sequence.body[..., 2] > 0
        assert (sequence.body[present, 0] < info.width).all() and (sequence.body[present, 1] < info.height).all()
    assert not (out / "sub" / "broken").exists()  # nothing written for a video that failed
    failures = read_failures(out)
    assert len(failures) == 1
    assert failures[0]["video"] == str(videos / "sub" / "broken.avi") and "OpenCV cannot open" in failures[0]["message"]
    assert (failures[0]["reason"], failures[0]["label"], failures[0]["split"]) == ("video_unreadable", "", "")

    # Rerun: both done videos are skipped (files untouched), the broken one fails again.
    before = {relative: snapshot(out / relative) for relative in ("a", "sub/b")}
    code, stdout, _ = run_cli(capsys, videos, "--out", out)
    assert code == 1 and "0 done, 2 skipped (already done), 1 failed" in stdout
    assert {relative: snapshot(out / relative) for relative in ("a", "sub/b")} == before
    assert len(read_failures(out)) == 1

    # Without the broken file the run succeeds and failures.csv is emptied.
    (videos / "sub" / "broken.avi").unlink()
    code, stdout, _ = run_cli(capsys, videos, "--out", out)
    assert code == 0 and "0 done, 2 skipped (already done), 0 failed" in stdout
    assert read_failures(out) == []


def test_killed_run_redoes_only_unfinished_videos(videos, tmp_path, capsys):
    (videos / "sub" / "broken.avi").unlink()
    out = tmp_path / "out"
    assert run_cli(capsys, videos, "--out", out)[0] == 0
    kept = snapshot(out / "sub" / "b")
    # A run killed while writing `a`: no marker, some frames, and a stale file from before.
    (out / "a" / DONE_MARKER).unlink()
    (out / "a" / "a_000000000003_keypoints.json").unlink()
    stale = out / "a" / "a_000000000042_keypoints.json"
    stale.write_text('{"version": 1.3, "people": []}')
    code, stdout, _ = run_cli(capsys, videos, "--out", out)
    assert code == 0 and "1 done, 1 skipped (already done), 0 failed" in stdout
    assert [index for index, _ in list_openpose_frames(out / "a")] == list(range(6))
    assert not stale.exists() and (out / "a" / DONE_MARKER).is_file()
    assert snapshot(out / "sub" / "b") == kept
    # --force redoes everything.
    code, stdout, _ = run_cli(capsys, videos, "--out", out, "--force")
    assert code == 0 and "2 done, 0 skipped" in stdout


def test_single_file_empty_video_and_collisions(videos, tmp_path, capsys):
    import cv2

    out = tmp_path / "out"
    code, stdout, _ = run_cli(capsys, videos / "sub" / "b.mp4", "--out", out, "--max-frames", "3")
    assert code == 0 and "1 done" in stdout
    assert [index for index, _ in list_openpose_frames(out / "b")] == [0, 1, 2]  # OUT/<stem>/
    assert json.loads((out / "b" / DONE_MARKER).read_text())["max_frames"] == 3

    other = tmp_path / "other"
    other.mkdir()
    writer = cv2.VideoWriter(str(other / "empty.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    writer.release()  # a valid container without frames
    shutil.copy(videos / "a.avi", other / "same.avi")
    shutil.copy(videos / "sub" / "b.mp4", other / "same.mp4")  # same stem, same output folder
    code, stdout, _ = run_cli(capsys, other, "--out", out)
    assert code == 1 and "1 done, 0 skipped (already done), 2 failed" in stdout
    rows = {row["video"]: row for row in read_failures(out)}
    assert "at least 1 decodable frame" in rows[str(other / "empty.avi")]["message"]
    assert "already used by" in rows[str(other / "same.mp4")]["message"]
    assert rows[str(other / "empty.avi")]["reason"] == "video_unreadable"
    assert rows[str(other / "same.mp4")]["reason"] == "duplicate_output"
    assert len(list_openpose_frames(out / "same")) == 6  # same.avi, the first by name


def test_bad_arguments_exit_2(tmp_path, capsys):
    code, _, err = run_cli(capsys, tmp_path / "missing", "--out", tmp_path / "out")
    assert code == 2 and "does not exist" in err
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "x.txt").write_text("x")
    code, _, err = run_cli(capsys, tmp_path / "empty", "--out", tmp_path / "out")
    assert code == 2 and "no video files" in err
    code, _, err = run_cli(capsys, tmp_path / "empty", "--out", tmp_path / "out", "--workers", "0")
    assert code == 2 and "--workers" in err


def test_real_clip_with_two_workers(videos, tmp_path, capsys, shared_data):
    clip = shared_data("isogd_sample", "train", "001", "M_00001.avi")
    shutil.copy(clip, videos / "sub" / clip.name)
    out = tmp_path / "out"
    code, stdout, _ = run_cli(capsys, videos, "--out", out, "--workers", "2", "--max-frames", "8")
    assert code == 1 and "3 done, 0 skipped (already done), 1 failed" in stdout
    assert [row["video"] for row in read_failures(out)] == [str(videos / "sub" / "broken.avi")]
    marker = json.loads((out / "sub" / "M_00001" / DONE_MARKER).read_text())
    assert (marker["frames"], marker["width"], marker["height"]) == (8, 320, 240)
    sequence = read_openpose_dir(out / "sub" / "M_00001", fps=marker["fps"], width=320, height=240)
    # A real seated person facing the camera: found in every frame, Neck inside the frame.
    assert (sequence.body[:, 1, 2] > 0).all()
    assert ((sequence.body[:, 1, :2] > 0) & (sequence.body[:, 1, :2] < [320, 240])).all()


def test_missing_mediapipe_is_a_one_line_error(videos, tmp_path, capsys, monkeypatch):
    import importlib.util

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mediapipe" else real_find_spec(name, *a))
    code, _, err = run_cli(capsys, videos, "--out", tmp_path / "out")
    assert code == 2 and "stadnet-keras[mediapipe]" in err and len(err.strip().splitlines()) == 1


def test_person_option_reaches_the_backend(tmp_path, capsys):
    root = tmp_path / "videos"
    write_video(root / "a.avi", drawn_person(3), fps=10)
    out = tmp_path / "out"
    code, stdout, _ = run_cli(capsys, root, "--out", out, "--person", "left")
    assert code == 0, stdout
    assert json.loads((out / "a" / DONE_MARKER).read_text())["config"]["person"] == "left"
    code, _, _ = run_cli(capsys, root, "--out", out, "--force", "--person", "none")
    assert code == 0 and json.loads((out / "a" / DONE_MARKER).read_text())["config"]["person"] is None
    with pytest.raises(SystemExit) as error:  # argparse: one line naming the option
        run_cli(capsys, root, "--out", out, "--person", "middle")
    assert error.value.code == 2 and "--person" in capsys.readouterr().err
