"""Person-locked MediaPipe on scenes with several people, built from real single-person IsoGD clips.

Two sample clips (``M_00023``, a woman, and ``M_00031``, a man; 320 x 240, 10 fps) are
combined into multi-person videos:

- side by side (640 x 240): ``person="left"`` must give the left clip's person in every
  frame, ``person=1`` (the second from the left) the right one's;
- the second clip pasted, at 0.4 scale, into the top-right corner of the first for the
  middle half of the frames: the default ``person="center"`` keeps the first person;
- side by side with the chosen (left) person gone for four frames (that half blacked
  out): full-frame Holistic (``person=None``) jumps to the neighbour and stays there,
  the locked backend gives missing frames and takes the chosen person back.

"On the chosen person" means: the extracted Neck lies within 0.25 shoulder widths of the
Neck the same backend extracts from that person's clip alone (shifted by 320 px for the
right half), in every frame where that reference has a Neck (a neighbour is more than
two shoulder widths away; measured agreement is below 0.07 on these clips), and no
frame carries a Neck that is not the chosen person's.
"""

from __future__ import annotations

import numpy as np
import pytest

from stadnet_keras.pose.keypoints import L_SHOULDER, NECK, R_SHOULDER

pytestmark = [pytest.mark.mediapipe, pytest.mark.slow]

FRAMES = 16
LEFT_CLIP, RIGHT_CLIP = 23, 31
WIDTH = 320


def clip_frames(shared_data, number):
    from stadnet_keras.video import read_video

    path = shared_data("isogd_sample", "train", "001") / f"M_{number:05d}.avi"
    return read_video(path, max_frames=FRAMES)[0]


@pytest.fixture(scope="module")
def clips():
    pytest.importorskip("mediapipe", reason="the `mediapipe` extra is not installed")
    from tests.conftest import shared_data_path

    left, right = clip_frames(shared_data_path, LEFT_CLIP), clip_frames(shared_data_path, RIGHT_CLIP)
    count = min(len(left), len(right))
    return left[:count], right[:count]


def extract(frames, **kwargs):
    from stadnet_keras.pose.backends import MediaPipeHolisticBackend

    with MediaPipeHolisticBackend(**kwargs) as backend:
        return backend.extract_frames(frames, fps=10.0)


@pytest.fixture(scope="module")
def references(clips):
    """Each person's pose from their own clip (one person in view)."""
    return extract(clips[0]), extract(clips[1])


def assert_on_person(sequence, reference, shift_x=0.0, absent=()):
    """Neck within 0.25 shoulder widths of the reference's in every frame it has one (but ``absent``)."""
    width = np.linalg.norm(reference.body[:, R_SHOULDER, :2] - reference.body[:, L_SHOULDER, :2], axis=1)
    expected = reference.body[:, NECK].copy()
    expected[:, 0] += shift_x
    for frame in range(len(sequence)):
        neck = sequence.body[frame, NECK]
        if frame in absent:
            assert neck[2] == 0, f"frame {frame}: a Neck at {neck[:2]} although the chosen person is not in view"
            continue
        if expected[frame, 2] > 0:
            assert neck[2] > 0, f"frame {frame}: no Neck, the reference has one at {expected[frame, :2]}"
            distance = np.linalg.norm(neck[:2] - expected[frame, :2]) / width[frame]
            assert distance < 0.25, f"frame {frame}: Neck {neck[:2]} is {distance:.2f} shoulder widths from {expected[frame, :2]}"
        elif neck[2] > 0:  # no reference here: at least on the chosen person's side of the scene
            side_centre = shift_x + WIDTH / 2
            assert abs(neck[0] - side_centre) < WIDTH / 2, f"frame {frame}: Neck {neck[:2]} is on the other side"


def test_side_by_side_left_and_right(clips, references):
    scene = np.concatenate(clips, axis=2)  # 640 x 240, two people
    left = extract(scene, person="left")
    assert (left.width, left.height) == (2 * WIDTH, 240)
    assert_on_person(left, references[0])
    # the integer rule counts from the image's left: 1 is the right one here
    assert_on_person(extract(scene, person=1), references[1], shift_x=WIDTH)


def test_second_person_pasted_into_a_corner_for_a_while(clips, references):
    import cv2

    scene = clips[0].copy()
    small = np.stack([cv2.resize(frame, (128, 96), interpolation=cv2.INTER_AREA) for frame in clips[1]])
    start, stop = len(scene) // 4, 3 * len(scene) // 4
    scene[start:stop, 4:100, WIDTH - 132 : WIDTH - 4] = small[start:stop]
    assert_on_person(extract(scene), references[0])  # person="center", the default


def test_chosen_person_leaves_and_comes_back(clips, references):
    scene = np.concatenate(clips, axis=2)
    gone = range(5, 9)
    scene[list(gone), :, :WIDTH] = 0
    full = extract(scene, person=None)
    # The scene exercises the problem: full-frame Holistic jumps to the neighbour and stays.
    jumped = full.body[gone.stop :, NECK, 0] > WIDTH
    assert jumped.all(), "full-frame Holistic no longer jumps on this scene; it tests nothing"
    locked = extract(scene, person="left")
    assert_on_person(locked, references[0], absent=gone)
