"""The input rules (stadnet_keras/input_rules.py) on real files: OpenCV-encoded videos cut with ``truncate``, AVI
headers stating no rate, real OpenPose JSON variants, and hand-worked keypoint limits."""

import json
import shutil
import struct
import subprocess

import numpy as np
import pytest

from stadnet_keras.failures import VideoFailure
from stadnet_keras.input_rules import (
    FPS_RANGE,
    InputRules,
    check_frame_count,
    check_frame_rate,
    check_keypoints,
    count_tolerance,
    has_person,
)
from stadnet_keras.video import VideoSource, write_video

WIDTH, HEIGHT = 64, 48


def _video(path, frames=40, fps=10.0):
    rng = np.random.default_rng(0)
    return write_video(path, list(rng.integers(0, 256, (frames, HEIGHT, WIDTH, 3), dtype=np.uint8)), fps)


def _truncate(path, fraction):
    size = path.stat().st_size
    if shutil.which("truncate"):
        subprocess.run(["truncate", "-s", str(int(size * fraction)), str(path)], check=True)
    else:
        with open(path, "r+b") as handle:
            handle.truncate(int(size * fraction))
    return path


def avi_without_rate(path):
    """An OpenCV-written AVI whose stream header (rate) and main header (microseconds per frame) both say 0."""
    data = bytearray(path.read_bytes())
    main, stream = data.find(b"avih"), data.find(b"strh")
    assert data[stream + 8 : stream + 12] == b"vids"  # the video stream: "strh", size, fccType, ..., scale, rate
    data[main + 8 : main + 12] = struct.pack("<I", 0)
    data[stream + 32 : stream + 36] = struct.pack("<I", 0)
    path.write_bytes(bytes(data))
    return path


def _failure(call, *args, **kwargs) -> VideoFailure:
    with pytest.raises(VideoFailure) as caught:
        call(*args, **kwargs)
    message = str(caught.value)
    assert "\n" not in message and "Received: " in message, message
    return caught.value


# --------------------------------------------------------------------------- frame rate
def test_a_plausible_rate_passes_and_given_rates_replace_it():
    assert check_frame_rate(25.0, "a.avi") == 25.0
    assert check_frame_rate(FPS_RANGE[0], "a.avi") == 1.0 and check_frame_rate(FPS_RANGE[1], "a.avi") == 240.0
    assert check_frame_rate(0.0, "a.avi", given=12) == 12.0  # --fps replaces what the file states
    assert check_frame_rate(0.0, "camera 0", camera=True) == 30.0 and check_frame_rate(15.0, "camera 0", camera=True) == 15.0


@pytest.mark.parametrize("stated", [0.0, 0.5, 240.5, 1000.0, float("nan")])
def test_an_implausible_rate_is_refused(stated):
    failure = _failure(check_frame_rate, stated, "clip.avi")
    assert failure.reason == "fps_implausible" and str(failure).startswith("clip.avi: the video states ")
    assert "--fps" in str(failure)


@pytest.mark.parametrize("given", [0, -5, 241, float("inf")])
def test_a_given_rate_outside_the_range_is_an_option_error(given):
    with pytest.raises(ValueError, match=r"--fps must be a frame rate in \[1, 240\]") as caught:
        InputRules(fps=given)
    assert not isinstance(caught.value, VideoFailure)


def test_an_avi_whose_header_states_no_rate_is_seen_so_although_opencv_says_25(tmp_path):
    path = avi_without_rate(_video(tmp_path / "rate0.avi", frames=8))
    with VideoSource(path) as video:
        import cv2

        assert video.capture.get(cv2.CAP_PROP_FPS) == 25.0  # FFmpeg's default for a missing rate
        assert video.reported_fps == 0.0
    failure = _failure(InputRules().probe_video, path)
    assert failure.reason == "fps_implausible" and "states no frame rate" in str(failure)
    assert InputRules(fps=10).probe_video(path).fps == 10.0
    with VideoSource(_video(tmp_path / "fine.avi", frames=8, fps=12)) as video:
        assert video.reported_fps == 12.0


