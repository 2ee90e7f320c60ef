"""Person choice around any pose backend: find everyone, choose one, follow them in a region of the frame.

A backend that follows one person (:class:`~stadnet_keras.pose.backends.PoseBackend`'s
``track``; MediaPipe Holistic is one) re-detects whoever its detector prefers when it
loses them: with several people in view it jumps to a neighbour for a few frames.
:class:`PersonLock` wraps the backend, chooses the person itself (``person=``, default
``"center"``) and runs ``track`` on a region of interest around them:

1. *Choice* (first frame, and again when the person is lost): every person in the frame
   is found with the backend's ``detect`` on the still frame, detect-and-blank (the
   person found is blanked out and the frame searched again, at most ``max_people``
   times; MediaPipe's pose detector sees one person at a time). The rule is that of the
   OpenPose path, :func:`stadnet_keras.pose.tracking.choose_person`: ``"center"`` (the
   most central, largest upper body), ``"largest"``, ``"left"``, ``"right"`` or an
   integer (rank from the image's left); see :mod:`stadnet_keras.pose.person`.
2. *Region*: a square of ``roi_scale`` times the person's scale (shoulder width, or
   0.55 times the upper-body size when that is larger), with the Neck at mid-width and
   45 % of its height from the top: room for both arms stretched out and raised (an arm
   is about two shoulder widths long). Parts outside the frame are black (Holistic
   letterboxes its input to a square anyway). The people found at the choice other
   than the chosen one are blanked out in that region (except where they overlap the
   chosen person's own box), so the backend cannot lock onto them. When the chosen
   person was alone, or the square holds the whole frame, the frame itself is
   processed, exactly as without a lock: on single-person IsoGD clips a region smaller
   than the frame (a small or off-centre person) lost hand detections near the frame
   border (clip 17: 30 hand detections in full frame, 0 in its 247-pixel region).
3. *Following*: ``track`` runs on the region of every frame; keypoints are mapped back
   to frame pixels (points outside the region or the frame are missing). The region is
   re-centred (and, when it is in use, the backend's tracking reset) only when the Neck
   drifted more than a tenth of the region's side, so the backend tracks in a still
   image frame.
4. *Lost*: no pose in the region, or a Neck more than one person scale away from the
   last one (another person) -> the people are found again on the whole frame and the
   one nearest the last Neck (within two scales) is taken, and the frame is processed
   in the new region. Only when the person has been lost for more than
   ``reacquire_after`` frames (10, one second at IsoGD's 10 fps) does the rule choose
   again among whoever is there; until then a frame without the chosen person is all
   missing: a missing frame (the skeleton filter bridges short gaps) is better than a
   neighbour's skeleton. (The OpenPose path, which sees every person in every frame,
   re-chooses at once.)

``person=None`` runs ``track`` on the full frame with no choice (MediaPipe Holistic as it
comes). On single-person video the keypoints are those of the full frame; the choice
costs two ``detect`` calls on the first frame (``benchmarks/bench_mediapipe.py`` times
both, and the region on two-person scenes).

No Keras import in this module.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from stadnet_keras.pose.keypoints import PoseSequence, check_frame, empty_person, inside_frame
from stadnet_keras.pose.person import DEFAULT_PERSON, check_person
from stadnet_keras.pose.tracking import choose_person, person_anchors, shoulder_widths, upper_body_size

#: Side of the person-locked region, in person scales (shoulder widths); see the module docstring.
ROI_SCALE = 5.0
#: Where the Neck sits in the region, as fractions of its side (from the left, from the top).
ROI_ANCHOR = (0.5, 0.45)
#: The region is re-centred when the Neck drifted more than this fraction of its side.
ROI_DEADBAND = 0.1
#: Most people looked for when choosing (detect-and-blank rounds).
MAX_PEOPLE = 4
#: Frames a lost person is looked for where they were before the rule chooses again (1 s at 10 fps).
REACQUIRE_AFTER = 10
#: The options of :class:`PersonLock` besides ``person`` (what :func:`~stadnet_keras.pose.backends.get_backend` keeps for it).
LOCK_OPTIONS = ("roi_scale", "max_people", "reacquire_after")


def check_lock_options(person=DEFAULT_PERSON, roi_scale: float = ROI_SCALE, max_people: int = MAX_PEOPLE,
                       reacquire_after: int = REACQUIRE_AFTER) -> dict:
    """The options of :class:`PersonLock`, validated (one-line errors ending in ``Received: ...``)."""
    person = check_person(person)
    if not (np.isfinite(roi_scale) and float(roi_scale) >= 1.0):
        raise ValueError(f"`roi_scale` must be >= 1 (person scales). Received: roi_scale={roi_scale!r}")
    for name, value in (("max_people", max_people), ("reacquire_after", reacquire_after)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < (1 if name == "max_people" else 0):
            raise ValueError(f"`{name}` must be a {'positive' if name == 'max_people' else 'non-negative'} integer. "
                             f"Received: {name}={value!r}")
    return {"person": person, "roi_scale": float(roi_scale), "max_people": int(max_people),
            "reacquire_after": int(reacquire_after)}


# --------------------------------------------------------------------------- geometry
def _shift_person(person: dict, offset_x: float, offset_y: float, width: int, height: int) -> dict:
    """Move a person from region pixels to frame pixels; points that land outside the frame are missing."""
    moved = {}
    for name, points in person.items():
        points = points.copy()
        present = points[:, 2] > 0
        points[present, 0] += offset_x
        points[present, 1] += offset_y
        points[present & ~inside_frame(points, width, height)] = 0.0
        moved[name] = points
    return moved


def _person_box(person: dict, width: int, height: int, margin: float = 0.15) -> tuple[int, int, int, int] | None:
    """``(x0, y0, x1, y1)`` around every present keypoint, grown by ``margin`` of its larger side, clipped to the frame."""
    points = np.concatenate([points[points[:, 2] > 0, :2] for points in person.values()])
    if len(points) < 2:
        return None
    low, high = points.min(axis=0), points.max(axis=0)
    grow = margin * float(max(high - low)) + 2.0
    x0, y0 = np.floor(low - grow).astype(int)
    x1, y1 = np.ceil(high + grow).astype(int)
    return max(0, x0), max(0, y0), min(width, x1), min(height, y1)


def _person_scale(body: np.ndarray) -> float:
    """Shoulder width, or 0.55 times the upper-body size when that is larger (a turned torso); 0 if unknown."""
    return float(max(shoulder_widths(body[None])[0], 0.55 * upper_body_size(body[None])[0]))


def _blank_others(image: np.ndarray, others, own_box, offset_x: int, offset_y: int) -> None:
    """Black out the other people's boxes (frame pixels) in a region image at ``offset``, except the own box."""
    height, width = image.shape[:2]

    def window(box):
        x0, y0, x1, y1 = box
        return (slice(min(max(y0 - offset_y, 0), height), min(max(y1 - offset_y, 0), height)),
                slice(min(max(x0 - offset_x, 0), width), min(max(x1 - offset_x, 0), width)))

    kept = None
    if own_box is not None:
        own = window(own_box)
        kept = image[own].copy()
    for box in others:
        image[window(box)] = 0
    if kept is not None:
        image[own] = kept


