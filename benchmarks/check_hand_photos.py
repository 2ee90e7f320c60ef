"""Real check of ``stadnet train-static`` on photos of people: crop hit rate and held-out accuracy.

On the 40 whole-person photos of ``../shared/data/gesture_photos/`` (10 each of call,
four, none, rock; about 384 x 512, upper or full body):

1. **Crops**: every photo goes through :func:`stadnet_keras.data.hand_photos.crop_hand_photos`
   (the pipeline's pose models and crop geometry, as ``train-static`` runs it). Reported:
   ``hit_rate``, photos with a hand crop over photos; how each crop was made (kind,
   centre source); and ``verified``: the crops that MediaPipe Hands, run on its own,
   confirms, either on the whole photo (a hand whose landmark mean lies inside the
   crop box, within ``--centre-tolerance`` box sides of its centre: ``centre_offsets``
   lists the offsets) or, where it finds no hand in the photo, on the crop itself
   (upscaled to 448 px, a hand within that tolerance of the crop's centre). A contact
   sheet (``--sheet``, PNG) shows each photo with its box (crop top edge in red) beside
   its crop, to look at. ``hand_box_scale``: the ratio of the depth-sized box side to the
   wrist -> knuckles length over the hands the hand model saw with a body (median and
   quartiles), where :data:`stadnet_keras.hands.HAND_BOX_SCALE` comes from.
2. **Held-out accuracy**: ``stadnet train-static PHOTOS/ --out RUN --seed S`` (each run
   a fresh process, the command as a user types it) for each ``--seeds`` seed: the
   command's stratified random hold-out of ``--validation-split`` (0.2: 8 photos, 2 per
   class, the other 32 train), a different draw per seed; reported per run and as mean,
   standard deviation, minimum and maximum. ``--photos`` compares the modes (``people``:
   hand crops; ``crops``: the photos as they are, the old behaviour); ``--set`` and
   ``--option`` change the training (``--option=--input-size=75``).

The load average is printed before and after: the machine is shared.

Run:
    .venv/bin/python benchmarks/check_hand_photos.py [--seeds 0,1,2,3,4] [--photos people,crops]
        [--sheet /tmp/hand_photos_sheet.png] [--json OUT.json] [--option=--epochs=30 ...]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

from stadnet_keras.hands import box_corners, points_in_boxes  # noqa: E402

PHOTOS = PROJECT_ROOT.parent / "shared" / "data" / "gesture_photos"
#: a verified crop's independent hand lies within this many box sides of the crop centre
CENTRE_TOLERANCE = 0.25
#: side the crop is upscaled to before MediaPipe Hands looks at it
CROP_CHECK_SIZE = 448


def _hand_centre(hand: np.ndarray) -> np.ndarray:
    return hand[hand[:, 2] > 0, :2].mean(axis=0)


def verify_crops(rows, photos_root: Path, crops_root: Path, tolerance: float = CENTRE_TOLERANCE) -> list[dict]:
    """Per crop: the offset of the nearest MediaPipe Hands hand (photo, else crop) from its centre, in box sides."""
    import cv2

    from stadnet_keras.pose.mediapipe_holistic import MediaPipeHolisticBackend
    from stadnet_keras.video import read_image

    checks = []
    with MediaPipeHolisticBackend(static_image_mode=True) as backend:
        for row in rows:
            if not row["centre_x"]:
                checks.append({"photo": row["photo"], "verified": False, "by": "none", "offset": None})
                continue
            box = np.array([float(row[key]) for key in ("centre_x", "centre_y", "side", "angle")])
            offsets = []
            for hand in backend.detect_hands(read_image(photos_root / row["photo"])[0]):
                centre = _hand_centre(hand["hand"])
                if points_in_boxes(centre, box):
                    offsets.append(float(np.linalg.norm(centre - box[:2]) / box[2]))
            by = "photo"
            if not offsets:
                crop = cv2.resize(read_image(crops_root / row["crop"])[0], (CROP_CHECK_SIZE, CROP_CHECK_SIZE))
                offsets = [float(np.linalg.norm(_hand_centre(hand["hand"]) / CROP_CHECK_SIZE - 0.5))
                           for hand in backend.detect_hands(crop)]
                by = "crop" if offsets else "none"
            offset = min(offsets) if offsets else None
            checks.append({"photo": row["photo"], "verified": offset is not None and offset <= tolerance, "by": by,
                           "offset": offset})
    return checks


def contact_sheet(rows, photos_root: Path, crops_root: Path, path: Path, columns: int = 5) -> Path:
    """Each photo (box drawn, crop top edge red) beside its crop, ``columns`` pairs a row, as a PNG."""
    import cv2

    from stadnet_keras.io import atomic_write_bytes

    tiles = []
    for row in rows:
        image = cv2.imread(str(photos_root / row["photo"]))
        if row["centre_x"]:
            corners = box_corners(np.array([float(row[key]) for key in ("centre_x", "centre_y", "side", "angle")]))
            corners = np.round(corners).astype(np.int32)
            cv2.polylines(image, [corners], True, (0, 255, 0), 2)
            cv2.line(image, tuple(map(int, corners[0])), tuple(map(int, corners[1])), (0, 0, 255), 3)
        scale = 240 / max(image.shape[:2])
        image = cv2.resize(image, (int(image.shape[1] * scale), int(image.shape[0] * scale)))
        tile = np.zeros((240, 480, 3), np.uint8)
        tile[: image.shape[0], : image.shape[1]] = image
        if row["crop"]:
            tile[5:235, 245:475] = cv2.resize(cv2.imread(str(crops_root / row["crop"])), (230, 230))
        text = f"{row['label']} {Path(row['photo']).name[:4]} {row['kind']} {row['hand']} {row['centre_source']}"
        cv2.putText(tile, text, (3, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 255), 1)
        tiles.append(tile)
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    sheet = np.vstack([np.hstack(tiles[start : start + columns]) for start in range(0, len(tiles), columns)])
    ok, payload = cv2.imencode(".png", sheet)
    atomic_write_bytes(path, payload.tobytes())
    return path


def hand_box_scales(cropper, photos) -> np.ndarray:
    """Depth-sized box side / wrist -> knuckles length of every hand the hand model saw with a body."""
    from stadnet_keras.clip import BOX_SIZINGS, image_features
    from stadnet_keras.hands import CENTRE_SOURCES, SIDES, hand_own_sides
    from stadnet_keras.video import read_image

    ratios = []
    for path in photos:
        rgb = read_image(path)[0]
        person = cropper.person_keypoints(rgb)
        features = image_features(rgb, person, cropper.depth_estimators, size=cropper.size)
        for column, side in enumerate(SIDES):
            length = hand_own_sides(getattr(person, f"hand_{side}"), scale=1.0)[0]
            if BOX_SIZINGS[features.box_sizing[0, column]] == "depth" and length > 0 \
                    and CENTRE_SOURCES[features.hand_source[0, column]] == "hand":
                ratios.append(features.boxes[0, column, 2] / length)
    return np.asarray(ratios)


def check_crops(photos_root: Path, out: Path, size: int, sheet: Path | None) -> dict:
    from stadnet_keras.data.hand_photos import CROPS_FOLDER, HandPhotoCropper, crop_hand_photos
    from stadnet_keras.training.static import FolderSource

    source = FolderSource(photos_root)
    started = time.perf_counter()
    with HandPhotoCropper(size, "people") as cropper:
        crops = crop_hand_photos(source.paths, source.labels, source.class_names, photos_root, out, cropper,
                                 progress=False)
        seconds = time.perf_counter() - started
        ratios = hand_box_scales(cropper, source.paths)
    checks = verify_crops(crops.rows, photos_root, out / CROPS_FOLDER)
    if sheet is not None:
        contact_sheet(crops.rows, photos_root, out / CROPS_FOLDER, sheet)
    kinds, sources = {}, {}
    for row in crops.rows:
        kinds[row["kind"]] = kinds.get(row["kind"], 0) + 1
        sources[row["centre_source"] or "none"] = sources.get(row["centre_source"] or "none", 0) + 1
    verified = [check for check in checks if check["verified"]]
    return {
        **crops.summary(), "kinds": kinds, "centre_sources": sources, "seconds": round(seconds, 1),
        "verified": len(verified), "verified_rate": len(verified) / len(checks),
        "verified_by": {by: sum(check["by"] == by and check["verified"] for check in checks) for by in ("photo", "crop")},
        "not_verified": [check["photo"] for check in checks if not check["verified"]],
        "max_verified_offset": max((check["offset"] for check in verified), default=None),
        "hand_box_scale": {"hands": len(ratios), "median": float(np.median(ratios)),
                           "quartiles": [float(value) for value in np.percentile(ratios, [25, 75])]},
        "checks": checks,
    }


def held_out_runs(photos_root: Path, work: Path, seeds, modes, options, validation_split: float) -> dict:
    results = {}
    for mode in modes:
        runs = []
        for seed in seeds:
            out = work / f"{mode}_seed{seed}"
            argv = [sys.executable, "-m", "stadnet_keras.cli", "train-static", str(photos_root), "--out", str(out),
                    "--photos", mode, "--seed", str(seed), "--validation-split", str(validation_split),
                    "--progress", "epoch", *options]
            started = time.perf_counter()
            subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, cwd=PROJECT_ROOT,
                           env={**os.environ, "PYTHONPATH": str(PROJECT_ROOT)})
            seconds = time.perf_counter() - started
            metrics = json.loads((out / "metrics.json").read_text())
            runs.append({"seed": seed, "accuracy": metrics["accuracy"], "num_evaluated": metrics["num_evaluated"],
                         "num_train": metrics["num_train"], "seconds": round(seconds, 1),
                         "evaluated_items": metrics["evaluated_items"]})
            print(f"  {mode} seed {seed}: {metrics['accuracy']:.1%} of {metrics['num_evaluated']} held out, "
                  f"{seconds:.0f} s", flush=True)
        accuracies = [run["accuracy"] for run in runs]
        results[mode] = {
            "runs": runs,
            "mean": statistics.mean(accuracies),
            "std": statistics.stdev(accuracies) if len(accuracies) > 1 else 0.0,
            "min": min(accuracies),
            "max": max(accuracies),
            "median_seconds": statistics.median(run["seconds"] for run in runs),
        }
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photos-root", type=Path, default=PHOTOS)
    parser.add_argument("--size", type=int, default=224, help="crop side of the crop check (default: 224)")
    parser.add_argument("--seeds", default="0,1,2,3,4", help="hold-out draws, comma-separated ('' : none)")
    parser.add_argument("--photos", default="people,crops", help="modes to train with, comma-separated")
    parser.add_argument("--validation-split", type=float, default=0.2)
    parser.add_argument("--option", action="append", default=[], help="an extra train-static option, e.g. --option=--epochs=30")
    parser.add_argument("--sheet", type=Path, default=None, help="write the contact sheet here (PNG)")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--work", type=Path, default=None, help="folder of the runs (default: a temporary one)")
    args = parser.parse_args(argv)
    if not args.photos_root.is_dir():
        print(f"skipped: {args.photos_root} is absent (the shared gesture photos)")
        return 0
    print(f"load average before: {os.getloadavg()}", flush=True)
    work = args.work or Path(tempfile.mkdtemp(prefix="stadnet_hand_photos_"))
    report = {"photos": str(args.photos_root), "crops": check_crops(args.photos_root, work / "crop_check", args.size,
                                                                    args.sheet)}
    crops = report["crops"]
    print(f"crops: {crops['body'] + crops['hand']} of {crops['images']} photos (hit rate {crops['hit_rate']:.1%}; "
          f"{crops['kinds']}, centres {crops['centre_sources']}), {crops['seconds']} s; verified by MediaPipe Hands "
          f"{crops['verified']} ({crops['verified_rate']:.1%}: {crops['verified_by']}), not verified "
          f"{crops['not_verified']}, largest verified offset {crops['max_verified_offset']:.3f} box sides; "
          f"depth-sized side / wrist-knuckles length {crops['hand_box_scale']}", flush=True)
    seeds = [int(seed) for seed in args.seeds.split(",") if seed.strip()]
    if seeds:
        modes = [mode for mode in args.photos.split(",") if mode]
        report["options"] = args.option
        report["held_out"] = held_out_runs(args.photos_root, work, seeds, modes, args.option, args.validation_split)
        for mode, result in report["held_out"].items():
            print(f"held-out accuracy, --photos {mode} {' '.join(args.option)}: mean {result['mean']:.1%} "
                  f"(std {result['std']:.1%}, {result['min']:.1%}-{result['max']:.1%}) over {len(seeds)} draws; "
                  f"median {result['median_seconds']:.0f} s a run", flush=True)
    report["load_average_after"] = os.getloadavg()
    print(f"load average after: {report['load_average_after']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
