"""Reader selection (stadnet_keras.pose.formats), conversion to OpenPose JSON, and the two
MediaPipe-made formats on a real clip.

On 20 frames of a real IsoGD clip, the MediaPipe backend's own sequence is the reference
for (1) the landmark JSON our writer saves from the backend's raw Holistic results and
(2) the ``.pose`` file that the ``pose-format`` package writes with its own Holistic run
(``pose_format.utils.holistic.load_holistic``, same MediaPipe 0.10.21 and settings). Both
must read back equal to the reference: MediaPipe on CPU is deterministic for the same
frames, JSON keeps the float32 values exactly, and ``.pose`` stores float32 pixels, so
the bound is float32 rounding of ``x * width`` (1e-3 px).
"""

import io
import json

import numpy as np
import pytest

from stadnet_keras.pose.formats import convert_to_openpose, detect_pose_format, find_pose_inputs, read_pose
from stadnet_keras.pose.keypoints import KEYPOINT_FIELDS
from stadnet_keras.pose.openpose import read_openpose_dir, write_openpose_dir
from tests.pose.test_wholebody import HEIGHT, WIDTH, instance, person_keypoints

FIELDS = ("body", "hand_left", "hand_right")


@pytest.fixture
def inputs(tmp_path):
    """One video's pose in each JSON format: an OpenPose folder, an MMPose file, a landmark file."""
    mmpose = tmp_path / "in" / "mm" / "clip_a.json"
    mmpose.parent.mkdir(parents=True)
    mmpose.write_text(json.dumps([{"frame_id": t, "instances": [instance(*person_keypoints(shift_x=2.0 * t, seed=t))]}
                                  for t in range(3)]))
    sequence = read_pose(mmpose, format="mmpose", fps=25, width=WIDTH, height=HEIGHT)
    openpose = tmp_path / "in" / "op" / "clip_b"
    write_openpose_dir(sequence, openpose, "clip_b")
    landmarks = tmp_path / "in" / "clip_c.json"
    pose = [{"x": 0.5, "y": 0.5, "visibility": 0.0} for _ in range(33)]
    pose[11], pose[12] = {"x": 0.6, "y": 0.4, "visibility": 0.9}, {"x": 0.4, "y": 0.4, "visibility": 0.9}
    landmarks.write_text(json.dumps({"width": WIDTH, "height": HEIGHT, "fps": 25, "frames": [{"pose_landmarks": pose}] * 2}))
    return {"mmpose": mmpose, "openpose": openpose, "mediapipe-json": landmarks, "sequence": sequence}


def test_detection_and_dispatch(inputs):
    for name in ("mmpose", "openpose", "mediapipe-json"):
        assert detect_pose_format(inputs[name]) == name
        sequence = read_pose(inputs[name], fps=25, width=WIDTH, height=HEIGHT)
        assert sequence.frame_size == (WIDTH, HEIGHT) and sequence.fps == 25
    np.testing.assert_array_equal(read_pose(inputs["openpose"], width=WIDTH, height=HEIGHT).body, inputs["sequence"].body)
    with pytest.raises(ValueError, match="unknown pose format; expected one of auto, openpose"):
        read_pose(inputs["mmpose"], format="coco")
    single_frame = next(inputs["openpose"].glob("*_keypoints.json"))
    with pytest.raises(ValueError, match="give the folder that holds all frames"):
        detect_pose_format(single_frame)


def test_convert_to_openpose_writes_readable_folders_and_resumes(tmp_path, inputs):
    source = tmp_path / "in"
    found = find_pose_inputs(source)
    assert [(str(relative), name) for _, relative, name in found] == [
        ("clip_c", "mediapipe-json"), ("mm/clip_a", "mmpose"), ("op/clip_b", "openpose")]
    broken = source / "broken.json"
    broken.write_text("{not json")
    out = tmp_path / "out"
    result = convert_to_openpose(source, out, width=WIDTH, height=HEIGHT)
    assert (result.done, result.skipped, len(result.failures)) == (3, 0, 1)
    assert "broken.json" in result.failures[0]["video"] and "not a readable JSON file" in result.failures[0]["message"]
    assert result.failures[0]["reason"] == "pose_invalid"
    assert "broken.json" in (out / "failures.csv").read_text()
    for relative, name in (("mm/clip_a", "mmpose"), ("clip_c", "mediapipe-json")):
        written = read_openpose_dir(out / relative, fps=25, width=WIDTH, height=HEIGHT)
        original = read_pose(inputs[name], fps=25, width=WIDTH, height=HEIGHT)
        for field in FIELDS:
            np.testing.assert_array_equal(getattr(written, field), getattr(original, field))
        marker = json.loads((out / relative / "extract_pose.done.json").read_text())
        assert marker["source_format"] == name and marker["frames"] == len(original)
    broken.unlink()
    again = convert_to_openpose(source, out, width=WIDTH, height=HEIGHT)
    assert (again.done, again.skipped, again.failures) == (0, 3, [])


