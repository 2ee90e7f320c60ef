"""Benchmark: the StaDNet head at batch 1 against its weight-traffic bound, and the streaming step.

In one run, at the paper's head size (3 × LSTM 1024, fusion 1024, pose 256, dynamic 512,
249 classes, ``T = 40``, random weights):

- ``keras``: ``predict_on_batch`` and ``predict`` on one video;
- ``fast``: :class:`stadnet_keras.models.fast_head.FastHead` on the same video, each
  backend tried (NumPy + BLAS at the default threads and at 1 thread; ``tf.function``
  graph; ``tf.function`` with XLA ``jit_compile``), with their largest deviation from
  ``predict_on_batch``;
- ``bound``: bytes of weights read per video at batch 1 with every input projection
  hoisted (input kernels once per layer, recurrent kernels ``T`` times per layer, the dense
  layers once) divided by the memory bandwidth measured in the same run (a sum over a
  1 GiB float32 buffer, far larger than the cache, with 1 and 2 threads, best of 5);
  ratio = the best fast time / bound (target <= 1.5). The variants are timed in turn,
  round after round, so a load spike from other processes hits them all alike;
- ``stream``: one per-frame recurrent step of all layers (``FastHead.step``, NumPy with
  one BLAS thread as :class:`~stadnet_keras.inference.live.StreamRecognizer` runs it;
  also at the default BLAS threads and as a ``tf.function``) and ``classify`` at batch 1,
  against today's per-segment window re-run (``predict_on_batch`` on ``T`` frames);
  target: step <= 1/15 of the re-run.

Medians over ``--repeats`` after a warm-up; load average printed before and after.

Run:
    .venv/bin/python benchmarks/bench_head.py [--quick] [--repeats 15] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

STEPS = 40
PAPER_HEAD = dict(num_classes=249, sequence_length=STEPS, embedding_dim=1024, pose_units=256,
                  fusion_units=1024, rnn_units=(1024, 1024, 1024), dynamic_units=512)
QUICK_HEAD = dict(num_classes=20, sequence_length=STEPS, embedding_dim=64, pose_units=16,
                  fusion_units=64, rnn_units=(64, 64, 64), dynamic_units=32)


def interleaved_ms(functions: dict, repeats: int, warmup: int = 2) -> dict:
    """Median / min (ms) of each function, timed in turn round after round (a load spike hits all alike)."""
    for function in functions.values():
        for _ in range(warmup):
            function()
    values = {label: [] for label in functions}
    for _ in range(repeats):
        for label, function in functions.items():
            started = time.perf_counter()
            function()
            values[label].append(1000.0 * (time.perf_counter() - started))
    return {label: {"median_ms": statistics.median(times), "min_ms": min(times), "repeats": repeats}
            for label, times in values.items()}


def memory_bandwidth(gib: float = 1.0, repeats: int = 5) -> dict:
    """Read bandwidth (GB/s): a float32 sum over a ``gib`` GiB buffer, 1 and 2 threads, best of ``repeats``."""
    buffer = np.ones(int(gib * 2**30) // 4, np.float32)
    result = {"buffer_bytes": int(buffer.nbytes)}
    for threads in (1, 2):
        parts = np.array_split(buffer, threads)
        best = float("inf")
        for _ in range(repeats):
            workers = [threading.Thread(target=part.sum) for part in parts]  # NumPy releases the GIL in the sum
            started = time.perf_counter()
            for worker in workers:
                worker.start()
            for worker in workers:
                worker.join()
            best = min(best, time.perf_counter() - started)
        result[f"threads_{threads}_gb_s"] = buffer.nbytes / best / 1e9
    result["gb_s"] = max(result["threads_1_gb_s"], result["threads_2_gb_s"])
    return result


def _inputs(head_arguments: dict, rng) -> dict:
    steps, embedding = head_arguments["sequence_length"], head_arguments["embedding_dim"]
    return {"left_embedding": rng.normal(size=(1, steps, embedding)).astype(np.float32),
            "right_embedding": rng.normal(size=(1, steps, embedding)).astype(np.float32),
            "pose": rng.normal(size=(1, steps, 129)).astype(np.float32)}


def run(quick: bool = False, repeats: int = 15) -> dict:
    """Every measurement above; returns a JSON-ready dict."""
    import keras

    from stadnet_keras.models.fast_head import FastHead, head_weights
    from stadnet_keras.models.stadnet import build_stadnet_head

    repeats = 3 if quick else int(repeats)
    arguments = QUICK_HEAD if quick else PAPER_HEAD
    load_before = os.getloadavg()
    keras.utils.set_random_seed(0)
    head = build_stadnet_head(**arguments)
    inputs = _inputs(arguments, np.random.default_rng(0))
    reference = np.asarray(head.predict_on_batch(inputs))
    results = {"head": {key: list(value) if isinstance(value, tuple) else value for key, value in arguments.items()},
               "load_before": load_before}
    variants = {"numpy (BLAS default threads)": FastHead(head, backend="numpy", threads=None),
                "numpy (BLAS 1 thread)": FastHead(head, backend="numpy", threads=1),
                "tf.function graph": FastHead(head, backend="tensorflow"),
                "tf.function XLA jit_compile": FastHead(head, backend="tensorflow", jit_compile=True)}

    def timed(fast):
        return lambda: fast.predict(inputs)

    warm_up_s = {}
    for label, fast in variants.items():  # tracing (tf.function) or XLA compilation, once per process
        started = time.perf_counter()
        fast.predict(inputs)
        warm_up_s[label] = time.perf_counter() - started

    functions = {"predict_on_batch": lambda: head.predict_on_batch(inputs),
                 "predict": lambda: head.predict(inputs, verbose=0)}
    functions.update({label: timed(fast) for label, fast in variants.items()})
    timings = interleaved_ms(functions, repeats)
    results["keras"] = {label: timings[label] for label in ("predict_on_batch", "predict")}
    fast_results = {}
    for label, fast in variants.items():
        fast_results[label] = {**timings[label], "first_call_s": warm_up_s[label],
                               "max_abs_difference": float(np.abs(fast.predict(inputs) - reference).max())}
    results["fast"] = fast_results

    weights = head_weights(head)
    bandwidth = memory_bandwidth(0.25 if quick else 1.0)
    traffic = weights.recurrent_bytes(STEPS)
    bound_ms = 1000.0 * traffic / (bandwidth["gb_s"] * 1e9)
    best_label = min(fast_results, key=lambda label: fast_results[label]["median_ms"])
    results["bound"] = {"weight_bytes_per_video": traffic, "bandwidth": bandwidth, "bound_ms": bound_ms,
                        "best": best_label, "best_median_ms": fast_results[best_label]["median_ms"],
                        "ratio_best_to_bound": fast_results[best_label]["median_ms"] / bound_ms,
                        "ratio_predict_on_batch_to_bound": results["keras"]["predict_on_batch"]["median_ms"] / bound_ms}

    # the stream's choice (StreamRecognizer): NumPy, one BLAS thread; against the other ways of stepping
    fast = FastHead(head, backend="numpy", threads=1)
    others = {"step numpy (BLAS default threads)": FastHead(head, backend="numpy", threads=None),
              "step tf.function graph": FastHead(head, backend="tensorflow")}
    frame = (inputs["left_embedding"][0, 0], inputs["right_embedding"][0, 0], inputs["pose"][0, 0])
    for candidate in (fast, *others.values()):
        candidate.step(candidate.initial_state(), *frame)  # traces the tf.function once
    state = fast.step(fast.initial_state(), *frame)
    functions = {"step": lambda: fast.step(state, *frame), "classify": lambda: fast.classify(state),
                 "rerun": lambda: head.predict_on_batch(inputs)}
    functions.update({label: (lambda candidate=candidate: candidate.step(state, *frame))
                      for label, candidate in others.items()})
    stream = interleaved_ms(functions, repeats)
    step, classify, rerun = stream["step"], stream["classify"], stream["rerun"]["median_ms"]
    results["stream"] = {"backend": "numpy, 1 BLAS thread", "step": step,
                         "other_steps": {label: stream[label] for label in others}, "classify": classify,
                         "window_rerun_predict_on_batch_ms": rerun,
                         "step_over_rerun": step["median_ms"] / rerun,
                         "step_bytes": sum(layer.kernel.nbytes + layer.recurrent_kernel.nbytes for layer in weights.layers)}
    results["load_after"] = os.getloadavg()
    return results


def report(results: dict) -> str:
    """The results as Markdown-ready lines."""
    keras_results, bound, stream = results["keras"], results["bound"], results["stream"]
    bandwidth = bound["bandwidth"]
    other_steps = ", ".join(f"{label} {timing['median_ms']:.2f} ms" for label, timing in stream["other_steps"].items())
    lines = [
        f"head {results['head']['rnn_units']} T={results['head']['sequence_length']}; "
        f"load {results['load_before'][0]:.2f} before, {results['load_after'][0]:.2f} after",
        f"predict_on_batch {keras_results['predict_on_batch']['median_ms']:.1f} ms, "
        f"predict {keras_results['predict']['median_ms']:.1f} ms",
    ]
    for label, timing in results["fast"].items():
        lines.append(f"FastHead {label}: {timing['median_ms']:.1f} ms (min {timing['min_ms']:.1f}), "
                     f"max |diff| {timing['max_abs_difference']:.1e}, first call {timing['first_call_s']:.2f} s")
    lines += [
        f"bandwidth {bandwidth['threads_1_gb_s']:.1f} GB/s (1 thread), {bandwidth['threads_2_gb_s']:.1f} GB/s (2 threads) "
        f"over {bandwidth['buffer_bytes'] / 2**30:.2f} GiB",
        f"weights per video {bound['weight_bytes_per_video'] / 1e9:.3f} GB -> bound {bound['bound_ms']:.1f} ms; "
        f"best {bound['best']} {bound['best_median_ms']:.1f} ms = {bound['ratio_best_to_bound']:.2f} x bound "
        f"(predict_on_batch {bound['ratio_predict_on_batch_to_bound']:.2f} x)",
        f"stream ({stream['backend']}): step {stream['step']['median_ms']:.2f} ms "
        f"({other_steps}), classify "
        f"{stream['classify']['median_ms']:.3f} ms, window re-run {stream['window_rerun_predict_on_batch_ms']:.1f} ms, "
        f"step / re-run = 1/{1.0 / stream['step_over_rerun']:.0f}",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny head, few repeats (a smoke test)")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    args = parser.parse_args(argv)
    results = run(quick=args.quick, repeats=args.repeats)
    print(report(results))
    if args.json is not None:
        from stadnet_keras.io import atomic_write_json

        atomic_write_json(args.json, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
