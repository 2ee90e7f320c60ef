"""COCO-WholeBody predictions as MMPose writes them -> PoseSequence (stadnet_keras.pose.wholebody).

The sample is written here in the three layouts MMPose 1.x saves (``MMPoseInferencer``
with ``pred_out_dir`` on a video and on images, and ``demo/topdown_demo_with_mmdet.py
--save-predictions``), instance fields exactly as ``mmpose.structures.split_instances``
makes them (``keypoints`` as ``[x, y]`` pairs, ``keypoint_scores``, ``bbox`` as a
one-element list of boxes, ``bbox_score``). Expected values are worked out by hand from
the table in the module docstring.
"""

import json

import numpy as np
import pytest

from stadnet_keras.pose.keypoints import L_SHOULDER, L_WRIST, NECK, NOSE, R_SHOULDER, R_WRIST
from stadnet_keras.pose.wholebody import read_mmpose, wholebody_to_openpose

WIDTH, HEIGHT = 640, 480


def person_keypoints(shift_x=0.0, scale=1.0, seed=0):
    """A seated person facing the camera: 133 ``[x, y]`` and scores (MMPose reports every point)."""
    rng = np.random.default_rng(seed)
    points = np.zeros((133, 2), np.float64)
    scores = rng.uniform(0.55, 0.98, 133)
    body = {0: (320, 120), 1: (335, 105), 2: (305, 105), 3: (350, 115), 4: (290, 115), 5: (400, 200), 6: (240, 200),
            7: (430, 290), 8: (210, 290), 9: (420, 370), 10: (220, 360), 11: (370, 400), 12: (270, 400),
            13: (375, 470), 14: (265, 470), 15: (380, 540), 16: (260, 540)}
    for index, (x, y) in body.items():
        points[index] = (x, y)
    points[17:23] = [(390, 560), (370, 560), (380, 545), (250, 560), (270, 560), (260, 545)]  # feet, below the frame
    points[23:91] = np.column_stack([np.linspace(290, 350, 68), np.full(68, 130.0)])  # face
    points[91:112] = np.column_stack([np.linspace(410, 440, 21), np.linspace(380, 430, 21)])  # left hand
    points[112:133] = np.column_stack([np.linspace(200, 230, 21), np.linspace(370, 420, 21)])  # right hand
    scores[9] = 0.21  # left wrist below MMPose's kpt_thr 0.3 -> missing
    scores[6] = 0.8
    scores[5] = 0.9
    scores[0] = 1.07  # SimCC scores can exceed 1 -> clipped
    points = (points - (320, 0)) * scale + (320 + shift_x, 0)
    return points, scores


def instance(points, scores):
    x1, y1 = points.min(axis=0)
    x2, y2 = points.max(axis=0)
    return {"keypoints": points.tolist(), "keypoint_scores": scores.tolist(), "bbox": [[x1, y1, x2, y2]], "bbox_score": 0.97}


@pytest.fixture
def frames():
    """Frame 0: one person; frame 1: that person moved 6 px plus a small far person; frame 2: nobody."""
    main = person_keypoints()
    moved = person_keypoints(shift_x=6.0, seed=1)
    far = person_keypoints(shift_x=250.0, scale=0.4, seed=2)
    return [[instance(*main)], [instance(*far), instance(*moved)], []], (main, moved)


def write_layouts(tmp_path, frames):
    """The same predictions in MMPose's three layouts; returns their paths."""
    video = tmp_path / "inferencer" / "clip.json"
    video.parent.mkdir()
    video.write_text(json.dumps([{"frame_id": t, "instances": people} for t, people in enumerate(frames)], indent=2))
    demo = tmp_path / "demo" / "results_clip.json"
    demo.parent.mkdir()
    meta = {"dataset_name": "coco_wholebody", "num_keypoints": 133}
    demo.write_text(json.dumps({"meta_info": meta, "instance_info": [
        {"frame_id": t + 1, "instances": people} for t, people in enumerate(frames)]}, indent="\t"))
    images = tmp_path / "images"
    images.mkdir()
    for t, people in enumerate(frames):
        (images / f"frame_{t + 1:06d}.json").write_text(json.dumps(people, indent=2))
    return video, demo, images


