"""Tests of the augmented pose vectors x_n (97), x_r / x_l (54) and x_dyn (129) (docs/architecture.md#body-pose-vector).

Hand-worked skeletons use image coordinates (y down), joints in UPPER_BODY order
(Neck, Nose, RShoulder, RElbow, RWrist, LShoulder, LElbow, LWrist).
"""

import math

import numpy as np
import pytest

from stadnet_keras.pose.descriptors import (
    BODY_ANATOMICAL_PAIRS,
    BODY_JOINT_NAMES,
    BODY_NON_ANATOMICAL_PAIRS,
    BODY_PAIRS,
    BODY_VECTOR_COLUMNS,
    BODY_VECTOR_DIM,
    DYNAMIC_COLUMNS,
    DYNAMIC_DIM,
    HAND_JOINTS,
    HAND_VECTOR_COLUMNS,
    HAND_VECTOR_DIM,
    body_pose_vector,
    dynamic_features,
    hand_pose_vector,
    line_of_best_fit,
    normalise_joints,
    upper_body,
)
from stadnet_keras.pose.keypoints import UPPER_BODY

PI = math.pi

# Standing with arms down ("attention"): the principal axis is vertical.
ATTENTION = np.array(
    [[200, 100], [200, 60], [160, 100], [160, 160], [160, 220], [240, 100], [240, 160], [240, 220]], np.float32
)
# T-pose: the principal axis is horizontal.
T_POSE = np.array(
    [[200, 100], [200, 60], [160, 100], [120, 100], [80, 100], [240, 100], [280, 100], [320, 100]], np.float32
)
ALL_PRESENT = np.ones((1, 8), bool)


def column(vector, name, layout="paper"):
    return vector[..., BODY_VECTOR_COLUMNS[layout].index(name)]


def random_poses(rng, frames):
    """Plausible random upper bodies (pixels) around a random position."""
    base = ATTENTION.astype(np.float64) - ATTENTION[0]
    poses = base[None] * rng.uniform(0.5, 2.0, (frames, 1, 1)) + rng.normal(0, 25, (frames, 8, 2))
    poses = poses + rng.uniform(300, 1200, (frames, 1, 2))
    return (np.round(poses * 64) / 64).astype(np.float32)  # multiples of 1/64 px: shifts below are exact


def pinhole(points_3d, fx=1060.0, fy=1060.0, cx=960.0, cy=540.0):
    """Project camera-frame points (metres, y down, z forward) to pixels."""
    return np.stack(
        [fx * points_3d[..., 0] / points_3d[..., 2] + cx, fy * points_3d[..., 1] / points_3d[..., 2] + cy], axis=-1
    )


# Upper body in metres relative to the Neck (y down), all at the Neck's depth.
POSE_3D = np.array(
    [[0, 0, 0], [0.02, -0.22, 0], [-0.19, 0.02, 0], [-0.30, 0.25, 0], [-0.12, 0.05, 0],
     [0.19, 0.02, 0], [0.35, -0.15, 0], [0.30, -0.42, 0]]
)


# --------------------------------------------------------------------------- dimensions and tables
@pytest.mark.parametrize("layout", ["paper", "released"])
def test_dimensions_both_layouts(layout):
    xy = random_poses(np.random.default_rng(0), 6)
    present = np.ones((6, 8), bool)
    assert body_pose_vector(xy, present, layout=layout).shape == (6, BODY_VECTOR_DIM) == (6, 97)
    features = dynamic_features(xy, present, np.full(6, 2.0), fps=12.0, layout=layout)
    assert features.shape == (6, DYNAMIC_DIM) == (6, 129) and features.dtype == np.float32
    assert len(set(BODY_VECTOR_COLUMNS[layout])) == 97 and len(set(DYNAMIC_COLUMNS[layout])) == 129
    for side in ("right", "left"):
        vector = hand_pose_vector(xy, present, side=side)
        assert vector.shape == (6, HAND_VECTOR_DIM) == (6, 54) and vector.dtype == np.float32
        assert len(set(HAND_VECTOR_COLUMNS[side])) == 54


