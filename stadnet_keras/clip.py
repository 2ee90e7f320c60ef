"""The per-clip pipeline: pose -> skeleton filter -> depth -> ``x_dyn`` + oriented hand crops.

One function, :func:`video_features`, turns a video (file, array or frame iterator) and
the raw keypoints of its person into everything StaDNet consumes, exactly as the paper's
spatial attention module does (§5-6, ``docs/architecture.md#data-flow``); :func:`image_features`
does the same for one still photo (``stadnet train-static`` on photos of people), with the
hand's own box where no body is visible. ``stadnet prepare``
(:mod:`stadnet_keras.data.prepare`), offline recognition
(:mod:`stadnet_keras.inference.offline`) and the benchmarks call it; the live recogniser
(:mod:`stadnet_keras.inference.live`) runs the same steps frame by frame with the
streaming skeleton filter and the same geometry of :mod:`stadnet_keras.hands`.

NumPy + OpenCV only (no Keras import).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Iterator

import numpy as np

# the crop geometry and its checks live in hands.py; this module only chains the stages
from stadnet_keras.hands import (
    DEFAULT_DEPTH,
    HAND_BOX_SCALE,
    MAX_SIDE,
    MIN_SIDE,
    REFERENCE_HEIGHT,
    SIDES,
    _check_frame,
    _crop_stream,
    box_sides,
    crop_matrices,
    hand_locations,
    hand_own_sides,
    pose_hand_from_hand,
)
from stadnet_keras.parameters import CROP_SIZE, check_crop_side
from stadnet_keras.pose.keypoints import PoseSequence


# --------------------------------------------------------------------------- whole videos
@dataclasses.dataclass
class VideoFeatures:
    """Everything the spatial attention module produces for one video.

    Attributes:
        x_dyn: ``(T, 129)`` float32 dynamic pose features (§6.1).
        left: ``(T, S, S, 3)`` uint8 crops of the left hand (zeros where absent).
        right: ``(T, S, S, 3)`` uint8 crops of the right hand.
        hand_present: ``(T, 2)`` uint8, column 0 left, column 1 right.
        boxes: ``(T, 2, 4)`` float32, ``[:, 0]`` left and ``[:, 1]`` right, each
            ``(centre_x, centre_y, side, angle_degrees)`` in ORIGINAL pixels; zeros where
            the hand is absent.
        sequence: the filtered :class:`PoseSequence`, original pixels, ``T`` frames.
        depth: ``{"neck", "left", "right"}`` -> ``(T,)`` float32 metres, as predicted.
        num_frames: ``T`` = min(pose frames, video frames).
        sequence_frames: frames in the pose sequence given.
        video_frames: frames of the video: exact for arrays, sized sequences and
            anything that ended before the pose; for a file that outlasts the pose
            (decoding stops at the pose's end) the container-reported count; for an
            iterator of unknown length that outlasts the pose, the frames read (= T).
        size: crop side ``S``.
        reference_height: rows of the reference frame used for all geometry.
        hand_source: ``(T, 2)`` int8, where each hand centre came from: an index into
            :data:`stadnet_keras.hands.CENTRE_SOURCES` (``hand``, ``pose_hand``,
            ``held``, ``forearm``, ``wrist``, ``absent``).
        box_sizing: ``(T, 2)`` int8, how each box side was found: an index into
            :data:`BOX_SIZINGS` (``depth``; ``hand``, the hand's own box of
            :func:`image_features`; ``absent``); ``None`` from :func:`video_features`,
            where every box is ``depth``-sized.
    """

    x_dyn: np.ndarray
    left: np.ndarray
    right: np.ndarray
    hand_present: np.ndarray
    boxes: np.ndarray
    sequence: PoseSequence
    depth: dict
    num_frames: int
    sequence_frames: int
    video_frames: int
    size: int
    reference_height: float = REFERENCE_HEIGHT
    hand_source: np.ndarray | None = None
    box_sizing: np.ndarray | None = None


#: How a box side was found (``VideoFeatures.box_sizing`` indexes this).
BOX_SIZINGS = ("absent", "depth", "hand")
SIZING_ABSENT, SIZING_DEPTH, SIZING_HAND = range(len(BOX_SIZINGS))


def _frame_source(video_or_frames) -> tuple[Iterator[np.ndarray], int, int, int | None, str]:
    """``(frames iterator, height, width, known frame count or None, source name)``."""
    if isinstance(video_or_frames, (str, os.PathLike)):
        from stadnet_keras.video import iter_frames, video_info

        info = video_info(video_or_frames)
        return iter_frames(video_or_frames), info.height, info.width, None, str(video_or_frames)
    if isinstance(video_or_frames, np.ndarray):
        if video_or_frames.ndim != 4 or video_or_frames.shape[3] != 3 or video_or_frames.dtype != np.uint8:
            raise ValueError(
                "video_features: frames must be a (T, H, W, 3) uint8 RGB array. "
                f"Received: {video_or_frames.shape} {video_or_frames.dtype}"
            )
        height, width = video_or_frames.shape[1:3]
        return iter(video_or_frames), int(height), int(width), int(video_or_frames.shape[0]), "<frames>"
    known = len(video_or_frames) if hasattr(video_or_frames, "__len__") else None
    iterator = iter(video_or_frames)
    try:
        first = next(iterator)
    except StopIteration:
        raise ValueError("video_features: expected at least one frame. Received: an empty frame sequence")
    first = _check_frame(first, 0, None, "<frames>")

    def chained():
        yield first
        yield from iterator

    return chained(), int(first.shape[0]), int(first.shape[1]), known, "<frames>"


def _container_frame_count(path) -> int:
    from stadnet_keras.video import video_info

    return int(video_info(path).frame_count)


def _depths(depth_estimators, body_ref: np.ndarray, source: str) -> dict[str, np.ndarray]:
    predicted = depth_estimators.predict(body_ref)
    frames = body_ref.shape[0]
    depths = {}
    for key in ("neck", "left", "right"):
        if not isinstance(predicted, dict) or key not in predicted:
            raise ValueError(
                f"{source}: depth_estimators.predict must return a dict with 'neck', 'left', 'right'. "
                f"Received: {type(predicted).__name__} {sorted(predicted) if isinstance(predicted, dict) else ''}"
            )
        value = np.asarray(predicted[key], np.float32).reshape(-1)
        if value.shape[0] != frames:
            raise ValueError(
                f"{source}: depth '{key}' must have one value per frame ({frames}). Received: shape {value.shape}"
            )
        depths[key] = value
    return depths


def _valid_depth(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


def video_features(
    video_or_frames,
    sequence: PoseSequence,
    depth_estimators,
    size: int = CROP_SIZE,
    layout: str = "paper",
    filter_kwargs: dict | None = None,
    reference_height: float = REFERENCE_HEIGHT,
    min_side: float = MIN_SIDE,
    max_side: float = MAX_SIDE,
) -> VideoFeatures:
    """The spatial attention module on one video: ``x_dyn`` and both oriented hand crops.

    Steps: skeleton filter (``filter_pose``) -> reference frame (``reference_height``
    rows) -> one batched depth call -> scale normalisation and ``dynamic_features`` ->
    hand centres, box sides (from the hand depths; a missing hand depth falls back to the
    neck depth, then to 1.5 m), forearm angles -> every affine matrix in one vectorised
    step -> one ``cv2.warpAffine`` per present hand per frame on the original-resolution
    frame.

    The pose features are computed over the whole sequence, then everything is cut to
    ``T = min(pose frames, video frames)`` (the number used is recorded), so a pose that
    runs past the video only influences the last frames through the filter window and
    the velocity stencil. A video file is streamed: frames are decoded one at a time,
    cropped and dropped, and decoding stops once the pose ends.

    Args:
        video_or_frames: a video file path, a ``(T, H, W, 3)`` uint8 RGB array, or an
            iterable of ``(H, W, 3)`` uint8 RGB frames.
        sequence: raw keypoints of the person in the video's pixels (``sequence.height``
            0 = take the video's size; otherwise it must equal the video's height).
        depth_estimators: object with ``.predict(body_ref (T, 25, 3)) -> {"neck", "left",
            "right"}`` (metres), e.g. ``stadnet_keras.depth.estimators.load_depth_estimators()``.
        size: crop side ``S`` (>= 75).
        layout: 97-d layout of ``x_dyn``, ``"paper"`` or ``"released"``.
        filter_kwargs: keyword arguments of ``filter_pose`` (window, max_replacements,
            sigma, threshold).
        reference_height: rows of the reference frame.
        min_side: smallest box side, reference-frame pixels.
        max_side: largest box side, reference-frame pixels.

    Returns:
        A :class:`VideoFeatures`.

    Example:
    >>> from stadnet_keras.pose.backends import get_backend                # doctest: +SKIP
    >>> from stadnet_keras.depth.estimators import load_depth_estimators  # doctest: +SKIP
    >>> pose = get_backend("mediapipe").extract_video("clip.avi")        # doctest: +SKIP
    >>> features = video_features("clip.avi", pose, load_depth_estimators())  # doctest: +SKIP
    >>> features.left.shape                                              # doctest: +SKIP
    (40, 224, 224, 3)
    """
    from stadnet_keras.pose.descriptors import dynamic_features, upper_body
    from stadnet_keras.pose.filter import filter_pose

    size = check_crop_side(size)
    if not isinstance(sequence, PoseSequence):
        raise ValueError(f"video_features: `sequence` must be a PoseSequence. Received: {type(sequence).__name__}")
    frames, height, width, known_frames, source = _frame_source(video_or_frames)
    if sequence.height and sequence.height != height:
        raise ValueError(
            f"{source}: the pose ({sequence.source}) is for frames of {sequence.width}x{sequence.height} "
            f"pixels but the video is {width}x{height}. Received: height {sequence.height} != {height}"
        )
    sequence = sequence.replace(width=width, height=height) if not sequence.height else sequence

    filtered = filter_pose(sequence, **(filter_kwargs or {}))
    reference = filtered.to_reference_frame(reference_height)
    depths = _depths(depth_estimators, reference.body, source)
    xy, body_present = upper_body(reference.body)
    x_dyn = np.asarray(
        dynamic_features(xy, body_present, depths["neck"], filtered.fps, layout=layout), np.float32
    )

    neck_or_default = np.where(_valid_depth(depths["neck"]), depths["neck"], DEFAULT_DEPTH)
    scale = float(height) / float(reference_height)
    boxes = np.zeros((len(filtered), 2, 4), np.float32)
    presence, matrices = [], []
    sources = np.zeros((len(filtered), 2), np.int8)
    for column, side in enumerate(SIDES):
        hand = getattr(reference, f"hand_{side}")
        # a hand the filter shows where the raw input had none was carried over ("held")
        seen = np.any(getattr(sequence, f"hand_{side}")[..., 2] > 0, axis=1)
        located = hand_locations(reference.body, hand, side, pose_hand=getattr(reference, f"pose_hand_{side}"),
                                 hand_held=~seen)
        centres, present, angles = located["centres"], located["present"], located["angles"]
        sources[:, column] = located["source"]
        hand_depth = np.where(_valid_depth(depths[side]), depths[side], neck_or_default)
        sides = box_sides(hand_depth, min_side=min_side, max_side=max_side)
        box = np.concatenate([centres * scale, (sides * scale)[:, None], angles[:, None]], axis=1)
        boxes[:, column] = np.where(present[:, None], box, 0.0)
        presence.append(present)
        matrices.append(crop_matrices(box[:, :2], box[:, 2], box[:, 3], size))

    try:
        (left, right), consumed = _crop_stream(frames, matrices, presence, size, height, source)
    finally:
        if isinstance(video_or_frames, (str, os.PathLike)):
            frames.close()  # release the decoder as soon as the pose ends
    if known_frames is not None:
        video_frames = known_frames
    elif consumed < len(filtered) or not isinstance(video_or_frames, (str, os.PathLike)):
        video_frames = consumed
    else:
        video_frames = max(_container_frame_count(video_or_frames), consumed)
    count = min(len(filtered), consumed)
    hand_present = np.stack(presence, axis=1).astype(np.uint8)[:count]
    return VideoFeatures(
        x_dyn=x_dyn[:count],
        left=left[:count],
        right=right[:count],
        hand_present=hand_present,
        boxes=boxes[:count],
        sequence=filtered[:count],
        depth={key: value[:count] for key, value in depths.items()},
        num_frames=count,
        sequence_frames=len(sequence),
        video_frames=int(video_frames),
        size=size,
        reference_height=float(reference_height),
        hand_source=sources[:count],
    )


# --------------------------------------------------------------------------- still images
def image_features(
    image,
    sequence: PoseSequence,
    depth_estimators,
    size: int = CROP_SIZE,
    hand_box_scale: float = HAND_BOX_SCALE,
    **kwargs,
) -> VideoFeatures:
    """The spatial attention module on one still image: :func:`video_features` on a one-frame clip.

    Where a body is visible (the depth estimators have what the Neck or that hand's
    estimate needs: ``DepthEstimators.predict(..., return_valid=True)``), each box is the
    pipeline's: centred and oriented by :func:`~stadnet_keras.hands.hand_locations`,
    sized from the learned depth. Where only a hand is visible, the depth would be a
    guess, so the box is the hand's own (:func:`~stadnet_keras.hands.hand_own_sides`):
    the mean of its keypoints, oriented along its wrist -> knuckles axis, ``hand_box_scale``
    wrist -> knuckles lengths wide. ``box_sizing`` records which (:data:`BOX_SIZINGS`).

    Args:
        image: ``(H, W, 3)`` uint8 RGB image.
        sequence: the person's raw keypoints in the image's pixels, one frame.
        depth_estimators: as for :func:`video_features`, with ``predict(body_ref,
            return_valid=True)``.
        size: crop side ``S`` (>= 75).
        hand_box_scale: side of a hand's own box in wrist -> knuckles lengths.
        **kwargs: more :func:`video_features` arguments (``layout``, ``filter_kwargs``, ...).

    Returns:
        A one-frame :class:`VideoFeatures` with ``box_sizing``.

    Example:
    >>> person = get_backend("mediapipe", static_image_mode=True).extract_frames(rgb[None], fps=1.0)  # doctest: +SKIP
    >>> features = image_features(rgb, person, load_depth_estimators(), size=224)                   # doctest: +SKIP
    >>> features.right[0].shape, BOX_SIZINGS[features.box_sizing[0, 1]]                              # doctest: +SKIP
    ((224, 224, 3), 'depth')
    """
    image = _check_frame(image, 0, None, "image_features")
    if not isinstance(sequence, PoseSequence) or len(sequence) != 1:
        raise ValueError(f"image_features: `sequence` must be a one-frame PoseSequence. Received: "
                         f"{len(sequence) if isinstance(sequence, PoseSequence) else type(sequence).__name__} frames")
    features = video_features(image[None], sequence, depth_estimators, size=size, **kwargs)
    reference = features.sequence.to_reference_frame(features.reference_height)
    valid = depth_estimators.predict(reference.body, return_valid=True)
    sizing = np.where(features.hand_present.astype(bool), SIZING_DEPTH, SIZING_ABSENT).astype(np.int8)
    for column, side in enumerate(SIDES):
        if valid["neck_valid"][0] or valid[f"{side}_valid"][0]:
            continue
        hand = getattr(features.sequence, f"hand_{side}")
        sides = hand_own_sides(hand, hand_box_scale)
        if not sides[0] > 0:
            continue
        located = hand_locations(np.zeros_like(features.sequence.body), hand, side, pose_hand=pose_hand_from_hand(hand))
        box = np.concatenate([located["centres"][0], sides, located["angles"]]).astype(np.float32)
        (crops,), _ = _crop_stream(image[None], [crop_matrices(box[None, :2], box[None, 2], box[None, 3], features.size)],
                                   [np.ones(1, bool)], features.size, image.shape[0], "image_features")
        getattr(features, side)[0] = crops[0]
        features.boxes[0, column] = box
        features.hand_present[0, column] = 1
        features.hand_source[0, column] = located["source"][0]
        sizing[0, column] = SIZING_HAND
    features.box_sizing = sizing
    return features


__all__ = ["BOX_SIZINGS", "VideoFeatures", "image_features", "video_features"]