# --------------------------------------------------------------------------- frame count
def test_count_tolerance_is_two_frames_or_five_percent():
    assert [count_tolerance(n) for n in (1, 40, 41, 60, 100, 1000)] == [2, 2, 3, 3, 5, 50]
    assert check_frame_count("a.avi", 38, 40) == 38 and check_frame_count("a.avi", 5, None) == 5
    assert _failure(check_frame_count, "a.avi", 37, 40).reason == "video_truncated"
    assert _failure(check_frame_count, "a.avi", 0, 40).reason == "video_unreadable"
    assert _failure(check_frame_count, "a.avi", 4, 4).reason == "too_short"
    assert check_frame_count("a.avi", 4, 4, min_frames=4) == 4


@pytest.mark.parametrize("suffix, fraction, reason", [
    (".avi", 0.5, "video_truncated"),
    (".avi", 0.9, "video_truncated"),
    (".webm", 0.5, "video_truncated"),
    (".mkv", 0.5, "video_truncated"),
    (".mp4", 0.5, "video_unreadable"),  # an MP4 cut anywhere loses its index (moov at the end)
])
def test_a_video_cut_with_truncate_is_refused(tmp_path, suffix, fraction, reason):
    path = _truncate(_video(tmp_path / f"clip{suffix}"), fraction)
    for call in (InputRules().probe_video, lambda video: InputRules().read_video(video)):
        failure = _failure(call, path)
        assert failure.reason == reason and str(failure).startswith(str(path)), str(failure)
    if reason == "video_truncated":
        assert "of the 40 the container lists decode" in str(failure)


def test_a_whole_video_and_one_cut_within_its_last_frame_pass(tmp_path):
    whole = _video(tmp_path / "whole.avi")
    info = InputRules().probe_video(whole)
    assert (info.frame_count, info.fps, info.width, info.height) == (40, 10.0, WIDTH, HEIGHT)
    frames, read = InputRules().read_video(whole)
    assert frames.shape == (40, HEIGHT, WIDTH, 3) and read.frame_count == 40
    shutil.copy(whole, tmp_path / "cut.avi")
    assert InputRules().probe_video(_truncate(tmp_path / "cut.avi", 0.99)).frame_count >= 40 - count_tolerance(40)


def test_short_missing_and_garbage_videos(tmp_path):
    assert _failure(InputRules().probe_video, _video(tmp_path / "one.avi", frames=1)).reason == "too_short"
    assert InputRules(min_frames=1).probe_video(tmp_path / "one.avi").frame_count == 1
    assert InputRules().probe_video(_video(tmp_path / "five.avi", frames=5)).frame_count == 5
    assert _failure(InputRules().probe_video, tmp_path / "missing.avi").reason == "video_missing"
    (tmp_path / "garbage.avi").write_bytes(b"not a video" * 100)
    assert _failure(InputRules().probe_video, tmp_path / "garbage.avi").reason == "video_unreadable"


# --------------------------------------------------------------------------- keypoints
def _person(frames=4):
    """Keypoints of one person well inside a 64 x 48 frame."""
    body = np.zeros((frames, 25, 3))
    body[:, :8] = [32.0, 20.0, 0.9]
    hand = np.zeros((frames, 21, 3))
    hand[:, :, :] = [20.0, 20.0, 1.0]
    return {"body": body, "hand_left": hand, "hand_right": np.zeros((frames, 21, 3))}


def test_keypoints_at_the_limits_pass_and_just_beyond_fail():
    person = _person()
    person["body"][2, 3, :2] = [-0.5 * WIDTH, 1.5 * HEIGHT]  # exactly on the margin's corner
    check_keypoints(person, "a.avi", WIDTH, HEIGHT)
    person["body"][2, 3, 0] = -0.5 * WIDTH - 0.01
    failure = _failure(check_keypoints, person, "a.avi", WIDTH, HEIGHT, source="a_pose/")
    assert failure.reason == "pose_coordinates"
    assert str(failure).startswith("a.avi: frame 2, body keypoint 3 of the pose a_pose/ at (-32.01, 72) lies outside")
    person["body"][2, 3] = [1e6, 1e6, 0.0]  # a missing keypoint (confidence 0) is not looked at
    check_keypoints(person, "a.avi", WIDTH, HEIGHT)
    check_keypoints(person, "a.avi", 0, 0)  # frame size unknown: coordinates not checked