def test_column_tables_follow_design():
    assert len(BODY_PAIRS) == 28 and len(BODY_ANATOMICAL_PAIRS) == 7 and len(BODY_NON_ANATOMICAL_PAIRS) == 21
    assert BODY_JOINT_NAMES == ("Neck", "Nose", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist")
    paper, released = BODY_VECTOR_COLUMNS["paper"], BODY_VECTOR_COLUMNS["released"]
    counts = lambda columns, prefix: sum(c.startswith(prefix) for c in columns)  # noqa: E731
    assert [counts(paper, p) for p in ("vec_", "length:", "angle:", "line_angle:")] == [42, 21, 6, 28]
    assert [counts(released, p) for p in ("vec_", "length:", "angle:", "line_angle:")] == [56, 28, 6, 7]
    assert "vec_x:Neck-Nose" not in paper and paper[:2] == ("vec_x:Neck-RElbow", "vec_y:Neck-RElbow")
    assert released[:2] == ("vec_x:Neck-Nose", "vec_y:Neck-Nose")
    assert released[-7:] == tuple(f"line_angle:{a}-{b}" for a, b in [
        ("Neck", "Nose"), ("Neck", "RShoulder"), ("RShoulder", "RElbow"), ("RElbow", "RWrist"),
        ("Neck", "LShoulder"), ("LShoulder", "LElbow"), ("LElbow", "LWrist")])
    assert [BODY_JOINT_NAMES[i] for i in HAND_JOINTS["left"]] == [
        "Nose", "Neck", "LShoulder", "LElbow", "LWrist", "RShoulder"]
    assert DYNAMIC_COLUMNS["paper"][97:99] == ("velocity_x:Neck", "velocity_y:Neck")
    assert DYNAMIC_COLUMNS["paper"][113] == "acceleration_x:Neck"


def test_upper_body_order_and_threshold():
    body = np.zeros((2, 25, 3), np.float32)
    for position, index in enumerate(UPPER_BODY):
        body[:, index] = [10 * index, 100 + index, 0.5 + 0.05 * position]
    body[1, UPPER_BODY[3], 2] = 0.1
    xy, present = upper_body(body, threshold=0.2)
    assert xy.shape == (2, 8, 2) and xy.dtype == np.float32
    np.testing.assert_array_equal(xy[0, 0], [10, 101])  # Neck (OpenPose 1) first
    np.testing.assert_array_equal(xy[0, 1], [0, 100])  # Nose (OpenPose 0) second
    assert present[0].all() and not present[1, 3] and present[1, [0, 1, 2, 4]].all()
    np.testing.assert_array_equal(xy[1, 3], [0, 0])


# --------------------------------------------------------------------------- hand-worked values
def test_attention_pose_hand_worked():
    # Scatter of the 8 joints: S_xx = 9600, S_yy = 24800, S_xy = 0 -> vertical line,
    # oriented towards the Nose (above the Neck): u = (0, -1).
    xy = ATTENTION[None]
    direction, valid = line_of_best_fit(xy, ALL_PRESENT)
    np.testing.assert_allclose(direction[0], [0, -1], atol=1e-7)
    assert valid[0]
    for layout in ("paper", "released"):
        vector = body_pose_vector(xy, ALL_PRESENT, layout=layout)[0]
        expected = {
            "vec_x:Nose-RShoulder": -40, "vec_y:Nose-RShoulder": 40, "length:Nose-RShoulder": 40 * math.sqrt(2),
            "vec_x:Neck-RElbow": -40, "vec_y:Neck-RElbow": 60, "length:Neck-RElbow": math.sqrt(5200),
            "vec_x:RShoulder-LElbow": 80, "vec_y:RShoulder-LElbow": 60, "length:RShoulder-LElbow": 100,
            "length:RWrist-LWrist": 80,
            "angle:Nose-Neck-RShoulder": PI / 2, "angle:Nose-Neck-LShoulder": PI / 2,
            "angle:Neck-RShoulder-RElbow": PI / 2, "angle:RShoulder-RElbow-RWrist": PI,
            "angle:Neck-LShoulder-LElbow": PI / 2, "angle:LShoulder-LElbow-LWrist": PI,
            "line_angle:Neck-Nose": 0.0, "line_angle:Neck-RShoulder": PI / 2,
            "line_angle:RShoulder-RElbow": PI, "line_angle:RElbow-RWrist": PI,
        }
        if layout == "paper":
            expected.update({
                "line_angle:RShoulder-LElbow": math.acos(-0.6), "line_angle:Nose-RShoulder": 3 * PI / 4,
                "line_angle:RWrist-LWrist": PI / 2, "line_angle:Nose-RWrist": math.acos(-160 / math.hypot(40, 160)),
            })
        else:
            expected.update({"vec_x:Neck-Nose": 0, "vec_y:Neck-Nose": -40, "length:Neck-Nose": 40})
        for name, value in expected.items():
            assert column(vector, name, layout) == pytest.approx(value, abs=1e-5), name


def test_t_pose_hand_worked_and_tie_break():
    # Horizontal principal axis (S_xx = 44800 > S_yy = 1400, S_xy = 0), perpendicular to
    # Nose - Neck and to image up: the documented last tie-break gives u = (+1, 0).
    xy = T_POSE[None]
    direction, _ = line_of_best_fit(xy, ALL_PRESENT)
    np.testing.assert_allclose(direction[0], [1, 0], atol=1e-7)
    vector = body_pose_vector(xy, ALL_PRESENT, layout="released")[0]
    expected = {
        "vec_x:Neck-RShoulder": -40, "vec_y:Neck-RShoulder": 0, "length:RWrist-LWrist": 240,
        "vec_x:RElbow-LWrist": 200, "length:Nose-LWrist": math.hypot(120, 40),
        "angle:Nose-Neck-RShoulder": PI / 2, "angle:Neck-RShoulder-RElbow": PI, "angle:RShoulder-RElbow-RWrist": PI,
        "line_angle:Neck-Nose": PI / 2, "line_angle:Neck-RShoulder": PI, "line_angle:Neck-LShoulder": 0.0,
        "line_angle:LElbow-LWrist": 0.0,
    }
    for name, value in expected.items():
        assert column(vector, name, "released") == pytest.approx(value, abs=1e-5), name


def test_line_follows_nose_then_image_up():
    upside_down = (2 * ATTENTION[0] - ATTENTION)[None]  # rotated 180 degrees about the Neck
    vector = body_pose_vector(upside_down, ALL_PRESENT)[0]
    # The line follows the Nose (now below the Neck): angles unchanged by the rotation.
    angles = [i for i, name in enumerate(BODY_VECTOR_COLUMNS["paper"]) if "angle" in name]
    np.testing.assert_allclose(vector[angles], body_pose_vector(ATTENTION[None], ALL_PRESENT)[0, angles], atol=1e-5)
    assert column(vector, "line_angle:RShoulder-RElbow") == pytest.approx(PI, abs=1e-6)
    no_nose = ALL_PRESENT.copy()
    no_nose[0, 1] = False
    direction, _ = line_of_best_fit(upside_down, no_nose)
    np.testing.assert_allclose(direction[0], [0, -1], atol=1e-7)  # image up
    vector = body_pose_vector(upside_down, no_nose)[0]
    assert column(vector, "line_angle:RShoulder-RElbow") == pytest.approx(0.0, abs=1e-6)  # arm points up
    assert column(vector, "line_angle:Neck-RShoulder") == pytest.approx(PI / 2, abs=1e-6)
    assert column(vector, "line_angle:Neck-Nose") == 0.0 and column(vector, "angle:Nose-Neck-RShoulder") == 0.0


def test_line_angles_match_svd_line():
    rng = np.random.default_rng(1)
    xy = random_poses(rng, 25)
    present = rng.random((25, 8)) > 0.15
    vector = body_pose_vector(xy, present, layout="paper")
    names = BODY_VECTOR_COLUMNS["paper"]
    for frame in range(25):
        points = xy[frame][present[frame]].astype(np.float64)
        if len(points) < 2:
            assert np.all(vector[frame, names.index("line_angle:Neck-Nose"):] == 0)
            continue
        _, _, vt = np.linalg.svd(points - points.mean(axis=0))
        u = vt[0]
        reference = xy[frame, 1] - xy[frame, 0] if present[frame, :2].all() else np.array([0.0, -1.0])
        u = -u if u @ reference < 0 else u
        for a, b in BODY_PAIRS:
            value = vector[frame, names.index(f"line_angle:{BODY_JOINT_NAMES[a]}-{BODY_JOINT_NAMES[b]}")]
            if not (present[frame, a] and present[frame, b]):
                assert value == 0.0
                continue
            v = (xy[frame, b] - xy[frame, a]).astype(np.float64)
            assert value == pytest.approx(math.acos(np.clip(v @ u / np.linalg.norm(v), -1, 1)), abs=2e-4)


def test_hand_vector_hand_worked_and_mirror():
    xy = ATTENTION[None]
    right = hand_pose_vector(xy, ALL_PRESENT, "right")[0]
    names = HAND_VECTOR_COLUMNS["right"]
    value = lambda name: right[names.index(name)]  # noqa: E731
    assert (value("vec_x:Nose-Neck"), value("vec_y:Nose-Neck"), value("length:Nose-Neck")) == (0, 40, 40)
    assert value("length:RShoulder-LShoulder") == pytest.approx(80)
    assert value("angle:Nose-Neck-RShoulder") == pytest.approx(PI / 2)
    assert value("angle:RShoulder-Neck-LShoulder") == pytest.approx(PI)
    assert value("angle:RShoulder-RElbow-RWrist") == pytest.approx(PI)
    # Line through the 6 joints: its Nose-oriented direction from the SVD, by hand below.
    points = xy[0, list(HAND_JOINTS["right"])].astype(np.float64)
    _, _, vt = np.linalg.svd(points - points.mean(axis=0))
    u = vt[0] if vt[0] @ (xy[0, 1] - xy[0, 0]) >= 0 else -vt[0]
    nose_neck = np.array([0.0, 40.0])
    assert value("line_angle:Nose-Neck") == pytest.approx(math.acos(nose_neck @ u / 40), abs=1e-5)
    # Mirroring the person (x -> 400 - x, right <-> left) maps x_l onto x_r with x negated.
    swap = [0, 1, 5, 6, 7, 2, 3, 4]
    rng = np.random.default_rng(2)
    poses = random_poses(rng, 10)
    mirrored = poses[:, swap].copy()
    mirrored[..., 0] = 400 - mirrored[..., 0]
    present = rng.random((10, 8)) > 0.1
    right, left = hand_pose_vector(poses, present, "right"), hand_pose_vector(mirrored, present[:, swap], "left")
    sign = np.ones(54, np.float32)
    sign[0:30:2] = -1
    np.testing.assert_allclose(left, right * sign, atol=1e-3)


# --------------------------------------------------------------------------- invariances
@pytest.mark.parametrize("layout", ["paper", "released"])
def test_translation_invariance(layout):
    rng = np.random.default_rng(3)
    xy = random_poses(rng, 20)
    present = rng.random((20, 8)) > 0.1
    shift = np.array([-287.5, 913.25], np.float32)
    original, moved = body_pose_vector(xy, present, layout), body_pose_vector(xy + shift, present, layout)
    angles = [i for i, name in enumerate(BODY_VECTOR_COLUMNS[layout]) if "angle" in name]
    np.testing.assert_allclose(moved[:, angles], original[:, angles], atol=1e-4)
    np.testing.assert_allclose(moved, original, atol=1e-3)  # vectors and lengths too
    for side in ("left", "right"):
        np.testing.assert_allclose(hand_pose_vector(xy + shift, present, side), hand_pose_vector(xy, present, side),
                                   atol=1e-3)
    depth = rng.uniform(1.0, 4.0, 20)
    np.testing.assert_allclose(
        dynamic_features(xy + shift, present, depth, 15.0, layout), dynamic_features(xy, present, depth, 15.0, layout),
        atol=2e-3,
    )


def test_angles_invariant_to_rotation():
    rng = np.random.default_rng(4)
    xy = random_poses(rng, 10).astype(np.float64)
    angle = 0.7
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    rotated = ((xy - 500) @ rotation.T + 500).astype(np.float32)
    present = np.ones((10, 8), bool)
    original, turned = body_pose_vector(xy, present), body_pose_vector(rotated, present)
    keep = [i for i, name in enumerate(BODY_VECTOR_COLUMNS["paper"]) if not name.startswith("vec_")]
    np.testing.assert_allclose(turned[:, keep], original[:, keep], atol=1e-3)


def test_normalised_joints_invariant_to_distance():
    # The same planar pose at 2 m and 4 m (and at different lateral offsets), projected
    # with fx = fy = 1060, cx = 960, cy = 540, normalised with the true Neck depth.
    near = POSE_3D + [0.3, -0.1, 2.0]
    far = POSE_3D + [-0.5, 0.2, 4.0]
    xy_near, xy_far = pinhole(near)[None], pinhole(far)[None]
    present = ALL_PRESENT
    assert abs(xy_near[0, 4, 0] - xy_near[0, 0, 0]) > 1.9 * abs(xy_far[0, 4, 0] - xy_far[0, 0, 0])
    p_near = normalise_joints(xy_near, present, np.array([2.0]))
    p_far = normalise_joints(xy_far, present, np.array([4.0]))
    np.testing.assert_allclose(p_near, p_far, rtol=1e-5, atol=1e-4)
    # Multiplying by depth / 1.5 m gives fx * (X - X_neck) / 1.5.
    np.testing.assert_allclose(p_near[0], 1060 * POSE_3D[:, :2] / 1.5, rtol=1e-5, atol=1e-3)
    # A pose with depth relief is invariant up to the perspective effect |dz| / Z.
    relief = POSE_3D.copy()
    relief[[3, 4, 6, 7], 2] = [-0.15, -0.3, -0.1, -0.2]
    p_near = normalise_joints(pinhole(relief + [0, 0, 2.0])[None], present, np.array([2.0]))[0]
    p_far = normalise_joints(pinhole(relief + [0, 0, 4.0])[None], present, np.array([4.0]))[0]
    planar = 1060 * relief[:, :2] / 1.5
    assert np.all(np.abs(p_near - p_far) <= np.abs(planar) * 0.3 / (2.0 - 0.3) + 1e-3)


def test_dynamic_features_invariant_to_distance():
    frames = 9
    time = np.arange(frames)[:, None, None]
    motion = np.zeros((frames, 8, 3))
    motion[:, 4] = np.concatenate([0.02 * time[:, 0], 0.01 * time[:, 0] ** 2, 0 * time[:, 0]], axis=-1)
    poses = POSE_3D[None] + motion
    present = np.ones((frames, 8), bool)
    near = dynamic_features(pinhole(poses + [0.1, 0, 2.0]), present, np.full(frames, 2.0), fps=30.0)
    far = dynamic_features(pinhole(poses + [-0.2, 0.1, 4.0]), present, np.full(frames, 4.0), fps=30.0)
    np.testing.assert_allclose(near, far, rtol=1e-4, atol=2e-2)
    assert np.abs(near[:, 97:]).max() > 1.0  # the motion does show up in the dynamic part


# --------------------------------------------------------------------------- missing joints
def test_missing_joint_zeroes_exactly_its_quantities():
    rng = np.random.default_rng(6)
    xy = random_poses(rng, 5)
    full = body_pose_vector(xy, np.ones((5, 8), bool), "released")
    for missing_position, missing_name in enumerate(BODY_JOINT_NAMES):
        present = np.ones((5, 8), bool)
        present[:, missing_position] = False
        garbage = xy.copy()
        garbage[:, missing_position] = np.nan  # coordinates of a missing joint are ignored
        vector = body_pose_vector(garbage, present, "released")
        assert np.all(np.isfinite(vector))
        for index, name in enumerate(BODY_VECTOR_COLUMNS["released"]):
            joints = name.split(":")[1].split("-")
            if missing_name in joints:
                assert np.all(vector[:, index] == 0), name
            elif not name.startswith("line_angle"):  # the line itself depends on all present joints
                np.testing.assert_allclose(vector[:, index], full[:, index], rtol=1e-5, atol=1e-3, err_msg=name)


def test_all_missing_and_single_joint_frames_are_zero():
    xy = np.full((3, 8, 2), 123.0, np.float32)
    present = np.zeros((3, 8), bool)
    present[1, 2] = True  # one joint: no pair, no line
    for layout in ("paper", "released"):
        vector = body_pose_vector(xy, present, layout)
        assert np.all(vector == 0) and np.all(np.isfinite(vector))
        features = dynamic_features(xy, present, np.array([np.nan, 2.0, 0.0]), fps=10.0, layout=layout)
        assert np.all(features == 0)
    for side in ("left", "right"):
        assert np.all(hand_pose_vector(xy, present, side) == 0)
    _, valid = line_of_best_fit(xy, present)
    assert not valid.any()


def test_coincident_joints_give_no_nan():
    xy = np.full((1, 8, 2), 50.0, np.float32)
    vector = body_pose_vector(xy, ALL_PRESENT)
    assert np.all(np.isfinite(vector)) and np.all(vector == 0)


def test_normalise_joints_neck_root_and_missing():
    xy = ATTENTION[None].repeat(3, axis=0)
    present = np.ones((3, 8), bool)
    present[1, 4] = False
    present[2, 0] = False  # no Neck: the whole frame is zero
    result = normalise_joints(xy, present, np.array([3.0, 1.5, np.nan]))
    assert result.dtype == np.float32
    np.testing.assert_array_equal(result[:, 0], 0.0)
    np.testing.assert_allclose(result[0], (ATTENTION - ATTENTION[0]) * 2.0)
    np.testing.assert_array_equal(result[1, 4], 0.0)
    np.testing.assert_allclose(result[1, 3], ATTENTION[3] - ATTENTION[0])
    np.testing.assert_array_equal(result[2], 0.0)
    with pytest.raises(ValueError, match="frame 0.*Received"):
        normalise_joints(xy, present, np.array([0.0, 1.0, 1.0]))


# --------------------------------------------------------------------------- velocity / acceleration
def wrist_motion(positions):
    """A still body whose RWrist (position 4) follows ``positions (T, 2)``."""
    xy = np.repeat(ATTENTION[None].astype(np.float64), len(positions), axis=0)
    xy[:, 4] = positions
    return xy.astype(np.float32)


def test_velocity_of_linear_motion():
    frames, fps, depth = 10, 25.0, 3.0
    scale = depth / 1.5
    step = np.array([3.0, -2.0])  # pixels per frame
    positions = ATTENTION[4] + step * np.arange(frames)[:, None]
    features = dynamic_features(wrist_motion(positions), np.ones((frames, 8), bool), np.full(frames, depth), fps)
    names = DYNAMIC_COLUMNS["paper"]
    velocity = features[:, [names.index("velocity_x:RWrist"), names.index("velocity_y:RWrist")]]
    acceleration = features[:, [names.index("acceleration_x:RWrist"), names.index("acceleration_y:RWrist")]]
    # dp^/dt = step * scale * fps; the feature is p^_{k+1} - p^_{k-1} times fps = 2 dp^/dt.
    derivative = step * scale * fps
    np.testing.assert_allclose(velocity[1:-1], np.tile(2 * derivative, (frames - 2, 1)), rtol=1e-5)
    np.testing.assert_allclose(velocity[[0, -1]], np.tile(derivative, (2, 1)), rtol=1e-5)  # edge replicated
    np.testing.assert_allclose(acceleration[2:-2], 0.0, atol=1e-3)
    np.testing.assert_allclose(acceleration[0], 2 * step * scale * fps, rtol=1e-5)  # p2 + p0 - 2 p0
    np.testing.assert_allclose(acceleration[1], step * scale * fps, rtol=1e-5)  # p3 + p0 - 2 p1
    still = [i for i, name in enumerate(names[97:]) if not name.endswith(":RWrist")]
    np.testing.assert_array_equal(features[:, 97:][:, still], 0.0)


def test_velocity_and_acceleration_of_quadratic_motion():
    frames, fps, depth = 12, 30.0, 1.5
    k = np.arange(frames, dtype=np.float64)
    a, b, c = np.array([300.0, 400.0]), np.array([1.0, 2.0]), np.array([0.5, -0.25])
    positions = a + b * k[:, None] + c * k[:, None] ** 2
    features = dynamic_features(wrist_motion(positions), np.ones((frames, 8), bool), np.full(frames, depth), fps)
    names = DYNAMIC_COLUMNS["released"]
    velocity = features[:, [names.index("velocity_x:RWrist"), names.index("velocity_y:RWrist")]]
    acceleration = features[:, [names.index("acceleration_x:RWrist"), names.index("acceleration_y:RWrist")]]
    time = k / fps
    # p(t) = a + b fps t + c fps^2 t^2: p'(t) = b fps + 2 c fps^2 t, p'' = 2 c fps^2.
    first = b * fps + 2 * c * fps**2 * time[:, None]
    second = 2 * c * fps**2
    np.testing.assert_allclose(velocity[1:-1], 2 * first[1:-1], rtol=1e-4)  # central difference exact
    np.testing.assert_allclose(acceleration[2:-2], np.tile(4 * second / fps, (frames - 4, 1)), rtol=1e-4)
    np.testing.assert_allclose(acceleration[2:-2], np.tile(8 * c * fps, (frames - 4, 1)), rtol=1e-4)


def test_dynamic_features_missing_neighbour_and_neck():
    frames = 7
    positions = ATTENTION[4] + np.array([1.0, 0.0]) * np.arange(frames)[:, None] ** 2
    xy = wrist_motion(positions)
    present = np.ones((frames, 8), bool)
    present[3, 4] = False  # wrist missing at frame 3
    present[5, 0] = False  # neck missing at frame 5: the whole frame counts as missing
    features = dynamic_features(xy, present, np.full(frames, 1.5), fps=10.0)
    names = DYNAMIC_COLUMNS["paper"]
    vx = features[:, names.index("velocity_x:RWrist")]
    ax = features[:, names.index("acceleration_x:RWrist")]
    np.testing.assert_array_equal(vx[[2, 3, 4, 5, 6]], 0.0)  # touch frame 3 or 5
    assert vx[1] == pytest.approx(40.0)  # (p2 - p0) * fps = (4 - 0) px * 10
    np.testing.assert_array_equal(ax[[1, 3, 5]], 0.0)  # frame 1 uses frame 3; 3 and 5 are missing themselves
    # x = k^2 px: frame 0 uses 2, 0 (clipped), 0; frame 2 uses 4, 0, 2; 4 uses 6, 2, 4; 6 uses 6 (clipped), 4, 6
    expected = [(4 + 0 - 0) * 10.0, (16 + 0 - 8) * 10.0, (36 + 4 - 32) * 10.0, (36 + 16 - 72) * 10.0]
    np.testing.assert_allclose(ax[[0, 2, 4, 6]], expected)
    np.testing.assert_array_equal(features[5], 0.0)
    assert np.all(np.isfinite(features))


# --------------------------------------------------------------------------- consistency and bad input
def test_vectorised_equals_frame_by_frame():
    rng = np.random.default_rng(8)
    xy = random_poses(rng, 12)
    present = rng.random((12, 8)) > 0.2
    for layout in ("paper", "released"):
        batch = body_pose_vector(xy, present, layout)
        for frame in range(12):
            single = body_pose_vector(xy[frame:frame + 1], present[frame:frame + 1], layout)[0]
            np.testing.assert_allclose(batch[frame], single, rtol=1e-6, atol=1e-6)


def test_bad_input_raises():
    with pytest.raises(ValueError, match=r"\(T, 8, 2\).*Received"):
        body_pose_vector(np.zeros((3, 7, 2)), np.ones((3, 7), bool))
    with pytest.raises(ValueError, match="present.*Received"):
        body_pose_vector(np.zeros((3, 8, 2)), np.ones((3, 7), bool))
    with pytest.raises(ValueError, match="layout.*Received"):
        body_pose_vector(np.zeros((3, 8, 2)), np.ones((3, 8), bool), layout="other")
    with pytest.raises(ValueError, match="side.*Received"):
        hand_pose_vector(np.zeros((3, 8, 2)), np.ones((3, 8), bool), side="middle")
    with pytest.raises(ValueError, match="fps.*Received"):
        dynamic_features(np.zeros((3, 8, 2)), np.ones((3, 8), bool), np.ones(3), fps=0)
    with pytest.raises(ValueError, match="neck_depth.*Received"):
        dynamic_features(np.zeros((3, 8, 2)), np.ones((3, 8), bool), np.ones(4), fps=10)
    with pytest.raises(ValueError, match="NaN.*Received"):
        body_pose_vector(np.full((1, 8, 2), np.nan), np.ones((1, 8), bool))
    with pytest.raises(ValueError, match=r"\(T, 25, 3\).*Received"):
        upper_body(np.zeros((2, 18, 3)))
