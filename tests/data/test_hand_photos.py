"""Photos of people -> hand crops (``stadnet train-static PHOTOS/``): the hand choice, hands from
MediaPipe Hands, the folder run (table, failures, resume) and the real gesture photos.

The real check crops the 40 whole-person photos of ``../shared/data/gesture_photos`` (10
each of call, four, none, rock) and confirms each crop with MediaPipe Hands run on its own
(``benchmarks/check_hand_photos.py``). Measured (MediaPipe 0.10.21, CPU, 224-px crops):
a crop for 40 of 40 photos (39 sized from the depth of a body, 1 the hand's own box; 37
centres from hand keypoints, 3 from the pose model's hand points), 37 confirmed (36 by
Hands on the whole photo, the hand's landmark mean inside the box at most 0.049 box sides
from its centre; 1 by Hands on the crop). The 3 it cannot confirm are the pose-model ones,
where neither Holistic nor Hands sees a hand: by eye (the contact sheet of the benchmark)
one holds the far, blurred hand and two show the face beside a hand held to the ear in a
dark or tiny photo. The floors below leave one photo of room on each figure.
"""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from stadnet_keras.data.hand_photos import (
    CROPS_TABLE,
    HandPhotoCropper,
    PhotoCrop,
    attach_detected_hands,
    check_photo_mode,
    choose_hand,
    crop_hand_photos,
)
from stadnet_keras.failures import read_failures
from stadnet_keras.hands import SOURCE_FOREARM, SOURCE_HAND, SOURCE_POSE_HAND
from stadnet_keras.pose.keypoints import (
    L_ELBOW,
    L_SHOULDER,
    L_WRIST,
    NECK,
    NOSE,
    R_ELBOW,
    R_SHOULDER,
    R_WRIST,
    PoseSequence,
    empty_person,
)

PROJECT_ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------- hand-made people
def _hand(centre, palm=20.0, up=(0.0, -1.0)):
    """21 keypoints of an open hand around ``centre``: wrist below, knuckles ``palm`` px along ``up``."""
    centre, up = np.asarray(centre, np.float32), np.asarray(up, np.float32)
    across = np.array([-up[1], up[0]], np.float32)
    hand = np.zeros((21, 3), np.float32)
    hand[:, 2] = 1.0
    wrist = centre - 0.9 * palm * up
    hand[0, :2] = wrist
    for finger, offset in enumerate((-1.0, -0.4, 0.2, 0.8)):  # index .. little finger knuckles, then along
        base = wrist + palm * up + offset * 0.5 * palm * across
        for joint in range(4):
            hand[5 + 4 * finger + joint, :2] = base + joint * 0.35 * palm * up
    hand[1:5, :2] = wrist + np.linspace(0.3, 1.2, 4)[:, None] * palm * (up - across)  # thumb
    hand[[5, 17], :2] = wrist + palm * up + np.array([-0.5, 0.5])[:, None] * 0.5 * palm * across
    hand[:, :2] += centre - hand[:, :2].mean(axis=0)
    return hand


def _standing_person(raised="right"):
    """A frontal person in a 480 x 640 photo: the ``raised`` hand up by the face, the other at the hip."""
    person = empty_person()
    joints = {NECK: (240, 200), NOSE: (240, 150), R_SHOULDER: (200, 205), L_SHOULDER: (280, 205),
              R_ELBOW: (185, 290), R_WRIST: (180, 370), L_ELBOW: (295, 290), L_WRIST: (300, 370)}
    if raised == "right":
        joints.update({R_ELBOW: (160, 250), R_WRIST: (165, 175)})
    elif raised == "left":
        joints.update({L_ELBOW: (320, 250), L_WRIST: (315, 175)})
    for joint, (x, y) in joints.items():
        person["body"][joint] = (x, y, 0.9)
    for side, wrist in (("left", L_WRIST), ("right", R_WRIST)):
        elbow = L_ELBOW if side == "left" else R_ELBOW
        axis = person["body"][wrist, :2] - person["body"][elbow, :2]
        axis /= np.linalg.norm(axis)
        person[f"hand_{side}"] = _hand(person["body"][wrist, :2] + 22 * axis, up=axis)
    return person


def _photo(height=640, width=480):
    rng = np.random.default_rng(0)
    return cv2.GaussianBlur(rng.integers(0, 255, (height, width, 3), dtype=np.uint8), (9, 9), 3)


class _Extractor:
    """Layer-above stand-in of the person-locked backend: the hand-made person, and Hands' detections."""

    def __init__(self, person, detected=()):
        self.person, self.detected = person, list(detected)
        self.backend = self

    def extract_frames(self, frames, fps, source="<frames>"):
        frames = np.asarray(frames)
        return PoseSequence.from_people([self.person], fps=fps, width=frames.shape[2], height=frames.shape[1],
                                        source=source)

    def detect_hands(self, image):
        return self.detected

    def close(self):
        pass


