"""Real check of the hand crops: our oriented boxes vs an automatic hand detector on IsoGD.

On the 40 IsoGD clips of ``../shared/data/isogd_sample/train/001/`` (320 x 240, ~10 fps,
seated people), the pose comes from the MediaPipe Holistic backend and the hand depths
from the shipped depth estimators (``weights/depth``). Our boxes come from
:func:`stadnet_keras.clip.video_features`, exactly as data preparation makes them.

The reference is ``isogd_sample/hand_boxes/train/001/Label_M_x.txt``: one line per
frame with a detection, ``<frame 0-based> x1 y1 x2 y2 x1 y1 x2 y2`` (two boxes, 320 x 240
pixels, ``000`` = no hand); which box is the left hand is not given, so each detected
box is matched to the nearer of our two (present) hands. Reported:

- ``inside``: fraction of detected boxes whose centre lies inside the (rotated) crop of
  the matched hand; a detected box with no hand of ours in that frame counts as a miss;
- ``median_distance_diagonal``: median distance between the detected box centre and our
  matched hand centre, divided by the detected box's **diagonal** (also given per
  detected-box *side*, the mean of width and height, as ``median_distance_side``);
- two stricter figures, because "inside" is lenient (our crop is about 1.6 times the
  detected box, and a time-reversed null still scores about 66 % on all 40 clips):
  ``within_half_side``, the fraction of detected boxes whose centre is within half a
  detected box side (the mean of width and height) of our matched centre, and
  ``median_iou``, the median intersection over union of our rotated crop with the
  detected box (a crop 1.6 times the box that holds it entirely has an IoU of
  ``1 / 1.6**2 = 0.39``, the most a perfect centre can give);
- per clip: ``min_clip_inside`` (the worst clip) and ``clips_below_80`` (clips with
  fewer than 80 % of their boxes inside);
- a null baseline, ``time_reversed_*``: the same figures against our boxes of frame
  ``T - 1 - t`` (same clip and person, wrong moment), to show what the figures mean;
- the same split by how our centre was obtained (``source``: MediaPipe's 21 hand
  keypoints seen in that frame, ``held`` = hand keypoints the skeleton filter carried
  over frames where the hand model saw nothing, ``pose_hand`` = the pose model's own
  hand points, ``forearm`` = the forearm extrapolation; see
  :func:`stadnet_keras.hands.hand_locations`), and the crop side relative to the
  detected box side.

MediaPipe poses are cached (``.npz`` per clip, keyed by file size, mtime and the
backend's settings) in ``$TMPDIR/stadnet_hand_check`` so reruns are fast.

``--clips`` takes the first N clips (``40``), a range (``21-40``) or a list
(``1,5,9``): tune on one part of the sample (e.g. ``1-20``), report on the rest.

Run:
    .venv/bin/python benchmarks/check_hand_boxes.py [--clips 40] [--png-dir /tmp/hand_check]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

from stadnet_keras.clip import video_features  # noqa: E402
from stadnet_keras.hands import CENTRE_SOURCES, box_corners, points_in_boxes  # noqa: E402
from stadnet_keras.pose.keypoints import KEYPOINT_FIELDS, PoseSequence  # noqa: E402

#: Clips with fewer boxes inside than this count in ``clips_below_80``.
CLIP_FLOOR = 0.80

SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"
CLIP_DIR = SHARED_DATA / "isogd_sample" / "train" / "001"
BOX_DIR = SHARED_DATA / "isogd_sample" / "hand_boxes" / "train" / "001"
DEFAULT_CACHE = Path(tempfile.gettempdir()) / "stadnet_hand_check"


# --------------------------------------------------------------------------- inputs
def read_detector_boxes(path) -> dict[int, np.ndarray]:
    """``{frame: (n, 4) x1 y1 x2 y2}`` of one ``Label_M_x.txt``; all-zero boxes dropped."""
    boxes = {}
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 9:
            raise ValueError(f"{path}: line {number} must hold a frame and 8 coordinates. Received: {line!r}")
        values = np.asarray([float(v) for v in fields[1:]]).reshape(2, 4)
        kept = values[np.any(values != 0, axis=1)]
        if len(kept):
            boxes[int(fields[0])] = kept
    return boxes


def cached_pose(video: Path, cache_dir: Path, backend_factory, backend_config: dict | None = None) -> PoseSequence:
    """MediaPipe pose of ``video``, from ``cache_dir`` when it was computed before with the same backend settings."""
    stat = video.stat()
    settings = hashlib.sha1(json.dumps(backend_config or {}, sort_keys=True).encode()).hexdigest()[:10]
    cache = Path(cache_dir) / f"{video.stem}_{stat.st_size}_{int(stat.st_mtime)}_{settings}.npz"
    if cache.is_file():
        data = np.load(cache)
        arrays = {name: data[name] for name, _ in KEYPOINT_FIELDS if name in data}
        return PoseSequence(fps=float(data["fps"]), width=int(data["width"]), height=int(data["height"]),
                            source=str(video), **arrays)
    backend = backend_factory()
    sequence = backend.extract_video(video)
    cache.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=cache.parent, suffix=".npz")
    os.close(handle)
    np.savez(temporary, fps=sequence.fps, width=sequence.width, height=sequence.height, **sequence.keypoints())
    os.replace(temporary, cache)
    return sequence


class ConstantDepth:
    """Every depth the same (metres): a stand-in for the estimators, never the default."""

    def __init__(self, depth: float):
        self.depth = float(depth)

    def predict(self, body_ref):
        frames = len(body_ref)
        return {key: np.full(frames, self.depth, np.float32) for key in ("neck", "left", "right")}


def default_depth_estimators():
    from stadnet_keras.depth.estimators import load_depth_estimators

    return load_depth_estimators()


# --------------------------------------------------------------------------- comparison
def box_iou(box, detected) -> float:
    """Intersection over union of one oriented box ``(cx, cy, side, angle)`` and an ``x1 y1 x2 y2`` box."""
    import cv2

    x1, y1, x2, y2 = detected
    rectangle = np.array([[min(x1, x2), min(y1, y2)], [max(x1, x2), min(y1, y2)],
                          [max(x1, x2), max(y1, y2)], [min(x1, x2), max(y1, y2)]], np.float32)
    intersection = float(cv2.intersectConvexConvex(box_corners(box).astype(np.float32), rectangle)[0])
    union = float(box[2]) ** 2 + abs(x2 - x1) * abs(y2 - y1) - intersection
    return intersection / union if union > 0 else 0.0


def compare_clip(
    features,
    detections: dict[int, np.ndarray],
    hand_keypoints_seen: np.ndarray,
    time_reversed: bool = False,
) -> list[dict]:
    """One record per detected box: matched hand, inside flag, distances, IoU, centre source.

    Args:
        features: :class:`~stadnet_keras.clip.VideoFeatures` of the clip.
        detections: from :func:`read_detector_boxes`.
        hand_keypoints_seen: ``(T, 2)`` bool, MediaPipe's hand model saw the hand (left,
            right) in that frame of the raw sequence.
        time_reversed: compare frame ``t`` with our boxes of frame ``T - 1 - t`` (a null
            baseline: right clip and person, wrong moment).

    Returns:
        Records with ``frame``, ``diagonal``, ``side`` (detected box), ``matched``,
        ``inside``, ``distance`` (pixels), ``within_half_side``, ``iou``, ``hand``,
        ``source`` (``keypoints`` = seen, ``held``, ``pose_hand``, ``forearm``,
        ``wrist``) and ``crop_side``.
    """
    boxes_all, present_all = features.boxes, features.hand_present
    sources = getattr(features, "hand_source", None)
    if sources is None:  # features of an older pipeline: seen or forearm
        sources = np.where(hand_keypoints_seen, CENTRE_SOURCES.index("hand"), CENTRE_SOURCES.index("forearm"))
    if time_reversed:
        boxes_all, present_all, sources = boxes_all[::-1], present_all[::-1], sources[::-1]
    records = []
    for frame, boxes in sorted(detections.items()):
        for x1, y1, x2, y2 in boxes:
            centre = np.array([(x1 + x2) / 2.0, (y1 + y2) / 2.0])
            width, height = abs(x2 - x1), abs(y2 - y1)
            record = {
                "frame": frame, "diagonal": float(np.hypot(width, height)),
                "side": float((width + height) / 2.0), "matched": False, "inside": False,
                "distance": float("nan"), "within_half_side": False, "iou": 0.0, "hand": None,
                "source": None, "crop_side": float("nan"),
            }
            if frame < features.num_frames:
                present = present_all[frame].astype(bool)
                ours = boxes_all[frame]  # (2, 4) original pixels
                if present.any():
                    distances = np.where(present, np.linalg.norm(ours[:, :2] - centre, axis=1), np.inf)
                    hand = int(np.argmin(distances))
                    source = CENTRE_SOURCES[int(sources[frame, hand])]
                    record.update(
                        matched=True,
                        hand="left" if hand == 0 else "right",
                        distance=float(distances[hand]),
                        inside=bool(points_in_boxes(centre, ours[hand])),
                        within_half_side=bool(distances[hand] <= record["side"] / 2.0),
                        iou=box_iou(ours[hand], (x1, y1, x2, y2)),
                        source="keypoints" if source == "hand" else source,
                        crop_side=float(ours[hand, 2]),
                    )
            records.append(record)
    return records


def summarise(records: list[dict]) -> dict:
    """Aggregate figures of :func:`compare_clip` records (see the module docstring)."""
    if not records:
        return {"detected_boxes": 0}
    inside = np.array([r["inside"] for r in records])
    matched = np.array([r["matched"] for r in records])
    distance = np.array([r["distance"] for r in records])
    diagonal = np.array([r["diagonal"] for r in records])
    side = np.array([r["side"] for r in records])
    crop = np.array([r["crop_side"] for r in records])
    within = np.array([r["within_half_side"] for r in records])
    iou = np.array([r["iou"] for r in records])
    source = np.array([r["source"] or "none" for r in records])
    summary = {
        "detected_boxes": int(len(records)),
        "matched": float(matched.mean()),
        "inside": float(inside.mean()),
        "median_distance_diagonal": float(np.median(distance[matched] / diagonal[matched])) if matched.any() else None,
        "median_distance_side": float(np.median(distance[matched] / side[matched])) if matched.any() else None,
        "within_half_side": float(within.mean()),
        "median_iou": float(np.median(iou)),
        "median_crop_over_box_side": float(np.median(crop[matched] / side[matched])) if matched.any() else None,
    }
    for name in ("keypoints", "held", "pose_hand", "forearm"):
        chosen = source == name
        summary[f"{name}_boxes"] = int(chosen.sum())
        summary[f"{name}_inside"] = float(inside[chosen].mean()) if chosen.any() else None
        summary[f"{name}_median_distance_diagonal"] = (
            float(np.median(distance[chosen] / diagonal[chosen])) if chosen.any() else None
        )
    return summary


def per_clip_figures(per_clip: dict) -> dict:
    """``min_clip_inside``, the clip it is, and ``clips_below_80`` from per-clip summaries."""
    inside = {clip: figures["inside"] for clip, figures in per_clip.items() if figures.get("detected_boxes")}
    if not inside:
        return {"min_clip_inside": None, "min_clip": None, "clips_below_80": 0}
    worst = min(inside, key=inside.get)
    return {"min_clip_inside": float(inside[worst]), "min_clip": worst,
            "clips_below_80": int(sum(value < CLIP_FLOOR for value in inside.values()))}


def parse_clips(text: str) -> list[int]:
    """``"40"`` -> 1..40, ``"21-40"`` -> 21..40, ``"1,5,9"`` -> [1, 5, 9].

    Example:
    >>> parse_clips("3"), parse_clips("4-6"), parse_clips("2,7")
    ([1, 2, 3], [4, 5, 6], [2, 7])
    """
    text = str(text).strip()
    try:
        if "," in text:
            return [int(part) for part in text.split(",") if part.strip()]
        if "-" in text:
            first, last = (int(part) for part in text.split("-", 1))
            return list(range(first, last + 1))
        return list(range(1, int(text) + 1))
    except ValueError:
        raise ValueError(f"--clips must be N, A-B or a,b,c. Received: {text!r}") from None


def check_clips(
    clips=None,
    cache_dir: Path = DEFAULT_CACHE,
    depth_estimators=None,
    size: int = 96,
    png_dir: Path | None = None,
    png_clips: int = 0,
    progress: bool = True,
    backend_kwargs: dict | None = None,
) -> dict:
    """Run the comparison on IsoGD clips.

    Args:
        clips: clip numbers (1..40) or ``None`` for all that exist.
        cache_dir: where MediaPipe poses are cached.
        depth_estimators: object with ``.predict(body_ref)``; default the shipped ones.
        size: crop side (does not change the boxes).
        png_dir: where to write overlay PNGs (``None``: none).
        png_clips: how many of the clips get overlay PNGs.
        backend_kwargs: arguments of ``get_backend("mediapipe", ...)`` (default: its defaults,
            the person-locked backend).

    Returns:
        ``{"summary": ..., "per_clip": {clip: summary}, "seconds": ...}``; the summary
        also holds ``min_clip_inside``, ``min_clip`` and ``clips_below_80``.
    """
    from stadnet_keras.pose.backends import get_backend

    if clips is None:
        clips = [int(p.stem.split("_")[1]) for p in sorted(CLIP_DIR.glob("M_*.avi"))]
    depth_estimators = depth_estimators or default_depth_estimators()
    backend = {}

    def factory():
        if "backend" not in backend:
            backend["backend"] = get_backend("mediapipe", **(backend_kwargs or {}))
        return backend["backend"]

    config = _backend_config(backend_kwargs)

    started = time.perf_counter()
    all_records, null_records, per_clip = [], [], {}
    from stadnet_keras.progress import progress_bar

    for count, clip in enumerate(progress_bar(clips, unit="clip", desc="clips", enabled=progress)):
        video = CLIP_DIR / f"M_{clip:05d}.avi"
        labels = BOX_DIR / f"Label_M_{clip:05d}.txt"
        sequence = cached_pose(video, cache_dir, factory, config)
        features = video_features(video, sequence, depth_estimators, size=size)
        seen = np.stack(  # the raw hands: what the hand model saw
            [np.any(sequence.hand_left[: features.num_frames, :, 2] > 0, axis=1),
             np.any(sequence.hand_right[: features.num_frames, :, 2] > 0, axis=1)], axis=1)
        detections = read_detector_boxes(labels)
        records = compare_clip(features, detections, seen)
        for record in records:
            record["clip"] = clip
        all_records += records
        null_records += compare_clip(features, detections, seen, time_reversed=True)
        per_clip[clip] = summarise(records)
        if png_dir is not None and count < png_clips:
            write_overlays(video, features, detections, Path(png_dir), clip)
    if "backend" in backend:
        backend["backend"].close()
    summary = summarise(all_records)
    summary.update(per_clip_figures(per_clip))
    null = summarise(null_records)
    for key in ("inside", "median_distance_diagonal", "within_half_side", "median_iou"):
        summary[f"time_reversed_{key}"] = null.get(key)
    return {"summary": summary, "per_clip": per_clip,
            "seconds": round(time.perf_counter() - started, 1), "records": all_records}


def _backend_config(backend_kwargs: dict | None) -> dict:
    """The backend's settings for the cache key, without building a MediaPipe graph."""
    import inspect

    from stadnet_keras.pose.mediapipe_holistic import MediaPipeHolisticBackend
    from stadnet_keras.pose.person_lock import PersonLock

    defaults = {name: parameter.default for method in (MediaPipeHolisticBackend.__init__, PersonLock.__init__)
                for name, parameter in inspect.signature(method).parameters.items() if name not in ("self", "backend")}
    return {**defaults, **(backend_kwargs or {})}


