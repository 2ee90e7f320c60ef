"""OpenPose JSON: reading and writing the per-frame ``<name>_<12-digit frame>_keypoints.json`` files.

The on-disk contract of the OpenPose path: versions 1.0-1.3, BODY_25 or COCO-18 bodies
(COCO-18 indices are mapped to BODY_25; both share indices 0-7, which is all the upper
body needs), zero, one or several ``people`` per frame, gaps in the frame numbering. A
folder is read into a :class:`~stadnet_keras.pose.keypoints.PoseSequence`; with several
people the person is chosen by :func:`stadnet_keras.pose.tracking.track_person`.

No Keras import in this module.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Iterable

import numpy as np

from stadnet_keras.io import atomic_write_text
from stadnet_keras.pose.keypoints import NUM_BODY_JOINTS, NUM_HAND_JOINTS, NUM_POSE_HAND_POINTS, PoseSequence
from stadnet_keras.pose.person import DEFAULT_PERSON, Person
from stadnet_keras.pose.tracking import track_person

#: COCO-18 keypoint index -> BODY_25 index (COCO has no MidHip nor feet).
COCO18_TO_BODY25 = (0, 1, 2, 3, 4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18)

_FRAME_INDEX = re.compile(r"(\d{12})_keypoints\.json$")
#: Extra per-person keys (not OpenPose's; other readers ignore them): the pose model's hand points.
POSE_HAND_KEYS = {"pose_hand_left": "pose_hand_left_keypoints_2d", "pose_hand_right": "pose_hand_right_keypoints_2d"}


# --------------------------------------------------------------------------- OpenPose JSON
def _parse_flat(values, joints: int, where: str, key: str) -> np.ndarray:
    """``values`` (a flat JSON list of ``joints * 3`` numbers, or empty / null) as ``(joints, 3)`` float32."""
    if values is None or (isinstance(values, list) and len(values) == 0):
        return np.zeros((joints, 3), np.float32)
    expected = f"a flat list of {joints * 3} numbers ({joints} keypoints x 3: x, y, confidence)"
    if not isinstance(values, (list, tuple)):
        raise ValueError(f"{where} `{key}`: expected {expected}. Received: {type(values).__name__} {str(values)[:40]}")
    try:
        array = np.asarray(values)
    except ValueError:  # ragged nesting
        array = np.asarray(values, dtype=object)
    if array.ndim != 1 or array.dtype.kind not in "iuf":
        wrong = next((value for value in values if not isinstance(value, (int, float)) or isinstance(value, bool)), values[0])
        raise ValueError(f"{where} `{key}`: expected {expected}. Received: a list holding {type(wrong).__name__} "
                         f"{str(wrong)[:40]}")
    if array.size != joints * 3:
        raise ValueError(f"{where} `{key}`: expected {expected}. Received: {array.size} values")
    array = array.astype(np.float32).reshape(joints, 3)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{where} `{key}`: must hold finite numbers. Received: NaN or inf")
    return array


def _first_key(person: dict, *keys: str) -> str:
    """The first of ``keys`` the person holds (else the first), e.g. 1.0's ``pose_keypoints`` vs ``pose_keypoints_2d``."""
    return next((key for key in keys if key in person), keys[0])


def parse_openpose_people(document: dict, path: str = "<json>") -> list[dict[str, np.ndarray]]:
    """The people of one parsed OpenPose frame, each ``{"body": (25,3), "hand_left": (21,3), "hand_right": (21,3)}``.

    Accepts versions 1.0-1.3 (``pose_keypoints`` in 1.0, ``pose_keypoints_2d`` later),
    BODY_25 (75 values) and COCO-18 (54 values) bodies; empty (or null) keypoint arrays
    are missing parts.

    Raises:
        ValueError: one line naming the file, the person index and the key: ``people``
            not a list, a person that is not an object, keypoints that are not a flat
            list of numbers of the right length.
    """
    if not isinstance(document, dict) or "people" not in document:
        raise ValueError(f"{path}: expected an OpenPose object with a `people` list. Received: {str(document)[:60]}")
    people = document["people"]
    if not isinstance(people, list):
        raise ValueError(f"{path}: `people` must be a list. Received: {type(people).__name__}")
    result = []
    for index, person in enumerate(people):
        where = f"{path}: person {index}"
        if not isinstance(person, dict):
            raise ValueError(f"{where}: expected an object with `pose_keypoints_2d` (and hand keypoints). "
                             f"Received: {type(person).__name__} {str(person)[:40]}")
        key = _first_key(person, "pose_keypoints_2d", "pose_keypoints")
        raw = person.get(key)
        if isinstance(raw, list) and len(raw) == 18 * 3:
            coco = _parse_flat(raw, 18, where, key)
            body = np.zeros((NUM_BODY_JOINTS, 3), np.float32)
            body[list(COCO18_TO_BODY25)] = coco
        else:
            body = _parse_flat(raw, NUM_BODY_JOINTS, where, key)
        hands = {}
        for side in ("left", "right"):
            hand_key = _first_key(person, f"hand_{side}_keypoints_2d", f"hand_{side}_keypoints")
            hands[side] = _parse_flat(person.get(hand_key), NUM_HAND_JOINTS, where, hand_key)
        entry = {"body": body, "hand_left": hands["left"], "hand_right": hands["right"]}
        for name, extra_key in POSE_HAND_KEYS.items():  # written by `stadnet extract-pose` (MediaPipe)
            if person.get(extra_key) is not None:
                entry[name] = _parse_flat(person[extra_key], NUM_POSE_HAND_POINTS, where, extra_key)
        result.append(entry)
    return result