def test_hand_worked_values_and_tracking(tmp_path, frames):
    people, (main, moved) = frames
    video, _, _ = write_layouts(tmp_path, people)
    sequence = read_mmpose(video, fps=25, width=WIDTH, height=HEIGHT)
    assert len(sequence) == 3 and sequence.fps == 25 and sequence.frame_size == (WIDTH, HEIGHT)
    body = sequence.body[0]
    np.testing.assert_allclose(body[NOSE], (320, 120, 1.0))  # score 1.07 clipped
    np.testing.assert_allclose(body[L_SHOULDER], (400, 200, 0.9), rtol=1e-6)
    np.testing.assert_allclose(body[R_SHOULDER], (240, 200, 0.8), rtol=1e-6)
    np.testing.assert_allclose(body[NECK], (320, 200, 0.8), rtol=1e-6)  # midpoint, lower score
    assert np.all(body[L_WRIST] == 0)  # score 0.21 < 0.3
    np.testing.assert_allclose(body[R_WRIST, :2], main[0][10])
    np.testing.assert_allclose(body[16, :2], main[0][1])  # left_eye -> LEye
    np.testing.assert_allclose(body[15, :2], main[0][2])  # right_eye -> REye
    np.testing.assert_allclose(body[12, :2], main[0][11])  # left_hip -> LHip
    np.testing.assert_allclose(body[8, :2], (320, 400))  # MidHip
    assert np.all(body[[11, 14, 19, 20, 21, 22, 23, 24]] == 0)  # ankles, feet: y > 480, outside the frame
    np.testing.assert_allclose(sequence.hand_left[0, :, :2], main[0][91:112], rtol=1e-6)
    np.testing.assert_allclose(sequence.hand_right[0, :, :2], main[0][112:133], rtol=1e-6)
    np.testing.assert_allclose(sequence.hand_left[0, :, 2], main[1][91:112], rtol=1e-6)
    # frame 1: the person who moved 6 px is followed, not the small far one listed first
    np.testing.assert_allclose(sequence.body[1, NOSE, :2], moved[0][0], rtol=1e-6)
    assert np.all(sequence.body[2] == 0) and np.all(sequence.hand_left[2] == 0)
    # without a frame size, nothing is dropped for lying outside
    unsized = read_mmpose(video)
    assert np.all(unsized.body[0, 11, 2] > 0)


def test_the_three_layouts_read_the_same(tmp_path, frames):
    video, demo, images = write_layouts(tmp_path, frames[0])
    reference = read_mmpose(video, fps=25, width=WIDTH, height=HEIGHT)
    for path in (demo, images):
        other = read_mmpose(path, fps=25, width=WIDTH, height=HEIGHT)
        for name in ("body", "hand_left", "hand_right"):
            np.testing.assert_array_equal(getattr(other, name), getattr(reference, name))


def test_gaps_in_frame_ids_are_empty_frames_and_coco17_has_no_hands(tmp_path):
    points, scores = person_keypoints()
    path = tmp_path / "gap.json"
    path.write_text(json.dumps([{"frame_id": 3, "instances": [instance(points[:17], scores[:17])]},
                                {"frame_id": 5, "instances": [instance(points[:17], scores[:17])]}]))
    sequence = read_mmpose(path, width=WIDTH, height=HEIGHT)
    assert len(sequence) == 3  # frames 3, 4, 5 -> 0, 1, 2
    assert np.all(sequence.body[1] == 0) and sequence.body[2, NECK, 2] > 0
    assert np.all(sequence.hand_left == 0) and np.all(sequence.hand_right == 0)


def test_mmpose0_keypoints_with_scores_inline():
    points, scores = person_keypoints()
    inline = np.column_stack([points, scores])
    person = wholebody_to_openpose(inline, WIDTH, HEIGHT)
    np.testing.assert_allclose(person["body"][NECK], (320, 200, 0.8), rtol=1e-6)


@pytest.mark.parametrize(
    "document, message",
    [
        ([{"frame_id": 0, "instances": [{"keypoints": [[1, 2]] * 50, "keypoint_scores": [1] * 50}]}], "frame_id 0, instance 0"),
        ([{"frame_id": 0, "instances": [{"keypoints": [[1, 2]] * 133}]}], "need `keypoint_scores`"),
        ({"predictions": []}, "instance_info"),
    ],
)
def test_bad_input_names_the_file_and_frame(tmp_path, document, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match="Received") as error:
        read_mmpose(path)
    assert str(path) in str(error.value) and message in str(error.value)
