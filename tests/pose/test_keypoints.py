"""PoseSequence and OpenPose JSON reading/writing, on hand-made and real OpenPose files."""

import json
import re

import numpy as np
import pytest

from stadnet_keras.pose import keypoints
from stadnet_keras.pose.keypoints import BODY_25_NAMES, NUM_BODY_JOINTS, NUM_HAND_JOINTS, PoseSequence
from stadnet_keras.pose.openpose import parse_openpose_people, read_openpose_dir, read_openpose_frame, read_openpose_people, write_openpose_dir

# COCO-18 keypoint names in COCO order (OpenPose documentation), to map by *name*.
COCO_18_NAMES = (
    "Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "RHip", "RKnee",
    "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar",
)
FRAME_INDEX = re.compile(r"(\d{12})_keypoints\.json$")


def random_sequence(frames=6, seed=0, **kwargs):
    rng = np.random.default_rng(seed)

    def points(joints):
        values = rng.uniform(-50, 2000, size=(frames, joints, 3)).astype(np.float32)
        values[..., 2] = rng.uniform(0.01, 1.0, size=(frames, joints)).astype(np.float32)
        return values

    return PoseSequence(points(NUM_BODY_JOINTS), points(NUM_HAND_JOINTS), points(NUM_HAND_JOINTS), **kwargs)


def write_json(path, document):
    path.write_text(json.dumps(document))
    return path


def raw_person(body, left=None, right=None, version="1.3"):
    """One OpenPose person entry in the key layout of ``version``."""
    suffix = "" if version == "1.0" else "_2d"
    person = {
        f"pose_keypoints{suffix}": list(map(float, np.ravel(body))),
        f"hand_left_keypoints{suffix}": [] if left is None else list(map(float, np.ravel(left))),
        f"hand_right_keypoints{suffix}": [] if right is None else list(map(float, np.ravel(right))),
    }
    if version != "1.0":
        person["face_keypoints_2d"] = []
    return person


def parse_raw_file(path):
    """Independent parse of a real OpenPose file with the json module: list of (body, left, right)."""
    document = json.loads(path.read_text())
    people = []
    for person in document["people"]:
        arrays = []
        for key, joints in (("pose_keypoints_2d", 25), ("hand_left_keypoints_2d", 21), ("hand_right_keypoints_2d", 21)):
            values = person.get(key) or []
            arrays.append(np.array(values, np.float32).reshape(joints, 3) if values else np.zeros((joints, 3), np.float32))
        people.append(arrays)
    return document, people


