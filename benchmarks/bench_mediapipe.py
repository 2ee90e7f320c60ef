"""MediaPipe Holistic extraction time per frame on the real IsoGD sample clips: person-locked vs full frame.

Each clip is decoded first (decoding is not timed), then every frame goes through
``PersonLock.process_frame`` on the MediaPipe Holistic backend (video mode, tracking state
reset per clip) twice, in the same run and interleaved clip by clip so both see the same machine load:

- ``locked``: the default backend (``person="center"``): the person is chosen on the first
  frame (a few static Pose calls) and Holistic runs on a region around them (on these
  single-person 320 x 240 clips the region holds the whole frame, so the frame itself is
  processed);
- ``full_frame``: ``person=None``, full-frame Holistic without a choice (the backend
  before the lock).

Then the same on two-person scenes made of two sample clips side by side (640 x 240,
``person="left"``), where the locked region (a square of five shoulder widths around the
left person) is smaller than the frame.

The first frame of each clip is reported apart (it includes the detector's warm-up and,
locked, the person choice) and left out of the per-frame figures.

Run (from the project root):

    .venv/bin/python benchmarks/bench_mediapipe.py                    # 5 clips, 2 scenes
    .venv/bin/python benchmarks/bench_mediapipe.py --clips 10 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

DEFAULT_DATA = PROJECT_ROOT.parent / "shared" / "data" / "isogd_sample" / "train" / "001"


def _time_clip(backend, frames) -> dict:
    """Per-frame wall and CPU times of one clip through ``backend.process_frame`` (state reset first)."""
    from stadnet_keras.pose.keypoints import NECK

    backend.reset()
    times, cpu_ms, first, body, hands, regions = [], 0.0, None, 0, 0, 0
    for index, frame in enumerate(frames):
        tic, cpu_tic = time.perf_counter(), time.process_time()
        person = backend.process_frame(frame, index=index)
        elapsed = 1000.0 * (time.perf_counter() - tic)
        if index == 0:
            first = elapsed
        else:
            times.append(elapsed)
            cpu_ms += 1000.0 * (time.process_time() - cpu_tic)
        body += int(person["body"][NECK, 2] > 0)
        hands += int((person["hand_left"][:, 2] > 0).any() or (person["hand_right"][:, 2] > 0).any())
        regions += int(getattr(backend, "last_region", None) is not None)
    return {"times": times, "cpu_ms": cpu_ms, "first": first, "body": body, "hands": hands,
            "regions": regions, "frames": len(frames)}


def _figures(clips: list[dict]) -> dict:
    from stadnet_keras.meters import timing_stats

    times = np.asarray([value for clip in clips for value in clip["times"]], np.float64)
    stats = {key: float("nan") if value is None else value for key, value in timing_stats(times, (90,)).items()}
    frames = sum(clip["frames"] for clip in clips)
    return {
        "median_ms_per_frame": stats["median"],
        "mean_ms_per_frame": stats["mean"],
        "p90_ms_per_frame": stats["p90"],
        "clip_median_ms": float(np.median([np.median(clip["times"]) for clip in clips if clip["times"]])),
        "cpu_ms_per_frame": sum(clip["cpu_ms"] for clip in clips) / max(times.size, 1),
        "first_frame_ms": float(np.median([clip["first"] for clip in clips])),
        "timed_frames": int(times.size),
        "frames": int(frames),
        "body_detected": sum(clip["body"] for clip in clips) / max(frames, 1),
        "hands_detected": sum(clip["hands"] for clip in clips) / max(frames, 1),
        "region_frames": sum(clip["regions"] for clip in clips) / max(frames, 1),
    }


def run(data_dir=DEFAULT_DATA, clips: int = 5, max_frames: int | None = None, scenes: int = 2,
        **backend_kwargs) -> dict:
    """Time the person-locked and the full-frame backend on the first ``clips`` ``M_*.avi`` of ``data_dir``.

    Args:
        data_dir: folder of IsoGD ``M_000xx.avi`` clips.
        clips: how many clips (sorted by name).
        max_frames: only the first frames of each clip.
        scenes: how many two-person scenes (clips ``2k+1`` and ``2k+2`` side by side).
        **backend_kwargs: passed to every ``get_backend("mediapipe", ...)`` (but ``person``).

    Returns:
        dict with the locked backend's ``median_ms_per_frame``, ``mean_ms_per_frame``,
        ``p90_ms_per_frame``, ``clip_median_ms`` (median of the per-clip medians),
        ``cpu_ms_per_frame`` (process CPU time, all threads, per timed frame: less
        sensitive than wall time to other load on a shared machine), ``first_frame_ms``,
        ``body_detected`` / ``hands_detected`` (fractions of frames with a Neck / a hand);
        the same figures of full-frame Holistic as ``full_frame_*``; ``locked_over_full``
        (ratio of the medians); the two-person scenes as ``scene_locked_*`` and
        ``scene_full_frame_*`` with ``scene_region_frames`` (frames processed on a
        region smaller than the frame); ``frames``, ``clips``, ``frame_size``, ``init_s``,
        ``machine``, ``config``.
    """
    from stadnet_keras.pose.backends import get_backend
    from stadnet_keras.video import read_video

    paths = sorted(Path(data_dir).glob("M_*.avi"))
    if not paths[:clips]:
        raise ValueError(f"{data_dir}: no M_*.avi clips to time. Received: an empty or missing folder")
    backend_kwargs.pop("person", None)
    start = time.perf_counter()
    locked = get_backend("mediapipe", **backend_kwargs)
    init_seconds = time.perf_counter() - start
    full = get_backend("mediapipe", person=None, **backend_kwargs)
    left = get_backend("mediapipe", person="left", **backend_kwargs)
    timed = {"locked": [], "full_frame": [], "scene_locked": [], "scene_full_frame": []}
    frame_size = None
    try:
        for path in paths[:clips]:
            frames, info = read_video(path, max_frames=max_frames)
            frame_size = (info.width, info.height)
            timed["locked"].append(_time_clip(locked, frames))
            timed["full_frame"].append(_time_clip(full, frames))
        for scene in range(min(scenes, len(paths) // 2)):
            pair = [read_video(paths[2 * scene + offset], max_frames=max_frames)[0] for offset in (0, 1)]
            count = min(len(pair[0]), len(pair[1]))
            frames = np.concatenate([pair[0][:count], pair[1][:count]], axis=2)
            timed["scene_locked"].append(_time_clip(left, frames))
            timed["scene_full_frame"].append(_time_clip(full, frames))
        config = locked.get_config()
    finally:
        for backend in (locked, full, left):
            backend.close()
    result = _figures(timed["locked"])
    for key in ("full_frame", "scene_locked", "scene_full_frame"):
        if timed[key]:
            result.update({f"{key}_{name}": value for name, value in _figures(timed[key]).items()})
    result["locked_over_full"] = result["median_ms_per_frame"] / result["full_frame_median_ms_per_frame"]
    if timed["scene_locked"]:
        result["scene_locked_over_full"] = (
            result["scene_locked_median_ms_per_frame"] / result["scene_full_frame_median_ms_per_frame"]
        )
    result.update({
        "clips": [path.name for path in paths[:clips]],
        "frame_size": frame_size,
        "init_s": init_seconds,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs (load {os.getloadavg()[0]:.1f})",
        "config": config,
    })
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(DEFAULT_DATA))
    parser.add_argument("--clips", type=int, default=5)
    parser.add_argument("--scenes", type=int, default=2, help="two-person side-by-side scenes (default 2)")
    parser.add_argument("--max-frames", type=int, default=None)
    parser.add_argument("--json", default=None, help="also write the result to this JSON file")
    args = parser.parse_args(argv)
    if not Path(args.data).is_dir():
        print(f"bench_mediapipe: data folder not found: {args.data}", file=sys.stderr)
        return 2
    result = run(args.data, clips=args.clips, max_frames=args.max_frames, scenes=args.scenes)
    print(
        f"MediaPipe Holistic (model_complexity={result['config']['model_complexity']}) on {len(result['clips'])} IsoGD "
        f"clips {result['frame_size'][0]}x{result['frame_size'][1]}, {result['timed_frames']} timed frames: "
        f"person-locked median {result['median_ms_per_frame']:.1f} ms/frame vs full frame "
        f"{result['full_frame_median_ms_per_frame']:.1f} (ratio {result['locked_over_full']:.2f}; "
        f"CPU {result['cpu_ms_per_frame']:.1f} vs {result['full_frame_cpu_ms_per_frame']:.1f} ms/frame; "
        f"first frame {result['first_frame_ms']:.0f} vs {result['full_frame_first_frame_ms']:.0f} ms); "
        f"body found in {100 * result['body_detected']:.0f}% of frames, a hand in {100 * result['hands_detected']:.0f}%"
    )
    if "scene_locked_median_ms_per_frame" in result:
        print(
            f"two-person scenes 640x240 ({result['scene_locked_timed_frames']} timed frames): locked on the left person "
            f"{result['scene_locked_median_ms_per_frame']:.1f} ms/frame (region smaller than the frame in "
            f"{100 * result['scene_locked_region_frames']:.0f}% of frames) vs full frame "
            f"{result['scene_full_frame_median_ms_per_frame']:.1f} (ratio {result['scene_locked_over_full']:.2f}); "
            f"{result['machine']}"
        )
    if args.json:
        from stadnet_keras.io import atomic_write_text

        atomic_write_text(args.json, json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
