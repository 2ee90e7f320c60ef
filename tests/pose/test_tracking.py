"""Person tracking on multi-person OpenPose folders built from real single-person recordings.

Real OpenPose output of one person (the DGS and PSL clips) is scaled and shifted onto a
larger canvas, two people per frame, written as OpenPose JSON with the people of each
frame in shuffled order, and read back with ``read_openpose_dir`` (which follows one person).
"""

import json

import numpy as np
import pytest

from stadnet_keras.pose.keypoints import L_SHOULDER, NECK, R_SHOULDER, UPPER_BODY
from stadnet_keras.io import atomic_write_text
from stadnet_keras.pose.openpose import openpose_document, read_openpose_dir, read_openpose_people
from stadnet_keras.pose.person import check_person
from stadnet_keras.pose.tracking import choose_person, person_anchors, track_person

CANVAS = (1280, 720)
PARTS = ("body", "hand_left", "hand_right")


def moved(person, scale, offset):
    """A copy of a person dict scaled about the origin and shifted; missing points stay (0, 0, 0)."""
    result = {}
    for name in PARTS:
        points = np.array(person[name], np.float32)
        present = points[:, 2] > 0
        points[present, :2] = points[present, :2] * np.float32(scale) + np.asarray(offset, np.float32)
        result[name] = points
    return result


def single_person_frames(folder):
    frames, _ = read_openpose_people(folder)
    return [people[0] for people in frames if people]  # the non-empty frames, in order


