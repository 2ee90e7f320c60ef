"""Real check of ``stadnet prepare`` on the 40 real IsoGD clips of ``../shared/data/isogd_sample``.

Runs the whole preparation (MediaPipe Holistic pose -> skeleton filter -> depth
estimators -> x_dyn -> oriented hand crops -> pad / trim -> features HDF5) on the real
clips, then reports:

- the share of (real, non-padding) frames in which each hand was found;
- the wall time per video (and frames per second);
- a contact sheet PNG of left / right crops from every video (``crops.png``), to look at.

Nothing is written into the project: the output goes to ``--out`` (default
``/tmp/stadnet_isogd_sample``), with ``report.json`` beside the features file.

Usage:
    ``.venv/bin/python benchmarks/prepare_isogd_sample.py [--workers 2] [--size 224]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(PROJECT.parent / "shared" / "data" / "isogd_sample"))
    parser.add_argument("--out", default="/tmp/stadnet_isogd_sample")
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--depth-weights", default=None, help="depth estimator folder (default: shipped weights/depth)")
    parser.add_argument("--keep", action="store_true", help="reuse finished videos of an earlier run (default: restart)")
    parser.add_argument("--sheet-videos", type=int, default=40, help="videos shown in the contact sheet")
    args = parser.parse_args(argv)

    from stadnet_keras.data import isogd
    from stadnet_keras.data.hdf5 import read_all
    from stadnet_keras.config import PreparationConfig
    from stadnet_keras.data.prepare import prepare_dataset
    from stadnet_keras.data.sequences import valid_mask
    from stadnet_keras.render import contact_sheet, save_png

    data = Path(args.data)
    if not (data / "train_list.txt").is_file():
        print(f"no IsoGD sample at {data} (../shared/data is not part of a fresh clone)")
        return 2
    records = isogd.load_isogd(data)
    out = Path(args.out) / "features.h5"
    config = PreparationConfig(crop_size=args.size, depth_weights=args.depth_weights)
    started = time.perf_counter()
    result = prepare_dataset(records, out, isogd.CLASS_NAMES, config, workers=args.workers, restart=not args.keep,
                             description={"kind": "isogd", "root": str(data)})
    wall = time.perf_counter() - started
    print(result.summary())

    features = read_all(out)
    mask = valid_mask(features["length"], features["pose"].shape[1])
    present = features["hand_present"].astype(bool)
    frames = int(mask.sum())
    left_share = float(present[..., 0][mask].mean())
    right_share = float(present[..., 1][mask].mean())
    both_share = float((present[..., 0] & present[..., 1])[mask].mean())
    either_share = float((present[..., 0] | present[..., 1])[mask].mean())
    kept_frames = int(np.minimum(features["length"], features["pose"].shape[1]).sum())
    total_frames = int(features["length"].sum())
    per_video = [
        {
            "video": video,
            "frames": int(length),
            "left": float(present[i, :, 0][mask[i]].mean()),
            "right": float(present[i, :, 1][mask[i]].mean()),
        }
        for i, (video, length) in enumerate(zip(features["video"], features["length"]))
    ]

    # contact sheet: per video, the crops of both hands at three moments of the kept frames
    tiles, labels = [], []
    for i in range(min(args.sheet_videos, len(features["video"]))):
        real = np.flatnonzero(mask[i])
        for t in real[np.linspace(0, len(real) - 1, 5).round().astype(int)[1:4]]:
            for side, name in ((1, "R"), (0, "L")):
                crop = features["right" if side == 1 else "left"][i, t]
                tiles.append(crop)
                labels.append(f"{i + 1:02d}{name}{t}" + ("" if present[i, t, side] else " -"))
    sheet = contact_sheet(np.stack(tiles), columns=12, labels=labels)
    sheet_path = save_png(Path(args.out) / "crops.png", sheet)

    report = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "videos": len(records),
        "done": result.done,
        "skipped": result.skipped,
        "failed": result.failed,
        "failures": result.failures,
        "workers": args.workers,
        "size": args.size,
        "wall_seconds": wall,
        "seconds_per_video": wall / max(result.done, 1),
        "frames_processed": total_frames,
        "frames_per_second": total_frames / wall if result.done == len(records) else None,
        "valid_frames_in_file": frames,
        "kept_frames": kept_frames,
        "left_present": left_share,
        "right_present": right_share,
        "both_present": both_share,
        "either_present": either_share,
        "per_video": per_video,
        "contact_sheet": str(sheet_path),
    }
    (Path(args.out) / "report.json").write_text(json.dumps(report, indent=2))
    print(
        f"hands present in the {frames} real frames kept in the file: left {left_share:.1%}, right {right_share:.1%}, "
        f"both {both_share:.1%}, either {either_share:.1%}"
    )
    print(f"time: {wall:.1f} s for {result.done} videos = {report['seconds_per_video']:.2f} s/video "
          f"({total_frames} frames decoded and processed, {args.workers} worker(s))")
    print(f"contact sheet: {sheet_path}; report: {Path(args.out) / 'report.json'}")
    return 0 if not result.failed else 1


if __name__ == "__main__":
    raise SystemExit(main())
