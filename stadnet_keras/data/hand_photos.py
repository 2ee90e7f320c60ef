"""Photos of people -> the hand crops the static detector trains on (``stadnet train-static PHOTOS/``).

Users have photos of people, not hand crops. Each photo goes through the models and the
crop geometry of the video pipeline, on one still frame:

1. **Person and hands**: the pose backend of ``stadnet prepare`` (MediaPipe Holistic, here
   in still-image mode) behind the person lock (:func:`~stadnet_keras.pose.backends.get_backend`,
   ``person="center"`` unless asked otherwise): body, both 21-point hands and the pose
   model's hand points of the chosen person. A hand Holistic misses (it looks for hands
   only around the body's wrists) is taken from MediaPipe Hands on the whole photo
   (:meth:`~stadnet_keras.pose.mediapipe_holistic.MediaPipeHolisticBackend.detect_hands`;
   its palm detector and hand model ship in the ``mediapipe`` wheel) when its wrist lies
   near that side's wrist (:func:`attach_detected_hands`); with no body at all, the hands
   it finds are the photo's hands.
2. **Crops**: :func:`stadnet_keras.clip.image_features`, the pipeline's crop on a
   one-frame clip: centred and oriented along the forearm by
   :func:`~stadnet_keras.hands.hand_locations`, sized from the learned depth where a body
   is visible, the hand's own box (its keypoints, oriented wrist -> knuckles) where only a
   hand is.
3. **Which hand** (:func:`choose_hand`): a photo shows one gesture, made with the hand
   that is *raised*: the hand whose box centre is higher in the photo. When the two are
   level (centres within a quarter of a box side in height) the hand the hand model
   actually saw wins over one placed from the pose model's hand points, then the higher
   one. One crop per photo, also for a class of "no gesture" photos (the hand that is
   there). With one hand found, it is that hand.

What a photo is (``photos``, ``--photos``): ``people`` (every image is a photo of people),
``crops`` (every image is a ready crop, used as it is: zero-padded to a square and
resized, as before), or ``auto`` (the default), decided per image: an image within 2 % of
square in which no body is found is a ready crop (a hand crop holds no shoulders), any
other image is a photo of people.

Outputs (in the training run's folder, ``OUT``):

- ``OUT/hand_crops/<label>/<photo name>.png``: the crop of each photo (the ``S x S``
  training images; a ready crop is copied under its own name);
- ``OUT/hand_crops.csv``: one row per image: photo, label, kind (``body``: depth-sized
  crop of a person; ``hand``: the hand's own box; ``crop``: a ready crop; ``no_hand``),
  the hand (``left`` / ``right``, the person's own), where its centre came from, the box
  ``centre_x, centre_y, side, angle`` in photo pixels, the crop file, and what a resumed
  run compares (settings, photo size in bytes and modification time): a run whose
  settings and photos are unchanged reuses the crops it finds;
- ``OUT/failures.csv`` (:mod:`stadnet_keras.failures`): every photo with no hand found
  (``no_hand``) or that cannot be read (``error``), also logged as a warning (on
  standard error under ``stadnet``); they are left out of training, never silently.

Measured on the 40 whole-person photos of the shared gesture set (10 each of call, four,
rock, none; ``tests/data/test_hand_photos.py``): see the README's own-gestures recipe.

No Keras import in this module (the depth estimators it is given use Keras).

Example:
>>> with HandPhotoCropper(size=224) as cropper:              # doctest: +SKIP
...     result = cropper(read_image("photos/call/1.jpg")[0])
>>> result.kind, result.side, result.crop.shape              # doctest: +SKIP
('body', 'right', (224, 224, 3))
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
import shutil
from pathlib import Path
from typing import Sequence

import numpy as np

from stadnet_keras.failures import FAILURES_FILE, write_failures
from stadnet_keras.hands import CENTRE_SOURCES, SIDES, SOURCE_HAND
from stadnet_keras.io import atomic_path, atomic_write_bytes, atomic_write_text
from stadnet_keras.parameters import CROP_SIZE, check_crop_side
from stadnet_keras.pose.keypoints import L_WRIST, NUM_HAND_JOINTS, R_WRIST, PoseSequence

#: what an image folder of ``train-static`` holds: decided per image, photos of people, ready crops
PHOTO_MODES = ("auto", "people", "crops")
#: the crops folder, its table and the failures list inside the training run's folder
CROPS_FOLDER = "hand_crops"
CROPS_TABLE = "hand_crops.csv"
#: what each photo gave: a depth-sized crop of a person, the hand's own box, a ready crop, nothing
KINDS = ("body", "hand", "crop", "no_hand")
#: an image within this fraction of square may be a ready crop (``auto``)
SQUARE_TOLERANCE = 0.02
#: two hands whose centres differ in height by less than this fraction of a box side are level
LEVEL_FRACTION = 0.25
#: a hand MediaPipe Hands found belongs to a side when its wrist is this many wrist -> knuckle
#: lengths (about 9 cm on an adult) from that side's body or pose-model wrist
ATTACH_REACH = 2.0
#: the columns of ``hand_crops.csv``
TABLE_COLUMNS = ("photo", "label", "kind", "hand", "centre_source", "centre_x", "centre_y", "side", "angle", "crop",
                 "message", "settings", "photo_bytes", "photo_mtime_ns")
_WRISTS = {"left": L_WRIST, "right": R_WRIST}

logger = logging.getLogger(__name__)


def check_photo_mode(mode: str) -> str:
    """``mode`` when it is one of :data:`PHOTO_MODES`, else a one-line error."""
    if mode not in PHOTO_MODES:
        raise ValueError(f"`photos` must be one of {', '.join(PHOTO_MODES)}. Received: {mode!r}")
    return mode


def is_square(shape, tolerance: float = SQUARE_TOLERANCE) -> bool:
    """Whether an image of ``shape`` ``(H, W, ...)`` is within ``tolerance`` of square.

    Example:
    >>> is_square((224, 224, 3)), is_square((512, 384, 3)), is_square((100, 99))
    (True, False, True)
    """
    height, width = int(shape[0]), int(shape[1])
    return abs(height - width) <= float(tolerance) * max(height, width)


# --------------------------------------------------------------------------- which hand
def choose_hand(boxes, present, sources) -> int:
    """Which hand of a photo its crop shows: ``0`` (left), ``1`` (right) or ``-1`` (none).

    The raised hand: the one whose box centre is higher in the photo (smaller ``y``).
    When the two are level (centres within :data:`LEVEL_FRACTION` of the mean box side in
    height), a hand the hand model saw (centre source ``hand``) wins over one placed from
    the pose model's points or the forearm, then the higher one.

    Args:
        boxes: ``(2, 4)`` boxes ``(centre_x, centre_y, side, angle)``, row 0 left, row 1 right.
        present: ``(2,)`` whether each hand has a box.
        sources: ``(2,)`` indices into :data:`~stadnet_keras.hands.CENTRE_SOURCES`.

    Returns:
        The column of the chosen hand, ``-1`` when neither is present.

    Example:
    >>> import numpy as np
    >>> boxes = np.array([[100, 300, 80, 90], [220, 120, 80, 90]])   # the right hand is raised
    >>> choose_hand(boxes, [True, True], [1, 1])
    1
    """
    boxes = np.asarray(boxes, np.float64).reshape(2, 4)
    present = np.asarray(present, bool).reshape(2)
    sources = np.asarray(sources).reshape(2)
    if not present.any():
        return -1
    if not present.all():
        return int(np.flatnonzero(present)[0])
    left_y, right_y = boxes[0, 1], boxes[1, 1]
    if abs(left_y - right_y) >= LEVEL_FRACTION * boxes[:, 2].mean():
        return 0 if left_y < right_y else 1
    seen = sources == SOURCE_HAND
    if seen[0] != seen[1]:
        return 0 if seen[0] else 1
    return 0 if left_y <= right_y else 1


def _hand_scale(hand: np.ndarray) -> float:
    """Wrist -> knuckles length of one ``(21, 3)`` hand (0 when unknown)."""
    from stadnet_keras.hands import hand_own_sides

    return float(hand_own_sides(hand[None], scale=1.0)[0])


def attach_detected_hands(person: dict, detected: Sequence[dict], reach: float = ATTACH_REACH) -> dict:
    """The person with the hands Holistic missed filled in from MediaPipe Hands' detections.

    A detected hand goes to a side without a hand when its wrist lies within ``reach``
    wrist -> knuckles lengths of that side's wrist (the body's, else the pose model's),
    the nearest side first. When the person has no wrist on either side without a hand
    (no body in view), a detected hand goes to the side its handedness names (or the
    other free side), unless it is one of the hands already there (its centre within
    ``reach`` lengths of theirs). Each detected hand is used once; the most confident
    come first.

    Args:
        person: one frame's keypoints (``body``, ``hand_left``, ``hand_right``,
            ``pose_hand_left``, ``pose_hand_right``), pixels.
        detected: :meth:`detect_hands` dicts (``hand`` ``(21, 3)``, ``side``, ``score``).
        reach: see above.

    Returns:
        A new person dict (the input is not changed).

    Example:
    >>> import numpy as np
    >>> from stadnet_keras.pose.keypoints import empty_person
    >>> person = empty_person(); person["body"][4] = (200, 100, 1)           # a right wrist, no hands
    >>> hand = np.zeros((21, 3)); hand[:, 2] = 1; hand[:, :2] = (205, 90); hand[[5, 17], 1] = 70
    >>> attached = attach_detected_hands(person, [{"hand": hand, "side": "left", "score": 0.9}])
    >>> bool(attached["hand_right"][:, 2].any()), bool(attached["hand_left"][:, 2].any())
    (True, False)
    """
    person = {key: np.array(value, np.float32, copy=True) for key, value in person.items()}
    free = [side for side in SIDES if not (person[f"hand_{side}"][:, 2] > 0).any()]

    def wrist(side):
        for point in (person["body"][_WRISTS[side]], person[f"pose_hand_{side}"][0]):
            if point[2] > 0:
                return point[:2].astype(np.float64)
        return None

    wrists = {side: wrist(side) for side in free}
    anchored = any(value is not None for value in wrists.values())
    for candidate in sorted(detected, key=lambda hand: -float(hand.get("score", 0.0))):
        if not free:
            break
        hand = np.asarray(candidate["hand"], np.float32).reshape(NUM_HAND_JOINTS, 3)
        points = hand[hand[:, 2] > 0, :2]
        scale = _hand_scale(hand)
        if len(points) == 0 or scale <= 0 or hand[0, 2] <= 0:
            continue
        limit = float(reach) * scale
        side = None
        if anchored:
            distances = {name: np.linalg.norm(hand[0, :2] - point) for name, point in wrists.items()
                         if name in free and point is not None}
            if distances:
                nearest = min(distances, key=distances.get)
                side = nearest if distances[nearest] <= limit else None
        else:
            taken = [person[f"hand_{name}"] for name in SIDES if name not in free]
            duplicate = any(np.linalg.norm(points.mean(axis=0) - other[other[:, 2] > 0, :2].mean(axis=0)) <= limit
                            for other in taken)
            if not duplicate:
                side = candidate.get("side") if candidate.get("side") in free else free[0]
        if side is not None:
            person[f"hand_{side}"] = hand
            free.remove(side)
    return person


# --------------------------------------------------------------------------- one photo
@dataclasses.dataclass
class PhotoCrop:
    """What one image gave.

    Attributes:
        kind: one of :data:`KINDS`.
        crop: ``(S, S, 3)`` uint8 RGB crop (``None`` for ``crop``, used as it is, and ``no_hand``).
        hand: ``"left"`` / ``"right"`` (the person's own), ``""`` without one.
        centre_source: where the box centre came from (:data:`~stadnet_keras.hands.CENTRE_SOURCES`).
        box: ``(centre_x, centre_y, side, angle)`` in photo pixels (``None`` without one).
        message: why there is no crop (``no_hand``).
    """

    kind: str
    crop: np.ndarray | None = None
    hand: str = ""
    centre_source: str = ""
    box: tuple | None = None
    message: str = ""


class HandPhotoCropper:
    """Still photos -> one hand crop each, with the pipeline's models and crop geometry (module docstring).

    Args:
        size: crop side ``S`` (>= 75).
        photos: one of :data:`PHOTO_MODES`; ``"crops"`` needs no model.
        backend: pose backend name (:data:`~stadnet_keras.pose.backends.BACKENDS`).
        person: whom to crop when several people are in view (:mod:`stadnet_keras.pose.person`).
        depth_weights: the depth estimators' folder (``None``: the shipped ones), loaded on
            first use unless ``depth_estimators`` are given.
        depth_estimators: ready ``DepthEstimators`` (they should be those of ``depth_weights``,
            which the crops table records).
        **backend_options: more backend options (``visibility_threshold``, ...); still-image
            mode is always on.

    Example:
    >>> with HandPhotoCropper(size=75) as cropper:            # doctest: +SKIP
    ...     cropper(rgb).kind
    'body'
    """

    def __init__(self, size: int = CROP_SIZE, photos: str = "auto", backend: str = "mediapipe", person="center",
                 depth_weights=None, depth_estimators=None, **backend_options):
        self.size = check_crop_side(size)
        self.photos = check_photo_mode(photos)
        self.backend_name = str(backend)
        self.person = person
        self.backend_options = {**backend_options, "static_image_mode": True}
        self.depth_weights = None if depth_weights is None else str(depth_weights)
        self._depth = depth_estimators
        self._extractor = None

    @property
    def extractor(self):
        """The person-locked pose backend (built on first use)."""
        if self._extractor is None:
            from stadnet_keras.pose.backends import get_backend

            self._extractor = get_backend(self.backend_name, person=self.person, **self.backend_options)
        return self._extractor

    @property
    def depth_estimators(self):
        if self._depth is None:
            from stadnet_keras.depth.estimators import load_depth_estimators

            self._depth = load_depth_estimators(self.depth_weights)
        return self._depth

    def close(self) -> None:
        if self._extractor is not None:
            self._extractor.close()
            self._extractor = None

    def __enter__(self) -> "HandPhotoCropper":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def person_keypoints(self, rgb) -> PoseSequence:
        """The chosen person's keypoints in ``rgb`` (one frame), missing hands filled from MediaPipe Hands."""
        sequence = self.extractor.extract_frames(rgb[None], fps=1.0, source="<photo>")
        person = {key: value[0] for key, value in sequence.keypoints().items()}
        detect_hands = getattr(self.extractor.backend, "detect_hands", None)
        if detect_hands is not None and any(not (person[f"hand_{side}"][:, 2] > 0).any() for side in SIDES):
            person = attach_detected_hands(person, detect_hands(rgb))
        return PoseSequence.from_people([person], fps=1.0, width=rgb.shape[1], height=rgb.shape[0], source="<photo>")

    def __call__(self, rgb) -> PhotoCrop:
        """The crop of one ``(H, W, 3)`` uint8 RGB image (a :class:`PhotoCrop`)."""
        if self.photos == "crops":
            return PhotoCrop("crop")
        from stadnet_keras.clip import BOX_SIZINGS, image_features

        features = image_features(rgb, self.person_keypoints(rgb), self.depth_estimators, size=self.size)
        body_seen = (np.asarray(features.box_sizing) == BOX_SIZINGS.index("depth")).any()
        if self.photos == "auto" and is_square(rgb.shape) and not body_seen:
            return PhotoCrop("crop")
        column = choose_hand(features.boxes[0], features.hand_present[0], features.hand_source[0])
        if column < 0:
            found = "a person but no hand" if features.sequence.body[0, :, 2].any() else "no person and no hand"
            return PhotoCrop("no_hand", message=f"MediaPipe found {found} in the photo")
        side = SIDES[column]
        return PhotoCrop(
            kind="body" if BOX_SIZINGS[features.box_sizing[0, column]] == "depth" else "hand",
            crop=getattr(features, side)[0],
            hand=side,
            centre_source=CENTRE_SOURCES[features.hand_source[0, column]],
            box=tuple(float(value) for value in features.boxes[0, column]),
        )


# --------------------------------------------------------------------------- a folder of photos
@dataclasses.dataclass
class HandCrops:
    """The crops of a folder of photos (:func:`crop_hand_photos`).

    Attributes:
        paths: the training images, one per photo with a crop.
        labels: ``(N,)`` int64 class index of each.
        photos: the photo each came from (relative to the photo root).
        rows: every row of ``hand_crops.csv`` (dicts of :data:`TABLE_COLUMNS`).
        failures: the photos left out (dicts of :mod:`stadnet_keras.failures`).
        root: the crops folder.
    """

    paths: list
    labels: np.ndarray
    photos: list
    rows: list
    failures: list
    root: Path

    def summary(self) -> dict:
        """Counts per kind and the hit rate (photos with a hand crop / photos, ready crops aside)."""
        counts = {kind: sum(row["kind"] == kind for row in self.rows) for kind in KINDS}
        counts["error"] = sum(row["kind"] == "error" for row in self.rows)
        photos = len(self.rows) - counts["crop"]
        found = counts["body"] + counts["hand"]
        return {"images": len(self.rows), **counts, "hit_rate": (found / photos) if photos else None}


def _read_table(path: Path) -> dict:
    if not path.is_file():
        return {}
    with open(path, newline="", encoding="utf-8") as handle:
        return {row["photo"]: row for row in csv.DictReader(handle)}


def _write_table(path: Path, rows) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, TABLE_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows({key: row.get(key, "") for key in TABLE_COLUMNS} for row in rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, buffer.getvalue())


def _settings(cropper: HandPhotoCropper) -> str:
    return (f"size={cropper.size} photos={cropper.photos} backend={cropper.backend_name} person={cropper.person} "
            f"depth={getattr(cropper, 'depth_weights', None) or 'shipped'}")


def _copy(source: Path, target: Path) -> None:
    with atomic_path(target) as temporary:
        shutil.copyfile(source, temporary)


def crop_hand_photos(photos: Sequence, labels: Sequence[int], class_names: Sequence[str], root, out,
                     cropper: HandPhotoCropper, progress: bool = True) -> HandCrops:
    """Crop the hand of every photo into ``out/hand_crops/`` (module docstring), resuming where a run stopped.

    Args:
        photos: the image paths (inside ``root``).
        labels: class index of each.
        class_names: the class (folder) names.
        root: the photo folder.
        out: the training run's folder (created).
        cropper: a :class:`HandPhotoCropper`.
        progress: a progress bar of the photos on standard error.

    Returns:
        A :class:`HandCrops`; ``out/hand_crops.csv`` and ``out/failures.csv`` are written,
        and the photos left out are logged as one warning (``stadnet_keras.data.hand_photos``).

    Example:
    >>> source = FolderSource("photos/")                                     # doctest: +SKIP
    >>> with HandPhotoCropper(224) as cropper:                                # doctest: +SKIP
    ...     crops = crop_hand_photos(source.paths, source.labels, source.class_names, "photos/", "static/", cropper)
    >>> crops.summary()["hit_rate"]                                           # doctest: +SKIP
    0.95
    """
    from stadnet_keras.progress import progress_bar

    root, out = Path(root), Path(out)
    crops_root = out / CROPS_FOLDER
    settings = _settings(cropper)
    previous = _read_table(out / CROPS_TABLE)
    rows, paths, kept_labels, kept_photos, failures = [], [], [], [], []
    bar = progress_bar(total=len(photos), unit="photo", desc="train-static: hand crops", enabled=progress)
    try:
        for index, (path, label) in enumerate(zip(photos, labels)):
            path = Path(path)
            name = path.relative_to(root).as_posix()
            stat = path.stat()
            stamp = {"settings": settings, "photo_bytes": str(stat.st_size), "photo_mtime_ns": str(stat.st_mtime_ns)}
            row = previous.pop(name, None)
            if not (row and all(row[key] == value for key, value in stamp.items())
                    and (row["kind"] in ("no_hand", "error") or (crops_root / row["crop"]).is_file())):
                row = {**_crop_one(path, name, class_names[int(label)], cropper, crops_root), **stamp}
            rows.append(row)
            if row["kind"] in ("no_hand", "error"):
                failures.append({"video": str(path), "label": class_names[int(label)], "reason":
                                 row["kind"] if row["kind"] == "no_hand" else "error", "message": row["message"]})
            else:
                paths.append(crops_root / row["crop"])
                kept_labels.append(int(label))
                kept_photos.append(name)
            bar.update(1)
            if (index + 1) % 50 == 0:  # what a resumed run reuses: the rows so far and those not reached yet
                _write_table(out / CROPS_TABLE, rows + list(previous.values()))
    finally:
        bar.close()
    _write_table(out / CROPS_TABLE, rows)
    write_failures(out / FAILURES_FILE, failures)
    if failures:
        lines = [failure["message"] if failure["message"].startswith(failure["video"])
                 else f"{failure['video']}: {failure['message']}" for failure in failures]
        logger.warning(f"no hand crop for {len(failures)} of {len(rows)} photos (left out; listed in "
                       f"{out / FAILURES_FILE}):\n  " + "\n  ".join(lines))
    return HandCrops(paths, np.asarray(kept_labels, "int64"), kept_photos, rows, failures, crops_root)


def _crop_one(path: Path, name: str, label: str, cropper, crops_root: Path) -> dict:
    """The table row of one photo, its crop written to ``crops_root``."""
    from stadnet_keras.data.crops_codec import encode_crop
    from stadnet_keras.video import read_image

    row = {"photo": name, "label": label, "kind": "", "hand": "", "centre_source": "", "centre_x": "",
           "centre_y": "", "side": "", "angle": "", "crop": "", "message": ""}
    try:
        result = cropper(read_image(path)[0])
    except ValueError as error:
        row.update(kind="error", message=str(error))
        return row
    row.update(kind=result.kind, hand=result.hand, centre_source=result.centre_source, message=result.message)
    if result.box is not None:
        row.update({key: f"{value:.2f}" for key, value in zip(("centre_x", "centre_y", "side", "angle"), result.box)})
    if result.kind == "crop":
        row["crop"] = name
        target = crops_root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        _copy(path, target)
    elif result.crop is not None:
        row["crop"] = name + ".png"
        target = crops_root / row["crop"]
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(target, encode_crop(result.crop, "png").tobytes())
    return row


__all__ = ["CROPS_FOLDER", "CROPS_TABLE", "HandCrops", "HandPhotoCropper", "KINDS", "PHOTO_MODES", "PhotoCrop",
           "attach_detected_hands", "check_photo_mode", "choose_hand", "crop_hand_photos", "is_square"]