# --------------------------------------------------------------------------- PoseSequence
class TestPoseSequence:
    def test_missing_hands_become_zero_arrays(self):
        sequence = PoseSequence(np.ones((3, 25, 3)))
        assert sequence.hand_left.shape == (3, 21, 3) and sequence.hand_right.dtype == np.float32
        assert not sequence.hand_left.any() and not sequence.hand_right.any()
        assert sequence.body.dtype == np.float32

    @pytest.mark.parametrize("shape", [(3, 24, 3), (3, 25, 2), (25, 3), (3, 25, 3, 1)])
    def test_wrong_body_shape(self, shape):
        with pytest.raises(ValueError, match=r"`body` must have shape \(T, 25, 3\).*Received: shape"):
            PoseSequence(np.zeros(shape))

    def test_wrong_hand_shape_and_frame_count(self):
        with pytest.raises(ValueError, match=r"`hand_left` must have shape \(T, 21, 3\)"):
            PoseSequence(np.zeros((3, 25, 3)), hand_left=np.zeros((3, 20, 3)))
        with pytest.raises(ValueError, match=r"`hand_right` must have as many frames as `body` \(3\).*Received: 2"):
            PoseSequence(np.zeros((3, 25, 3)), hand_right=np.zeros((2, 21, 3)))

    @pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
    def test_non_finite_values_name_the_frame(self, bad):
        body = np.zeros((5, 25, 3), np.float32)
        body[3, 7, 1] = bad
        with pytest.raises(ValueError, match="frame 3 has NaN or inf") as error:
            PoseSequence(body, source="clip.json")
        assert "clip.json" in str(error.value) and "\n" not in str(error.value)
        hand = np.zeros((5, 21, 3), np.float32)
        hand[1, 0, 2] = bad
        with pytest.raises(ValueError, match="`hand_right`.*frame 1"):
            PoseSequence(np.zeros((5, 25, 3)), hand_right=hand)

    @pytest.mark.parametrize("fps", [0.0, -5.0, np.nan])
    def test_bad_fps(self, fps):
        with pytest.raises(ValueError, match="fps"):
            PoseSequence(np.zeros((2, 25, 3)), fps=fps)

    def test_negative_frame_size(self):
        with pytest.raises(ValueError, match="non-negative"):
            PoseSequence(np.zeros((2, 25, 3)), width=-1, height=10)

    def test_slicing(self):
        sequence = random_sequence(frames=6, fps=12.5, width=640, height=480, source="x")
        part = sequence[1:4]
        assert len(part) == 3 and isinstance(part, PoseSequence)
        for name in ("body", "hand_left", "hand_right"):
            np.testing.assert_array_equal(getattr(part, name), getattr(sequence, name)[1:4])
        assert (part.fps, part.width, part.height, part.source) == (12.5, 640, 480, "x")
        for index in (0, 2, -1, -2):
            single = sequence[index]
            assert len(single) == 1
            np.testing.assert_array_equal(single.body[0], sequence.body[index])
            np.testing.assert_array_equal(single.hand_left[0], sequence.hand_left[index])
        np.testing.assert_array_equal(sequence[::2].hand_right, sequence.hand_right[[0, 2, 4]])
        mask = np.array([True, False, False, True, False, True])
        np.testing.assert_array_equal(sequence[mask].body, sequence.body[mask])

    def test_integer_index_out_of_range(self):
        sequence = random_sequence(frames=3)
        for index in (3, 10, -4):
            with pytest.raises(IndexError):
                sequence[index]

    def test_empty_concatenate_threshold_reference_frame(self):
        empty = PoseSequence.empty(4, fps=10.0, width=320, height=240)
        assert len(empty) == 4 and not empty.present()["body"].any()
        sequence = random_sequence(frames=3, width=320, height=240)
        joined = PoseSequence.concatenate([sequence, empty, sequence[:1]])
        assert len(joined) == 8
        np.testing.assert_array_equal(joined.body[:3], sequence.body)
        np.testing.assert_array_equal(joined.body[7], sequence.body[0])
        assert not joined.body[3:7].any()
        thresholded = sequence.with_threshold(0.5)
        kept = sequence.body[..., 2] > 0.5
        np.testing.assert_array_equal(thresholded.body[kept], sequence.body[kept])
        assert not thresholded.body[~kept].any()
        reference = sequence.to_reference_frame(1080)
        assert reference.height == 1080 and reference.width == 1440
        np.testing.assert_allclose(reference.body[..., :2], sequence.body[..., :2] * 4.5, rtol=1e-6)
        np.testing.assert_array_equal(reference.body[..., 2], sequence.body[..., 2])
        with pytest.raises(ValueError, match="height"):
            random_sequence(frames=2).to_reference_frame()

    def test_pose_model_hand_points_travel_with_every_operation(self):
        rng = np.random.default_rng(4)
        points = rng.uniform(1, 300, (5, 4, 3)).astype(np.float32)
        points[..., 2] = [[0.9, 0.2, 0.6, 0.0]] * 5
        sequence = random_sequence(frames=5, width=320, height=240).replace(pose_hand_left=points)
        assert sequence.pose_hand_right.shape == (5, 4, 3) and not sequence.pose_hand_right.any()
        np.testing.assert_array_equal(sequence[1:3].pose_hand_left, points[1:3])
        np.testing.assert_array_equal(sequence[-1].pose_hand_left[0], points[4])
        np.testing.assert_array_equal(PoseSequence.concatenate([sequence, sequence[:2]]).pose_hand_left[5:], points[:2])
        np.testing.assert_allclose(sequence.to_reference_frame(1080).pose_hand_left[..., :2], points[..., :2] * 4.5, rtol=1e-6)
        np.testing.assert_allclose(sequence.with_threshold(0.5).pose_hand_left[:, :, 2], [[0.9, 0.0, 0.6, 0.0]] * 5, rtol=1e-6)
        assert sequence.present()["pose_hand_left"].tolist() == [[True, True, True, False]] * 5
        copied = sequence.copy()
        copied.pose_hand_left[0, 0, 0] = -1.0
        assert sequence.pose_hand_left[0, 0, 0] == points[0, 0, 0]
        assert set(sequence.keypoints()) == {name for name, _ in keypoints.KEYPOINT_FIELDS}
        with pytest.raises(ValueError, match=r"`pose_hand_right` must have shape \(T, 4, 3\).*Received"):
            PoseSequence(np.zeros((2, 25, 3)), pose_hand_right=np.zeros((2, 21, 3)))
        with pytest.raises(ValueError, match=r"`pose_hand_left` must have as many frames as `body` \(2\)"):
            PoseSequence(np.zeros((2, 25, 3)), pose_hand_left=np.zeros((3, 4, 3)))