def find_people(backend, frame: np.ndarray, max_people: int = MAX_PEOPLE) -> list[dict]:
    """Every person of a frame by detect-and-blank: ``backend.detect``, black out that person's box, repeat.

    Args:
        backend: a :class:`~stadnet_keras.pose.backends.PoseBackend`.
        frame: ``(H, W, 3)`` uint8 RGB frame (not changed).
        max_people: most rounds.

    Returns:
        ``[{"body": (25, 3), ..., "box": (x0, y0, x1, y1)}]`` in the order found; the
        search stops at the first round that finds nobody, or a person without a box or
        an anchor.
    """
    height, width = frame.shape[:2]
    image = frame.copy()
    people = []
    for _ in range(max_people):
        person = backend.detect(image)
        if person is None:
            break
        person = dict(person)
        box = _person_box({"outline": person.pop("outline")}, width, height)
        if box is None or not person_anchors(person["body"][None])[1][0]:
            break
        person["box"] = box
        people.append(person)
        x0, y0, x1, y1 = box
        image[y0:y1, x0:x1] = 0
    return people


# --------------------------------------------------------------------------- the lock
class PersonLock:
    """A pose backend with person choice: frames and videos -> the chosen person's keypoints (module docstring).

    Args:
        backend: a :class:`~stadnet_keras.pose.backends.PoseBackend`; the lock owns it
            (closing the lock closes it).
        person: whom to follow: ``"center"`` (default), ``"largest"``, ``"left"``,
            ``"right"``, an integer (rank from the image's left, 0-based), or ``None``
            for the backend on the full frame without a choice
            (:mod:`stadnet_keras.pose.person`).
        roi_scale: side of the person-locked region in person scales (shoulder widths).
        max_people: most people looked for when choosing.
        reacquire_after: frames the chosen person may stay lost (searched for near
            where they were last seen) before the rule chooses again.

    Example:
    >>> from stadnet_keras.pose.mediapipe_holistic import MediaPipeHolisticBackend
    >>> with PersonLock(MediaPipeHolisticBackend(), person="left") as extractor:  # doctest: +SKIP
    ...     sequence = extractor.extract_video("clip.mp4")
    >>> sequence.body.shape  # doctest: +SKIP
    (149, 25, 3)
    """

    def __init__(self, backend, person=DEFAULT_PERSON, roi_scale: float = ROI_SCALE, max_people: int = MAX_PEOPLE,
                 reacquire_after: int = REACQUIRE_AFTER):
        options = check_lock_options(person, roi_scale, max_people, reacquire_after)
        self.backend = backend
        self.person = options["person"]
        self.roi_scale = options["roi_scale"]
        self.max_people = options["max_people"]
        self.reacquire_after = options["reacquire_after"]
        self._lock = None  # the chosen person's region and last position, see _locked_frame
        self.last_region = None  # (x0, y0, side) of the last frame's region; None = the full frame

    @property
    def name(self) -> str:
        """The backend's name."""
        return self.backend.name

    def get_config(self) -> dict:
        """The backend's constructor arguments and the lock's options (``get_backend(name, **config)`` rebuilds it)."""
        return {**self.backend.get_config(), "person": self.person, "roi_scale": self.roi_scale,
                "max_people": self.max_people, "reacquire_after": self.reacquire_after}

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Close the backend (idempotent)."""
        self.backend.close()

    def __enter__(self) -> "PersonLock":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def reset(self) -> None:
        """Forget the chosen person and the backend's tracking (start of a new video)."""
        self.backend.reset()
        self._lock = None
        self.last_region = None

    # ------------------------------------------------------------------ extraction
    def process_frame(self, rgb, index: int | None = None) -> dict[str, np.ndarray]:
        """Keypoints of the chosen person in one RGB frame (streaming: frames in temporal order).

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            index: frame number, only used in error messages.

        Returns:
            ``{"body": (25, 3), "hand_left": (21, 3), "hand_right": (21, 3),
            "pose_hand_left": (4, 3), "pose_hand_right": (4, 3)}`` float32 in pixels of
            ``rgb``; all missing when nobody (or not the chosen person) is detected.
        """
        frame = check_frame(rgb, index)
        if self.person is None:
            return self.backend.track(frame)
        return self._locked_frame(frame)

    def _choose(self, frame: np.ndarray, near: dict | None, near_only: bool = False) -> bool:
        """Find the people of ``frame`` and lock onto one: the one nearest ``near``'s Neck, else the rule.

        With ``near_only`` nobody is chosen when no one is near ``near``'s Neck.
        """
        height, width = frame.shape[:2]
        people = find_people(self.backend, frame, self.max_people)
        self._lock = None
        if not people:
            return False
        bodies = np.stack([person["body"] for person in people])
        anchors, valid = person_anchors(bodies)
        pick = -1
        if near is not None:
            distance = np.where(valid, np.linalg.norm(anchors - near["anchor"], axis=1), np.inf)
            nearest = int(np.argmin(distance))
            if distance[nearest] <= 2.0 * near["scale"]:
                pick = nearest
        if pick < 0 and not near_only:
            pick = choose_person(bodies, anchors, valid, width, height, self.person)
        if pick < 0:
            return False
        chosen = people[pick]
        scale = _person_scale(chosen["body"]) or (near["scale"] if near else 0.25 * height)
        self._lock = {
            "anchor": anchors[pick].astype(np.float64),
            "scale": float(scale),
            "own_box": chosen["box"],
            "others": [person["box"] for number, person in enumerate(people) if number != pick],
        }
        self._place_region()
        return True

    def _place_region(self, reset: bool = True) -> None:
        """Centre the lock's region on its anchor (side ``roi_scale`` scales); ``reset`` restarts the backend's tracking."""
        lock = self._lock
        side = max(int(round(self.roi_scale * lock["scale"])), 16)
        lock["region"] = (
            int(round(lock["anchor"][0] - ROI_ANCHOR[0] * side)),
            int(round(lock["anchor"][1] - ROI_ANCHOR[1] * side)),
            side,
        )
        lock["region_anchor"] = lock["anchor"].copy()
        if reset:
            self.backend.reset()

    def _region_person(self, frame: np.ndarray) -> dict:
        """The backend on the lock's region (others blanked out), mapped back to frame pixels."""
        lock = self._lock
        height, width = frame.shape[:2]
        x0, y0, side = lock["region"]
        # alone in view, or a region holding the whole frame: process the frame itself
        whole = not lock["others"] or (x0 <= 0 and y0 <= 0 and x0 + side >= width and y0 + side >= height)
        if whole:
            offset_x = offset_y = 0
            image = frame.copy() if lock["others"] else frame
            self.last_region = None
        else:
            offset_x, offset_y = x0, y0
            image = np.zeros((side, side, 3), np.uint8)
            left, top, right, bottom = max(x0, 0), max(y0, 0), min(x0 + side, width), min(y0 + side, height)
            if right > left and bottom > top:
                image[top - y0 : bottom - y0, left - x0 : right - x0] = frame[top:bottom, left:right]
            self.last_region = (x0, y0, side)
        if lock["others"]:
            _blank_others(image, lock["others"], lock["own_box"], offset_x, offset_y)
        person = self.backend.track(image)
        return _shift_person(person, offset_x, offset_y, width, height) if not whole else person

    def _on_track(self, person: dict) -> np.ndarray | None:
        """The person's anchor when it is the locked person (within one scale of the last Neck), else ``None``."""
        anchors, valid = person_anchors(person["body"][None])
        if not valid[0] or np.linalg.norm(anchors[0] - self._lock["anchor"]) > self._lock["scale"]:
            return None
        return anchors[0].astype(np.float64)

    def _locked_frame(self, frame: np.ndarray) -> dict:
        height, width = frame.shape[:2]
        if self._lock is None and not self._choose(frame, near=None):
            self.last_region = None
            return empty_person()
        person = self._region_person(frame)
        anchor = self._on_track(person)
        if anchor is None:  # lost, or another person: find the people again
            previous = self._lock
            previous["lost"] = previous.get("lost", 0) + 1
            if not self._choose(frame, near=previous, near_only=previous["lost"] <= self.reacquire_after):
                self._lock = previous  # not there now: keep looking where the person was
                return empty_person()
            person = self._region_person(frame)
            anchor = self._on_track(person)
            if anchor is None:
                return empty_person()
        lock = self._lock
        lock["lost"] = 0
        lock["anchor"] = anchor
        scale = _person_scale(person["body"])
        if scale > 0:
            lock["scale"] = scale
        lock["own_box"] = _person_box(person, width, height) or lock["own_box"]
        if np.linalg.norm(anchor - lock["region_anchor"]) > ROI_DEADBAND * lock["region"][2]:
            # from the next frame; the backend's tracking restarts only when it sees the region
            self._place_region(reset=bool(lock["others"]))
        return person

    def _run(self, frames: Iterable[np.ndarray]) -> tuple[list[dict[str, np.ndarray]], int, int]:
        self.reset()
        people = []
        width = height = 0
        for index, frame in enumerate(frames):
            frame = check_frame(frame, index)
            size = frame.shape[:2]
            if index == 0:
                height, width = size
            elif size != (height, width):
                raise ValueError(
                    f"frame {index} is {size[1]}x{size[0]} but the clip started at {width}x{height}; "
                    f"all frames must have one size. Received: shape {frame.shape}"
                )
            people.append(self.process_frame(frame, index=index))
        return people, width, height

    def extract_frames(self, frames: Iterable[np.ndarray], fps: float, source: str = "<frames>") -> PoseSequence:
        """Keypoints of a whole clip given as RGB frames (tracking state reset first).

        Args:
            frames: ``(T, H, W, 3)`` uint8 array or an iterable of ``(H, W, 3)`` frames.
            fps: frame rate stored in the result.
            source: name used in the result and in error messages.

        Returns:
            A :class:`PoseSequence` with the size of the first frame.
        """
        people, width, height = self._run(frames)
        if not people:
            raise ValueError(f"{source}: expected at least one frame. Received: 0 frames")
        return PoseSequence.from_people(people, fps=fps, width=width, height=height, source=source)

    def extract_video(self, path, max_frames: int | None = None) -> PoseSequence:
        """Keypoints of every frame of a video file.

        Args:
            path: any video OpenCV can decode.
            max_frames: stop after this many frames.

        Returns:
            A :class:`PoseSequence` with the video's fps and decoded frame size.

        Raises:
            ValueError: the file is missing, OpenCV cannot open it, or it has no
                decodable frame.
        """
        from stadnet_keras.video import iter_frames, video_info

        info = video_info(path)
        people, width, height = self._run(iter_frames(path, max_frames=max_frames))
        if not people:
            raise ValueError(
                f"{path}: expected a video with at least 1 decodable frame. "
                f"Received: 0 frames (the container reports {info.frame_count})"
            )
        return PoseSequence.from_people(people, fps=info.fps, width=width, height=height, source=str(path))


__all__ = [
    "LOCK_OPTIONS",
    "MAX_PEOPLE",
    "REACQUIRE_AFTER",
    "ROI_ANCHOR",
    "ROI_DEADBAND",
    "ROI_SCALE",
    "PersonLock",
    "check_lock_options",
    "find_people",
]
