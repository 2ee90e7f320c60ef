"""``.pose`` files written by the ``pose-format`` package itself -> PoseSequence (stadnet_keras.pose.poseformat).

- OpenPose layout: real OpenPose output with hands (``../shared/data/psl_openpose``) turned
  into a ``.pose`` file by ``pose_format.utils.openpose.load_openpose`` must read back as
  our own OpenPose reader reads the JSON folder (float32 values, so exactly);
- COCO-WholeBody layout: the MMPose sample of ``test_wholebody.py`` written with
  ``pose_format.utils.cocowholebody133_header`` must read as ``read_mmpose`` reads it;
- the holistic layout, written by ``pose_format.utils.holistic`` from a real MediaPipe run,
  is in ``tests/pose/test_formats.py``.
"""

import io
import json

import numpy as np
import pytest

from stadnet_keras.pose.openpose import read_openpose_dir
from stadnet_keras.pose.poseformat import read_pose_file
from stadnet_keras.pose.wholebody import read_mmpose
from tests.pose.test_wholebody import HEIGHT, WIDTH, instance, person_keypoints

pose_format = pytest.importorskip("pose_format", reason="the `formats` extra (pose-format) is not installed")

FIELDS = ("body", "hand_left", "hand_right")


def write_pose(pose, path):
    buffer = io.BytesIO()
    pose.write(buffer)
    path.write_bytes(buffer.getvalue())
    return path


def test_openpose_layout_from_real_openpose_output(tmp_path):
    from tests.conftest import shared_data_path
    from pose_format.utils.openpose import load_openpose

    folder = next(shared_data_path("psl_openpose", "words_dataset", "word_07").iterdir())
    frames = {}
    for file in sorted(folder.glob("*_keypoints.json")):
        document = json.loads(file.read_text())
        for person in document["people"]:
            # pose-format fills points component by component from the flat lists: the
            # empty face list of an OpenPose run without --face would shift the hands
            # into the face slots, so it is written as 70 missing points.
            person["face_keypoints_2d"] = person.get("face_keypoints_2d") or [0.0] * 210
        frames[int(file.name.split("_")[0])] = document
    pose = load_openpose(frames, fps=30, width=1280, height=720)
    path = write_pose(pose, tmp_path / "word_07.pose")

    sequence = read_pose_file(path)
    reference = read_openpose_dir(folder, fps=30, width=1280, height=720)
    assert (sequence.fps, sequence.frame_size, len(sequence)) == (30.0, (1280, 720), len(reference))
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(sequence, name), getattr(reference, name), err_msg=name)
    assert (reference.hand_left[..., 2] > 0).sum() > 100 and (reference.hand_right[..., 2] > 0).sum() > 100


def test_wholebody_layout_reads_as_mmpose_json(tmp_path):
    from pose_format import Pose
    from pose_format.numpy.pose_body import NumPyPoseBody
    from pose_format.pose_header import PoseHeader, PoseHeaderDimensions
    from pose_format.utils.cocowholebody133_header import cocowholebody_components

    people = [person_keypoints(shift_x=3.0 * frame, seed=frame) for frame in range(4)]
    points = np.stack([p for p, _ in people])[:, None].astype(np.float32)  # (T, 1, 133, 2)
    scores = np.stack([s for _, s in people])[:, None].astype(np.float32)
    header = PoseHeader(version=0.2, dimensions=PoseHeaderDimensions(width=WIDTH, height=HEIGHT),
                        components=cocowholebody_components())
    path = write_pose(Pose(header, NumPyPoseBody(fps=25, data=points, confidence=scores)), tmp_path / "clip.pose")
    json_path = tmp_path / "clip.json"
    json_path.write_text(json.dumps([{"frame_id": t, "instances": [instance(p, s)]} for t, (p, s) in enumerate(people)]))

    sequence = read_pose_file(path)
    reference = read_mmpose(json_path, fps=25, width=WIDTH, height=HEIGHT)
    assert sequence.frame_size == (WIDTH, HEIGHT) and sequence.fps == 25
    for name in FIELDS:
        np.testing.assert_allclose(getattr(sequence, name), getattr(reference, name), atol=1e-4, err_msg=name)
    with pytest.raises(ValueError, match="pixels of 640x480 frames, the video is 320x240"):
        read_pose_file(path, width=320, height=240)


def test_unknown_layout_and_bad_file(tmp_path):
    from pose_format import Pose
    from pose_format.numpy.pose_body import NumPyPoseBody
    from pose_format.pose_header import PoseHeader, PoseHeaderComponent, PoseHeaderDimensions

    component = PoseHeaderComponent(name="SKELETON", points=["a", "b"], limbs=[(0, 1)], colors=[(0, 0, 0)], point_format="XYC")
    header = PoseHeader(version=0.2, dimensions=PoseHeaderDimensions(width=10, height=10), components=[component])
    body = NumPyPoseBody(fps=10, data=np.zeros((1, 1, 2, 2), np.float32), confidence=np.ones((1, 1, 2), np.float32))
    path = write_pose(Pose(header, body), tmp_path / "other.pose")
    with pytest.raises(ValueError, match=r"other.pose: no known body component .* Received: components \['SKELETON'\]"):
        read_pose_file(path)
    broken = tmp_path / "broken.pose"
    broken.write_bytes(b"\x00\x01")
    with pytest.raises(ValueError, match="broken.pose: not a readable .pose file"):
        read_pose_file(broken)