# --------------------------------------------------------------------------- real files
class TestRealOpenPose:
    def test_dgs_gebaerden(self, shared_data):
        folder = shared_data("openpose_dgs", "gebaerden")
        files = sorted(folder.glob("*_keypoints.json"))
        assert len(files) == 149
        sequence = read_openpose_dir(folder, fps=25, width=640, height=480)
        assert len(sequence) == 149 and sequence.frame_size == (640, 480) and sequence.fps == 25
        # Hand arrays are empty in these files: all hands missing.
        assert not sequence.hand_left.any() and not sequence.hand_right.any()
        for path in files:
            document, people = parse_raw_file(path)
            assert document["version"] == 1.2 and len(people) == 1
            frame = int(FRAME_INDEX.search(path.name).group(1))
            np.testing.assert_array_equal(sequence.body[frame], people[0][0])
        # Frontal signer: the person's right shoulder is on the image's left.
        assert np.median(sequence.body[:, 2, 0]) < np.median(sequence.body[:, 5, 0])

    def test_psl_with_hands_and_gaps(self, shared_data):
        root = shared_data("psl_openpose", "words_dataset", "word_01")
        folder = next(path for path in sorted(root.iterdir()) if path.is_dir())
        files = {int(FRAME_INDEX.search(path.name).group(1)): path for path in folder.glob("*_keypoints.json")}
        last = max(files)
        assert len(files) < last + 1, "this sequence is expected to have gaps in its numbering"
        sequence = read_openpose_dir(folder, fps=30)
        assert len(sequence) == last + 1  # frame t is file index t, leading and inner gaps are empty
        for frame in range(last + 1):
            if frame not in files:
                assert not sequence.body[frame].any() and not sequence.hand_left[frame].any()
                continue
            document, people = parse_raw_file(files[frame])
            assert document["version"] == 1.3 and len(people) == 1
            np.testing.assert_array_equal(sequence.body[frame], people[0][0])
            np.testing.assert_array_equal(sequence.hand_left[frame], people[0][1])
            np.testing.assert_array_equal(sequence.hand_right[frame], people[0][2])
        assert sequence.present()["hand_left"].any() and sequence.present()["hand_right"].any()
        compact = read_openpose_dir(folder, fps=30, start_at_zero=False)
        first = min(files)
        assert len(compact) == last - first + 1
        np.testing.assert_array_equal(compact.body, sequence.body[first:])

    def test_real_round_trip_exact(self, shared_data, tmp_path):
        for folder, kwargs in (
            (shared_data("openpose_dgs", "gebaerden"), dict(fps=25, width=640, height=480)),
            (next(p for p in sorted(shared_data("psl_openpose", "alphabets_dataset", "alpha_02").iterdir())), dict(fps=30)),
        ):
            original = read_openpose_dir(folder, **kwargs)
            written = write_openpose_dir(original, tmp_path / folder.name, "clip")
            assert len(written) == len(original)
            again = read_openpose_dir(tmp_path / folder.name, **kwargs)
            for name in ("body", "hand_left", "hand_right"):
                assert np.array_equal(getattr(again, name), getattr(original, name)), name