def read_openpose_frame(path) -> list[dict[str, np.ndarray]]:
    """Read one ``*_keypoints.json`` file into a list of people (see :func:`parse_openpose_people`)."""
    path = str(path)
    try:
        with open(path, "r", encoding="utf-8") as handle:
            document = json.load(handle)
    except FileNotFoundError:
        raise ValueError(f"{path}: OpenPose JSON file not found. Received: a missing path")
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not valid JSON (line {error.lineno}). Received: {error.msg}")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not valid JSON (not UTF-8 text). Received: {error.reason} at byte {error.start}")
    return parse_openpose_people(document, path)


def list_openpose_frames(directory) -> list[tuple[int, Path]]:
    """``(frame index, path)`` of every ``*_<12 digits>_keypoints.json`` in a folder, sorted by index."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"{directory}: expected a folder of OpenPose *_keypoints.json files. Received: no such folder")
    frames = []
    for path in directory.iterdir():
        match = _FRAME_INDEX.search(path.name)
        if match:
            frames.append((int(match.group(1)), path))
    frames.sort()
    return frames


#: The longest run of missing frame numbers that is padded with empty frames is
#: ``max(MIN_GAP_CAP, GAP_FACTOR x the number of files)``; a longer gap is refused.
MIN_GAP_CAP = 100
GAP_FACTOR = 10


def gap_cap(num_files: int) -> int:
    """The largest gap in the frame numbering that is padded for a folder of ``num_files`` files.

    Example:
    >>> gap_cap(12), gap_cap(50)
    (120, 500)
    """
    return max(MIN_GAP_CAP, GAP_FACTOR * int(num_files))


def check_frame_gaps(listed: list[tuple[int, Path]], max_gap: int | None = None, leading: bool = False) -> None:
    """Refuse a frame numbering whose gaps would be padded with a huge number of empty frames.

    Gaps in the numbering become empty frames; one stray file numbered 2,000,000 in a
    12-frame folder would otherwise cost millions of frames (seconds and gigabytes). The
    error names the file on the smaller side of the gap (the likely stray one).

    Args:
        listed: :func:`list_openpose_frames` of a folder (sorted, not empty).
        max_gap: the most missing frames padded in one gap (default :func:`gap_cap`).
        leading: also count the frames before the first file (``start_at_zero``).

    Raises:
        ValueError: one line naming the stray file, the gap and the cap.
    """
    indices = np.fromiter((index for index, _ in listed), np.int64, len(listed))
    cap = gap_cap(len(listed)) if max_gap is None else int(max_gap)
    rule = f"max({MIN_GAP_CAP}, {GAP_FACTOR} x the {len(listed)} frames found)" if max_gap is None else "max_gap"
    if leading and indices[0] > cap:
        raise ValueError(
            f"{listed[0][1]}: the first file is frame {indices[0]}, so {indices[0]} empty frames would be padded before "
            f"it, more than the {cap} allowed ({rule}); number the frames from 0 (or read with start_at_zero=False). "
            f"Received: frames {indices[0]}..{indices[-1]}, {len(listed)} found"
        )
    gaps = np.diff(indices) - 1
    if not gaps.size or gaps.max() <= cap:
        return
    at = int(np.argmax(gaps > cap))
    before, after = at + 1, len(listed) - at - 1
    stray = listed[at + 1][1] if after <= before else listed[at][1]
    raise ValueError(
        f"{stray}: a stray frame? The frame numbers jump from {indices[at]} ({listed[at][1].name}) to {indices[at + 1]} "
        f"({listed[at + 1][1].name}), a gap of {gaps[at]} missing frames, more than the {cap} padded with empty frames "
        f"({rule}); remove the stray file or renumber the frames. Received: {before} frames up to frame {indices[at]}, "
        f"{after} from frame {indices[at + 1]}"
    )


def read_openpose_people(directory, max_gap: int | None = None) -> tuple[list[list[dict[str, np.ndarray]]], int]:
    """All people of every frame of an OpenPose folder.

    Args:
        directory: the folder.
        max_gap: the most missing frames padded in one gap of the numbering (default:
            ``max(100, 10 x the number of files)``, :func:`gap_cap`); a longer gap is an error.

    Returns:
        ``(frames, first_index)``: ``frames[t]`` is the list of people of frame
        ``first_index + t`` (an empty list for a gap in the numbering).

    Raises:
        ValueError: no frame files, a bad file, or a gap longer than ``max_gap``
            (:func:`check_frame_gaps`: the stray file is named, nothing is padded).
    """
    listed = list_openpose_frames(directory)
    if not listed:
        raise ValueError(f"{directory}: no *_<12-digit frame>_keypoints.json files. Received: an empty folder")
    check_frame_gaps(listed, max_gap)
    first, last = listed[0][0], listed[-1][0]
    frames: list[list[dict]] = [[] for _ in range(last - first + 1)]
    for index, path in listed:
        frames[index - first] = read_openpose_frame(path)
    return frames, first


def read_openpose_dir(
    directory,
    fps: float = 30.0,
    width: int = 0,
    height: int = 0,
    person: Person = DEFAULT_PERSON,
    start_at_zero: bool = True,
    list_index: int | None = None,
    max_gap: int | None = None,
) -> PoseSequence:
    """Read a folder of OpenPose JSON frames into a :class:`PoseSequence`.

    Args:
        directory: folder holding ``<name>_<12-digit frame>_keypoints.json`` files.
        fps: frame rate of the video the keypoints come from.
        width: frame width in pixels of that video (0 when unknown).
        height: frame height in pixels (0 when unknown).
        person: whom to follow through frames holding several people
            (:mod:`stadnet_keras.pose.person`: ``"center"``, ``"largest"``, ``"left"``,
            ``"right"``, the rank from the image's left, or ``None`` for ``"center"``;
            :func:`stadnet_keras.pose.tracking.track_person` follows them).
        start_at_zero: frame ``t`` of the result is file index ``t`` (missing leading
            files become empty frames), as for a video decoded from its first frame.
            With ``False`` the sequence starts at the first file found.
        max_gap: the most missing frame numbers padded with empty frames in one gap
            (and, with ``start_at_zero``, before the first file); default
            ``max(100, 10 x the number of files)``. A longer gap (a stray file such as
            frame 2,000,000 in a 12-frame folder) is refused with an error naming the
            file, not padded: that would cost millions of empty frames. Pass the
            video's frame count when it is known.
        list_index: instead of following a person, take the one at this index of
            every frame's ``people`` list (OpenPose lists people in no stable order, so
            this suits single-person folders and tests); ``None`` (default) follows
            ``person``.

    Returns:
        The sequence; frames without a file, or without people, are all-missing.

    Raises:
        ValueError: a file that is not OpenPose JSON (naming the file, the person and
            the key), or a gap longer than ``max_gap`` (naming the stray file).

    Example:
    >>> sequence = read_openpose_dir("openpose/clip", fps=25, width=640, height=480)  # doctest: +SKIP
    """
    if start_at_zero:
        listed = list_openpose_frames(directory)
        if listed:
            check_frame_gaps(listed, max_gap, leading=True)  # before any file is read
    frames, first = read_openpose_people(directory, max_gap)
    if start_at_zero and first > 0:
        frames = [[] for _ in range(first)] + frames
    if list_index is None:
        chosen = track_person(frames, width=width, height=height, person=person)
    else:
        index = int(list_index)
        chosen = [people[index] if len(people) > index else {} for people in frames]
    return PoseSequence.from_people(chosen, fps=fps, width=width, height=height, source=str(directory))


def _flat(points: np.ndarray) -> list[float]:
    return [float(value) for value in np.asarray(points, np.float32).reshape(-1)]


def openpose_document(people: Iterable[dict[str, np.ndarray]], version: float = 1.3) -> dict:
    """An OpenPose JSON object (version 1.3 layout) for a list of people."""
    return {
        "version": version,
        "people": [
            {
                "person_id": [-1],
                "pose_keypoints_2d": _flat(person["body"]),
                "face_keypoints_2d": [],
                "hand_left_keypoints_2d": _flat(person["hand_left"]),
                "hand_right_keypoints_2d": _flat(person["hand_right"]),
                "pose_keypoints_3d": [],
                "face_keypoints_3d": [],
                "hand_left_keypoints_3d": [],
                "hand_right_keypoints_3d": [],
                **{key: _flat(person[name]) for name, key in POSE_HAND_KEYS.items()
                   if name in person and np.any(person[name] != 0)},
            }
            for person in people
        ],
    }


def write_openpose_dir(sequence: PoseSequence, directory, name: str) -> list[Path]:
    """Write one ``<name>_<12-digit frame>_keypoints.json`` per frame (one person each).

    A frame whose body and hands are all missing is written with an empty ``people``
    list, as OpenPose does. The pose model's hand points (MediaPipe), when there are
    any, go into two extra keys, ``pose_hand_left_keypoints_2d`` and
    ``pose_hand_right_keypoints_2d`` (4 points each), which OpenPose readers ignore. Values are written as float32 decimals, so reading the
    folder back gives the same arrays exactly. Each file is written atomically.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for frame in range(len(sequence)):
        person = {
            "body": sequence.body[frame],
            "hand_left": sequence.hand_left[frame],
            "hand_right": sequence.hand_right[frame],
            **{name: getattr(sequence, name)[frame] for name in POSE_HAND_KEYS},
        }
        anything = any(np.any(person[key] != 0) for key in person)
        document = openpose_document([person] if anything else [])
        path = directory / f"{name}_{frame:012d}_keypoints.json"
        atomic_write_text(path, json.dumps(document, separators=(",", ":")))
        paths.append(path)
    return paths
