"""Benchmark of the Keras models (``stadnet_keras.models``).

Measures, as medians over repeats after a warm-up call (which includes graph tracing):

- ``static_cnn_per_crop``: the static detector (Inception V3 + embedding + softmax,
  random weights) on one crop, batch 1, at 75 / 128 / 224 px;
- ``head_per_video``: the StaDNet head at the paper's sizes (3 × LSTM 1024, fusion 1024,
  pose 256, dynamic 512, 249 classes) on one video's precomputed embeddings (batch 1,
  T = 40): ``predict_on_batch`` and ``model.predict`` (the paper's "one predict"), and
  with the padding mask on (which rules out the cuDNN kernel on a GPU);
- ``full_model_per_video``: the full model (224-px crops of both hands, T = 40 → CNN on
  80 crops + head), batch 1, ``predict_on_batch``;
- ``head_training``: training throughput of the head on embeddings (``train_on_batch``,
  batch 32, Adam), in samples per second.

The paper reports 57.17 ms per video, measured as one ``predict`` of the head on
precomputed embeddings on a GTX 1080 with Keras 2: compare it with ``head_per_video``,
keeping in mind the different hardware.

Run:
    .venv/bin/python benchmarks/bench_models.py [--quick] [--repeats 10] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

PAPER_MS = 57.17
PAPER_CAVEAT = (
    "paper: 57.17 ms per video = one Keras-2 predict of the head on precomputed embeddings, "
    "GTX 1080 GPU (i7-6800K); compare with head_per_video, not with the full model, and "
    "mind the different hardware and framework"
)
STEPS = 40
EMBEDDING_DIM = 1024
PAPER_HEAD = dict(num_classes=249, sequence_length=STEPS, embedding_dim=EMBEDDING_DIM, pose_units=256,
                  fusion_units=1024, rnn_units=(1024, 1024, 1024), dynamic_units=512)


def _timings_ms(function, repeats, warmup=1):
    for _ in range(warmup):
        function()
    values = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        values.append((time.perf_counter() - start) * 1000.0)
    return values


def _summary(values):
    return {"median_ms": statistics.median(values), "min_ms": min(values), "repeats": len(values)}


def _device():
    import tensorflow as tf

    gpus = tf.config.list_physical_devices("GPU")
    if gpus:
        details = tf.config.experimental.get_device_details(gpus[0])
        return f"GPU: {details.get('device_name', gpus[0].name)}"
    return f"CPU only ({os.cpu_count()} logical cores visible)"


def _head_inputs(batch, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "left_embedding": np.abs(rng.normal(size=(batch, STEPS, EMBEDDING_DIM))).astype("float32"),
        "right_embedding": np.abs(rng.normal(size=(batch, STEPS, EMBEDDING_DIM))).astype("float32"),
        "pose": rng.normal(size=(batch, STEPS, 129)).astype("float32"),
    }


def run(quick=False, repeats=None, full_repeats=None, train_steps=None):
    """Runs the model benchmarks.

    Args:
        quick: small repeat counts (a smoke run; figures indicative only).
        repeats: repeats of the per-crop and head timings (default 10, quick 3).
        full_repeats: repeats of the full-model timing (default 3, quick 1).
        train_steps: timed training steps of the head (default 5, quick 2).

    Returns:
        dict of figures (milliseconds, samples per second) and settings.
    """
    import keras
    import tensorflow as tf

    from stadnet_keras.models import build_stadnet, build_stadnet_head, build_static_detector

    repeats = int(repeats or (3 if quick else 10))
    full_repeats = int(full_repeats or (1 if quick else 3))
    train_steps = int(train_steps or (2 if quick else 5))
    keras.utils.set_random_seed(0)
    result = {
        "device": _device(),
        "tensorflow": tf.__version__,
        "keras": keras.__version__,
        "paper": {"prediction_per_video_ms": PAPER_MS, "measured_on": "GTX 1080, Keras 2", "caveat": PAPER_CAVEAT},
    }

    # Static CNN per crop, batch 1.
    per_crop = {}
    detector_224 = None
    for size in (75, 128, 224):
        detector = build_static_detector(crop_size=size, weights=None)
        crop = np.random.default_rng(size).random((1, size, size, 3), dtype=np.float32)
        per_crop[f"{size}px"] = _summary(_timings_ms(lambda: detector.predict_on_batch(crop), repeats))
        if size == 224:
            detector_224 = detector
    result["static_cnn_per_crop"] = per_crop

    # Head per video on precomputed embeddings, batch 1 (the paper's measurement).
    head = build_stadnet_head(**PAPER_HEAD)
    video = _head_inputs(1)
    head_figures = {"parameters": int(head.count_params())}
    head_figures["predict_on_batch"] = _summary(_timings_ms(lambda: head.predict_on_batch(video), repeats))
    head_figures["predict"] = _summary(_timings_ms(lambda: head.predict(video, verbose=0), repeats))
    masked = build_stadnet_head(use_mask=True, **PAPER_HEAD)
    head_figures["masked_predict_on_batch"] = _summary(_timings_ms(lambda: masked.predict_on_batch(video), repeats))
    result["head_per_video"] = head_figures
    del masked

    # Full model per video: 2 × 40 crops of 224 px through the CNN, then the head.
    full = build_stadnet(static_detector=detector_224, **{k: v for k, v in PAPER_HEAD.items() if k != "embedding_dim"})
    rng = np.random.default_rng(1)
    full_video = {
        "left_hand": rng.random((1, STEPS, 224, 224, 3), dtype=np.float32),
        "right_hand": rng.random((1, STEPS, 224, 224, 3), dtype=np.float32),
        "pose": video["pose"],
    }
    result["full_model_per_video"] = {
        "image_size": 224,
        "frames": STEPS,
        "parameters": int(full.count_params()),
        **_summary(_timings_ms(lambda: full.predict_on_batch(full_video), full_repeats)),
    }
    del full, full_video

    # Training throughput of the head on embeddings.
    batch_size = 32
    head.compile(optimizer=keras.optimizers.Adam(1e-3), loss="sparse_categorical_crossentropy", jit_compile=False)
    batch = _head_inputs(batch_size, seed=2)
    labels = np.random.default_rng(3).integers(0, PAPER_HEAD["num_classes"], batch_size)
    step_ms = _timings_ms(lambda: head.train_on_batch(batch, labels), train_steps)
    result["head_training"] = {
        "batch_size": batch_size,
        "step_median_ms": statistics.median(step_ms),
        "samples_per_s": batch_size * 1000.0 / statistics.median(step_ms),
        "steps": train_steps,
    }
    return result


def _print(result):
    print(f"device: {result['device']} (TensorFlow {result['tensorflow']}, Keras {result['keras']})")
    for size, figures in result["static_cnn_per_crop"].items():
        print(f"static CNN per crop, {size:>6}: {figures['median_ms']:9.2f} ms (median of {figures['repeats']})")
    head = result["head_per_video"]
    for key in ("predict_on_batch", "predict", "masked_predict_on_batch"):
        print(f"head per video, {key:>24}: {head[key]['median_ms']:9.2f} ms   [{PAPER_CAVEAT}]"
              if key == "predict" else f"head per video, {key:>24}: {head[key]['median_ms']:9.2f} ms")
    full = result["full_model_per_video"]
    print(f"full model per video (224 px, T=40): {full['median_ms']:9.1f} ms (median of {full['repeats']})")
    training = result["head_training"]
    print(f"head training: {training['samples_per_s']:.1f} samples/s "
          f"({training['step_median_ms']:.0f} ms per step of {training['batch_size']})")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small repeat counts")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    result = run(quick=args.quick, repeats=args.repeats)
    _print(result)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