def _cropper(person, detected=(), photos="people", size=96):
    from stadnet_keras.depth.estimators import load_depth_estimators

    cropper = HandPhotoCropper(size, photos, depth_estimators=load_depth_estimators())
    cropper._extractor = _Extractor(person, detected)
    return cropper


# ------------------------------------------------------------------------- which hand
def test_choose_hand_takes_the_raised_hand_then_the_seen_one_when_level():
    low, high = [100, 400, 80, 90], [300, 150, 80, 90]
    assert choose_hand([low, high], [True, True], [SOURCE_HAND] * 2) == 1
    assert choose_hand([high, low], [True, True], [SOURCE_POSE_HAND, SOURCE_HAND]) == 0  # raised beats seen
    level = [300, 150 + 15, 80, 90]  # 15 px apart: less than a quarter of the 80-px side
    assert choose_hand([high, level], [True, True], [SOURCE_POSE_HAND, SOURCE_HAND]) == 1
    assert choose_hand([level, high], [True, True], [SOURCE_FOREARM, SOURCE_FOREARM]) == 1  # then the higher
    assert choose_hand([high, low], [False, True], [0, SOURCE_FOREARM]) == 1  # the only one
    assert choose_hand([high, low], [False, False], [0, 0]) == -1


@pytest.mark.parametrize("raised, expected", [("right", "right"), ("left", "left")])
def test_the_cropper_crops_the_raised_hand_of_hand_made_keypoints(raised, expected):
    person = _standing_person(raised)
    with _cropper(person) as cropper:
        result = cropper(_photo())
    assert (result.kind, result.hand, result.centre_source) == ("body", expected, "hand")
    hand = person[f"hand_{expected}"]
    np.testing.assert_allclose(result.box[:2], hand[:, :2].mean(axis=0), atol=1e-3)
    # oriented along the raised forearm (pointing up: about 90 degrees), sized from the learned depth
    assert 60 < result.box[3] < 120 and 20 < result.box[2] < 300
    assert result.crop.shape == (96, 96, 3) and result.crop.dtype == np.uint8 and result.crop.any()


def test_a_hand_without_a_body_gets_its_own_box_and_a_square_image_without_a_body_is_a_ready_crop():
    person = empty_person()
    person["hand_right"] = _hand((250, 300), palm=30.0)
    with _cropper(person) as cropper:
        result = cropper(_photo())
    assert (result.kind, result.hand) == ("hand", "right")
    assert result.box[2] == pytest.approx(2.9 * 30.0, rel=0.02)  # HAND_BOX_SCALE wrist -> knuckles lengths
    assert result.box[3] == pytest.approx(90.0, abs=1.0)  # the hand points up: no rotation
    with _cropper(person, photos="auto") as cropper:
        assert cropper(_photo(300, 300)).kind == "crop" and cropper(_photo()).kind == "hand"
    with _cropper(empty_person()) as cropper:
        nothing = cropper(_photo())
    assert nothing.kind == "no_hand" and "no person and no hand" in nothing.message


def test_a_hand_holistic_missed_comes_from_mediapipe_hands_near_that_wrist():
    person = _standing_person("right")
    raised = person["hand_right"].copy()
    person["hand_right"][:] = 0.0
    stranger = _hand((60, 60))  # another person's hand, far from both wrists
    detected = [{"hand": stranger, "side": "right", "score": 0.99}, {"hand": raised, "side": "left", "score": 0.9}]
    attached = attach_detected_hands(person, detected)
    np.testing.assert_array_equal(attached["hand_right"], raised)  # by the wrist, whatever the handedness says
    np.testing.assert_array_equal(attached["hand_left"], person["hand_left"])
    assert not person["hand_right"].any()  # the input is not changed
    with _cropper(person, detected) as cropper:
        result = cropper(_photo())
    assert (result.hand, result.centre_source) == ("right", "hand")


def test_without_a_body_detected_hands_follow_their_handedness_and_duplicates_are_dropped():
    person = empty_person()
    first, second = _hand((100, 100)), _hand((300, 100))
    person["hand_left"] = first
    detected = [{"hand": first + 2.0 * np.array([1, 1, 0], np.float32), "side": "right", "score": 0.9},
                {"hand": second, "side": "left", "score": 0.8}]
    attached = attach_detected_hands(person, detected)
    np.testing.assert_array_equal(attached["hand_left"], first)
    np.testing.assert_array_equal(attached["hand_right"], second)  # the one free side; the duplicate is dropped


def test_check_photo_mode():
    assert check_photo_mode("people") == "people"
    with pytest.raises(ValueError, match="auto, people, crops. Received: 'photo'"):
        check_photo_mode("photo")


