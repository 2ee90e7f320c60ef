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
- a null baseline, ``time_reversed_*``: the same figures against our boxes of frame
  ``T - 1 - t`` (same clip and person, wrong moment), to show what the figures mean;
- the same split by how our centre was obtained (MediaPipe hand keypoints or the
  forearm extrapolation when MediaPipe saw no hand), and the crop side relative to
  the detected box side.

MediaPipe poses are cached (``.npz`` per clip, keyed by file size and mtime) in
``$TMPDIR/stadnet_hand_check`` so reruns are fast.

Run:
    .venv/bin/python benchmarks/check_hand_boxes.py [--clips 40] [--png-dir /tmp/hand_check]
"""

from __future__ import annotations

import argparse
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
from stadnet_keras.hands import points_in_boxes  # noqa: E402
from stadnet_keras.pose.keypoints import PoseSequence  # noqa: E402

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


def cached_pose(video: Path, cache_dir: Path, backend_factory) -> PoseSequence:
    """MediaPipe pose of ``video``, from ``cache_dir`` when it was computed before."""
    stat = video.stat()
    cache = Path(cache_dir) / f"{video.stem}_{stat.st_size}_{int(stat.st_mtime)}.npz"
    if cache.is_file():
        data = np.load(cache)
        return PoseSequence(
            data["body"], data["hand_left"], data["hand_right"], fps=float(data["fps"]),
            width=int(data["width"]), height=int(data["height"]), source=str(video),
        )
    backend = backend_factory()
    sequence = backend.extract_video(video)
    cache.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=cache.parent, suffix=".npz")
    os.close(handle)
    np.savez(temporary, body=sequence.body, hand_left=sequence.hand_left, hand_right=sequence.hand_right,
             fps=sequence.fps, width=sequence.width, height=sequence.height)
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
def compare_clip(
    features,
    detections: dict[int, np.ndarray],
    hand_keypoints_seen: np.ndarray,
    time_reversed: bool = False,
) -> list[dict]:
    """One record per detected box: matched hand, inside flag, distances.

    Args:
        features: :class:`~stadnet_keras.clip.VideoFeatures` of the clip.
        detections: from :func:`read_detector_boxes`.
        hand_keypoints_seen: ``(T, 2)`` bool, MediaPipe saw the hand (left, right) in the
            filtered sequence (else our centre is the forearm extrapolation).
        time_reversed: compare frame ``t`` with our boxes of frame ``T - 1 - t`` (a null
            baseline: right clip and person, wrong moment).
    """
    boxes_all, present_all = features.boxes, features.hand_present
    if time_reversed:
        boxes_all, present_all, hand_keypoints_seen = boxes_all[::-1], present_all[::-1], hand_keypoints_seen[::-1]
    records = []
    for frame, boxes in sorted(detections.items()):
        for x1, y1, x2, y2 in boxes:
            centre = np.array([(x1 + x2) / 2.0, (y1 + y2) / 2.0])
            width, height = abs(x2 - x1), abs(y2 - y1)
            record = {
                "frame": frame, "diagonal": float(np.hypot(width, height)),
                "side": float((width + height) / 2.0), "matched": False, "inside": False,
                "distance": float("nan"), "hand": None, "source": None, "crop_side": float("nan"),
            }
            if frame < features.num_frames:
                present = present_all[frame].astype(bool)
                ours = boxes_all[frame]  # (2, 4) original pixels
                if present.any():
                    distances = np.where(present, np.linalg.norm(ours[:, :2] - centre, axis=1), np.inf)
                    hand = int(np.argmin(distances))
                    record.update(
                        matched=True,
                        hand="left" if hand == 0 else "right",
                        distance=float(distances[hand]),
                        inside=bool(points_in_boxes(centre, ours[hand])),
                        source="keypoints" if hand_keypoints_seen[frame, hand] else "forearm",
                        crop_side=float(ours[hand, 2]),
                    )
            records.append(record)
    return records


def summarise(records: list[dict]) -> dict:
    """Aggregate figures of :func:`compare_clip` records."""
    if not records:
        return {"detected_boxes": 0}
    inside = np.array([r["inside"] for r in records])
    matched = np.array([r["matched"] for r in records])
    distance = np.array([r["distance"] for r in records])
    diagonal = np.array([r["diagonal"] for r in records])
    side = np.array([r["side"] for r in records])
    crop = np.array([r["crop_side"] for r in records])
    source = np.array([r["source"] or "none" for r in records])
    summary = {
        "detected_boxes": int(len(records)),
        "matched": float(matched.mean()),
        "inside": float(inside.mean()),
        "median_distance_diagonal": float(np.median(distance[matched] / diagonal[matched])) if matched.any() else None,
        "median_distance_side": float(np.median(distance[matched] / side[matched])) if matched.any() else None,
        "median_crop_over_box_side": float(np.median(crop[matched] / side[matched])) if matched.any() else None,
    }
    for name in ("keypoints", "forearm"):
        chosen = source == name
        summary[f"{name}_boxes"] = int(chosen.sum())
        summary[f"{name}_inside"] = float(inside[chosen].mean()) if chosen.any() else None
        summary[f"{name}_median_distance_diagonal"] = (
            float(np.median(distance[chosen] / diagonal[chosen])) if chosen.any() else None
        )
    return summary


def check_clips(
    clips=None,
    cache_dir: Path = DEFAULT_CACHE,
    depth_estimators=None,
    size: int = 96,
    png_dir: Path | None = None,
    png_clips: int = 0,
    progress: bool = True,
) -> dict:
    """Run the comparison on IsoGD clips.

    Args:
        clips: clip numbers (1..40) or ``None`` for all that exist.
        cache_dir: where MediaPipe poses are cached.
        depth_estimators: object with ``.predict(body_ref)``; default the shipped ones.
        size: crop side (does not change the boxes).
        png_dir: where to write overlay PNGs (``None``: none).
        png_clips: how many of the clips get overlay PNGs.

    Returns:
        ``{"summary": ..., "per_clip": {clip: summary}, "seconds": ...}``.
    """
    from stadnet_keras.pose.backends import MediaPipeHolisticBackend

    if clips is None:
        clips = [int(p.stem.split("_")[1]) for p in sorted(CLIP_DIR.glob("M_*.avi"))]
    depth_estimators = depth_estimators or default_depth_estimators()
    backend = {}

    def factory():
        if "backend" not in backend:
            backend["backend"] = MediaPipeHolisticBackend()
        return backend["backend"]

    started = time.perf_counter()
    all_records, null_records, per_clip = [], [], {}
    iterator = clips
    if progress:
        from tqdm import tqdm

        iterator = tqdm(clips, desc="clips", unit="clip")
    for count, clip in enumerate(iterator):
        video = CLIP_DIR / f"M_{clip:05d}.avi"
        labels = BOX_DIR / f"Label_M_{clip:05d}.txt"
        sequence = cached_pose(video, cache_dir, factory)
        features = video_features(video, sequence, depth_estimators, size=size)
        seen = np.stack(
            [np.any(features.sequence.hand_left[..., 2] > 0, axis=1),
             np.any(features.sequence.hand_right[..., 2] > 0, axis=1)], axis=1)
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
    null = summarise(null_records)
    summary["time_reversed_inside"] = null.get("inside")
    summary["time_reversed_median_distance_diagonal"] = null.get("median_distance_diagonal")
    return {"summary": summary, "per_clip": per_clip,
            "seconds": round(time.perf_counter() - started, 1), "records": all_records}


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
    parser.add_argument("--clips", type=int, default=40, help="first N clips (default 40)")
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
    clips = list(range(1, args.clips + 1))
    depth = None if args.depth == "shipped" else ConstantDepth(float(args.depth))
    result = check_clips(clips, cache_dir=args.cache, depth_estimators=depth,
                         png_dir=args.png_dir, png_clips=args.png_clips)
    summary = dict(result["summary"], depth=args.depth)
    print(json.dumps(summary, indent=2))
    worst = sorted(result["per_clip"].items(), key=lambda item: item[1].get("inside", 1.0))[:5]
    print("lowest 'inside' per clip:", ", ".join(f"M_{c:05d} {s['inside']:.2f} ({s['detected_boxes']})" for c, s in worst))
    print(f"seconds: {result['seconds']}")
    if args.json:
        args.json.write_text(json.dumps({k: v for k, v in result.items() if k != "records"}, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
