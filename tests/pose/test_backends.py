"""The MediaPipe Holistic backend on real video, checked against real OpenPose output.

Bounds (measured with ``benchmarks/compare_openpose.py`` and the same windows as here;
distances in OpenPose shoulder widths, joints present in both):

- frames 0-29 of ``gebaerden.mp4`` (arms at rest): median 0.019, worst per-joint median
  0.036 (Nose); whole clip 0.024; bound 0.05 overall and 0.10 per joint;
- frames 62-91 (both hands signing): median 0.043, worst per-joint median 0.061
  (LElbow); bound 0.08 overall and 0.12 per joint.

The two detectors define some joints differently (OpenPose's learned Neck vs the
shoulder midpoint, the nose tip), which is the 2-4 % floor. The bounds leave about
twice that for CPU / XNNPACK numeric differences, and stay far below what a mapping
error costs: a left/right swap is about 1 shoulder width, y scaled by the width instead
of the height about 0.4, elbow and wrist exchanged about 0.7.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from stadnet_keras.pose.keypoints import L_SHOULDER, L_WRIST, NECK, R_SHOULDER, R_WRIST, UPPER_BODY, UPPER_BODY_NAMES
from stadnet_keras.pose.openpose import read_openpose_dir

pytestmark = pytest.mark.mediapipe

REST = slice(0, 30)
SIGNING = slice(62, 92)


def agreement(estimate, reference):
    """Per-joint and overall median distance in reference shoulder widths (joints present in both)."""
    ours, theirs = estimate.body[:, UPPER_BODY], reference.body[:, UPPER_BODY]
    width = np.linalg.norm(reference.body[:, R_SHOULDER, :2] - reference.body[:, L_SHOULDER, :2], axis=-1)
    both = (ours[..., 2] > 0) & (theirs[..., 2] > 0)
    distance = np.linalg.norm(ours[..., :2] - theirs[..., :2], axis=-1) / width[:, None]
    per_joint = {name: np.median(distance[both[:, j], j]) for j, name in enumerate(UPPER_BODY_NAMES) if both[:, j].sum() >= 5}
    return float(np.median(distance[both])), per_joint, int(both.sum())


@pytest.fixture(scope="module")
def dgs_paths():
    from tests.conftest import shared_data_path

    return shared_data_path("openpose_dgs", "gebaerden.mp4"), shared_data_path("openpose_dgs", "gebaerden")


@pytest.fixture(scope="module")
def backend():
    pytest.importorskip("mediapipe", reason="the `mediapipe` extra is not installed")
    from stadnet_keras.pose.backends import get_backend

    with get_backend("mediapipe") as instance:  # closed at the end: an open graph can hang the exit
        yield instance


@pytest.fixture(scope="module")
def openpose(dgs_paths):
    return read_openpose_dir(dgs_paths[1], fps=25, width=640, height=480)


@pytest.fixture(scope="module")
def rest(backend, dgs_paths):
    return backend.extract_video(dgs_paths[0], max_frames=REST.stop)


@pytest.fixture(scope="module")
def signing(backend, dgs_paths):
    from stadnet_keras.video import read_video

    frames, info = read_video(dgs_paths[0], max_frames=SIGNING.stop)
    return backend.extract_frames(frames[SIGNING], fps=info.fps, source="gebaerden[62:92]")


class TestAgainstOpenPose:
    def test_sequence_metadata_and_conventions(self, rest):
        assert len(rest) == 30 and rest.fps == 25.0 and rest.frame_size == (640, 480)
        assert rest.source.endswith("gebaerden.mp4")
        body = rest.body
        present = body[..., 2] > 0
        assert not body[~present].any()  # missing is exactly (0, 0, 0)
        assert (body[present, 2] <= 1).all() and (body[present, 2] >= 0.3).all()  # visibility threshold
        assert (body[present, 0] >= 0).all() and (body[present, 0] < 640).all()
        assert (body[present, 1] >= 0).all() and (body[present, 1] < 480).all()
        assert present[:, [NECK, R_SHOULDER, L_SHOULDER]].all()
        midpoint = (body[:, R_SHOULDER, :2] + body[:, L_SHOULDER, :2]) / 2
        np.testing.assert_allclose(body[:, NECK, :2], midpoint, atol=1e-4)
        np.testing.assert_array_equal(body[:, NECK, 2], np.minimum(body[:, R_SHOULDER, 2], body[:, L_SHOULDER, 2]))
        assert not present[:, [20, 23]].any()  # small toes: MediaPipe has none

    def test_upper_body_matches_openpose_at_rest(self, rest, openpose):
        median, per_joint, pairs = agreement(rest, openpose[REST])
        assert pairs >= 30 * 6
        assert median < 0.05, median
        assert set(per_joint) >= {"Neck", "Nose", "RShoulder", "RElbow", "LShoulder", "LElbow"}
        assert max(per_joint.values()) < 0.10, per_joint

    def test_upper_body_matches_openpose_while_signing(self, signing, openpose):
        median, per_joint, pairs = agreement(signing, openpose[SIGNING])
        assert pairs >= 30 * 7
        assert median < 0.08, median
        assert len(per_joint) == 8 and max(per_joint.values()) < 0.12, per_joint

    def test_left_right_convention(self, signing, openpose):
        """``hand_left`` is the person's own left hand: its wrist is at OpenPose's LWrist (7)."""
        reference = openpose[SIGNING].body
        width = np.linalg.norm(reference[:, R_SHOULDER, :2] - reference[:, L_SHOULDER, :2], axis=-1)
        for hand, same, other in (("hand_left", L_WRIST, R_WRIST), ("hand_right", R_WRIST, L_WRIST)):
            points = getattr(signing, hand)
            seen = points[:, 0, 2] > 0
            assert seen.sum() >= 15, f"{hand} detected in only {seen.sum()} of 30 signing frames"
            confidences = points[seen][..., 2]
            assert set(np.unique(confidences)) <= {0.0, 1.0} and (confidences == 1.0).mean() > 0.9  # 0 = off-frame
            wrist = points[seen, 0, :2]
            to_same = np.linalg.norm(wrist - reference[seen, same, :2], axis=-1) / width[seen]
            to_other = np.linalg.norm(wrist - reference[seen, other, :2], axis=-1) / width[seen]
            assert (to_same < to_other).all(), hand
            assert np.median(to_same) < 0.15 and np.median(to_other) > 0.4, (hand, np.median(to_same), np.median(to_other))
            # and the backend's own body wrist agrees with its hand
            own = signing.body[seen, same]
            has_own = own[:, 2] > 0
            to_own = np.linalg.norm(wrist[has_own] - own[has_own, :2], axis=-1) / width[seen][has_own]
            assert has_own.sum() >= 10 and np.median(to_own) < 0.15
        # the person's left is on the image's right for a frontal signer
        assert np.median(signing.body[:, L_WRIST, 0]) > np.median(signing.body[:, R_WRIST, 0])


class TestErrors:
    def test_missing_unreadable_and_empty_video(self, backend, tmp_path):
        import cv2

        with pytest.raises(ValueError, match="not found.*Received"):
            backend.extract_video(tmp_path / "nothing.mp4")
        corrupt = tmp_path / "corrupt.avi"
        corrupt.write_bytes(np.random.default_rng(0).bytes(4000))
        with pytest.raises(ValueError, match=r"corrupt\.avi: OpenCV cannot open"):
            backend.extract_video(corrupt)
        empty = tmp_path / "empty.avi"
        writer = cv2.VideoWriter(str(empty), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
        writer.release()  # a valid container with no frame
        with pytest.raises(ValueError, match=r"empty\.avi: expected a video with at least 1 decodable frame") as error:
            backend.extract_video(empty)
        assert "\n" not in str(error.value) and "Received: 0 frames" in str(error.value)

    def test_bad_frames(self, backend):
        with pytest.raises(ValueError, match=r"at least one frame.*Received: 0 frames"):
            backend.extract_frames([], fps=10)
        with pytest.raises(ValueError, match=r"frame 1 must be an \(H, W, 3\) uint8 RGB image"):
            backend.extract_frames([np.zeros((48, 64, 3), np.uint8), np.zeros((48, 64, 3), np.float32)], fps=10)
        with pytest.raises(ValueError, match=r"frame 1 is 32x24 but the clip started at 64x48"):
            backend.extract_frames([np.zeros((48, 64, 3), np.uint8), np.zeros((24, 32, 3), np.uint8)], fps=10)
        with pytest.raises(ValueError, match=r"\(H, W, 3\).*Received: shape \(48, 64\)"):
            backend.process_frame(np.zeros((48, 64), np.uint8))

    def test_blank_frame_gives_nobody(self, backend):
        person = backend.process_frame(np.zeros((120, 160, 3), np.uint8))
        assert set(person) == {"body", "hand_left", "hand_right", "pose_hand_left", "pose_hand_right"}
        assert person["body"].shape == (25, 3) and person["hand_left"].shape == (21, 3)
        assert not any(person[name].any() for name in person)

    def test_closed_backend_and_options(self):
        from stadnet_keras.pose.backends import PoseBackend, get_backend
        from stadnet_keras.pose.mediapipe_holistic import MediaPipeHolisticBackend
        from stadnet_keras.pose.person_lock import PersonLock

        instance = get_backend("mediapipe", visibility_threshold=0.6)
        assert isinstance(instance, PersonLock) and isinstance(instance.backend, MediaPipeHolisticBackend)
        assert isinstance(instance.backend, PoseBackend) and instance.name == "mediapipe"
        assert instance.get_config()["visibility_threshold"] == 0.6
        instance.close()
        instance.close()  # idempotent
        with pytest.raises(ValueError, match="closed"):
            instance.process_frame(np.zeros((8, 8, 3), np.uint8))
        with pytest.raises(ValueError, match="Unknown pose backend.*Received: 'openpose'"):
            get_backend("openpose")
        with pytest.raises(ValueError, match="visibility_threshold"):
            MediaPipeHolisticBackend(visibility_threshold=1.5)
        for bad in ({"person": "middle"}, {"roi_scale": 0.5}, {"max_people": 0}, {"reacquire_after": -1}):
            with pytest.raises(ValueError, match="Received"):
                get_backend("mediapipe", **bad)
        with get_backend("mediapipe", person="2") as ranked:
            assert ranked.get_config()["person"] == 2 and ranked.get_config()["roi_scale"] == 5.0

    def test_models_that_would_be_downloaded_are_refused(self):
        import mediapipe

        from stadnet_keras.pose.mediapipe_holistic import MediaPipeHolisticBackend

        if (Path(mediapipe.__file__).parent / "modules/pose_landmark/pose_landmark_heavy.tflite").exists():
            pytest.skip("the heavy pose model is installed here, so model_complexity=2 is legitimately allowed")
        with pytest.raises(ValueError, match=r"model_complexity=2 needs pose_landmark_heavy\.tflite.*never downloads"):
            MediaPipeHolisticBackend(model_complexity=2)


def test_missing_mediapipe_names_the_extra(monkeypatch):
    from stadnet_keras.pose import mediapipe_holistic

    monkeypatch.setitem(sys.modules, "mediapipe", None)  # makes `import mediapipe` fail
    with pytest.raises(ImportError, match=r"stadnet-keras\[mediapipe\]"):
        mediapipe_holistic.MediaPipeHolisticBackend()


def test_landmark_mapping_hand_worked():
    """Pure mapping, no model: indices, pixel scaling, threshold, frame border, midpoints."""
    from stadnet_keras.pose.mediapipe_landmarks import mediapipe_hand_to_openpose, mediapipe_pose_to_body25

    landmarks = np.zeros((33, 3), np.float32)
    landmarks[0] = (0.5, 0.25, 0.99)  # nose
    landmarks[11] = (0.75, 0.5, 0.9)  # the person's left shoulder
    landmarks[12] = (0.25, 0.5, 0.8)  # right shoulder
    landmarks[15] = (0.7, 0.9, 0.2)  # left wrist, below the threshold
    landmarks[16] = (0.3, 1.05, 0.9)  # right wrist, outside the frame
    landmarks[23] = (0.6, 0.95, 0.7)  # left hip
    landmarks[24] = (0.4, 0.95, 0.6)  # right hip
    landmarks[31] = (0.6, 0.99, 0.5)  # left foot index -> LBigToe
    body = mediapipe_pose_to_body25(landmarks, width=200, height=100, visibility_threshold=0.3)
    np.testing.assert_allclose(body[0], (100, 25, 0.99), rtol=1e-6)
    np.testing.assert_allclose(body[5], (150, 50, 0.9), rtol=1e-6)  # LShoulder
    np.testing.assert_allclose(body[2], (50, 50, 0.8), rtol=1e-6)  # RShoulder
    np.testing.assert_allclose(body[1], (100, 50, 0.8), rtol=1e-6)  # Neck = midpoint, min confidence
    np.testing.assert_allclose(body[12], (120, 95, 0.7), rtol=1e-6)  # LHip
    np.testing.assert_allclose(body[8], (100, 95, 0.6), rtol=1e-6)  # MidHip
    np.testing.assert_allclose(body[19], (120, 99, 0.5), rtol=1e-6)  # LBigToe
    assert not body[7].any() and not body[4].any()  # below threshold / outside the frame
    landmarks[12, 2] = 0.1  # right shoulder unseen -> no Neck
    assert not mediapipe_pose_to_body25(landmarks, 200, 100)[1].any()
    hand = np.tile(np.array([[0.5, 0.5]], np.float32), (21, 1))
    hand[3] = (1.2, 0.5)
    converted = mediapipe_hand_to_openpose(hand, 200, 100)
    np.testing.assert_array_equal(converted[0], (100, 50, 1.0))
    assert not converted[3].any() and (converted[np.arange(21) != 3, 2] == 1.0).all()
    assert not mediapipe_hand_to_openpose(None, 200, 100).any()


def test_pose_model_hand_points_hand_worked():
    from stadnet_keras.pose.mediapipe_landmarks import mediapipe_pose_hands

    landmarks = np.zeros((33, 3), np.float32)
    landmarks[15] = (0.5, 0.5, 0.9)  # left wrist
    landmarks[17] = (0.45, 0.4, 0.8)  # left pinky
    landmarks[19] = (0.55, 0.4, 0.2)  # left index, below the threshold
    landmarks[22] = (1.01, 0.3, 0.9)  # right thumb, outside the frame
    landmarks[20] = (0.25, 0.5, 0.7)  # right index
    hands = mediapipe_pose_hands(landmarks, width=200, height=100, visibility_threshold=0.3)
    np.testing.assert_allclose(hands["pose_hand_left"], [(100, 50, 0.9), (90, 40, 0.8), (0, 0, 0), (0, 0, 0)], rtol=1e-6)
    np.testing.assert_allclose(hands["pose_hand_right"], [(0, 0, 0), (0, 0, 0), (50, 50, 0.7), (0, 0, 0)], rtol=1e-6)
    with pytest.raises(ValueError, match=r"\(33, 3\).*Received: shape \(25, 3\)"):
        mediapipe_pose_hands(np.zeros((25, 3)), 10, 10)


def test_region_helpers_hand_worked():
    """Mapping region pixels back to the frame, the person's box, blanking the others."""
    from stadnet_keras.pose.person_lock import _blank_others, _person_box, _shift_person

    person = {"body": np.array([[10, 20, 0.9], [0, 0, 0], [95, 5, 0.5]], np.float32),
              "hand_left": np.array([[30, 40, 1.0]], np.float32)}
    moved = _shift_person(person, offset_x=-20, offset_y=10, width=100, height=60)
    # (10, 20) -> (-10, 30): left of the frame, missing; (95, 5) -> (75, 15); missing stays missing
    np.testing.assert_array_equal(moved["body"], [[0, 0, 0], [0, 0, 0], [75, 15, 0.5]])
    np.testing.assert_array_equal(moved["hand_left"], [[10, 50, 1.0]])
    assert person["body"][0, 0] == 10  # the input is not changed
    # box of (10, 20), (95, 5), (30, 40): 85 x 35, grown by 0.15 * 85 + 2 = 14.75 px, clipped to 100 x 60
    assert _person_box(person, 100, 60) == (0, 0, 100, 55)
    assert _person_box({"body": np.zeros((3, 3), np.float32)}, 100, 60) is None
    image = np.full((10, 10, 3), 200, np.uint8)  # a region whose top-left is frame pixel (5, 5)
    _blank_others(image, others=[(5, 5, 11, 11), (13, 13, 40, 40)], own_box=(8, 8, 12, 12), offset_x=5, offset_y=5)
    blanked = image[..., 0] == 0
    expected = np.zeros((10, 10), bool)
    expected[0:6, 0:6] = True  # the first box
    expected[8:10, 8:10] = True  # the second box, cut at the region's edge
    expected[3:7, 3:7] = False  # the own box is kept
    np.testing.assert_array_equal(blanked, expected)
