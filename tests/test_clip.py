"""The per-clip pipeline's hand centres: which source each frame's centre comes from, end to end.

``clip.video_features`` tells seen hand keypoints from ones the skeleton filter carried
(``held``), and falls back to the pose model's hand points before the forearm
(``stadnet_keras.hands.hand_locations``). The expectations below are worked out from
the filter's rules (window 7, so the output of frame ``t`` is made when raw frame
``t + 3`` comes in) on still or rigidly moving people, where the right answer is known.
"""

from __future__ import annotations

import numpy as np

from stadnet_keras import clip
from stadnet_keras.hands import CENTRE_SOURCES
from stadnet_keras.pose.keypoints import R_ELBOW, R_WRIST, PoseSequence
from tests.test_hands import ConstantDepth, _frames, _person


def sources(features, column):
    return [CENTRE_SOURCES[code] for code in features.hand_source[:, column]]


def test_seen_then_held_then_pose_hand_points():
    frames = 12
    person = _person(frames)
    right = person.hand_right.copy()
    right[6:] = 0.0  # the hand model loses the right hand from frame 6 on
    pose_hand = np.zeros((frames, 4, 3), np.float32)
    # from raw frame 10 on the pose model gives wrist (110, 120), pinky (96, 100), index (104, 96)
    pose_hand[10:, :3] = [(110, 120, 0.9), (96, 100, 0.9), (104, 96, 0.9)]
    features = clip.video_features(_frames(frames), person.replace(hand_right=right, pose_hand_right=pose_hand),
                                   ConstantDepth(), size=80)
    # frame 6: held (copied, nothing else yet); the pose points are back-filled into the
    # window when raw frame 10 enters, i.e. from output frame 7 on; the left hand has
    # neither hand keypoints nor pose points: the forearm.
    assert sources(features, 1) == ["hand"] * 6 + ["held"] + ["pose_hand"] * 5
    assert sources(features, 0) == ["forearm"] * frames
    # A still person: seen and held centres are the keypoints' mean, the pose centre the
    # knuckles' midpoint (100, 98).
    np.testing.assert_allclose(features.boxes[:7, 1, :2], [[105, 105]] * 7, atol=1e-3)
    np.testing.assert_allclose(features.boxes[7:, 1, :2], [[100, 98]] * 5, atol=1e-3)
    assert features.hand_source.shape == (frames, 2) and features.hand_source.dtype == np.int8


def test_held_hand_keypoints_move_with_the_wrist_through_the_pipeline():
    # The right arm swings 6 px per frame to the right; the hand is rigidly attached.
    frames = 14
    person = _person(frames)
    shift = np.zeros((frames, 1, 2), np.float32)
    shift[:, 0, 0] = 6.0 * np.arange(frames)
    body, hand = person.body.copy(), person.hand_right.copy()
    body[:, [R_ELBOW, R_WRIST], :2] += shift
    hand[..., :2] += shift
    moving = person.replace(body=body, hand_right=hand)
    complete = clip.video_features(_frames(frames), moving, ConstantDepth(), size=80)
    gappy_hand = hand.copy()
    gappy_hand[5:9] = 0.0
    gappy = clip.video_features(_frames(frames), moving.replace(hand_right=gappy_hand), ConstantDepth(), size=80)
    assert sources(gappy, 1) == ["hand"] * 5 + ["held"] * 4 + ["hand"] * 5
    np.testing.assert_allclose(gappy.boxes[:, 1], complete.boxes[:, 1], atol=1e-3)
    # The paper's filter would leave the held hand behind the arm (up to 4 x 6 px).
    paper = clip.video_features(_frames(frames), moving.replace(hand_right=gappy_hand), ConstantDepth(), size=80,
                                filter_kwargs={"hands_follow_wrist": False})
    lag = complete.boxes[5:9, 1, 0] - paper.boxes[5:9, 1, 0]
    assert lag.max() > 10.0


# --------------------------------------------------------------------------- still images
def _one_frame(sequence):
    return sequence[:1].replace(fps=1.0)


def test_image_features_is_the_video_pipeline_on_one_frame_where_a_body_is_visible():
    from stadnet_keras.depth.estimators import load_depth_estimators

    depth = load_depth_estimators()
    image, person = _frames(1)[0], _one_frame(_person(1))
    still = clip.image_features(image, person, depth, size=80)
    video = clip.video_features(image[None], person, depth, size=80)
    np.testing.assert_array_equal(still.boxes, video.boxes)
    np.testing.assert_array_equal(still.right, video.right)
    assert [clip.BOX_SIZINGS[code] for code in still.box_sizing[0]] == ["depth", "depth"]
    assert video.box_sizing is None


def test_image_features_gives_a_hand_without_a_body_its_own_box():
    from stadnet_keras.depth.estimators import load_depth_estimators
    from stadnet_keras.hands import HAND_BOX_SCALE, crop_hands

    image = _frames(1)[0]
    hand = np.zeros((1, 21, 3), np.float32)
    hand[0, :, :2] = (150, 120)
    hand[0, :, 2] = 1.0
    hand[0, 0, :2] = (150, 150)  # wrist below, knuckles 24 px to its right and 24 px up: the hand leans right
    hand[0, 5, :2], hand[0, 17, :2] = (164, 126), (184, 126)
    person = PoseSequence(np.zeros((1, 25, 3), np.float32), None, hand, fps=1.0, width=320, height=240)
    still = clip.image_features(image, person, load_depth_estimators(), size=80)
    assert [clip.BOX_SIZINGS[code] for code in still.box_sizing[0]] == ["absent", "hand"]
    assert still.hand_present[0].tolist() == [0, 1] and CENTRE_SOURCES[still.hand_source[0, 1]] == "hand"
    centre = hand[0, :, :2].mean(axis=0)
    side = HAND_BOX_SCALE * np.hypot(24, 24)
    np.testing.assert_allclose(still.boxes[0, 1], [*centre, side, 45.0], rtol=1e-4)
    # the crop is the one crop_hands cuts for that box (one crop routine)
    expected = crop_hands(image[None], [centre], [side], [45.0], [True], 240, 80, reference_height=240)
    np.testing.assert_array_equal(still.right[0], expected[0])
    assert not still.left.any()