def write_overlays(video: Path, features, detections, png_dir: Path, clip: int, frames_per_clip: int = 4) -> list[Path]:
    """Overlay PNGs (ours: skeleton + rotated boxes; detector: thin white rectangles), 2x enlarged."""
    import cv2

    from stadnet_keras.render import render_overlay, save_png
    from stadnet_keras.video import read_video

    frames, _ = read_video(video, max_frames=features.num_frames)
    labelled = sorted(detections)
    chosen = [labelled[int(i)] for i in np.linspace(0, len(labelled) - 1, min(frames_per_clip, len(labelled)))] if labelled else []
    chosen = [frame for frame in chosen if frame < features.num_frames]
    if not chosen:
        return []
    enlarged = np.stack([cv2.resize(frames[f], None, fx=2, fy=2, interpolation=cv2.INTER_LINEAR) for f in chosen])
    paths = []
    for index, frame in enumerate(chosen):
        one = features.sequence[frame:frame + 1]
        boxes = features.boxes[frame:frame + 1].copy()
        boxes[..., :3] *= 2.0
        image = render_overlay(enlarged[index:index + 1], one, boxes,
                               labels={"left": "L", "right": "R"}, title=f"M_{clip:05d} frame {frame}")[0]
        for x1, y1, x2, y2 in detections[frame]:
            cv2.rectangle(image, (int(2 * x1), int(2 * y1)), (int(2 * x2), int(2 * y2)), (255, 255, 255), 1)
        paths.append(save_png(png_dir / f"M_{clip:05d}_{frame:04d}.png", image))
    return paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", default="40", help="first N clips (default 40), a range A-B or a list a,b,c")
    parser.add_argument("--person", default="center",
                        help="the backend's person choice: center, largest, left, right, an index, or 'none' "
                             "(full-frame Holistic, no choice)")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="MediaPipe pose cache folder")
    parser.add_argument("--png-dir", type=Path, default=None, help="write overlay PNGs here")
    parser.add_argument("--png-clips", type=int, default=4, help="clips that get overlay PNGs")
    parser.add_argument("--depth", default="shipped",
                        help="'shipped' (weights/depth) or a constant depth in metres for every joint "
                             "(a stand-in, e.g. when no weights are shipped)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args(argv)
    if not CLIP_DIR.is_dir():
        print(f"IsoGD sample not found at {CLIP_DIR}", file=sys.stderr)
        return 2
    clips = parse_clips(args.clips)
    depth = None if args.depth == "shipped" else ConstantDepth(float(args.depth))
    person = None if args.person.lower() == "none" else args.person
    result = check_clips(clips, cache_dir=args.cache, depth_estimators=depth,
                         png_dir=args.png_dir, png_clips=args.png_clips, backend_kwargs={"person": person})
    summary = dict(result["summary"], depth=args.depth, clips=args.clips)
    print(json.dumps(summary, indent=2))
    worst = sorted(result["per_clip"].items(), key=lambda item: item[1].get("inside", 1.0))[:5]
    print("lowest 'inside' per clip:", ", ".join(f"M_{c:05d} {s['inside']:.2f} ({s['detected_boxes']})" for c, s in worst))
    print(f"seconds: {result['seconds']}")
    if args.json:
        from stadnet_keras.io import atomic_write_text

        atomic_write_text(args.json, json.dumps({k: v for k, v in result.items() if k != "records"}, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