def write_multi(folder, frames, seed=0):
    """Write frames (lists of people) as OpenPose JSON, shuffling the people of every frame."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for index, people in enumerate(frames):
        order = rng.permutation(len(people))
        document = openpose_document([people[i] for i in order])
        atomic_write_text(folder / f"multi_{index:012d}_keypoints.json", json.dumps(document))
    return folder


def upper_bbox_diagonal(body):
    upper = body[list(UPPER_BODY)]
    upper = upper[upper[:, 2] > 0, :2]
    return float(np.linalg.norm(upper.max(0) - upper.min(0)))


def assert_same_person(chosen, expected):
    for name in PARTS:
        assert np.array_equal(chosen[name], expected[name]), name


@pytest.fixture
def dgs(shared_data):
    return {
        "gebaerden": single_person_frames(shared_data("openpose_dgs", "gebaerden")),
        "linguistik": single_person_frames(shared_data("openpose_dgs", "linguistik")),
    }


def drifting_scene(dgs):
    """Person A central, drifting left; person B small at the right, growing and moving to the centre."""
    frames = min(len(dgs["gebaerden"]), len(dgs["linguistik"]))
    a_neck = np.median([p["body"][NECK, :2] for p in dgs["gebaerden"]], axis=0)
    b_neck = np.median([p["body"][NECK, :2] for p in dgs["linguistik"]], axis=0)
    centre = np.array(CANVAS, np.float32) / 2
    people_a, people_b = [], []
    for t in range(frames):
        progress = t / (frames - 1)
        a_offset = centre - 0.6 * a_neck + np.array([-1.5 * t, 0.0])
        b_scale = 0.3 + 0.6 * progress
        b_target = np.array([1150.0 - 510.0 * progress, 360.0])
        people_a.append(moved(dgs["gebaerden"][t], 0.6, a_offset))
        people_b.append(moved(dgs["linguistik"][t], b_scale, b_target - b_scale * b_neck))
    return people_a, people_b


class TestFollow:
    def test_follows_the_first_choice_although_the_other_becomes_more_attractive(self, dgs, tmp_path):
        people_a, people_b = drifting_scene(dgs)
        folder = write_multi(tmp_path / "scene", [[a, b] for a, b in zip(people_a, people_b)])
        centre = np.array(CANVAS) / 2
        # The scene is a real test: at the start A is the one to choose (central, larger),
        # at the end B is nearer the centre and larger, so re-choosing per frame would switch.
        first_a, first_b, last_a, last_b = people_a[0]["body"], people_b[0]["body"], people_a[-1]["body"], people_b[-1]["body"]
        assert np.linalg.norm(first_a[NECK, :2] - centre) < np.linalg.norm(first_b[NECK, :2] - centre)
        assert upper_bbox_diagonal(first_a) > upper_bbox_diagonal(first_b)
        assert np.linalg.norm(last_b[NECK, :2] - centre) < np.linalg.norm(last_a[NECK, :2] - centre)
        assert upper_bbox_diagonal(last_b) > upper_bbox_diagonal(last_a)

        for width, height in (CANVAS, (0, 0)):  # given and estimated frame size
            sequence = read_openpose_dir(folder, fps=25, width=width, height=height)
            assert len(sequence) == len(people_a)
            for t, expected in enumerate(people_a):
                assert np.array_equal(sequence.body[t], expected["body"]), t

    def test_hands_come_with_the_tracked_person(self, shared_data, dgs, tmp_path):
        root = shared_data("psl_openpose", "alphabets_dataset", "alpha_02")
        psl = single_person_frames(next(p for p in sorted(root.iterdir()) if p.is_dir()))
        assert all((p["hand_left"][:, 2] > 0).any() and (p["hand_right"][:, 2] > 0).any() for p in psl)
        small = [moved(dgs["gebaerden"][t], 0.5, (0.0, 20.0)) for t in range(len(psl))]
        folder = write_multi(tmp_path / "hands", [[a, b] for a, b in zip(small, psl)], seed=4)
        sequence = read_openpose_dir(folder, fps=30, width=1280, height=720)
        for t, expected in enumerate(psl):
            assert np.array_equal(sequence.body[t], expected["body"])
            assert np.array_equal(sequence.hand_left[t], expected["hand_left"])
            assert np.array_equal(sequence.hand_right[t], expected["hand_right"])

    def test_missing_neck_falls_back_to_shoulders_then_upper_body(self, dgs):
        people_a, people_b = drifting_scene(dgs)
        rng = np.random.default_rng(5)
        for t, person in enumerate(people_a):
            person["body"][NECK] = 0  # no Neck at all
            if t % 3 == 0:  # and in a third of the frames no right shoulder either
                person["body"][R_SHOULDER] = 0
        frames = [[people_a[t], people_b[t]][:: rng.choice([-1, 1])] for t in range(len(people_a))]
        chosen = track_person(frames, *CANVAS)
        for t, expected in enumerate(people_a):
            assert_same_person(chosen[t], expected)

    def test_single_person_input_is_returned_unchanged(self, dgs):
        frames = [[person] for person in dgs["linguistik"]]
        frames[10] = []
        chosen = track_person(frames)
        for t, people in enumerate(frames):
            if people:
                assert_same_person(chosen[t], people[0])
            else:
                assert not any(chosen[t][name].any() for name in PARTS)


class TestLostTrack:
    def test_absent_person_gives_reselection(self, dgs):
        people_a, people_b = drifting_scene(dgs)
        frames = []
        for t in range(len(people_a)):
            if 50 <= t < 70:
                frames.append([people_b[t]])  # A out of view: only B, far away
            else:
                frames.append([people_a[t], people_b[t]] if t % 2 else [people_b[t], people_a[t]])
        chosen = track_person(frames, *CANVAS)
        for t in range(len(frames)):
            expected = people_a[t] if t < 50 else people_b[t]  # lost at 50 -> B; B is then followed
            assert_same_person(chosen[t], expected)

    def test_empty_frames_keep_the_track(self, dgs):
        people_a, people_b = drifting_scene(dgs)
        frames = [[] if 20 <= t < 30 else [people_b[t], people_a[t]] for t in range(len(people_a))]
        chosen = track_person(frames, *CANVAS)
        for t in range(len(frames)):
            if 20 <= t < 30:
                assert not any(chosen[t][name].any() for name in PARTS)
            else:
                assert_same_person(chosen[t], people_a[t])

    def test_jump_beyond_max_jump_reselects(self, dgs):
        base = dgs["gebaerden"]  # B is a shifted, smaller copy of A: sizes scale exactly
        centre = np.array(CANVAS, np.float32) / 2
        neck = np.median([p["body"][NECK, :2] for p in base], axis=0)
        half_diagonal = np.hypot(*CANVAS) / 2
        frames, people_a, people_b = [], [], []
        for t in range(60):
            # A: scale 0.6, 200 px left of the centre; at frame 30 it jumps 250 px up.
            a_neck = centre + np.array([-200.0, -250.0 if t >= 30 else 0.0])
            people_a.append(moved(base[t], 0.6, a_neck - 0.6 * neck))
            # B: scale 0.5, 150 px right of the centre.
            people_b.append(moved(base[t], 0.5, centre + np.array([150.0, 0.0]) - 0.5 * neck))
            frames.append([people_a[t], people_b[t]][:: 1 if t % 3 else -1])
        a_shoulder = np.linalg.norm(people_a[29]["body"][R_SHOULDER, :2] - people_a[29]["body"][L_SHOULDER, :2])
        jump = np.linalg.norm(people_a[30]["body"][NECK, :2] - people_a[29]["body"][NECK, :2])
        to_b = np.linalg.norm(people_b[30]["body"][NECK, :2] - people_a[29]["body"][NECK, :2])
        assert a_shoulder < jump < to_b  # both candidates beyond the default limit, A the nearer one

        def score(person):  # the documented selection score, computed here from the geometry
            body = person["body"]
            return upper_bbox_diagonal(body) * max(0.0, 1 - np.linalg.norm(body[NECK, :2] - centre) / half_diagonal)

        assert score(people_a[0]) > score(people_b[0]) and score(people_b[30]) > score(people_a[30])
        default = track_person(frames, *CANVAS)
        for t in range(60):
            assert_same_person(default[t], people_a[t] if t < 30 else people_b[t])
        # A larger explicit max_jump keeps following A (the nearest candidate) through the jump.
        generous = track_person(frames, *CANVAS, max_jump=float(jump) + 1.0)
        for t in range(60):
            assert_same_person(generous[t], people_a[t])


class TestSelection:
    @pytest.fixture
    def person(self, dgs):
        return dgs["gebaerden"][0]

    def place(self, person, scale, neck_at):
        return moved(person, scale, np.asarray(neck_at, np.float32) - scale * person["body"][NECK, :2])

    @pytest.mark.parametrize("order", [1, -1])
    def test_most_central_among_equal_sizes(self, person, order):
        central = self.place(person, 0.5, (660, 350))
        side = self.place(person, 0.5, (300, 350))
        chosen = track_person([[central, side][::order]], *CANVAS)[0]
        assert_same_person(chosen, central)

    @pytest.mark.parametrize("order", [1, -1])
    def test_largest_among_equally_central(self, person, order):
        small = self.place(person, 0.4, (440, 360))
        large = self.place(person, 0.7, (840, 360))  # same distance to the centre, mirrored
        chosen = track_person([[small, large][::order]], *CANVAS)[0]
        assert_same_person(chosen, large)

    def test_documented_trade_off(self, person):
        # score = size * (1 - d / half_diagonal): a person twice as large near a corner
        # (d ~ 0.9 half-diagonal) loses to a central one.
        central = self.place(person, 0.4, (640, 360))
        corner = self.place(person, 0.8, (640 - 0.9 * 640, 360 - 0.9 * 360))
        assert track_person([[corner, central]], *CANVAS)[0]["body"][NECK, 0] == central["body"][NECK, 0]

    def test_first_frame_with_people_decides(self, person):
        central = self.place(person, 0.5, (640, 360))
        side = self.place(person, 0.5, (1000, 360))
        frames = [[], [], [side, central], [central, side]]
        chosen = track_person(frames, *CANVAS)
        assert not chosen[0]["body"].any() and not chosen[1]["body"].any()
        assert_same_person(chosen[2], central) and assert_same_person(chosen[3], central)

    def test_person_without_keypoints_is_never_chosen(self, person):
        nobody = {name: np.zeros_like(person[name]) for name in PARTS}
        side = self.place(person, 0.5, (1100, 600))
        chosen = track_person([[nobody, side], [nobody]], *CANVAS)
        assert_same_person(chosen[0], side)
        assert not chosen[1]["body"].any()


class TestPersonRules:
    """``person=``: the choice the OpenPose path and the person-locked MediaPipe backend share."""

    @pytest.fixture
    def scene(self, dgs):
        base = dgs["gebaerden"][0]

        def place(scale, neck_x, t=0):
            person = dgs["gebaerden"][t]
            return moved(person, scale, np.asarray((neck_x, 360.0), np.float32) - scale * base["body"][NECK, :2])

        # small at the left, medium just right of the centre, large near the right edge
        return [[place(0.3, 250, t), place(0.5, 700, t), place(0.8, 1050, t)] for t in range(3)]

    @pytest.mark.parametrize("rule,expected", [("center", 1), ("largest", 2), ("left", 0), ("right", 2),
                                               (0, 0), (1, 1), (2, 2), (-1, 2), ("1", 1)])
    def test_rule_picks_and_the_choice_is_followed(self, scene, rule, expected):
        shuffled = [scene[0], scene[1][::-1], [scene[2][1], scene[2][2], scene[2][0]]]
        chosen = track_person(shuffled, *CANVAS, person=rule)
        for t in range(3):
            assert_same_person(chosen[t], scene[t][expected])

    def test_centre_score_against_an_independent_computation(self, scene):
        bodies = np.stack([person["body"] for person in scene[0]])
        anchors, valid = person_anchors(bodies)
        centre, half_diagonal = np.array(CANVAS) / 2, np.hypot(*CANVAS) / 2
        scores = [upper_bbox_diagonal(body) * max(0.0, 1 - np.linalg.norm(body[NECK, :2] - centre) / half_diagonal)
                  for body in bodies]
        assert choose_person(bodies, anchors, valid, *CANVAS, person="center") == int(np.argmax(scores))
        sizes = [upper_bbox_diagonal(body) for body in bodies]
        assert choose_person(bodies, anchors, valid, *CANVAS, person="largest") == int(np.argmax(sizes))

    def test_integer_rule_waits_for_enough_people(self, scene):
        frames = [scene[0][:1], scene[1][:2], scene[2]]
        chosen = track_person(frames, *CANVAS, person=2)
        assert not chosen[0]["body"].any() and not chosen[1]["body"].any()
        assert_same_person(chosen[2], scene[2][2])
        bodies = np.stack([person["body"] for person in scene[0]])
        assert choose_person(bodies, *person_anchors(bodies), *CANVAS, person=3) == -1
        assert choose_person(bodies, *person_anchors(bodies), *CANVAS, person=-4) == -1

    @pytest.mark.parametrize("bad", ["middle", "", 1.5, True, np.bool_(False), "track"])
    def test_bad_rules_raise(self, bad):
        with pytest.raises(ValueError, match="`person` must be one of center, largest, left, right or an integer.*Received"):
            check_person(bad)

    def test_none_asks_for_no_choice_and_the_trackers_follow_the_default(self, scene):
        assert check_person(None) is None and check_person(" None ") is None
        bodies = np.stack([person["body"] for person in scene[0]])
        anchors, valid = person_anchors(bodies)
        assert choose_person(bodies, anchors, valid, *CANVAS, person=None) == choose_person(
            bodies, anchors, valid, *CANVAS, person="center")
        for chosen, expected in zip(track_person(scene, *CANVAS, person=None), track_person(scene, *CANVAS)):
            assert_same_person(chosen, expected)


class TestAnchorsAndErrors:
    def test_anchor_fallbacks_hand_worked(self):
        body = np.zeros((4, 25, 3), np.float32)
        body[0, NECK] = (10, 20, 0.9)
        body[1, R_SHOULDER] = (0, 0, 1)
        body[1, L_SHOULDER] = (40, 10, 1)
        body[2, R_SHOULDER] = (0, 0, 1)
        body[2, 7] = (30, 60, 1)  # LWrist
        body[2, 10] = (500, 500, 1)  # RKnee: not an upper-body joint
        anchors, valid = person_anchors(body)
        np.testing.assert_allclose(anchors[:3], [[10, 20], [20, 5], [15, 30]])
        assert valid.tolist() == [True, True, True, False]
        hands = np.zeros((4, 42, 3), np.float32)
        hands[3, 0] = (7, 9, 1)
        anchors, valid = person_anchors(body, hands)
        assert valid[3] and anchors[3].tolist() == [7, 9]

    def test_bad_person_shape_names_the_frame(self):
        good = {"body": np.zeros((25, 3)), "hand_left": np.zeros((21, 3)), "hand_right": np.zeros((21, 3))}
        good["body"][NECK] = (1, 1, 1)
        with pytest.raises(ValueError, match=r"frame 1, person 0: `body` must have shape \(25, 3\).*Received"):
            track_person([[good], [{"body": np.zeros((18, 3))}]])
        with pytest.raises(ValueError, match="frame 0, person 1"):
            track_person([[good, [1, 2, 3]]])
        with pytest.raises(ValueError, match="max_jump"):
            track_person([[good]], max_jump=-1)