# --------------------------------------------------------------------------- formats and versions
class TestFormats:
    def test_frame_order_from_index_with_gaps(self, tmp_path):
        rng = np.random.default_rng(1)
        bodies = {index: rng.uniform(1, 100, (25, 3)).astype(np.float32) for index in (5, 2, 9, 3)}
        for index, body in bodies.items():  # written out of order on purpose
            write_json(tmp_path / f"v_{index:012d}_keypoints.json", {"version": 1.3, "people": [raw_person(body)]})
        (tmp_path / "notes.txt").write_text("not a frame")
        sequence = read_openpose_dir(tmp_path)
        assert len(sequence) == 10
        for frame in range(10):
            expected = bodies.get(frame, np.zeros((25, 3), np.float32))
            np.testing.assert_array_equal(sequence.body[frame], expected)
        compact = read_openpose_dir(tmp_path, start_at_zero=False)
        assert len(compact) == 8  # indices 2..9
        np.testing.assert_array_equal(compact.body[0], bodies[2])
        np.testing.assert_array_equal(compact.body[3], bodies[5])
        frames, first = read_openpose_people(tmp_path)
        assert first == 2 and [len(people) for people in frames] == [1, 1, 0, 1, 0, 0, 0, 1]

    def test_coco18_mapped_by_name(self, tmp_path):
        coco = np.arange(18 * 3, dtype=np.float32).reshape(18, 3) + 1
        people = parse_openpose_people({"version": 1.1, "people": [{"pose_keypoints_2d": coco.ravel().tolist()}]})
        body = people[0]["body"]
        assert body.shape == (25, 3)
        for coco_index, name in enumerate(COCO_18_NAMES):
            np.testing.assert_array_equal(body[BODY_25_NAMES.index(name)], coco[coco_index])
        mapped = {BODY_25_NAMES.index(name) for name in COCO_18_NAMES}
        for index in set(range(25)) - mapped:  # MidHip and the feet: missing
            assert not body[index].any(), BODY_25_NAMES[index]
        assert not people[0]["hand_left"].any()

    @pytest.mark.parametrize("version", ["1.0", "1.1", "1.2", "1.3"])
    def test_versions(self, tmp_path, version):
        rng = np.random.default_rng(2)
        body = rng.uniform(0, 500, (25, 3)).astype(np.float32)
        left = rng.uniform(0, 500, (21, 3)).astype(np.float32)
        right = rng.uniform(0, 500, (21, 3)).astype(np.float32)
        document = {"version": float(version), "people": [raw_person(body, left, right, version)]}
        path = write_json(tmp_path / "x_000000000000_keypoints.json", document)
        person = read_openpose_frame(path)[0]
        np.testing.assert_array_equal(person["body"], body)
        np.testing.assert_array_equal(person["hand_left"], left)
        np.testing.assert_array_equal(person["hand_right"], right)

    def test_people_empty_or_several(self, tmp_path):
        first = np.full((25, 3), 1.0, np.float32)
        second = np.full((25, 3), 2.0, np.float32)
        write_json(tmp_path / "v_000000000000_keypoints.json", {"version": 1.3, "people": []})
        write_json(tmp_path / "v_000000000001_keypoints.json", {"version": 1.3, "people": [raw_person(first), raw_person(second)]})
        write_json(tmp_path / "v_000000000002_keypoints.json", {"version": 1.3, "people": [raw_person(first)]})
        frames, _ = read_openpose_people(tmp_path)
        assert [len(people) for people in frames] == [0, 2, 1]
        np.testing.assert_array_equal(frames[1][1]["body"], second)
        by_index = read_openpose_dir(tmp_path, list_index=1)
        assert not by_index.body[0].any() and not by_index.body[2].any()  # no person 1 there
        np.testing.assert_array_equal(by_index.body[1], second)
        np.testing.assert_array_equal(read_openpose_dir(tmp_path, list_index=0).body[1], first)
        tracked = read_openpose_dir(tmp_path)  # default: one person followed, never a mix
        assert not tracked.body[0].any()
        assert any(np.array_equal(tracked.body[1], body) for body in (first, second))

    def test_random_round_trip_exact(self, tmp_path):
        sequence = random_sequence(frames=7, seed=3, fps=25, width=640, height=480)
        body, left, right = sequence.body.copy(), sequence.hand_left.copy(), sequence.hand_right.copy()
        body[2] = 0  # a frame with only hands
        left[4] = 0
        right[4] = 0
        body[4] = 0  # a frame with nobody: written with an empty people list
        sequence = sequence.replace(body=body, hand_left=left, hand_right=right)
        paths = write_openpose_dir(sequence, tmp_path / "out", "clip")
        assert [path.name for path in paths] == [f"clip_{index:012d}_keypoints.json" for index in range(7)]
        assert json.loads(paths[4].read_text())["people"] == []
        assert json.loads(paths[0].read_text())["version"] == 1.3
        again = read_openpose_dir(tmp_path / "out", fps=25, width=640, height=480, list_index=0)
        for name in ("body", "hand_left", "hand_right"):
            assert np.array_equal(getattr(again, name), getattr(sequence, name)), name
        assert not list((tmp_path / "out").glob("*.tmp"))  # atomic writes leave no temporaries

    def test_pose_model_hand_points_round_trip(self, tmp_path):
        sequence = random_sequence(frames=4, seed=5, fps=10, width=320, height=240)
        points = np.random.default_rng(6).uniform(1, 300, (4, 4, 3)).astype(np.float32)
        points[2] = 0.0  # a frame without them: no extra key
        sequence = sequence.replace(pose_hand_right=points)
        paths = write_openpose_dir(sequence, tmp_path, "clip")
        people = [json.loads(path.read_text())["people"][0] for path in paths]
        assert "pose_hand_right_keypoints_2d" in people[0] and "pose_hand_right_keypoints_2d" not in people[2]
        assert "pose_hand_left_keypoints_2d" not in people[0]  # all missing: not written
        again = read_openpose_dir(tmp_path, fps=10, width=320, height=240)
        np.testing.assert_array_equal(again.pose_hand_right, points)
        assert not again.pose_hand_left.any()
        np.testing.assert_array_equal(again.body, sequence.body)


