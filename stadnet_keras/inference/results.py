"""What recognition reports: top-k lists, per-hand static entries, frame and gesture records.

Shared by offline (:mod:`.offline`) and live (:mod:`.live`) recognition, so both write
the same JSON fields.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def top_k_entries(probabilities: np.ndarray, names, k: int) -> list[dict]:
    """The ``k`` best classes of one probability row: ``[{"label", "index", "probability"}, ...]``."""
    order = np.argsort(-probabilities)[: max(1, int(k))]
    return [
        {"label": str(names[index]) if index < len(names) else str(index), "index": int(index), "probability": float(probabilities[index])}
        for index in order
    ]


def static_entry(probabilities: np.ndarray, present: bool, names) -> dict | None:
    """The static gesture of one hand in one frame, ``{"label", "probability"}``; None when absent."""
    if not present:
        return None
    index = int(np.argmax(probabilities))
    return {"label": str(names[index]), "probability": float(probabilities[index])}


@dataclasses.dataclass
class FrameResult:
    """What the stream reports for one (filtered) frame.

    Attributes:
        frame: 0-based index of the frame in the stream (the filter output lags the input
            by ``(K - 1) / 2`` frames, the index is the frame's own).
        left: ``{"label", "probability"}`` static gesture of the left hand, ``None`` if absent.
        right: the same for the right hand.
        energy: motion energy of the normalised skeleton at this frame (px/s).
        in_gesture: whether the spotter is inside a gesture after this frame.
        boxes: ``(2, 4)`` hand boxes ``(centre_x, centre_y, side, angle)`` in the frame's
            pixels (row 0 left, row 1 right; zeros where absent).
        keypoints: the filtered ``{"body" (25, 3), "hand_left" (21, 3), "hand_right" (21, 3)}``
            in the frame's pixels.
        image: the RGB frame itself (for rendering; not copied).
        processing_ms: time of the :meth:`StreamRecognizer.push` call that produced it.
    """

    frame: int
    left: dict | None
    right: dict | None
    energy: float
    in_gesture: bool
    boxes: np.ndarray
    keypoints: dict
    image: np.ndarray | None
    processing_ms: float

    def to_json(self) -> dict:
        return {"type": "frame", "frame": self.frame, "left": self.left, "right": self.right,
                "energy": round(float(self.energy), 3), "in_gesture": bool(self.in_gesture),
                "processing_ms": round(float(self.processing_ms), 3)}


@dataclasses.dataclass
class GestureEvent:
    """A dynamic gesture spotted in the stream (frames ``start`` … ``end`` inclusive).

    Attributes:
        start: first frame of the gesture.
        end: last frame.
        label: top-1 dynamic class name.
        index: its 0-based index.
        score: its probability.
        top_k: ``[{label, index, probability}, ...]``.
        reported_at: index of the last frame pushed when the gesture was reported.
        delay_frames: ``reported_at - end``.
        delay_ms: ``delay_frames`` at the stream's frame rate + compute of the reporting call.
        wall_delay_ms: measured time from the arrival of frame ``end`` to the report.
    """

    start: int
    end: int
    label: str
    index: int
    score: float
    top_k: list
    reported_at: int
    delay_frames: int
    delay_ms: float
    wall_delay_ms: float

    def to_json(self) -> dict:
        return {"type": "gesture", **dataclasses.asdict(self)}