def test_scaled_and_negated_coordinates_fail():
    scaled = _person()
    scaled["hand_left"][..., :2] *= 1e30
    failure = _failure(check_keypoints, scaled, "a.avi", WIDTH, HEIGHT)
    assert failure.reason == "pose_coordinates" and "frame 0, hand_left keypoint 0" in str(failure)
    negated = _person()
    for value in negated.values():
        value[..., :2] *= -1  # inside the margin (>= -0.5 W) but none inside the frame
    failure = _failure(check_keypoints, negated, "a.avi", WIDTH, HEIGHT)
    assert failure.reason == "pose_coordinates" and "only 0 of 116 found keypoints" in str(failure)
    half = _person()  # 32 body and 84 left-hand keypoints found
    half["hand_left"][:, :14, 0] = -1.0  # 56 of 116 outside the frame (within the margin), 60 inside
    check_keypoints(half, "a.avi", WIDTH, HEIGHT)
    half["hand_left"][:, 14, 0] = -1.0  # 60 outside, 56 inside: fewer than half
    failure = _failure(check_keypoints, half, "a.avi", WIDTH, HEIGHT)
    assert failure.reason == "pose_coordinates" and "only 56 of 116 found keypoints" in str(failure)
    assert "the first outside: frame 0, hand_left keypoint 0 at (-1, 20)" in str(failure)


@pytest.mark.parametrize("value", [1e9, 1.0001, -0.1, float("nan")])
def test_a_confidence_outside_zero_one_fails(value):
    person = _person()
    person["hand_left"][3, 7, 2] = value
    failure = _failure(check_keypoints, person, "a.avi", WIDTH, HEIGHT)
    assert failure.reason == "pose_confidence"
    assert str(failure).startswith("a.avi: frame 3, hand_left keypoint 7 has confidence")


def test_nobody_in_any_frame_is_no_person_unless_kept():
    empty = {name: np.zeros_like(value) for name, value in _person(6).items()}
    failure = _failure(check_keypoints, empty, "a.avi", WIDTH, HEIGHT)
    assert failure.reason == "no_person" and str(failure).startswith("a.avi: no person found in any of 6 frames")
    check_keypoints(empty, "a.avi", WIDTH, HEIGHT, keep_empty=True)
    frames = [{name: value[index] for name, value in empty.items()} for index in range(6)]
    assert InputRules(keep_empty=True).check_keypoint_frames(frames, "a.avi", WIDTH, HEIGHT) == frames
    assert _failure(InputRules().check_keypoint_frames, frames, "a.avi", WIDTH, HEIGHT).reason == "no_person"


def _openpose_folder(folder, person):
    folder.mkdir()
    for frame in range(5):
        people = [] if person is None else [person]
        (folder / f"clip_{frame:012d}_keypoints.json").write_text(json.dumps({"version": 1.3, "people": people}))
    return folder


@pytest.mark.parametrize("person", [
    None,  # "people": []
    {"hand_left_keypoints_2d": [], "hand_right_keypoints_2d": []},  # no pose_keypoints_2d
    {"pose_keypoints_2d": None, "hand_left_keypoints_2d": None, "hand_right_keypoints_2d": None},
    {"pose_keypoints_2d": [0.0] * 75},  # every keypoint 0, 0, 0
], ids=["people-empty", "pose-keypoints-missing", "keypoints-null", "all-zero"])
def test_openpose_json_without_a_person_is_no_person(tmp_path, person):
    from stadnet_keras.pose.formats import read_pose

    sequence = read_pose(_openpose_folder(tmp_path / "pose", person), fps=10, width=WIDTH, height=HEIGHT)
    assert len(sequence) == 5 and not has_person(sequence)
    failure = _failure(InputRules().check_pose, sequence, "clip.avi", WIDTH, HEIGHT)
    assert failure.reason == "no_person" and f"of the pose {tmp_path / 'pose'}" in str(failure)
    assert InputRules(keep_empty=True).check_pose(sequence, "clip.avi", WIDTH, HEIGHT) is sequence