def test_extract_pose_from_another_format_on_the_command_line(tmp_path, inputs):
    from stadnet_keras.cli import main

    out = tmp_path / "converted"
    assert main(["extract-pose", str(inputs["mmpose"]), "--from", "mmpose", "--out", str(out)]) == 0
    written = read_openpose_dir(out / "clip_a", fps=25, width=WIDTH, height=HEIGHT)
    np.testing.assert_array_equal(written.body, read_pose(inputs["mmpose"], format="mmpose").body)
    assert main(["extract-pose", str(tmp_path / "nothing"), "--from", "auto", "--out", str(out)]) == 2


def test_the_recognizer_reads_any_format_at_the_video_size(tmp_path, inputs):
    from types import SimpleNamespace

    from stadnet_keras.inference.offline import Recognizer
    from stadnet_keras.video import write_video

    video = write_video(tmp_path / "clip.avi", np.zeros((3, HEIGHT, WIDTH, 3), np.uint8), fps=25)
    recognizer = SimpleNamespace(person=None)  # Recognizer.pose reads only the person rule from self
    for name in ("mmpose", "openpose", "mediapipe-json"):
        sequence = Recognizer.pose(recognizer, video, pose_dir=inputs[name], pose_format=name)
        assert sequence.frame_size == (WIDTH, HEIGHT) and sequence.fps == pytest.approx(25)
    stem = inputs["mmpose"].with_suffix("")  # <pose root>/<video stem> finds <stem>.json
    assert len(Recognizer.pose(recognizer, video, pose_dir=stem)) == 3


# --------------------------------------------------------------------------- real MediaPipe
@pytest.fixture(scope="module")
def holistic_run(tmp_path_factory):
    pytest.importorskip("mediapipe", reason="the `mediapipe` extra is not installed")
    from tests.conftest import shared_data_path
    from stadnet_keras.pose.backends import get_backend
    from stadnet_keras.pose.landmarks_json import record_mediapipe_json

    clip = shared_data_path("isogd_sample", "train", "001", "M_00003.avi")
    folder = tmp_path_factory.mktemp("holistic")
    # person=None: Holistic on the whole frame, as pose-format runs it and as the JSON stores it
    with get_backend("mediapipe", person=None) as extractor:  # closed at the end: an open graph can hang the exit
        reference = extractor.extract_video(clip, max_frames=20)
        landmarks = record_mediapipe_json(clip, folder / "M_00003.json", backend=extractor.backend, max_frames=20)
    return clip, reference, landmarks, folder


def assert_same_sequence(sequence, reference, atol):
    assert len(sequence) == len(reference) and sequence.frame_size == reference.frame_size
    for name, _ in KEYPOINT_FIELDS:
        np.testing.assert_allclose(getattr(sequence, name), getattr(reference, name), atol=atol, rtol=0, err_msg=name)


@pytest.mark.mediapipe
def test_landmark_json_from_a_real_backend_run_reads_as_the_backend(holistic_run):
    _, reference, landmarks, _ = holistic_run
    document = json.loads(landmarks.read_text())
    assert document["mediapipe"] == "0.10.21" and len(document["frames"]) == 20
    assert len(document["frames"][5]["pose_landmarks"]["landmark"]) == 33  # protobuf's JSON of NormalizedLandmarkList
    assert (reference.body[..., 2] > 0).sum() > 100 and (reference.hand_left[..., 2] > 0).sum() > 0
    sequence = read_pose(landmarks)
    assert sequence.fps == pytest.approx(reference.fps)
    assert_same_sequence(sequence, reference, atol=0.0)


@pytest.mark.mediapipe
def test_pose_file_written_by_pose_format_holistic_reads_as_the_backend(holistic_run):
    pytest.importorskip("pose_format", reason="the `formats` extra (pose-format) is not installed")
    import mediapipe
    from pose_format.utils.holistic import load_holistic

    from stadnet_keras.pose.poseformat import MEDIAPIPE_POSE_NAMES
    from stadnet_keras.video import read_video

    assert tuple(mediapipe.solutions.holistic.PoseLandmark._member_names_) == MEDIAPIPE_POSE_NAMES
    clip, reference, _, folder = holistic_run
    frames, info = read_video(clip, max_frames=20)
    pose = load_holistic(list(frames), fps=info.fps, width=info.width, height=info.height, reuse=False)
    buffer = io.BytesIO()
    pose.write(buffer)
    path = folder / "M_00003.pose"
    path.write_bytes(buffer.getvalue())
    assert detect_pose_format(path) == "pose-format"
    sequence = read_pose(path, width=info.width, height=info.height)
    assert sequence.fps == pytest.approx(reference.fps, rel=1e-6)  # stored as float32
    assert_same_sequence(sequence, reference, atol=1e-3)
