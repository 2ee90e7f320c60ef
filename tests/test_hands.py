"""Focus on Hands: centres, box sides, orientation and oriented crops (docs/architecture.md#hand-crops, paper §5.2)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stadnet_keras import clip
from stadnet_keras.hands import (
    CENTRE_SOURCES,
    FOCAL_LENGTH,
    HAND_EXTENT,
    box_sides,
    crop_hands,
    crop_matrices,
    forearm_angles,
    hand_centres,
    hand_locations,
    points_in_boxes,
)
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
)

RED = (255, 0, 0)


# --------------------------------------------------------------------------- helpers
def _body(frames: int, joints: dict) -> np.ndarray:
    body = np.zeros((frames, 25, 3), np.float32)
    for index, (x, y) in joints.items():
        body[:, index] = (x, y, 1.0)
    return body


def _hand_around(frames: int, centre, spread: float = 0.0, seed: int = 0) -> np.ndarray:
    """21 keypoints whose mean is exactly ``centre``."""
    rng = np.random.default_rng(seed)
    offsets = rng.normal(0.0, 1.0, (21, 2)) * spread
    offsets -= offsets.mean(axis=0)
    hand = np.zeros((frames, 21, 3), np.float32)
    hand[:, :, :2] = np.asarray(centre, np.float64) + offsets
    hand[:, :, 2] = 1.0
    return hand


def _depth_for_side(side_ref: float) -> float:
    return FOCAL_LENGTH * HAND_EXTENT / side_ref


def _crop_one(image, centre_orig, side_ref, angle, size=224, present=True):
    """Crop one frame; ``centre_orig`` in the image's pixels (scaled to the reference frame here)."""
    height = image.shape[0]
    centre_ref = np.asarray(centre_orig, np.float64) * 1080.0 / height
    return crop_hands(image[None], [centre_ref], [side_ref], [angle], [present], height, size)[0]


