"""The synthetic set: files, lists, OpenPose JSON, videos, static labels, class design."""

import json
from collections import defaultdict

import numpy as np
import pytest

from stadnet_keras.data import synthetic
from stadnet_keras.data.isogd import load_isogd, read_isogd_list
from stadnet_keras.data.manifest import load_manifest
from stadnet_keras.pose.keypoints import R_WRIST
from stadnet_keras.pose.openpose import read_openpose_dir
from stadnet_keras.video import read_video


def test_layout_and_lists(synth_set):
    root = synth_set.root
    for name in ("train_list.txt", "valid_list.txt", "test_list.txt", "classes.txt", "manifest.csv", "synth.json"):
        assert (root / name).is_file(), name
    train = read_isogd_list(root / "train_list.txt")
    valid = read_isogd_list(root / "valid_list.txt")
    assert len(train) == 4 and len(valid) == 4 and (root / "test_list.txt").read_text() == ""
    assert train[0].video.startswith("train/001/M_0000") and train[0].video.endswith(".avi")
    assert sorted(r.label for r in train) == [0, 1, 2, 3]
    assert (root / "classes.txt").read_text().split() == synth_set.class_names == [
        "circle-5", "circle-A", "swipe-5", "swipe-A"]
    records = load_isogd(root)
    manifest, names = load_manifest(root / "manifest.csv", class_names=synth_set.class_names)
    assert [(r.video, r.label, r.split) for r in records] == [(r.video, r.label, r.split) for r in manifest]
    assert all(r.subject for r in manifest)
    # subjects are disjoint between splits
    subjects = defaultdict(set)
    for record in manifest:
        subjects[record.split].add(record.subject)
    assert not subjects["train"] & subjects["valid"]


def test_every_trajectory_meets_every_shape(synth_set):
    document = json.loads((synth_set.root / "synth.json").read_text())
    pairs = [(c["trajectory"], c["shape"]) for c in document["classes"]]
    trajectories, shapes = {t for t, _ in pairs}, {s for _, s in pairs}
    assert len(trajectories) == 2 and len(shapes) == 2
    assert sorted(pairs) == sorted((t, s) for t in trajectories for s in shapes)
    # hence neither the trajectory nor the shape alone identifies a class
    for trajectory in trajectories:
        assert len({s for t, s in pairs if t == trajectory}) == 2
    for shape in shapes:
        assert len({t for t, s in pairs if s == shape}) == 2


def test_videos_json_and_static_labels_agree(synth_set):
    root = synth_set.root
    for record in synth_set.records:
        frames, info = read_video(record.path)
        assert frames.shape[1:] == (240, 320, 3) and abs(info.fps - 10.0) < 0.01
        assert 20 <= frames.shape[0] <= 30
        pose = read_openpose_dir(root / record.pose_dir, fps=10, width=320, height=240)
        assert len(pose) == frames.shape[0]
        assert pose.body.shape[1:] == (25, 3) and pose.hand_right.shape[1:] == (21, 3)
        # most right-hand keypoints are detected, but not all (dropped keypoints / hands)
        present = pose.present()["hand_right"].mean()
        assert 0.6 < present < 1.0
        static = synthetic.read_static_labels(root / "static_labels" / f"{record.stem}.csv", frames=frames.shape[0])
        shape = synth_set.class_names[record.label].split("-")[1]
        assert (static[:, 1] == synthetic.STATIC_CLASS_NAMES.index(shape)).all()
        assert (static[:, 0] == synthetic.STATIC_CLASS_NAMES.index("none")).all()


def test_video_shows_a_skin_coloured_hand_where_the_keypoints_are():
    subject = synthetic.make_subjects(3, seed=5)[1]
    rng = np.random.default_rng(2)
    frames, observed, exact, _ = synthetic.make_video(subject, "circle", "5", 12, rng)
    for t in range(12):
        hand = exact.hand_right[t, :, :2]
        palm = hand[0] + 0.4 * (hand[9] - hand[0])  # between the wrist and the middle knuckle: the palm
        x, y = np.round(palm).astype(int)
        pixel = frames[t, y, x].astype(float)
        assert np.linalg.norm(pixel - np.array(subject.skin)) < 30, (t, pixel, subject.skin)
    # the JSON is noisy: close to the drawn hand, not equal to it
    both = (observed.hand_right[..., 2] > 0)
    error = np.linalg.norm(observed.hand_right[..., :2] - exact.hand_right[..., :2], axis=-1)[both]
    assert 0.2 < np.median(error) < 3.0


def test_hand_shapes_differ_in_finger_extension():
    def tip_distances(shape):
        points = synthetic.hand_shape_points(shape)
        return np.linalg.norm(points[[4, 8, 12, 16, 20]] - points[0], axis=-1)

    palm = tip_distances("5")
    fist = tip_distances("A")
    v_sign = tip_distances("V")
    assert (palm[1:] > 0.8).all() and (fist[1:] < 0.5).all()
    assert (v_sign[1:3] > 0.8).all() and (v_sign[3:] < 0.5).all()
    assert tip_distances("L")[0] > 0.6 and tip_distances("L")[1] > 0.8 and (tip_distances("L")[2:] < 0.5).all()


def test_trajectories_differ_in_wrist_motion():
    subject = synthetic.make_subjects(1, seed=0)[0]
    paths = {}
    for trajectory in ("circle", "swipe"):
        motion = synthetic.animate(subject, trajectory, 40, np.random.default_rng(0))
        paths[trajectory] = motion["body"][10:30, R_WRIST, :2]  # frames fully inside the gesture
    extent = {name: path.max(axis=0) - path.min(axis=0) for name, path in paths.items()}
    # a swipe is wide and flat, a circle about as tall as wide
    assert extent["swipe"][0] > 2.5 * extent["swipe"][1]
    assert 0.5 < extent["circle"][0] / extent["circle"][1] < 2.0


def test_reproducible_and_cli(tmp_path):
    from stadnet_keras.cli import main

    code = main(["synth", "--out", str(tmp_path / "a"), "--classes", "2x1", "--videos-per-class", "1",
                 "--valid-per-class", "0", "--test-per-class", "0", "--min-frames", "6", "--max-frames", "8",
                 "--seed", "4"])
    assert code == 0
    again = synthetic.write_synthetic_dataset(tmp_path / "b", classes="2x1", videos_per_class=1, valid_per_class=0,
                                             test_per_class=0, min_frames=6, max_frames=8, seed=4)
    assert again.class_names == ["circle-5", "swipe-5"]
    for record in again.records:
        first = sorted((tmp_path / "a" / record.pose_dir).iterdir())
        second = sorted((tmp_path / "b" / record.pose_dir).iterdir())
        assert [p.name for p in first] == [p.name for p in second]
        assert all(a.read_text() == b.read_text() for a, b in zip(first, second))


def test_class_grid_options():
    assert synthetic.parse_class_grid("3x2") == [(t, s) for t in ("circle", "swipe", "raise") for s in ("5", "A")]
    assert len(synthetic.parse_class_grid(5)) == 5
    assert synthetic.parse_class_grid("1x2", shapes=["V", "L"]) == [("circle", "V"), ("circle", "L")]
    with pytest.raises(ValueError, match="TxS"):
        synthetic.parse_class_grid("two")
    with pytest.raises(ValueError, match="unknown hand shape"):
        synthetic.parse_class_grid("1x1", shapes=["Q"])
