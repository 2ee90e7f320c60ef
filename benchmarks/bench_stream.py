"""Benchmark of the live stream end to end, MediaPipe in the loop: pipelined vs one thread.

Real frames, decoded into memory first (a camera hands over decoded frames too), are fed
through :class:`stadnet_keras.inference.pipelined.PipelinedStream` with the MediaPipe
Holistic backend (person-locked, ``center``, as ``stadnet stream``) and a
:class:`~stadnet_keras.inference.live.StreamRecognizer` with the shipped depth
estimators, a static detector (Inception V3, ``--crop-size`` px, ``weights=None``) and the
paper-size head (3 x LSTM 1024, T = 40: ``benchmarks.bench_export.PAPER_HEAD``, random
weights), or the models of ``--run RUN``. Clips:

- ``320x240``: IsoGD clips ``../shared/data/isogd_sample/train/001/M_*.avi`` concatenated
  to ``--frames`` frames (10 fps);
- ``640x480``: the DGS sign-language clip ``../shared/data/openpose_dgs/gebaerden.mp4``
  (640x480, 25 fps), its first ``--frames`` frames.

For every clip and pacing (``none``: frames as fast as the stream takes them, nothing
dropped = throughput; ``10`` / ``30``: released at 10 / 30 fps like a camera, drop policy
on), the one-thread stream (``threaded=False``: pose, crops, CNN and head one after the
other, a frame whose successor is already due skipped) and the pipelined one
(reader, pose and recognition threads, queues of ``--queue-size``) run one after the
other, the order alternating from one configuration to the next. Reported per run: fps
out, end-to-end delay per frame (capture to result, median / p95; it includes the
skeleton filter's 3-frame look-ahead), capture-to-pushed delay, frames dropped, pose and
push time per frame, process CPU time / wall time (cores used; > 1 means the threads ran
at the same time, i.e. MediaPipe and TensorFlow released the GIL) and the 1-minute load
average before and after the run (the machine is shared; our own run adds to it).

Run:
    .venv/bin/python benchmarks/bench_stream.py [--frames 300] [--clips 320x240,640x480] [--pacing none,10,30]
        [--crop-size 75] [--run RUN] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"
ISOGD_CLIPS = SHARED_DATA / "isogd_sample" / "train" / "001"
DGS_CLIP = SHARED_DATA / "openpose_dgs" / "gebaerden.mp4"
CLIPS = ("320x240", "640x480")


def load_frames(clip: str, frames: int) -> tuple[list[np.ndarray], float, str]:
    """``(RGB frames, fps, description)`` of a benchmark clip (``"320x240"`` or ``"640x480"``)."""
    from stadnet_keras.video import read_video

    if clip == "320x240":
        paths = sorted(ISOGD_CLIPS.glob("M_*.avi"))
        if not paths:
            raise ValueError(f"{ISOGD_CLIPS}: no IsoGD clips (../shared/data is not part of a fresh clone). Received: none")
        loaded, used = [], []
        while len(loaded) < frames:
            path = paths[len(used) % len(paths)]
            loaded += list(read_video(path)[0])
            used.append(path.stem)
        return loaded[:frames], 10.0, f"IsoGD {used[0]}..{used[-1]} concatenated ({len(used)} clips), 10 fps"
    if clip == "640x480":
        if not DGS_CLIP.exists():
            raise ValueError(f"{DGS_CLIP}: the DGS clip is absent (../shared/data is not part of a fresh clone). Received: none")
        clip_frames = list(read_video(DGS_CLIP, max_frames=frames)[0])
        loops = -(-frames // len(clip_frames))
        loaded = (clip_frames * loops)[:frames]
        looped = f", looped {loops} times" if loops > 1 else ""
        return loaded, 25.0, f"DGS {DGS_CLIP.name}, {len(clip_frames)} frames{looped} (25 fps source)"
    raise ValueError(f"--clips: expected {', '.join(CLIPS)}. Received: {clip!r}")


def build_models(run_dir=None, crop_size: int = 75) -> dict:
    """The head, the detector and their names: from ``run_dir``, else paper-size with random weights."""
    import keras

    if run_dir:
        from stadnet_keras.inference.offline import load_run

        artifacts = load_run(run_dir)
        return {"head": artifacts.head, "detector": artifacts.static_detector, "classes": artifacts.class_names,
                "static": artifacts.static_class_names, "layout": artifacts.layout, "source": str(run_dir)}
    from benchmarks.bench_export import PAPER_HEAD
    from stadnet_keras.models import build_stadnet_head, build_static_detector
    from stadnet_keras.models.static_detector import static_class_names

    keras.utils.set_random_seed(0)
    detector = build_static_detector(crop_size=crop_size, weights=None)
    head = build_stadnet_head(**PAPER_HEAD)
    return {"head": head, "detector": detector, "classes": [f"class {index}" for index in range(PAPER_HEAD["num_classes"])],
            "static": static_class_names(detector), "layout": "paper",
            "source": f"paper-size head (3 x LSTM 1024, random weights), Inception V3 at {crop_size} px (weights=None)"}


def measure(models: dict, depth, frames, fps: float, threaded: bool, pacing, queue_size: int = 2) -> dict:
    """One stream over ``frames``: the pipeline's summary, the recognizer's, and the load average around it."""
    from stadnet_keras.inference.live import StreamRecognizer
    from stadnet_keras.inference.pipelined import PipelinedStream
    from stadnet_keras.pose.backends import get_backend
    from stadnet_keras.spotting import SpottingConfig
    from stadnet_keras.inference.live import scale_spotting

    recognizer = StreamRecognizer(models["head"], models["detector"], models["classes"], models["static"], depth,
                                  fps=fps, frame_height=frames[0].shape[0], layout=models["layout"],
                                  spotting=scale_spotting(SpottingConfig(), fps), keep_images=False).warm_up()
    stream = PipelinedStream(recognizer, queue_size=queue_size, drop=pacing is not None, threaded=threaded,
                             realtime_fps=pacing, pose_factory=lambda: get_backend("mediapipe", person="center"))
    load_before = os.getloadavg()[0]
    with stream.start(frames):
        for _ in stream:
            pass
    summary = stream.latency_summary()
    figures = summary["stream"]
    return {
        "mode": "pipelined" if threaded else "one thread",
        "pacing": "none" if pacing is None else f"{pacing:g} fps",
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "fps_out": figures["fps_out"],
        "end_to_end_ms": figures["end_to_end_ms"],
        "pipeline_delay_ms": figures["pipeline_delay_ms"],
        "frames_read": figures["frames_read"],
        "frames_dropped": figures["frames_dropped"],
        "pose_ms": figures["pose_ms"],
        "push_ms": figures["push_ms"],
        "cnn_ms": summary["cnn_ms"],
        "head_ms": summary["head_ms"],
        "gestures": summary["gestures"],
        "cores_used": figures["cores_used"],
        "cpu_ms_per_frame": 1000.0 * figures["cpu_s"] / max(1, figures["frames_pushed"]),
        "wall_s": figures["wall_s"],
    }


def run(clips=CLIPS, frames: int = 300, pacings=(None, 10.0, 30.0), crop_size: int = 75, run_dir=None,
        queue_size: int = 2, progress=None) -> dict:
    """Every clip x pacing, one thread and pipelined in alternating order; returns the settings and the rows."""
    import keras
    import tensorflow as tf

    from stadnet_keras.depth.estimators import load_depth_estimators

    models = build_models(run_dir, crop_size)
    depth = load_depth_estimators()
    result = {"source": models["source"], "frames": frames, "queue_size": queue_size, "cpu_count": os.cpu_count(),
              "tensorflow": tf.__version__, "keras": keras.__version__, "clips": {}, "rows": []}
    configuration = 0
    for clip in clips:
        loaded, fps, description = load_frames(clip, frames)
        result["clips"][clip] = description
        for pacing in pacings:
            order = (False, True) if configuration % 2 == 0 else (True, False)
            configuration += 1
            for threaded in order:
                row = {"clip": clip, **measure(models, depth, loaded, fps, threaded, pacing, queue_size)}
                result["rows"].append(row)
                if progress is not None:
                    progress(format_row(row))
    return result


def _ms(stats) -> str:
    if not stats["count"]:
        return "-"
    return f"{stats['median']:.0f} / {stats['p95']:.0f}"


def format_row(row: dict) -> str:
    fps = "-" if row["fps_out"] is None else f"{row['fps_out']:.1f}"
    return (f"| {row['clip']} | {row['pacing']} | {row['mode']} | {fps} | {_ms(row['end_to_end_ms'])} | "
            f"{_ms(row['pipeline_delay_ms'])} | {row['frames_dropped']} / {row['frames_read']} | {_ms(row['pose_ms'])} | "
            f"{_ms(row['push_ms'])} | {row['cores_used']:.2f} | {row['cpu_ms_per_frame']:.0f} | "
            f"{row['load_before']:.1f} / {row['load_after']:.1f} |")


HEADER = ("| clip | pacing | stream | fps out | end to end ms, median / p95 | capture->pushed ms | dropped / read | "
          "pose ms | push ms | cores used | CPU ms per frame | load before / after |\n"
          "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    parser.add_argument("--clips", default=",".join(CLIPS), help=f"comma-separated, of {', '.join(CLIPS)}")
    parser.add_argument("--pacing", default="none,10,30", help="comma-separated: none and / or camera rates in fps")
    parser.add_argument("--crop-size", type=int, default=75, help="static detector input size (default 75, the demo's)")
    parser.add_argument("--run", default=None, help="use this training run's models instead of paper-size random ones")
    parser.add_argument("--queue-size", type=int, default=2)
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    pacings = tuple(None if item.strip() == "none" else float(item) for item in args.pacing.split(","))
    clips = tuple(item.strip() for item in args.clips.split(","))
    started = time.strftime("%H:%M")
    print(HEADER, flush=True)
    result = run(clips, args.frames, pacings, args.crop_size, args.run, args.queue_size,
                 progress=lambda line: print(line, flush=True))
    result["spell"] = f"{started}-{time.strftime('%H:%M')}"
    print(f"\n{result['source']}; {result['clips']}; spell {result['spell']}")
    if args.json:
        from stadnet_keras.io import atomic_write_json

        atomic_write_json(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
