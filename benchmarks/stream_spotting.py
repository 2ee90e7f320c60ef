"""Benchmark of live recognition: gesture spotting, matched-segment accuracy, latency.

A synthetic stream (:func:`stadnet_keras.data.synthetic_stream.make_synthetic_stream`: ``--clips``
synthetic gestures of the run's classes with still rest periods between them, one
subject and background, the keypoint noise of the synthetic generator) is pushed frame
by frame through :class:`stadnet_keras.inference.live.StreamRecognizer` built from a training
run (``--run``), with the OpenPose-format keypoints of the stream (no pose backend, so the
timing is the recogniser's own). Reported:

- spotting: precision / recall / F1 of the spotted segments against the true clips
  (temporal IoU >= 0.5, :func:`stadnet_keras.spotting.segment_scores`), mean IoU of the
  matches and the mean start / end offsets (frames);
- classification: accuracy of the matched segments (the head on the spotted segment),
  and, for reference, the head on the *true* segments (same buffers, same head), which
  separates spotting errors from classifier errors;
- latency: per-frame processing ms (median / p95; its static-detector part), head ms per
  gesture, end-of-gesture-to-report delay (frames and ms at the stream's frame rate);
- cost ratio: the full StaDNet (``full_model_from_run``) on one ``T``-frame window
  (images in: ``2 T`` CNN passes + head), i.e. what re-running the window at every frame
  would cost, divided by the stream's median per-frame cost (same run, same machine).

Run (a trained run; ``make demo`` writes one in ``demo_output/train``):
    .venv/bin/python benchmarks/stream_spotting.py --run demo_output/train [--clips 16] [--seed 100] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

from stadnet_keras.data.synthetic_stream import make_synthetic_stream  # noqa: E402
from stadnet_keras.data.synthetic import SHAPES, TRAJECTORIES  # noqa: E402
from stadnet_keras.spotting import Segment, SpottingConfig, match_segments, segment_scores  # noqa: E402


def _grid_of(class_names) -> tuple[list, list] | None:
    """``(trajectories, shapes)`` when the run's classes are a full synthetic grid, else None."""
    pairs = [str(name).split("-", 1) for name in class_names]
    if any(len(pair) != 2 for pair in pairs):
        return None
    trajectories = [name for name in TRAJECTORIES if name in {pair[0] for pair in pairs}]
    shapes = [name for name in SHAPES if name in {pair[1] for pair in pairs}]
    if len(trajectories) * len(shapes) != len(set(map(tuple, pairs))):
        return None
    return trajectories, shapes


def _median_ms(function, repeats: int) -> float:
    function()  # warm-up (tracing)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(1000.0 * (time.perf_counter() - started))
    return float(np.median(times))


def run(run_dir, clips: int = 16, seed: int = 100, depth_weights=None, rest_frames=(15, 30), repeats: int = 10,
        spotting: SpottingConfig | None = None, window_timing: bool = True) -> dict:
    """Spotting, accuracy and latency of a run on a synthetic stream.

    Args:
        run_dir: training run directory (``head.keras``, ``static_detector.keras``, …).
        clips: gestures in the stream.
        seed: seed of the stream (its subject, order, lengths, noise).
        depth_weights: depth estimator folder (default: the shipped ``weights/depth``).
        rest_frames: ``(low, high)`` frames of rest between gestures.
        repeats: timings of the full model on one window.
        spotting: spotting parameters (default :class:`SpottingConfig`).
        window_timing: also time the full model on a ``T``-frame window.

    Returns:
        A JSON-serialisable dict (see the module docstring).
    """
    from stadnet_keras.depth.estimators import load_depth_estimators
    from stadnet_keras.inference import full_model_from_run, load_run
    from stadnet_keras.inference.live import StreamRecognizer

    run_dir = Path(run_dir)
    artifacts = load_run(run_dir)
    grid = _grid_of(artifacts.class_names)
    if grid is None:
        raise ValueError(
            f"{run_dir}: the run's classes are not a synthetic grid 'trajectory-shape' (train it on `stadnet synth`). "
            f"Received: {artifacts.class_names}"
        )
    started = time.perf_counter()
    stream = make_synthetic_stream(clips=clips, seed=seed, rest_frames=rest_frames, trajectories=grid[0], shapes=grid[1],
                                   classes=f"{len(grid[0])}x{len(grid[1])}")
    made_s = time.perf_counter() - started
    depth = load_depth_estimators(depth_weights) if depth_weights else load_depth_estimators()
    recognizer = StreamRecognizer(artifacts.head, artifacts.static_detector, artifacts.class_names,
                                  artifacts.static_class_names, depth, fps=stream.fps,
                                  frame_height=stream.frames.shape[1], spotting=spotting, layout=artifacts.layout,
                                  keep_images=False).warm_up()
    truth_names = [stream.class_names[label] for label in stream.labels]
    oracle = {}  # true segment index -> predicted class name (head on the true segment's buffered frames)

    def classify_true_segments(filtered: int, final: bool = False):
        for index, segment in enumerate(stream.segments):
            if index not in oracle and (segment.end < filtered or final):
                inputs = recognizer.segment_inputs(segment)
                probabilities = np.asarray(recognizer.head.predict_on_batch(inputs))[0]
                oracle[index] = artifacts.class_names[int(np.argmax(probabilities))]

    events = []
    stream_started = time.perf_counter()
    for rgb, person in zip(stream.frames, stream.keypoints()):
        results, closed = recognizer.push(rgb, person)
        events += closed
        classify_true_segments(recognizer.frames_out)
    results, closed = recognizer.finish()
    events += closed
    classify_true_segments(len(stream), final=True)
    stream_s = time.perf_counter() - stream_started

    predicted = [Segment(event.start, event.end) for event in events]
    scores = segment_scores(predicted, stream.segments, min_iou=0.5)
    matches = match_segments(predicted, stream.segments, min_iou=0.5)
    correct = [events[i].label == truth_names[j] for i, j, _ in matches]
    latency = recognizer.latency_summary()
    result = {
        "run": str(run_dir),
        "stream": {"clips": clips, "seed": seed, "frames": len(stream), "fps": stream.fps,
                   "rest_frames": list(rest_frames), "classes": stream.class_names, "made_s": made_s},
        "spotting_config": dataclasses.asdict(recognizer.spotting),
        "spotting": {
            **scores,
            "mean_iou": float(np.mean([iou for _, _, iou in matches])) if matches else None,
            "start_offset_frames": float(np.mean([predicted[i].start - stream.segments[j].start for i, j, _ in matches])) if matches else None,
            "end_offset_frames": float(np.mean([predicted[i].end - stream.segments[j].end for i, j, _ in matches])) if matches else None,
        },
        "matched_accuracy": float(np.mean(correct)) if correct else None,
        "true_segment_accuracy": float(np.mean([oracle[j] == truth_names[j] for j in range(len(stream.segments))])),
        "latency": latency,
        "stream_seconds": stream_s,
        "realtime_factor": (len(stream) / stream.fps) / stream_s,
    }
    if window_timing:
        full = full_model_from_run(artifacts)
        steps, size = artifacts.sequence_length, artifacts.crop_size
        pose_dim = int(artifacts.head.get_layer("pose_normalization").output.shape[-1])
        rng = np.random.default_rng(0)
        window = {
            "left_hand": rng.uniform(size=(1, steps, size, size, 3)).astype(np.float32),
            "right_hand": rng.uniform(size=(1, steps, size, size, 3)).astype(np.float32),
            "pose": rng.normal(size=(1, steps, pose_dim)).astype(np.float32),
        }
        window_ms = _median_ms(lambda: full.predict_on_batch(window), repeats)
        frame_ms = latency["frame_ms"]["median"]
        result["window"] = {"frames": steps, "image_size": size, "full_model_ms": window_ms,
                            "stream_frame_ms": frame_ms, "cost_ratio": window_ms / frame_ms if frame_ms else None}
    return result


