"""COCO-WholeBody keypoints as MMPose writes them -> :class:`~stadnet_keras.pose.keypoints.PoseSequence`.

MMPose (1.x) saves its predictions as JSON in three layouts, all read here:

=====================================  ==================================================
written by                             content
=====================================  ==================================================
``MMPoseInferencer(...,                one file per video, ``<video stem>.json``: a list of
pred_out_dir=DIR)`` on a video         ``{"frame_id": t, "instances": [instance, ...]}``
                                       (``frame_id`` from 0, one entry per decoded frame)
the same on images (one per frame)     one file per image, ``<image stem>.json``: a list of
                                       instances; a folder of them is one video, frames
                                       ordered by the last number in the file name
``demo/topdown_demo_with_mmdet.py      ``{"meta_info": {...}, "instance_info": ...}`` with
--save-predictions``                   the video list above (``frame_id`` from 1) or an
                                       image's list of instances
=====================================  ==================================================

An *instance* (one person) is ``{"keypoints": [[x, y], ...], "keypoint_scores": [s, ...],
"bbox": [[x1, y1, x2, y2]], "bbox_score": b}`` with 133 keypoints (COCO-WholeBody) or 17
(COCO body only); MMPose 0.x's ``[[x, y, score], ...]`` keypoints are accepted too.
Frames are the entries sorted by ``frame_id``, counted from the smallest one (so the
inferencer's 0-based and the demo's 1-based numbering both start the sequence at frame
0); a gap in the numbering is an empty frame.

COCO-WholeBody 133 keypoints -> BODY_25 and the OpenPose hands:

==================  ======================  ===========================================
WholeBody index     name                    BODY_25 / hand
==================  ======================  ===========================================
0                   nose                    0 Nose
1, 2                left_eye, right_eye     16 LEye, 15 REye
3, 4                left_ear, right_ear     18 LEar, 17 REar
5, 6                left/right_shoulder     5 LShoulder, 2 RShoulder
7, 8                left/right_elbow        6 LElbow, 3 RElbow
9, 10               left/right_wrist        7 LWrist, 4 RWrist
11, 12              left/right_hip          12 LHip, 9 RHip
13, 14              left/right_knee         13 LKnee, 10 RKnee
15, 16              left/right_ankle        14 LAnkle, 11 RAnkle
17, 18, 19          left big/small toe,     19 LBigToe, 20 LSmallToe, 21 LHeel
                    heel
20, 21, 22          right big/small toe,    22 RBigToe, 23 RSmallToe, 24 RHeel
                    heel
(5 + 6) / 2         shoulders' midpoint     1 Neck (score: the lower of the two)
(11 + 12) / 2       hips' midpoint          8 MidHip (score: the lower of the two)
23-90               68 face points          not used
91-111              left hand, 21 points    ``hand_left`` 0-20 (same order as OpenPose:
                                            wrist, thumb 1-4, index 1-4, ... little 1-4)
112-132             right hand, 21 points   ``hand_right`` 0-20
==================  ======================  ===========================================

``left`` / ``right`` are the person's own sides in COCO, as in OpenPose: no swap. The
confidence of a keypoint is its ``keypoint_scores`` entry clipped to ``[0, 1]``; MMPose
reports every keypoint with some score, so a keypoint is missing (``0, 0, 0``) when its
score is below ``score_threshold`` (0.3, MMPose's own drawing threshold ``kpt_thr``) or,
when the frame size is known, when it lies outside the frame. Several instances in a
frame are resolved by :func:`stadnet_keras.pose.tracking.track_person`.

No Keras import in this module.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from stadnet_keras.io import read_json
from stadnet_keras.pose.keypoints import NUM_BODY_JOINTS, NUM_HAND_JOINTS, PoseSequence
from stadnet_keras.pose.person import DEFAULT_PERSON, Person
from stadnet_keras.pose.people import sequence_from_people

#: COCO-WholeBody keypoints per instance (17 body + 6 feet + 68 face + 2 x 21 hands).
NUM_WHOLEBODY_KEYPOINTS = 133
#: COCO body keypoints (the first 17 of COCO-WholeBody).
NUM_COCO_BODY_KEYPOINTS = 17

#: BODY_25 index -> COCO-WholeBody index (body and feet).
BODY25_FROM_WHOLEBODY = {
    0: 0, 16: 1, 15: 2, 18: 3, 17: 4, 5: 5, 2: 6, 6: 7, 3: 8, 7: 9, 4: 10,
    12: 11, 9: 12, 13: 13, 10: 14, 14: 15, 11: 16,
    19: 17, 20: 18, 21: 19, 22: 20, 23: 21, 24: 22,
}
#: BODY_25 joints built as midpoints of two BODY_25 joints (Neck = shoulders, MidHip = hips).
BODY25_MIDPOINTS = {1: (2, 5), 8: (9, 12)}
#: First COCO-WholeBody index of each 21-point hand.
WHOLEBODY_HAND_START = {"hand_left": 91, "hand_right": 112}

_TARGETS = np.array(sorted(BODY25_FROM_WHOLEBODY), dtype=np.int64)
_SOURCES = np.array([BODY25_FROM_WHOLEBODY[index] for index in _TARGETS], dtype=np.int64)
_NUMBER = re.compile(r"(\d+)(?!.*\d)")


def _keep(points: np.ndarray, threshold: float, width: int, height: int) -> np.ndarray:
    keep = (points[:, 2] >= threshold) & (points[:, 2] > 0)
    if width > 0 and height > 0:
        keep &= (points[:, 0] >= 0) & (points[:, 0] < width) & (points[:, 1] >= 0) & (points[:, 1] < height)
    return keep


def wholebody_to_openpose(keypoints, width: int = 0, height: int = 0, score_threshold: float = 0.3) -> dict[str, np.ndarray]:
    """One COCO-WholeBody (or COCO-17) person ``(K, 3)`` ``(x, y, score)`` -> OpenPose person dict.

    Args:
        keypoints: ``(133, 3)`` or ``(17, 3)`` pixel coordinates and scores.
        width: frame width in pixels (0: unknown, no out-of-frame check).
        height: frame height in pixels (0: unknown).
        score_threshold: keypoints with a lower score are missing.

    Returns:
        ``{"body": (25, 3), "hand_left": (21, 3), "hand_right": (21, 3)}`` float32 (see the
        module's mapping table); hands are missing for COCO-17 input.

    Example:
    >>> import numpy as np
    >>> points = np.zeros((133, 3), np.float32)
    >>> points[5] = (120, 80, 0.9); points[6] = (80, 80, 0.7)      # left, right shoulder
    >>> person = wholebody_to_openpose(points)
    >>> [round(float(value), 2) for value in person["body"][1]]     # Neck: midpoint, lower score
    [100.0, 80.0, 0.7]
    """
    keypoints = np.asarray(keypoints, np.float32)
    if keypoints.ndim != 2 or keypoints.shape not in ((NUM_WHOLEBODY_KEYPOINTS, 3), (NUM_COCO_BODY_KEYPOINTS, 3)):
        raise ValueError(
            f"COCO-WholeBody keypoints must have shape (133, 3) or (17, 3) as (x, y, score). Received: shape {keypoints.shape}"
        )
    points = keypoints.copy()
    points[:, 2] = np.clip(points[:, 2], 0.0, 1.0)
    points[~_keep(points, score_threshold, width, height)] = 0.0
    body = np.zeros((NUM_BODY_JOINTS, 3), np.float32)
    available = _SOURCES < len(points)
    body[_TARGETS[available]] = points[_SOURCES[available]]
    for target, (first, second) in BODY25_MIDPOINTS.items():
        if body[first, 2] > 0 and body[second, 2] > 0:
            body[target, :2] = (body[first, :2] + body[second, :2]) / 2
            body[target, 2] = min(body[first, 2], body[second, 2])
    person = {"body": body}
    for name, start in WHOLEBODY_HAND_START.items():
        person[name] = (
            points[start : start + NUM_HAND_JOINTS].copy()
            if len(points) == NUM_WHOLEBODY_KEYPOINTS
            else np.zeros((NUM_HAND_JOINTS, 3), np.float32)
        )
    return person


def _instance_keypoints(instance, where: str) -> np.ndarray:
    if not isinstance(instance, dict) or "keypoints" not in instance:
        raise ValueError(f"{where}: expected an MMPose instance with `keypoints`. Received: {str(instance)[:60]}")
    try:
        keypoints = np.asarray(instance["keypoints"], dtype=np.float32)
        scores = instance.get("keypoint_scores")
        if keypoints.ndim == 2 and keypoints.shape[1] == 2:
            if scores is None:
                raise ValueError(f"{where}: (x, y) keypoints need `keypoint_scores`. Received: no scores")
            scores = np.asarray(scores, dtype=np.float32).reshape(-1)
            if scores.shape[0] != keypoints.shape[0]:
                raise ValueError(
                    f"{where}: `keypoint_scores` must have one score per keypoint ({keypoints.shape[0]}). "
                    f"Received: {scores.shape[0]} scores"
                )
            keypoints = np.concatenate([keypoints, scores[:, None]], axis=1)
    except (TypeError, ValueError) as error:
        if str(error).startswith(where):
            raise
        raise ValueError(f"{where}: `keypoints` must be a list of [x, y] pairs. Received: {str(instance['keypoints'])[:60]}") from None
    if keypoints.ndim != 2 or keypoints.shape[1] != 3 or keypoints.shape[0] not in (NUM_WHOLEBODY_KEYPOINTS, NUM_COCO_BODY_KEYPOINTS):
        raise ValueError(
            f"{where}: expected 133 (COCO-WholeBody) or 17 (COCO) keypoints as [x, y] with scores. "
            f"Received: keypoints of shape {keypoints.shape}"
        )
    if not np.all(np.isfinite(keypoints)):
        raise ValueError(f"{where}: keypoints must be finite numbers. Received: NaN or inf")
    return keypoints


def _frames_of_document(document, path: str) -> dict[int, list] | list:
    """``{frame_id: instances}`` of a video document, or the instance list of an image document."""
    if isinstance(document, dict):
        if "instance_info" not in document:
            raise ValueError(
                f"{path}: expected MMPose predictions (a list, or an object with `instance_info`). "
                f"Received: an object with keys {sorted(document)[:6]}"
            )
        document = document["instance_info"]
    if not isinstance(document, list):
        raise ValueError(f"{path}: MMPose predictions must be a list. Received: {type(document).__name__}")
    if document and all(isinstance(entry, dict) and "instances" in entry for entry in document):
        frames = {}
        for number, entry in enumerate(document):
            frame_id = entry.get("frame_id", number)
            if not isinstance(frame_id, int) or isinstance(frame_id, bool) or frame_id < 0:
                raise ValueError(f"{path}: entry {number} has no valid `frame_id`. Received: frame_id={frame_id!r}")
            if frame_id in frames:
                raise ValueError(f"{path}: frame_id {frame_id} appears twice. Received: a duplicate frame")
            frames[frame_id] = entry["instances"] or []
        return frames
    return document


def _read_document(path: Path):
    return read_json(path, "MMPose JSON file")


def _people(instances, where: str, width: int, height: int, score_threshold: float) -> list[dict]:
    if not isinstance(instances, list):
        raise ValueError(f"{where}: `instances` must be a list. Received: {type(instances).__name__}")
    return [
        wholebody_to_openpose(_instance_keypoints(instance, f"{where}, instance {number}"), width, height, score_threshold)
        for number, instance in enumerate(instances)
    ]


def read_mmpose_people(path, width: int = 0, height: int = 0, score_threshold: float = 0.3) -> list[list[dict]]:
    """Every person of every frame of MMPose COCO-WholeBody predictions (a file or a folder).

    Args:
        path: a video's JSON file, an image's JSON file (one frame), or a folder of
            per-image JSON files (one video).
        width: frame width in pixels (0: unknown).
        height: frame height in pixels (0: unknown).
        score_threshold: keypoints with a lower score are missing.

    Returns:
        ``frames[t]``: the people of frame ``t`` as OpenPose person dicts.
    """
    path = Path(path)
    if path.is_dir():
        listed = []
        for file in path.glob("*.json"):
            match = _NUMBER.search(file.stem)
            listed.append((int(match.group(1)) if match else -1, file.name, file))
        if not listed:
            raise ValueError(f"{path}: no MMPose *.json prediction files in this folder. Received: an empty folder")
        if any(number < 0 for number, _, _ in listed):
            unnumbered = next(name for number, name, _ in listed if number < 0)
            raise ValueError(f"{path / unnumbered}: per-frame files must carry the frame number in their name. Received: {unnumbered}")
        listed.sort()
        by_frame = {}
        for number, _, file in listed:
            document = _frames_of_document(_read_document(file), str(file))
            if isinstance(document, dict):
                raise ValueError(f"{file}: a folder must hold one file per frame, this one holds a whole video. Received: {len(document)} frames")
            if number in by_frame:
                raise ValueError(f"{file}: frame number {number} appears in two files. Received: a duplicate frame")
            by_frame[number] = (document, str(file))
    else:
        document = _frames_of_document(_read_document(path), str(path))
        if isinstance(document, dict):
            by_frame = {frame_id: (instances, f"{path}: frame_id {frame_id}") for frame_id, instances in document.items()}
        else:
            by_frame = {0: (document, str(path))}
    if not by_frame:
        raise ValueError(f"{path}: no frames in these MMPose predictions. Received: an empty list")
    from stadnet_keras.pose.openpose import check_frame_gaps  # a stray frame number is refused, not padded

    check_frame_gaps(sorted((number, Path(where)) for number, (_, where) in by_frame.items()))
    first = min(by_frame)
    frames: list[list[dict]] = [[] for _ in range(max(by_frame) - first + 1)]
    for number, (instances, where) in by_frame.items():
        frames[number - first] = _people(instances, where, width, height, score_threshold)
    return frames


def read_mmpose(path, fps: float = 30.0, width: int = 0, height: int = 0, score_threshold: float = 0.3,
                person: Person = DEFAULT_PERSON) -> PoseSequence:
    """Read MMPose COCO-WholeBody predictions (see the module docstring) into a :class:`PoseSequence`.

    Args:
        path: a video's JSON file, or a folder of per-image JSON files.
        fps: frame rate of the video (MMPose does not store it).
        width: frame width in pixels (0: unknown).
        height: frame height in pixels (0: unknown).
        score_threshold: keypoints with a lower score are missing.
        person: whom to follow where a frame holds several (:mod:`stadnet_keras.pose.person`).

    Returns:
        One person per frame.

    Example:
    >>> sequence = read_mmpose("mmpose_out/clip.json", fps=25, width=640, height=480)  # doctest: +SKIP
    """
    frames = read_mmpose_people(path, width=width, height=height, score_threshold=score_threshold)
    return sequence_from_people(frames, fps=fps, width=width, height=height, source=str(path), person=person)


__all__ = [
    "BODY25_FROM_WHOLEBODY",
    "NUM_WHOLEBODY_KEYPOINTS",
    "read_mmpose",
    "read_mmpose_people",
    "wholebody_to_openpose",
]
