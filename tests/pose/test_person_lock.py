"""The person lock around a pose backend: any backend (a toy one that sees bright boxes as people),
then person-locked MediaPipe on scenes with several people, built from real single-person IsoGD clips.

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

from stadnet_keras.pose.keypoints import L_SHOULDER, NECK, NOSE, R_SHOULDER, empty_person


FRAMES = 16
LEFT_CLIP, RIGHT_CLIP = 23, 31
WIDTH = 320


# --------------------------------------------------------------------------- any backend
class BoxBackend:
    """A :class:`~stadnet_keras.pose.backends.PoseBackend` that sees every bright box as a person, the largest first.

    A box ``(x, y, w, h)`` is a person with the Nose at ``(x + w/2, y + 0.1 h)``, the Neck at
    ``(x + w/2, y + 0.3 h)`` and the shoulders at ``x + 0.2 w`` / ``x + 0.8 w`` on the Neck's
    row. ``track`` follows whoever is largest in its image, as a backend re-detecting on
    its own would; only the lock can keep it on a smaller person.
    """

    name = "boxes"

    def __init__(self):
        self.resets = 0

    @staticmethod
    def people(image):
        import cv2

        count, _, stats, _ = cv2.connectedComponentsWithStats((image.max(axis=2) > 127).astype(np.uint8))
        boxes = sorted((tuple(int(v) for v in stats[label, :4]) for label in range(1, count)), key=lambda b: -b[2] * b[3])
        people = []
        for x, y, w, h in boxes:
            body = np.zeros((25, 3), np.float32)
            body[NOSE] = (x + w / 2, y + 0.1 * h, 1)
            body[NECK] = (x + w / 2, y + 0.3 * h, 1)
            body[R_SHOULDER] = (x + 0.2 * w, y + 0.3 * h, 1)
            body[L_SHOULDER] = (x + 0.8 * w, y + 0.3 * h, 1)
            outline = np.array([(x, y, 1), (x + w - 1, y + h - 1, 1)], np.float32)
            people.append({"body": body, "outline": outline})
        return people

    def track(self, image):
        people = self.people(image)
        return {**empty_person(), "body": people[0]["body"]} if people else empty_person()

    def detect(self, image):
        people = self.people(image)
        return people[0] if people else None

    def reset(self):
        self.resets += 1

    def close(self):
        pass

    def get_config(self):
        return {}


def box_scene(frames=6):
    """640 x 240: a person at the left (80 x 100 px) and a larger one right beside them (250 x 240).

    Part of the large person falls into the small one's region, more of it than the small one
    shows there: only blanking the others out keeps the backend on the small person.
    """
    scene = np.zeros((frames, 240, 640, 3), np.uint8)
    scene[:, 100:200, 100:180] = 255
    scene[:, :, 222:472] = 255
    return scene, 140.0  # the small person's Neck x, from the drawing


def test_any_backend_gets_person_choice_from_the_lock():
    from stadnet_keras.pose.backends import PoseBackend
    from stadnet_keras.pose.person_lock import PersonLock

    assert isinstance(BoxBackend(), PoseBackend)
    scene, small_neck_x = box_scene()
    large_neck_x = 222 + 250 / 2
    # alone, the backend follows the large person; locked, every rule picks its person
    for person, expected in ((None, large_neck_x), ("left", small_neck_x), (0, small_neck_x), (1, large_neck_x),
                             ("right", large_neck_x), ("largest", large_neck_x)):
        with PersonLock(BoxBackend(), person=person) as extractor:
            sequence = extractor.extract_frames(scene, fps=10)
        np.testing.assert_allclose(sequence.body[:, NECK, 0], np.broadcast_to(expected, (len(scene),)), err_msg=str(person))
        assert (sequence.body[:, NECK, 2] == 1).all()
    with PersonLock(BoxBackend(), person="left") as extractor:
        extractor.extract_frames(scene, fps=10)
        # the small person is followed on a region of the frame, the large one blanked out of it
        x0, y0, side = extractor.last_region
        assert side < 640 and x0 < 222 < x0 + side  # the large person is partly inside the region
        assert extractor.get_config() == {"person": "left", "roi_scale": 5.0, "max_people": 4, "reacquire_after": 10}


# --------------------------------------------------------------------------- real MediaPipe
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
    from stadnet_keras.pose.backends import get_backend

    with get_backend("mediapipe", **kwargs) as backend:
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


@pytest.mark.mediapipe
@pytest.mark.slow
def test_side_by_side_left_and_right(clips, references):
    scene = np.concatenate(clips, axis=2)  # 640 x 240, two people
    left = extract(scene, person="left")
    assert (left.width, left.height) == (2 * WIDTH, 240)
    assert_on_person(left, references[0])
    # the integer rule counts from the image's left: 1 is the right one here
    assert_on_person(extract(scene, person=1), references[1], shift_x=WIDTH)


@pytest.mark.mediapipe
@pytest.mark.slow
def test_second_person_pasted_into_a_corner_for_a_while(clips, references):
    import cv2

    scene = clips[0].copy()
    small = np.stack([cv2.resize(frame, (128, 96), interpolation=cv2.INTER_AREA) for frame in clips[1]])
    start, stop = len(scene) // 4, 3 * len(scene) // 4
    scene[start:stop, 4:100, WIDTH - 132 : WIDTH - 4] = small[start:stop]
    assert_on_person(extract(scene), references[0])  # person="center", the default


@pytest.mark.mediapipe
@pytest.mark.slow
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