# ------------------------------------------------------------------------- a folder of photos
class _ScriptedCropper:
    """Layer-above stand-in: a crop for images with a bright centre, ``no_hand`` for dark ones; counts calls."""

    size, photos, backend_name, person = 80, "people", "mediapipe", "center"

    def __init__(self):
        self.calls = 0

    def __call__(self, rgb):
        self.calls += 1
        if rgb[rgb.shape[0] // 2, rgb.shape[1] // 2].max() < 100:
            return PhotoCrop("no_hand", message="MediaPipe found no person and no hand in the photo")
        return PhotoCrop("body", crop=np.full((80, 80, 3), 200, np.uint8), hand="left", centre_source="hand",
                         box=(10.0, 20.0, 30.0, 90.0))


def _photo_folder(root):
    for label in ("fist", "palm"):
        for index, value in enumerate((200, 220, 30)):
            (root / label).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / label / f"{index}.jpg"), np.full((60, 40, 3), value, np.uint8))
    (root / "palm" / "broken.jpg").write_bytes(b"not an image")
    from stadnet_keras.training.static import FolderSource

    return FolderSource(root)


def test_crop_hand_photos_writes_crops_table_and_failures_and_resumes(tmp_path, caplog):
    source = _photo_folder(tmp_path / "photos")
    out = tmp_path / "run"
    cropper = _ScriptedCropper()
    crops = crop_hand_photos(source.paths, source.labels, source.class_names, source.root, out, cropper,
                             progress=False)
    assert cropper.calls == 6  # the unreadable photo never reaches the cropper
    assert crops.photos == ["fist/0.jpg", "fist/1.jpg", "palm/0.jpg", "palm/1.jpg"]
    assert crops.labels.tolist() == [0, 0, 1, 1]
    assert all(path.is_file() and path.name.endswith(".jpg.png") for path in crops.paths)
    assert cv2.imread(str(crops.paths[0])).shape == (80, 80, 3)
    failures = read_failures(out / "failures.csv")
    assert [(Path(row["video"]).name, row["label"], row["reason"]) for row in failures] == [
        ("2.jpg", "fist", "no_hand"), ("2.jpg", "palm", "no_hand"), ("broken.jpg", "palm", "error")]
    (warning,) = [record for record in caplog.records if record.name == "stadnet_keras.data.hand_photos"]
    err = warning.getMessage()
    assert warning.levelname == "WARNING" and "no hand crop for 3 of 7 photos" in err and "broken.jpg: could not read the image" in err
    assert "2.jpg: MediaPipe found no person and no hand" in err
    with open(out / CROPS_TABLE, newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [row["kind"] for row in rows] == ["body", "body", "no_hand", "body", "body", "no_hand", "error"]
    assert rows[0]["centre_x"] == "10.00" and rows[0]["hand"] == "left" and rows[0]["crop"] == "fist/0.jpg.png"
    assert crops.summary()["hit_rate"] == pytest.approx(4 / 7)
    # the same photos and settings: nothing is cropped again; a changed photo is
    again = crop_hand_photos(source.paths, source.labels, source.class_names, source.root, out, cropper,
                             progress=False)
    assert cropper.calls == 6 and again.photos == crops.photos
    cv2.imwrite(str(source.root / "fist" / "2.jpg"), np.full((60, 40, 3), 250, np.uint8))
    third = crop_hand_photos(source.paths, source.labels, source.class_names, source.root, out, cropper,
                             progress=False)
    assert cropper.calls == 7 and "fist/2.jpg" in third.photos and len(third.failures) == 2


# ------------------------------------------------------------------------- the real gesture photos
def _benchmark():
    spec = importlib.util.spec_from_file_location("check_hand_photos",
                                                  PROJECT_ROOT / "benchmarks" / "check_hand_photos.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.mediapipe
def test_real_gesture_photos_get_a_crop_centred_on_a_hand_mediapipe_hands_finds(shared_data, tmp_path):
    pytest.importorskip("mediapipe", reason="the photo crops run MediaPipe Holistic and Hands")
    from stadnet_keras.training.static import FolderSource

    photos = shared_data("gesture_photos")
    source = FolderSource(photos)
    with HandPhotoCropper(224, "auto") as cropper:
        crops = crop_hand_photos(source.paths, source.labels, source.class_names, photos, tmp_path, cropper,
                                 progress=False)
    summary = crops.summary()
    assert summary["images"] == 40 and summary["crop"] == 0  # whole-person photos: none is taken for a crop
    assert summary["hit_rate"] >= 39 / 40, crops.failures
    checks = _benchmark().verify_crops(crops.rows, photos, tmp_path / "hand_crops")
    verified = [check for check in checks if check["verified"]]
    assert len(verified) >= 36, [check["photo"] for check in checks if not check["verified"]]
    by_photo = [check["offset"] for check in verified if check["by"] == "photo"]
    assert len(by_photo) >= 34 and max(by_photo) <= 0.1  # the hand MediaPipe Hands finds is at the crop's centre