def _smooth_scene(height: int, width: int) -> np.ndarray:
    """A smooth, asymmetric RGB scene defined in reference-frame coordinates.

    Pixel ``(x, y)`` of a frame with ``height`` rows shows the scene at reference
    coordinates ``(x, y) * 1080 / height`` (the keypoint convention), so the same scene
    can be sampled at any resolution.
    """
    scale = 1080.0 / height
    ys, xs = np.meshgrid(np.arange(height) * scale, np.arange(width) * scale, indexing="ij")
    image = np.zeros((height, width, 3), np.float64)
    image += 40.0 + 60.0 * (xs / (width * scale))[..., None] * np.array([1.0, 0.5, 0.2])
    blobs = [
        ((720, 540), 70, (200, 40, 40)),
        ((790, 500), 35, (20, 200, 60)),
        ((670, 600), 45, (30, 60, 220)),
        ((760, 620), 25, (180, 180, 0)),
    ]
    for (cx, cy), sigma, colour in blobs:
        weight = np.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2.0 * sigma**2))
        image += weight[..., None] * np.asarray(colour, np.float64)
    return np.clip(image, 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------- centres
def test_hand_centre_is_mean_of_present_keypoints():
    hand = np.zeros((1, 21, 3), np.float32)
    hand[0, 0] = (10, 20, 0.9)
    hand[0, 5] = (30, 40, 0.5)
    hand[0, 9] = (50, 0, 0.2)
    hand[0, 12] = (999, 999, 0.0)  # missing: ignored
    body = _body(1, {R_ELBOW: (0, 0), R_WRIST: (500, 500)})
    centres, present = hand_centres(body, hand, "right")
    np.testing.assert_allclose(centres, [[30.0, 20.0]], atol=1e-5)
    assert present.tolist() == [True]
    # A threshold drops low-confidence keypoints: (10, 20) and (30, 40) remain.
    centres, _ = hand_centres(body, hand, "right", threshold=0.3)
    np.testing.assert_allclose(centres, [[20.0, 30.0]], atol=1e-5)


def test_hand_centre_fallbacks_and_absence():
    no_hand = np.zeros((4, 21, 3), np.float32)
    body = np.zeros((4, 25, 3), np.float32)
    body[0, L_ELBOW] = (100, 200, 1)
    body[0, L_WRIST] = (130, 160, 1)  # forearm (30, -40): half further -> (145, 140)
    body[1, L_WRIST] = (70, 80, 1)  # wrist only -> the wrist
    body[2, L_ELBOW] = (70, 80, 1)  # elbow only -> absent
    body[3, R_ELBOW] = (100, 200, 1)  # the other arm only -> absent for the left side
    body[3, R_WRIST] = (100, 100, 1)
    centres, present = hand_centres(body, no_hand, "left")
    np.testing.assert_allclose(centres[:2], [[145.0, 140.0], [70.0, 80.0]], atol=1e-5)
    assert present.tolist() == [True, True, False, False]
    np.testing.assert_array_equal(centres[2:], 0.0)
    _, right_present = hand_centres(body, no_hand, "right")
    assert right_present.tolist() == [False, False, False, True]


def test_order_of_preference_hand_worked():
    # Seven frames, one per branch; the right arm: elbow (100, 300) -> wrist (100, 200).
    frames = 7
    body = _body(frames, {R_ELBOW: (100, 300), R_WRIST: (100, 200)})
    body[5, R_ELBOW] = 0.0  # wrist only
    body[6, [R_ELBOW, R_WRIST]] = 0.0  # nothing
    hand = np.zeros((frames, 21, 3), np.float32)
    hand[[0, 2, 3]] = _hand_around(3, (120, 150), spread=4.0)
    pose_hand = np.zeros((frames, 4, 3), np.float32)
    # wrist (100, 200), pinky (80, 170), index (110, 160), thumb: knuckle midpoint (95, 165)
    pose_hand[[0, 1, 2]] = [(100, 200, 0.9), (80, 170, 0.9), (110, 160, 0.9), (120, 180, 0.9)]
    held = np.array([False, False, True, True, False, False, False])
    located = hand_locations(body, hand, "right", pose_hand=pose_hand, hand_held=held)
    sources = [CENTRE_SOURCES[code] for code in located["source"]]
    # 0 seen hand; 1 pose points only; 2 held hand + pose points; 3 held hand only;
    # 4 forearm; 5 wrist alone; 6 absent.
    assert sources == ["hand", "pose_hand", "pose_hand", "held", "forearm", "wrist", "absent"]
    expected = [(120, 150), (95, 165), (95, 165), (120, 150), (100, 150), (100, 200), (0, 0)]
    np.testing.assert_allclose(located["centres"], expected, atol=1e-4)
    assert located["present"].tolist() == [True] * 6 + [False]
    # The forearm points up (90) wherever it is known; frame 5 has no elbow and no pose points.
    np.testing.assert_allclose(located["angles"], [90.0] * 7, atol=1e-4)
    # hand_centres is the same choice; without `hand_held` every present hand counts as seen.
    centres, present = hand_centres(body, hand, "right", pose_hand=pose_hand, hand_held=held)
    np.testing.assert_array_equal(centres, located["centres"])
    np.testing.assert_allclose(hand_centres(body, hand, "right", pose_hand=pose_hand)[0][2], (120, 150), atol=1e-4)


def test_pose_hand_reach_axis_and_missing_knuckle():
    body = _body(3, {R_WRIST: (100, 200)})  # no elbow: the orientation comes from the hand axis
    pose_hand = np.zeros((3, 4, 3), np.float32)
    pose_hand[:, :3] = [(100, 200, 1), (90, 190, 1), (110, 190, 1)]  # knuckles 10 px above the wrist
    pose_hand[2, 1] = 0.0  # a missing knuckle: the pose points are not used
    located = hand_locations(body, np.zeros((3, 21, 3)), "right", pose_hand=pose_hand, pose_hand_reach=2.0)
    np.testing.assert_allclose(located["centres"][:2], [(100, 180), (100, 180)], atol=1e-4)
    assert CENTRE_SOURCES[located["source"][2]] == "wrist"
    np.testing.assert_allclose(located["angles"], [90.0, 90.0, 90.0], atol=1e-4)  # wrist -> knuckles points up
    pose_hand[1, :3, 0] += [0, 10, 10]  # knuckles up and to the right: 45 degrees
    assert hand_locations(body, np.zeros((3, 21, 3)), "right", pose_hand=pose_hand)["angles"][1] == pytest.approx(45.0)


# --------------------------------------------------------------------------- angles, sides
def test_forearm_angles_inclination_to_horizontal():
    directions = [(10, 0), (0, -10), (-10, 0), (0, 10), (10, 10), (-5, -5)]
    expected = [0.0, 90.0, 180.0, -90.0, -45.0, 135.0]
    body = np.zeros((len(directions) + 2, 25, 3), np.float32)
    for frame, (dx, dy) in enumerate(directions):
        body[frame, R_ELBOW] = (200, 200, 1)
        body[frame, R_WRIST] = (200 + dx, 200 + dy, 1)
    body[-2, R_ELBOW] = (200, 200, 1)  # wrist missing -> no rotation (90)
    body[-1, R_WRIST] = (200, 200, 1)  # elbow missing -> no rotation
    np.testing.assert_allclose(forearm_angles(body, "right"), expected + [90.0, 90.0], atol=1e-4)
    assert np.all(forearm_angles(body, "left") == 90.0)


def test_box_sides_follow_inverse_depth_and_clip():
    depths = np.array([1.0, 1.3, 2.0, 4.0])
    sides = box_sides(depths)
    np.testing.assert_allclose(sides, 1060.0 * 0.26 / depths, rtol=1e-6)
    assert np.all(np.diff(sides) < 0), "boxes must shrink as depth grows"
    clipped = box_sides([0.05, 100.0], min_side=50.0, max_side=400.0)
    np.testing.assert_allclose(clipped, [400.0, 50.0])
    fallback = box_sides([np.nan, 0.0, -1.0, np.inf], default_depth=2.0)
    np.testing.assert_allclose(fallback, [137.8] * 4, rtol=1e-6)


# --------------------------------------------------------------------------- crops
def test_crop_lands_on_marked_square_and_equals_resize():
    image = np.full((1080, 1440, 3), 90, np.uint8)
    image[455:556, 655:756] = RED  # 101-px red square
    side = 212.0  # integer box in original pixels (H = 1080 = reference)
    x0, y0 = 600, 400
    centre = (x0 + (side - 1) / 2, y0 + (side - 1) / 2)
    crop = _crop_one(image, centre, side, 90.0)
    assert crop.shape == (224, 224, 3) and crop.dtype == np.uint8
    # Independent computation: an upright box is a plain slice + resize.
    expected = cv2.resize(image[y0 : y0 + 212, x0 : x0 + 212], (224, 224), interpolation=cv2.INTER_LINEAR)
    assert np.abs(crop.astype(int) - expected.astype(int)).mean() < 1.0
    # The square (x 55..155 of the box -> 58..164 of the crop) is red, the corners grey.
    np.testing.assert_array_equal(crop[80:140, 80:140], np.broadcast_to(RED, (60, 60, 3)))
    np.testing.assert_array_equal(crop[:30, :30], 90)
    np.testing.assert_array_equal(crop[-30:, -30:], 90)


def test_crop_of_rotated_box_still_centred_on_square():
    image = np.full((480, 640, 3), 90, np.uint8)
    image[215:266, 295:346] = RED  # 51-px square around (320, 240)
    side_ref = 250.0 * 1080 / 480  # 250 original pixels
    for angle in (15.0, 45.0, -120.0):
        crop = _crop_one(image, (320, 240), side_ref, angle, size=96)
        centre = crop[44:52, 44:52].reshape(-1, 3)  # inside the square at any angle
        assert np.all(centre == RED), f"angle {angle}: crop centre is not the square"
        assert np.all(crop[:6, :6] == 90)


def test_crop_same_after_rotating_image_and_skeleton():
    height, width = 480, 640
    image = _smooth_scene(height, width)
    scale = height / 1080.0
    body = _body(1, {R_ELBOW: (600 * scale, 760 * scale), R_WRIST: (690 * scale, 640 * scale)})
    hand = _hand_around(1, (730 * scale, 560 * scale), spread=12.0)
    depth = np.array([1.5])

    def crop(frame, body, hand):
        reference = 1080.0 / frame.shape[0]
        body_ref, hand_ref = body.copy(), hand.copy()
        body_ref[..., :2] *= reference
        hand_ref[..., :2] *= reference
        centres, present = hand_centres(body_ref, hand_ref, "right")
        angles = forearm_angles(body_ref, "right")
        return crop_hands(frame[None], centres, box_sides(depth), angles, present, frame.shape[0], 128)[0], angles

    reference_crop, angles = crop(image, body, hand)
    rotation = cv2.getRotationMatrix2D(((width - 1) / 2.0, (height - 1) / 2.0), 37.0, 1.0)
    rotated = cv2.warpAffine(image, rotation, (width, height), flags=cv2.INTER_LINEAR)

    def rotate(points):
        points = points.copy()
        points[..., :2] = points[..., :2] @ rotation[:, :2].T + rotation[:, 2]
        return points

    rotated_crop, rotated_angles = crop(rotated, rotate(body), rotate(hand))
    np.testing.assert_allclose(rotated_angles, angles + 37.0, atol=1e-3)
    difference = np.abs(rotated_crop.astype(float) - reference_crop.astype(float)).mean()
    assert difference < 3.0, f"rotation-equivariance broken: mean abs difference {difference:.2f}"
    # Control: the same centre without following the forearm's rotation differs clearly.
    centre_ref = rotate(hand)[0, :, :2].mean(axis=0) * 1080.0 / height
    unrotated = crop_hands(rotated[None], [centre_ref], box_sides(depth), angles, [True], height, 128)[0]
    control = np.abs(unrotated.astype(float) - reference_crop.astype(float)).mean()
    assert control > 4 * max(difference, 1.0), (control, difference)


@pytest.mark.parametrize("angle", [90.0, 0.0, 30.0, 135.0, -60.0, 180.0])
def test_forearm_points_up_in_crop(angle):
    height, width, length = 480, 640, 60.0
    direction = np.array([np.cos(np.radians(angle)), -np.sin(np.radians(angle))])
    image_centre = np.array([320.0, 240.0])
    wrist = image_centre - 0.5 * length * direction
    elbow = wrist - length * direction
    image = np.zeros((height, width, 3), np.uint8)
    cv2.line(image, tuple(np.round(elbow).astype(int)), tuple(np.round(wrist).astype(int)), (255, 255, 255), 3)
    body_ref = _body(1, {R_ELBOW: tuple(elbow * 1080 / height), R_WRIST: tuple(wrist * 1080 / height)})
    centres, present = hand_centres(body_ref, np.zeros((1, 21, 3)), "right")
    np.testing.assert_allclose(centres[0], image_centre * 1080 / height, atol=1e-3)
    side_orig = 220.0
    size = 110
    sides = [side_orig * 1080 / height]
    crop = crop_hands(image[None], centres, sides, forearm_angles(body_ref, "right"), present, height, size)[0]
    rows, columns = np.nonzero(crop[..., 0] > 128)
    middle = (size - 1) / 2.0
    pixels_per_unit = size / side_orig
    assert rows.size > 20
    assert abs(columns.mean() - middle) < 1.5 and columns.std() < 2.0, "forearm is not vertical in the crop"
    # Elbow below the wrist: the segment spans 0.5 .. 1.5 forearm lengths below the centre.
    assert rows.min() >= middle + 0.5 * length * pixels_per_unit - 3
    assert rows.max() <= middle + 1.5 * length * pixels_per_unit + 3
    assert rows.max() >= middle + 1.5 * length * pixels_per_unit - 3


def test_same_scene_at_240_and_1080_rows_gives_same_crop():
    centre_ref = np.array([[735.0, 555.0]])
    angle = [60.0]
    crops = {}
    for height, width in ((240, 320), (1080, 1440)):
        image = _smooth_scene(height, width)
        crops[height] = crop_hands(image[None], centre_ref, box_sides([1.5]), angle, [True], height, 160)[0]
    difference = np.abs(crops[240].astype(float) - crops[1080].astype(float)).mean()
    assert difference < 3.0, f"240-row and 1080-row crops differ: {difference:.2f}"
    # Control: geometry not taken into the reference frame (original-pixel centre used
    # as a reference-frame centre) crops something else.
    wrong = crop_hands(_smooth_scene(240, 320)[None], centre_ref * 240 / 1080, box_sides([1.5]), angle, [True], 240, 160)[0]
    assert np.abs(wrong.astype(float) - crops[1080].astype(float)).mean() > 4 * max(difference, 1.0)


def test_square_grows_in_crop_as_depth_grows():
    image = np.full((1080, 1440, 3), 90, np.uint8)
    image[510:570, 690:750] = RED
    areas = []
    for depth in (1.0, 2.0):
        crop = _crop_one(image, (719.5, 539.5), box_sides([depth])[0], 90.0, size=200)
        areas.append(np.all(crop == RED, axis=-1).sum())
    assert areas[1] > areas[0]
    # Box side ~ 1/depth, so the square's area in the crop ~ depth^2: ratio 4.
    assert 3.6 < areas[1] / areas[0] < 4.4, areas


def test_absent_hand_gives_zero_image():
    frames = np.full((3, 240, 320, 3), 200, np.uint8)
    crops = crop_hands(frames, [[700, 500]] * 3, [150, 150, 150], [90, 10, 90], [True, False, True], 240, 80)
    assert crops.shape == (3, 80, 80, 3)
    assert np.all(crops[1] == 0)
    assert np.all(crops[0] == 200) and np.all(crops[2] == 200)


def test_pixels_outside_the_frame_are_zero():
    frame = np.full((1, 240, 320, 3), 200, np.uint8)
    crop = crop_hands(frame, [[0.0, 540.0]], [300.0], [90.0], [True], 240, 100)[0]
    assert np.all(crop[:, :40] == 0) and np.all(crop[:, 60:] == 200)


def test_crop_matrices_vectorised_match_per_frame_construction():
    rng = np.random.default_rng(3)
    centres = rng.uniform(0, 300, (6, 2))
    sides = rng.uniform(40, 200, 6)
    angles = rng.uniform(-180, 180, 6)
    matrices = crop_matrices(centres, sides, angles, 128)
    for frame in range(6):
        # Independently: forward map = rotate the image by (90 - angle) counter-clockwise about the
        # centre (the forearm then points up), scale by S / side, centre at (S - 1) / 2, via OpenCV.
        forward = cv2.getRotationMatrix2D(tuple(centres[frame]), float(90.0 - angles[frame]), 128 / sides[frame])
        forward[:, 2] += (127 / 2.0) - centres[frame]
        np.testing.assert_allclose(cv2.invertAffineTransform(forward), matrices[frame], atol=1e-4)


def test_points_in_boxes_uses_rotation():
    # A 40-px box turned by 45 degrees reaches 20 * sqrt(2) = 28.3 px along the image axes
    # and only 20 px along its diagonals' directions.
    boxes = np.array([[100.0, 100.0, 40.0, 45.0]] * 4)
    points = np.array([[100.0, 100.0], [126.0, 100.0], [114.0, 86.0], [115.0, 115.0]])
    assert points_in_boxes(points, boxes).tolist() == [True, True, True, False]
    upright = boxes.copy()
    upright[:, 3] = 90.0
    assert points_in_boxes(points, upright).tolist() == [True, False, True, True]
    absent = boxes.copy()
    absent[:, 2] = 0.0
    assert not points_in_boxes(points, absent).any()


def test_bad_inputs_raise_value_error():
    body = np.zeros((2, 25, 3))
    with pytest.raises(ValueError, match="Received"):
        hand_centres(body, np.zeros((2, 21, 3)), "middle")
    with pytest.raises(ValueError, match="Received"):
        hand_centres(body, np.zeros((3, 21, 3)), "left")
    with pytest.raises(ValueError, match="size"):
        crop_hands(np.zeros((1, 240, 320, 3), np.uint8), [[0, 0]], [100], [90], [True], 240, 64)
    with pytest.raises(ValueError, match="frame 0"):
        crop_hands(np.zeros((1, 200, 320, 3), np.uint8), [[0, 0]], [100], [90], [True], 240, 80)


# --------------------------------------------------------------------------- whole videos
class ConstantDepth:
    """Layer-above mock of the depth estimators: known depths, records its calls."""

    def __init__(self, neck=1.5, left=1.3, right=2.0):
        self.values = {"neck": neck, "left": left, "right": right}
        self.calls = []

    def predict(self, body_ref):
        body_ref = np.asarray(body_ref)
        self.calls.append(body_ref.copy())
        return {key: np.full(len(body_ref), value, np.float32) for key, value in self.values.items()}


def _person(frames: int, height: int = 240, left_arm: bool = True, jitter: float = 0.0) -> PoseSequence:
    """A seated person facing a 4:3 camera; the right hand seen, the left hand from the forearm only."""
    scale = height / 240.0
    joints = {
        NECK: (160, 100), NOSE: (160, 70), R_SHOULDER: (130, 102), L_SHOULDER: (190, 102),
        R_ELBOW: (120, 150), R_WRIST: (110, 120), L_ELBOW: (200, 150), L_WRIST: (220, 130),
    }
    if not left_arm:
        joints.pop(L_WRIST)
    body = _body(frames, {k: (x * scale, y * scale) for k, (x, y) in joints.items()})
    rng = np.random.default_rng(1)
    body[..., :2] += rng.normal(0, jitter, body[..., :2].shape) * (body[..., 2:] > 0)
    right = _hand_around(frames, (105 * scale, 105 * scale), spread=4.0 * scale)
    return PoseSequence(body, None, right, fps=10.0, width=int(320 * scale), height=height, source="synthetic")


def _frames(count: int, height: int = 240) -> np.ndarray:
    scene = _smooth_scene(height, height * 4 // 3)
    return np.stack([np.roll(scene, 3 * t, axis=1) for t in range(count)])


def test_video_features_shapes_dtypes_and_geometry():
    frames, sequence, depth = _frames(6), _person(6), ConstantDepth()
    features = clip.video_features(frames, sequence, depth, size=96)
    assert features.x_dyn.shape == (6, 129) and features.x_dyn.dtype == np.float32
    assert np.all(np.isfinite(features.x_dyn))
    for crops in (features.left, features.right):
        assert crops.shape == (6, 96, 96, 3) and crops.dtype == np.uint8
    assert features.hand_present.shape == (6, 2) and features.hand_present.dtype == np.uint8
    assert features.hand_present.tolist() == [[1, 1]] * 6
    assert features.boxes.shape == (6, 2, 4) and features.boxes.dtype == np.float32
    assert (features.num_frames, features.sequence_frames, features.video_frames) == (6, 6, 6)
    assert len(features.sequence) == 6 and set(features.depth) == {"neck", "left", "right"}
    # One batched depth call, on the whole sequence in the 1080-row frame.
    assert len(depth.calls) == 1 and depth.calls[0].shape == (6, 25, 3)
    np.testing.assert_allclose(depth.calls[0][0, NECK, :2], np.array([160, 100]) * 4.5, atol=1e-3)
    # Boxes in original pixels: right = mean of its keypoints, left = wrist + half forearm.
    np.testing.assert_allclose(features.boxes[:, 1, :2], [[105, 105]] * 6, atol=1e-3)
    np.testing.assert_allclose(features.boxes[:, 0, :2], [[230, 120]] * 6, atol=1e-3)
    np.testing.assert_allclose(features.boxes[:, 0, 2], 275.6 / 1.3 / 4.5, rtol=1e-5)
    np.testing.assert_allclose(features.boxes[:, 1, 2], 275.6 / 2.0 / 4.5, rtol=1e-5)
    np.testing.assert_allclose(features.boxes[:, 1, 3], np.degrees(np.arctan2(30, -10)), atol=1e-3)
    # The crops are the crops of those boxes.
    expected = crop_hands(frames, features.boxes[:, 1, :2] * 4.5, features.boxes[:, 1, 2] * 4.5,
                          features.boxes[:, 1, 3], [True] * 6, 240, 96)
    np.testing.assert_array_equal(features.right, expected)


def test_video_features_absent_hand_is_zero():
    features = clip.video_features(_frames(5), _person(5, left_arm=False), ConstantDepth(), size=80)
    assert features.hand_present[:, 0].tolist() == [0] * 5
    assert features.hand_present[:, 1].tolist() == [1] * 5
    assert np.all(features.left == 0) and np.all(features.boxes[:, 0] == 0)
    assert features.right.max() > 0


def test_video_features_reference_frame_scaling_through_pipeline():
    crops = {}
    for height in (240, 1080):
        features = clip.video_features(_frames(4, height), _person(4, height), ConstantDepth(), size=128)
        crops[height] = features
    np.testing.assert_allclose(crops[240].boxes[..., :3] * 4.5, crops[1080].boxes[..., :3], rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(crops[240].x_dyn, crops[1080].x_dyn, rtol=1e-3, atol=1e-3)
    for side in ("left", "right"):
        difference = np.abs(getattr(crops[240], side).astype(float) - getattr(crops[1080], side).astype(float)).mean()
        assert difference < 4.0, (side, difference)


def test_video_features_uses_min_frames_and_streams(tmp_path):
    from stadnet_keras.video import read_video, write_video

    path = write_video(tmp_path / "clip.avi", _frames(6), fps=10.0)
    decoded, _ = read_video(path)
    longer = clip.video_features(path, _person(8), ConstantDepth(), size=80)
    assert (longer.num_frames, longer.sequence_frames, longer.video_frames) == (6, 8, 6)
    assert longer.left.shape[0] == longer.x_dyn.shape[0] == len(longer.sequence) == 6
    from_arrays = clip.video_features(decoded, _person(8), ConstantDepth(), size=80)
    np.testing.assert_array_equal(longer.right, from_arrays.right)
    np.testing.assert_array_equal(longer.x_dyn, from_arrays.x_dyn)
    shorter = clip.video_features(path, _person(4), ConstantDepth(), size=80)
    assert (shorter.num_frames, shorter.sequence_frames, shorter.video_frames) == (4, 4, 6)
    short_arrays = clip.video_features(decoded[:4], _person(4), ConstantDepth(), size=80)
    np.testing.assert_array_equal(shorter.right, short_arrays.right)


def test_video_features_stops_reading_frames_when_pose_ends():
    pulled = []

    def endless():
        frame = _smooth_scene(240, 320)
        while True:
            pulled.append(1)
            yield frame

    features = clip.video_features(endless(), _person(5), ConstantDepth(), size=80)
    assert features.num_frames == 5 and len(pulled) == 5


def test_video_features_rejects_bad_inputs():
    with pytest.raises(ValueError, match="Received"):
        clip.video_features(_frames(3, 480), _person(3, 240), ConstantDepth(), size=80)

    class WrongDepth:
        def predict(self, body_ref):
            return {"neck": np.ones(2), "left": np.ones(2), "right": np.ones(2)}

    with pytest.raises(ValueError, match="one value per frame"):
        clip.video_features(_frames(3), _person(3), WrongDepth(), size=80)
    with pytest.raises(ValueError, match="size"):
        clip.video_features(_frames(3), _person(3), ConstantDepth(), size=32)


def test_hand_own_sides_scale_the_wrist_to_knuckles_length_and_need_all_three_points():
    from stadnet_keras.hands import HAND_BOX_SCALE, hand_own_sides, pose_hand_from_hand

    hand = np.zeros((3, 21, 3), np.float32)
    hand[:, :, 2] = 1.0
    hand[:, 0, :2] = (100, 100)
    hand[:, 5, :2], hand[:, 17, :2] = (94, 70), (106, 62)  # knuckles' midpoint (100, 66): 34 px from the wrist
    hand[1, 17, 2] = 0.0  # no little-finger knuckle
    hand[2, 0, 2] = 0.0  # no wrist
    np.testing.assert_allclose(hand_own_sides(hand), [HAND_BOX_SCALE * 34, 0, 0], rtol=1e-6)
    assert pose_hand_from_hand(hand)[0, :3, :2].tolist() == [[100, 100], [106, 62], [94, 70]]  # wrist, pinky, index
    with pytest.raises(ValueError, match="scale"):
        hand_own_sides(hand, scale=0)