def format_result(result: dict) -> str:
    spot, lat = result["spotting"], result["latency"]
    lines = [
        f"run {result['run']}; synthetic stream: {result['stream']['clips']} gestures, {result['stream']['frames']} frames "
        f"at {result['stream']['fps']:g} fps (seed {result['stream']['seed']}, rest {result['stream']['rest_frames']})",
        f"spotting {result['spotting_config']}",
        f"  segments: precision {spot['precision']:.3f}  recall {spot['recall']:.3f}  F1 {spot['f1']:.3f} "
        f"({spot['matched']} matched / {spot['predicted']} spotted / {spot['true']} true, IoU >= 0.5)",
    ]
    if spot["mean_iou"] is not None:
        lines.append(f"  matched: mean IoU {spot['mean_iou']:.3f}, start {spot['start_offset_frames']:+.1f} frames, "
                     f"end {spot['end_offset_frames']:+.1f} frames")
    accuracy = result["matched_accuracy"]
    lines.append(f"  accuracy of matched segments {accuracy:.3f}" if accuracy is not None else "  no matched segment")
    lines.append(f"  accuracy of the head on the true segments {result['true_segment_accuracy']:.3f}")
    lines.append(f"  per frame {lat['frame_ms']['median']:.1f} ms median, {lat['frame_ms']['p95']:.1f} ms p95 "
                 f"(static detector x2: {lat['cnn_ms']['median']:.1f} ms); head {lat['head_ms']['median']:.1f} ms per gesture")
    if lat["report_delay_ms"]["count"]:
        lines.append(f"  end of gesture -> report: {lat['report_delay_frames']['median']:.0f} frames, "
                     f"{lat['report_delay_ms']['median']:.0f} ms median, {lat['report_delay_ms']['p95']:.0f} ms p95")
    lines.append(f"  stream processed at {result['realtime_factor']:.2f}x real time")
    if "window" in result:
        window = result["window"]
        lines.append(f"  full model on a {window['frames']}-frame window: {window['full_model_ms']:.0f} ms = "
                     f"{window['cost_ratio']:.1f}x the stream's per-frame cost")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="training run directory (e.g. demo_output/train)")
    parser.add_argument("--clips", type=int, default=16, help="gestures in the stream (default 16)")
    parser.add_argument("--seed", type=int, default=100, help="seed of the stream (default 100)")
    parser.add_argument("--rest", default="15,30", help="rest frames between gestures 'low,high' (default 15,30)")
    parser.add_argument("--depth-weights", default=None, help="depth estimator folder (default: shipped weights/depth)")
    parser.add_argument("--repeats", type=int, default=10, help="timings of the full model on one window")
    parser.add_argument("--no-window", action="store_true", help="skip timing the full model on a window")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    low, high = (int(value) for value in args.rest.split(","))
    result = run(args.run, clips=args.clips, seed=args.seed, depth_weights=args.depth_weights, rest_frames=(low, high),
                 repeats=args.repeats, window_timing=not args.no_window)
    print(json.dumps(result, indent=2) if args.json else format_result(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
