"""MediaPipe Holistic landmark JSON -> PoseSequence (stadnet_keras.pose.landmarks_json), hand-worked values.

The file written from a real MediaPipe run, compared with the backend, is tested in
``tests/pose/test_formats.py``.
"""

import json

import numpy as np
import pytest

from stadnet_keras.pose.keypoints import L_SHOULDER, L_WRIST, NECK, NOSE, R_SHOULDER, R_WRIST
from stadnet_keras.pose.landmarks_json import FORMAT_NAME, read_mediapipe_json

WIDTH, HEIGHT = 200, 100


def pose_landmarks(visibility=True):
    points = [{"x": 0.5, "y": 0.5, "z": -0.1, "visibility": 0.0} for _ in range(33)]
    points[0] = {"x": 0.5, "y": 0.2, "z": -0.3, "visibility": 0.95}  # nose
    points[11] = {"x": 0.6, "y": 0.5, "z": -0.2, "visibility": 0.9}  # left shoulder
    points[12] = {"x": 0.4, "y": 0.5, "z": -0.2, "visibility": 0.8}  # right shoulder
    points[15] = {"x": 0.7, "y": 0.9, "z": -0.2, "visibility": 0.1}  # left wrist, barely visible
    points[16] = {"x": 1.2, "y": 0.9, "z": -0.2, "visibility": 0.9}  # right wrist, outside the frame
    points[19] = {"x": 0.72, "y": 0.95, "z": -0.2, "visibility": 0.7}  # left index knuckle
    if not visibility:
        for point in points:
            point.pop("visibility")
    return points


def hand(x0):
    return [{"x": x0 + 0.01 * index, "y": 0.8, "z": 0.0} for index in range(21)]


def test_hand_worked_values(tmp_path):
    path = tmp_path / "clip.landmarks.json"
    frames = [
        {"frame": 0, "pose_landmarks": {"landmark": pose_landmarks()}, "left_hand_landmarks": {"landmark": hand(0.7)},
         "right_hand_landmarks": None, "face_landmarks": None},
        {"frame": 1, "pose_landmarks": pose_landmarks(visibility=False)},  # MediaPipe Tasks style: a bare list
        {"frame": 2},
    ]
    path.write_text(json.dumps({"format": FORMAT_NAME, "width": WIDTH, "height": HEIGHT, "fps": 12.5, "frames": frames}))
    sequence = read_mediapipe_json(path)
    assert len(sequence) == 3 and sequence.fps == 12.5 and sequence.frame_size == (WIDTH, HEIGHT)
    body = sequence.body[0]
    np.testing.assert_allclose(body[NOSE], (100, 20, 0.95), rtol=1e-6)
    np.testing.assert_allclose(body[L_SHOULDER], (120, 50, 0.9), rtol=1e-6)
    np.testing.assert_allclose(body[R_SHOULDER], (80, 50, 0.8), rtol=1e-6)
    np.testing.assert_allclose(body[NECK], (100, 50, 0.8), rtol=1e-6)
    assert np.all(body[L_WRIST] == 0) and np.all(body[R_WRIST] == 0)  # visibility 0.1 < 0.3; x = 240 > 200
    np.testing.assert_allclose(sequence.hand_left[0, :, 0], 200 * (0.7 + 0.01 * np.arange(21)), rtol=1e-5)
    np.testing.assert_allclose(sequence.hand_left[0, :, 1:], [[80, 1.0]] * 21, rtol=1e-6)
    assert np.all(sequence.hand_right[0] == 0)
    np.testing.assert_allclose(sequence.pose_hand_left[0, 2], (144, 95, 0.7), rtol=1e-5)  # index knuckle
    assert np.all(sequence.pose_hand_left[0, 0] == 0)  # its wrist, barely visible
    # no visibility in the file: every landmark inside the frame counts as seen
    assert sequence.body[1, L_WRIST, 2] == 1.0 and sequence.body[1, NECK, 2] == 1.0
    assert np.all(sequence.body[2] == 0)
    # a caller's frame size wins (the landmarks are normalised)
    assert read_mediapipe_json(path, width=400, height=200).body[0, NECK, 0] == 200


def test_a_bare_list_of_frames_needs_the_frame_size(tmp_path):
    path = tmp_path / "frames.json"
    path.write_text(json.dumps([{"pose_landmarks": pose_landmarks()}]))
    with pytest.raises(ValueError, match="frame size is needed"):
        read_mediapipe_json(path)
    assert read_mediapipe_json(path, fps=10, width=WIDTH, height=HEIGHT).body[0, NECK, 2] == pytest.approx(0.8)


@pytest.mark.parametrize(
    "frame, message",
    [
        ({"pose_landmarks": {"landmark": pose_landmarks()[:20]}}, "frame 0 pose_landmarks: expected 33 landmarks"),
        ({"left_hand_landmarks": [{"x": "a", "y": 1}] * 21}, "numeric `x` and `y`"),
        ({"pose_landmarks": [pose_landmarks(), pose_landmarks()]}, "one person per frame"),
    ],
)
def test_bad_frames_name_the_file_and_frame(tmp_path, frame, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"width": WIDTH, "height": HEIGHT, "frames": [frame]}))
    with pytest.raises(ValueError, match="Received") as error:
        read_mediapipe_json(path)
    assert str(path) in str(error.value) and message in str(error.value)
