"""The padded-gap cap: gaps in an OpenPose folder's frame numbering become empty frames, but
only up to ``max(100, 10 x the number of files)`` missing frames per gap. One stray file numbered
2,000,000 in a 12-frame folder used to cost ~19 s and ~5 GB (2,000,000 padded frames); it is now
refused at once with one line naming the stray file, the gap and the cap."""

from __future__ import annotations

import json
import time
import tracemalloc

import numpy as np
import pytest

from stadnet_keras.pose.openpose import check_frame_gaps, gap_cap, list_openpose_frames, read_openpose_dir

BODY = [10.0, 20.0, 0.9] * 25


def _folder(root, frames, name="clip"):
    root.mkdir(parents=True, exist_ok=True)
    for frame in frames:
        body = list(BODY)
        body[0] = float(frame % 1000)  # the nose's x tells which file a frame came from
        document = {"version": 1.3, "people": [{"pose_keypoints_2d": body}]}
        (root / f"{name}_{frame:012d}_keypoints.json").write_text(json.dumps(document))
    return root


def test_one_stray_file_far_away_is_refused_quickly_and_without_memory(tmp_path):
    folder = _folder(tmp_path / "clip", list(range(12)) + [2_000_000])
    tracemalloc.start()
    started = time.perf_counter()
    try:
        with pytest.raises(ValueError) as error:
            read_openpose_dir(folder, fps=10, width=64, height=64)
        elapsed = time.perf_counter() - started
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(f"{folder / 'clip_000002000000_keypoints.json'}: a stray frame?")
    assert "from 11 (clip_000000000011_keypoints.json) to 2000000" in message
    assert "a gap of 1999988 missing frames, more than the 130 padded" in message  # 13 files: max(100, 130)
    assert message.endswith("Received: 12 frames up to frame 11, 1 from frame 2000000")
    assert elapsed < 1.0 and peak < 5_000_000  # before: ~19 s and ~5 GB


def test_the_stray_file_named_is_the_one_on_the_smaller_side_of_the_gap(tmp_path):
    folder = _folder(tmp_path / "clip", [0] + list(range(500_000, 500_012)))
    with pytest.raises(ValueError, match=r"clip_000000000000_keypoints\.json: a stray frame\? .* Received: 1 frames up to "
                                         r"frame 0, 12 from frame 500000$"):
        read_openpose_dir(folder, start_at_zero=False)


def test_a_late_first_file_is_a_leading_gap_with_start_at_zero(tmp_path):
    folder = _folder(tmp_path / "clip", range(1000, 1012))
    with pytest.raises(ValueError, match=r"clip_000000001000_keypoints\.json: the first file is frame 1000, so 1000 empty "
                                         r"frames would be padded before it, more than the 120 allowed"):
        read_openpose_dir(folder)
    sequence = read_openpose_dir(folder, start_at_zero=False)  # not padded: only the files' frames
    assert len(sequence) == 12 and np.array_equal(sequence.body[:, 0, 0], np.arange(1000, 1012) % 1000)


def test_gaps_up_to_the_cap_are_padded_with_empty_frames_and_one_more_is_refused(tmp_path):
    # 12 files -> cap max(100, 120) = 120 missing frames per gap
    assert gap_cap(12) == 120 and gap_cap(3) == 100
    padded = _folder(tmp_path / "padded", list(range(6)) + list(range(126, 132)))  # a gap of 120 (frames 6..125)
    sequence = read_openpose_dir(padded, fps=10)
    assert len(sequence) == 132
    present = sequence.body[:, 1, 2] > 0
    assert np.array_equal(np.flatnonzero(present), np.r_[0:6, 126:132])
    assert np.array_equal(sequence.body[present, 0, 0], np.r_[0:6, 126:132].astype(np.float32))
    refused = _folder(tmp_path / "refused", list(range(6)) + list(range(127, 133)))  # a gap of 121
    with pytest.raises(ValueError, match=r"a gap of 121 missing frames, more than the 120 padded"):
        read_openpose_dir(refused)
    assert len(read_openpose_dir(refused, max_gap=121)) == 133  # the caller may allow more (e.g. the video's length)


def test_check_frame_gaps_on_a_listing(tmp_path):
    folder = _folder(tmp_path / "clip", [0, 1, 2, 400])
    listed = list_openpose_frames(folder)
    check_frame_gaps(listed, max_gap=397)  # gap 397: exactly the cap
    with pytest.raises(ValueError, match=r"clip_000000000400_keypoints\.json: .* more than the 396 padded .* \(max_gap\)"):
        check_frame_gaps(listed, max_gap=396)
    with pytest.raises(ValueError, match=r"more than the 100 padded .* \(max\(100, 10 x the 4 frames found\)\)"):
        check_frame_gaps(listed)


def test_stream_refuses_a_pose_folder_with_a_stray_file_in_one_line(tmp_path, capsys):
    import cv2

    from stadnet_keras.cli import main

    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 32))
    for _ in range(3):
        writer.write(np.zeros((32, 32, 3), np.uint8))
    writer.release()
    folder = _folder(tmp_path / "pose", list(range(12)) + [2_000_000])
    started = time.perf_counter()
    assert main(["stream", "--source", str(video), "--run", str(tmp_path / "run"), "--pose-dir", str(folder)]) == 2
    assert time.perf_counter() - started < 5.0
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith(f"stadnet stream: error: {folder / 'clip_000002000000_keypoints.json'}: a stray frame?")
    assert "Received: 12 frames up to frame 11, 1 from frame 2000000" in error


def test_mmpose_frame_ids_get_the_same_cap(tmp_path):
    from stadnet_keras.pose.wholebody import read_mmpose_people

    path = tmp_path / "clip.json"
    path.write_text(json.dumps([{"frame_id": frame, "instances": []} for frame in list(range(12)) + [2_000_000]]))
    with pytest.raises(ValueError, match=r"clip\.json: frame_id 2000000: a stray frame\? .* a gap of 1999988 missing "
                                         r"frames, more than the 130 padded"):
        read_mmpose_people(path)
    path.write_text(json.dumps([{"frame_id": frame, "instances": []} for frame in (0, 1, 50)]))
    assert len(read_mmpose_people(path)) == 51  # a gap within the cap is padded as before
