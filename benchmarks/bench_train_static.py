"""Benchmark: where the static detector's short training spends its time, and what each fix saves.

The demo trains Inception V3 at 75 px from scratch for 68 steps of 32 crops, so the
first step (tracing, graph optimisation, kernel set-up) weighs as much as the steps. In
one process, each variant gets its own freshly built classifier (the same seed) and one
batch of random crops:

- ``plain``: ``compile(Adam, metrics=["accuracy"])`` as Keras documents it (the optimizer
  and metric variables are created inside the first trace, so it is traced twice);
- ``built``: :func:`stadnet_keras.training.compiling.compile_for_fit` (traced once);
- ``built + fused``: the same with :class:`~stadnet_keras.training.compiling.FusedAdam`;
- ``built + fused, no grappler``: and the function first run under
  :func:`stadnet_keras.training.static.without_graph_optimizer` (the demo preset).

Figures: the first ``train_on_batch`` (s), then the median step (s) over ``--repeats``
rounds in which the variants take turns (a load spike hits them all alike). The BatchNorm
recalibration pass is timed the same way: 20 eager calls of 32 crops against 5 of 128
(the same 640 crops). Ratios are within this run; the load average is printed.

Run:
    .venv/bin/python benchmarks/bench_train_static.py [--repeats 8] [--json OUT.json]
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

SIZE, BATCH, CLASSES = 75, 32, 10


def _classifier(seed: int = 0):
    import keras

    from stadnet_keras.training.static import build_detector

    keras.utils.set_random_seed(seed)
    detector = build_detector(SIZE, weights=None, num_classes=CLASSES)
    return keras.Model(detector.input, detector.output["static_gesture"])


def _variant(name: str):
    import keras

    from stadnet_keras.training.compiling import FusedAdam, compile_for_fit

    model = _classifier()
    loss = "sparse_categorical_crossentropy"
    if name == "plain":
        model.compile(optimizer=keras.optimizers.Adam(1e-3), loss=loss, metrics=["accuracy"], jit_compile=False)
    else:
        optimizer = keras.optimizers.Adam(1e-3) if name == "built" else FusedAdam(1e-3)
        compile_for_fit(model, optimizer, loss, ["accuracy"], jit_compile=False)
    return model


VARIANTS = ("plain", "built", "built + fused", "built + fused, no grappler")


def run(repeats: int = 8) -> dict:
    import contextlib

    from stadnet_keras.training.static import recalibrate_batch_norm, without_graph_optimizer

    rng = np.random.default_rng(0)
    images = rng.random((BATCH, SIZE, SIZE, 3)).astype("float32")
    labels = rng.integers(0, CLASSES, BATCH).astype("int32")
    load_before = os.getloadavg()[0]
    models, first = {}, {}
    for name in VARIANTS:
        model = _variant(name)
        context = without_graph_optimizer() if name.endswith("no grappler") else contextlib.nullcontext()
        started = time.perf_counter()
        with context:
            model.train_on_batch(images, labels)
        first[name] = time.perf_counter() - started
        models[name] = model
    steps = {name: [] for name in VARIANTS}
    for _ in range(int(repeats)):
        for name, model in models.items():
            started = time.perf_counter()
            model.train_on_batch(images, labels)
            steps[name].append(time.perf_counter() - started)
    step = {name: statistics.median(values) for name, values in steps.items()}

    crops = rng.random((640, SIZE, SIZE, 3)).astype("float32")
    recalibration = {}
    for per_call in (32, 128):
        batches = [(crops[start : start + per_call], None) for start in range(0, len(crops), per_call)]
        started = time.perf_counter()
        recalibrate_batch_norm(models["plain"], batches, max_batches=len(batches))
        recalibration[per_call] = time.perf_counter() - started
    return {"first": first, "step": step, "recalibration": recalibration, "repeats": int(repeats),
            "load": (load_before, os.getloadavg()[0])}


def table(result: dict, steps: int = 68) -> str:
    """Markdown: first step, median step and a 68-step run per variant, with ratios to ``plain``."""
    lines = ["| variant | first step (s) | median step (s) | first + 67 steps (s) | vs plain |", "|---|---:|---:|---:|---:|"]
    base = result["first"]["plain"] + (steps - 1) * result["step"]["plain"]
    for name in VARIANTS:
        total = result["first"][name] + (steps - 1) * result["step"][name]
        lines.append(f"| {name} | {result['first'][name]:.2f} | {result['step'][name]:.3f} | {total:.1f} | {total / base:.2f}x |")
    small, large = result["recalibration"][32], result["recalibration"][128]
    lines.append("")
    lines.append(f"BatchNorm recalibration over 640 crops: 20 calls of 32 {small:.1f} s, 5 calls of 128 {large:.1f} s "
                 f"({small / large:.2f}x). Load average {result['load'][0]:.2f} before, {result['load'][1]:.2f} after; "
                 f"medians of {result['repeats']} rounds.")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=8, help="timed steps per variant (default 8)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    result = run(args.repeats)
    print(table(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
