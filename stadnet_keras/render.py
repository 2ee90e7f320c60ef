"""Draw what the spatial attention module sees: skeleton, oriented hand boxes, labels.

- :func:`render_overlay` draws the upper-body skeleton, both hand skeletons, the
  rotated hand boxes (the exact regions :mod:`stadnet_keras.hands` crops; a dot marks
  the crop's *top* edge, where the forearm points), per-hand labels, an optional
  dynamic label and a title onto copies of the frames.
- :func:`write_overlay_video`, :func:`save_png` write the results (atomically).
- :func:`contact_sheet` tiles crops ``(N, S, S, 3)`` into one image, to look at
  prepared data.

Frames are ``uint8`` RGB. No Keras / TensorFlow import in this module.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from stadnet_keras.hands import box_corners
from stadnet_keras.pose.keypoints import ANATOMICAL_EDGES, UPPER_BODY, PoseSequence
from stadnet_keras.io import atomic_write_bytes

#: Bones of the 21-point hand (OpenPose / MediaPipe order): wrist to each finger tip.
HAND_EDGES = tuple(
    edge
    for finger in range(5)
    for edge in zip((0, 1 + 4 * finger, 2 + 4 * finger, 3 + 4 * finger), range(1 + 4 * finger, 5 + 4 * finger))
)

#: RGB colours.
BODY_COLOUR = (0, 220, 255)
JOINT_COLOUR = (255, 255, 255)
HAND_COLOURS = {"left": (60, 255, 60), "right": (255, 140, 0)}
TEXT_COLOUR = (255, 255, 255)
OUTLINE_COLOUR = (0, 0, 0)


def _cv2():
    import cv2

    return cv2


def _check_frame(frame, index: int) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"render: frame {index} must be (H, W, 3) uint8 RGB. Received: {frame.shape} {frame.dtype}")
    return frame


def _per_frame(value, frames: int, name: str) -> list:
    """A label given once (str / None) or per frame (sequence of length T) -> list of T."""
    if value is None or isinstance(value, str):
        return [value] * frames
    value = list(value)
    if len(value) < frames:
        raise ValueError(f"render: `{name}` must give one label per frame ({frames}). Received: {len(value)} labels")
    return [None if item is None else str(item) for item in value[:frames]]


def _text(image, text: str, origin, scale: float, colour, thickness: int) -> None:
    cv2 = _cv2()
    origin = (int(round(origin[0])), int(round(origin[1])))
    cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, OUTLINE_COLOUR, thickness + 2, cv2.LINE_AA)
    cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thickness, cv2.LINE_AA)


def _draw_bones(image, points: np.ndarray, present: np.ndarray, edges, colour, thickness: int) -> None:
    cv2 = _cv2()
    for a, b in edges:
        if present[a] and present[b]:
            start = tuple(int(round(v)) for v in points[a])
            end = tuple(int(round(v)) for v in points[b])
            cv2.line(image, start, end, colour, thickness, cv2.LINE_AA)


def _draw_joints(image, points: np.ndarray, present: np.ndarray, radius: int, colour) -> None:
    cv2 = _cv2()
    for point in points[present]:
        cv2.circle(image, (int(round(point[0])), int(round(point[1]))), radius, colour, -1, cv2.LINE_AA)


def render_overlay(
    frames,
    sequence: PoseSequence | None,
    boxes=None,
    labels: dict | None = None,
    title: str | None = None,
    threshold: float = 0.0,
) -> list[np.ndarray]:
    """Copies of ``frames`` with the skeleton, hand boxes and labels drawn on.

    Args:
        frames: ``(T, H, W, 3)`` uint8 RGB array or an iterable of frames.
        sequence: keypoints of the person (any pixel frame with ``sequence.height`` set
            is scaled to the frames; ``height == 0`` means the frames' pixels), or
            ``None`` to draw no skeleton. Frames past its end get no skeleton.
        boxes: ``(T, 2, 4)`` hand boxes in the frames' pixels, ``[:, 0]`` left and
            ``[:, 1]`` right, each ``(centre_x, centre_y, side, angle_degrees)`` as in
            :class:`stadnet_keras.clip.VideoFeatures`; a side ``<= 0`` is not drawn.
        labels: optional ``{"left": ..., "right": ..., "dynamic": ...}``; each value a
            string for every frame or a sequence of one string (or ``None``) per frame.
            Hand labels are written next to their box, the dynamic label at the bottom.
        title: written at the top of every frame.
        threshold: keypoints with confidence ``<= threshold`` are not drawn.

    Returns:
        List of ``(H, W, 3)`` uint8 RGB frames (the inputs are not modified).

    Example:
    >>> features = video_features("clip.avi", pose, depth)              # doctest: +SKIP
    >>> overlay = render_overlay(read_video("clip.avi")[0], features.sequence, features.boxes,
    ...                          labels={"dynamic": "wave"}, title="M_00001")  # doctest: +SKIP
    >>> save_png("/tmp/frame.png", overlay[10])                        # doctest: +SKIP
    """
    cv2 = _cv2()
    images = [_check_frame(frame, index).copy() for index, frame in enumerate(frames)]
    count = len(images)
    labels = dict(labels or {})
    unknown = set(labels) - {"left", "right", "dynamic"}
    if unknown:
        raise ValueError(f"render: `labels` keys must be 'left', 'right', 'dynamic'. Received: {sorted(unknown)}")
    hand_labels = {side: _per_frame(labels.get(side), count, side) for side in ("left", "right")}
    dynamic = _per_frame(labels.get("dynamic"), count, "dynamic")
    corners = None
    if boxes is not None:
        boxes = np.asarray(boxes, np.float64)
        if boxes.ndim != 3 or boxes.shape[1:] != (2, 4):
            raise ValueError(f"render: `boxes` must have shape (T, 2, 4). Received: shape {boxes.shape}")
        corners = box_corners(boxes)  # (T, 2, 4, 2), all frames at once

    for index, image in enumerate(images):
        height, width = image.shape[:2]
        unit = max(height, width) / 640.0
        thickness = max(1, int(round(2 * unit)))
        radius = max(1, int(round(2.5 * unit)))
        font = max(0.35, 0.6 * unit)
        if sequence is not None and index < len(sequence):
            scale = height / sequence.height if sequence.height else 1.0
            body = sequence.body[index]
            body_present = body[:, 2] > threshold
            _draw_bones(image, body[:, :2] * scale, body_present, ANATOMICAL_EDGES, BODY_COLOUR, thickness)
            upper = np.zeros_like(body_present)
            upper[list(UPPER_BODY)] = body_present[list(UPPER_BODY)]
            _draw_joints(image, body[:, :2] * scale, upper, radius, JOINT_COLOUR)
            for side, hand in (("left", sequence.hand_left[index]), ("right", sequence.hand_right[index])):
                hand_present = hand[:, 2] > threshold
                _draw_bones(image, hand[:, :2] * scale, hand_present, HAND_EDGES, HAND_COLOURS[side], max(1, thickness // 2))
                _draw_joints(image, hand[:, :2] * scale, hand_present, max(1, radius // 2), HAND_COLOURS[side])
        for column, side in enumerate(("left", "right")):
            label = hand_labels[side][index]
            if corners is not None and index < len(boxes) and boxes[index, column, 2] > 0:
                polygon = corners[index, column]
                cv2.polylines(image, [np.round(polygon).astype(np.int32)], True, HAND_COLOURS[side], thickness, cv2.LINE_AA)
                top = (polygon[0] + polygon[1]) / 2.0
                cv2.circle(image, (int(round(top[0])), int(round(top[1]))), radius + 1, HAND_COLOURS[side], -1, cv2.LINE_AA)
                if label:
                    anchor = polygon[np.argmin(polygon[:, 1])]
                    _text(image, label, (anchor[0] - 10 * unit, max(anchor[1] - 6 * unit, 12 * unit)), font, HAND_COLOURS[side], thickness)
            elif label:
                corner = (6 * unit, height - 40 * unit) if side == "left" else (width / 2.0, height - 40 * unit)
                _text(image, f"{side}: {label}", corner, font, HAND_COLOURS[side], thickness)
        if title:
            _text(image, title, (6 * unit, 22 * unit), font, TEXT_COLOUR, thickness)
        if dynamic[index]:
            _text(image, dynamic[index], (6 * unit, height - 10 * unit), font * 1.2, TEXT_COLOUR, thickness)
    return images


def write_overlay_video(path, frames: Iterable[np.ndarray], fps: float) -> Path:
    """Write overlay frames as a video (``.webm`` VP9 plays in browsers; see ``video.FOURCC``), atomically."""
    from stadnet_keras.video import write_video

    return write_video(path, frames, fps)


def save_png(path, frame) -> Path:
    """Write one RGB frame as a PNG file, atomically."""
    cv2 = _cv2()
    frame = _check_frame(frame, 0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"{path}: OpenCV could not encode the frame as PNG. Received: {frame.shape} {frame.dtype}")
    return atomic_write_bytes(path, encoded.tobytes())


def contact_sheet(
    crops,
    columns: int = 8,
    labels: Sequence[str | None] | None = None,
    padding: int = 2,
    background: int = 40,
) -> np.ndarray:
    """Tile crops into one grid image.

    Args:
        crops: ``(N, S, S, 3)`` uint8 RGB (e.g. ``features.left``).
        columns: tiles per row.
        labels: optional ``N`` strings written at the top-left of each tile.
        padding: pixels between tiles and around the grid.
        background: grey level of the padding.

    Returns:
        ``(rows * (S + padding) + padding, columns * (S + padding) + padding, 3)`` uint8,
        ``rows = ceil(N / columns)``; tile ``i`` is at row ``i // columns``, column
        ``i % columns``.

    Example:
    >>> import numpy as np
    >>> contact_sheet(np.zeros((5, 80, 80, 3), np.uint8), columns=4).shape
    (166, 330, 3)
    """
    crops = np.asarray(crops)
    if crops.ndim != 4 or crops.shape[3] != 3 or crops.dtype != np.uint8 or crops.shape[1] != crops.shape[2]:
        raise ValueError(f"contact_sheet: `crops` must be (N, S, S, 3) uint8. Received: {crops.shape} {crops.dtype}")
    if int(columns) < 1 or padding < 0:
        raise ValueError(f"contact_sheet: needs columns >= 1 and padding >= 0. Received: columns={columns}, padding={padding}")
    count, size = crops.shape[0], crops.shape[1]
    columns = int(columns)
    rows = max(1, -(-count // columns))
    step = size + padding
    sheet = np.full((rows * step + padding, columns * step + padding, 3), background, np.uint8)
    for index in range(count):
        row, column = divmod(index, columns)
        top, left = padding + row * step, padding + column * step
        sheet[top : top + size, left : left + size] = crops[index]
    if labels is not None:
        labels = list(labels)
        if len(labels) != count:
            raise ValueError(f"contact_sheet: needs one label per crop ({count}). Received: {len(labels)} labels")
        scale = max(0.3, size / 300.0)
        for index, label in enumerate(labels):
            if label:
                row, column = divmod(index, columns)
                origin = (padding + column * step + 3, padding + row * step + int(14 * scale / 0.5))
                _text(sheet, str(label), origin, scale, TEXT_COLOUR, 1)
    return sheet


__all__ = ["HAND_EDGES", "contact_sheet", "render_overlay", "save_png", "write_overlay_video"]