# --------------------------------------------------------------------------- bad input
def assert_one_line(error, *fragments):
    message = str(error.value)
    assert "\n" not in message and "Received:" in message, message
    for fragment in fragments:
        assert str(fragment) in message, (fragment, message)


class TestBadInput:
    def test_missing_folder(self, tmp_path):
        with pytest.raises(ValueError) as error:
            read_openpose_dir(tmp_path / "nope")
        assert_one_line(error, tmp_path / "nope")

    def test_folder_without_frames(self, tmp_path):
        (tmp_path / "readme.txt").write_text("x")
        with pytest.raises(ValueError) as error:
            read_openpose_dir(tmp_path)
        assert_one_line(error, tmp_path)

    def test_corrupt_json(self, tmp_path):
        write_json(tmp_path / "v_000000000000_keypoints.json", {"version": 1.3, "people": []})
        bad = tmp_path / "v_000000000001_keypoints.json"
        bad.write_text('{"version": 1.3, "people": [{"pose_keypoints_2d": [1, 2,')
        with pytest.raises(ValueError) as error:
            read_openpose_dir(tmp_path)
        assert_one_line(error, bad)

    def test_binary_garbage(self, tmp_path):
        bad = tmp_path / "v_000000000000_keypoints.json"
        bad.write_bytes(bytes(range(128, 256)) * 4)
        with pytest.raises(ValueError) as error:
            read_openpose_frame(bad)
        assert_one_line(error, bad)

    def test_not_an_openpose_object(self, tmp_path):
        bad = write_json(tmp_path / "v_000000000000_keypoints.json", [1, 2, 3])
        with pytest.raises(ValueError) as error:
            read_openpose_frame(bad)
        assert_one_line(error, bad, "people")

    @pytest.mark.parametrize(
        "key,count", [("pose_keypoints_2d", 74), ("pose_keypoints_2d", 57), ("hand_left_keypoints_2d", 60), ("hand_right_keypoints_2d", 66)]
    )
    def test_wrong_number_of_values(self, tmp_path, key, count):
        write_json(tmp_path / "v_000000000000_keypoints.json", {"version": 1.3, "people": []})
        person = raw_person(np.ones((25, 3)), np.ones((21, 3)), np.ones((21, 3)))
        person[key] = [1.0] * count
        bad = write_json(tmp_path / "v_000000000003_keypoints.json", {"version": 1.3, "people": [person]})
        with pytest.raises(ValueError) as error:
            read_openpose_dir(tmp_path)
        assert_one_line(error, bad, key, f"{count} values")

    def test_non_numeric_and_nan_values(self, tmp_path):
        person = raw_person(np.ones((25, 3)))
        person["pose_keypoints_2d"][4] = "x"
        bad = write_json(tmp_path / "a_000000000000_keypoints.json", {"version": 1.3, "people": [person]})
        with pytest.raises(ValueError) as error:
            read_openpose_frame(bad)
        assert_one_line(error, bad)
        person["pose_keypoints_2d"][4] = float("nan")
        bad.write_text(json.dumps({"version": 1.3, "people": [person]}))  # json writes NaN
        with pytest.raises(ValueError) as error:
            read_openpose_frame(bad)
        assert_one_line(error, bad, "finite")

    def test_missing_file(self, tmp_path):
        with pytest.raises(ValueError) as error:
            read_openpose_frame(tmp_path / "v_000000000000_keypoints.json")
        assert_one_line(error, "v_000000000000_keypoints.json")


def test_module_has_no_keras_import():
    source = open(keypoints.__file__, encoding="utf-8").read()
    assert "import keras" not in source and "import tensorflow" not in source
