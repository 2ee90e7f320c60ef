"""Benchmark of the exported models (``stadnet_keras.inference.export``) against Keras, in one run.

For the head (one video's precomputed embeddings, batch 1) and the static detector (one
hand crop, batch 1), measured as medians over repeats after a warm-up call:

- ``keras``: the Keras model's ``predict_on_batch``;
- ``savedmodel``: the exported SavedModel's ``serving_default`` signature (TensorFlow);
- ``tflite`` / ``tflite_float16`` / ``tflite_dynamic_int8``: the LiteRT interpreter
  (``ai_edge_litert``, else ``tf.lite``) with as many threads as CPU cores;
- ``onnx``: onnxruntime's CPU provider (its default threads).

Each exported variant also reports its export time, its size on disk and its largest
difference from Keras on the timing input (scaled as :func:`stadnet_keras.inference.export.parity`
does: absolute for probabilities, relative to the largest value for embeddings). Without ``--run`` the models are
the paper's sizes with random weights (head: 3 x LSTM 1024, T = 40, 1024-d embeddings,
249 classes; detector: Inception V3 at 224 px, 10 classes). With ``--run RUN`` the run's
own head and detector are exported; adding ``--embeddings EMB.h5 --split test`` also
measures the top-1 accuracy of every head variant on that split (the accuracy cost of
quantisation).

Run:
    .venv/bin/python benchmarks/bench_export.py [--quick] [--run RUN [--embeddings EMB.h5]] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

from benchmarks.bench_models import _timings_ms  # noqa: E402  (same timing as the Keras benchmarks)

PAPER_HEAD = dict(num_classes=249, sequence_length=40, embedding_dim=1024, pose_units=256, fusion_units=1024,
                  rnn_units=(1024, 1024, 1024), dynamic_units=512)
#: variant -> (format, quantize)
VARIANTS = {
    "savedmodel": ("savedmodel", None),
    "tflite": ("tflite", None),
    "tflite_float16": ("tflite", "float16"),
    "tflite_dynamic_int8": ("tflite", "dynamic-int8"),
    "onnx": ("onnx", None),
}


def _size_mb(path: Path) -> float:
    files = [path] if path.is_file() else [item for item in path.rglob("*") if item.is_file()]
    return sum(item.stat().st_size for item in files) / 2**20


def _keras_call(model, inputs):
    single = not isinstance(model.input, dict)
    argument = inputs[model.inputs[0].name] if single else inputs
    return lambda: model.predict_on_batch(argument)


def measure_part(model, name: str, folder: Path, repeats: int, variants) -> dict:
    """Export ``model`` in each variant, then time Keras and every export on one batch-1 input."""
    from stadnet_keras.inference.export import parity, sample_inputs
    from stadnet_keras.inference.export_formats import export_model, input_specs, load_exported

    inputs = sample_inputs(input_specs(model, 1), seed=1)
    figures = {"parameters": int(model.count_params())}
    keras_ms = _timings_ms(_keras_call(model, inputs), repeats)
    figures["keras"] = {"median_ms": statistics.median(keras_ms), "min_ms": min(keras_ms), "repeats": repeats}
    for variant in variants:
        format, quantize = VARIANTS[variant]
        suffix = {"savedmodel": ".savedmodel", "tflite": ".tflite", "onnx": ".onnx"}[format]
        path = folder / f"{name}.{variant}{suffix}"
        try:
            started = time.perf_counter()
            export_model(model, path, format, batch_size=1 if format == "tflite" else None, quantize=quantize)
            export_s = time.perf_counter() - started
            exported = load_exported(path, num_threads=os.cpu_count() if format == "tflite" else None)
            differences = parity(model, exported, inputs)
            values = _timings_ms(lambda exported=exported: exported(inputs), repeats)
        except Exception as error:  # noqa: BLE001 - one variant failing must not hide the others
            figures[variant] = {"error": f"{type(error).__name__}: {str(error)[:300]}"}
            continue
        median = statistics.median(values)
        figures[variant] = {
            "median_ms": median, "min_ms": min(values), "repeats": repeats,
            "speedup_vs_keras": figures["keras"]["median_ms"] / median,
            "export_s": export_s, "size_mb": _size_mb(path),
            "max_scaled_difference": max(differences.values()),
        }
    return figures


class _ExportedHead:
    """An exported head as :func:`stadnet_keras.evaluation.evaluate.predict_split` calls a model (batch-1 files looped)."""

    def __init__(self, exported, names):
        self.exported = exported
        self.inputs = [type("Input", (), {"name": name})() for name in names]
        self.fixed = exported.inputs[names[0]][0][0] == 1  # TFLite: batch fixed to 1

    def predict_on_batch(self, batch):
        count = len(next(iter(batch.values())))
        if not self.fixed:
            return self.exported(batch)
        rows = [self.exported({name: value[row : row + 1] for name, value in batch.items()}) for row in range(count)]
        return {name: np.concatenate([row[name] for row in rows]) for name in rows[0]}


def accuracy_cost(head, folder: Path, embeddings, split: str, variants) -> dict:
    """Top-1 % of the Keras head and of each exported variant on ``split`` of ``embeddings``."""
    from stadnet_keras.evaluation.evaluate import model_input_names, predict_split
    from stadnet_keras.inference.export_formats import load_exported

    reference = predict_split(head, embeddings, split=split)
    labels = reference["labels"]
    keep = labels >= 0

    def top1(probabilities):
        return 100.0 * float(np.mean(np.argmax(probabilities[keep], axis=1) == labels[keep]))

    result = {"split": split, "videos": int(keep.sum()), "keras_top1": top1(reference["probabilities"])}
    names = model_input_names(head)
    for variant in variants:
        format, _ = VARIANTS[variant]
        suffix = {"savedmodel": ".savedmodel", "tflite": ".tflite", "onnx": ".onnx"}[format]
        path = folder / f"head.{variant}{suffix}"
        if not path.exists():
            continue
        predicted = predict_split(_ExportedHead(load_exported(path), names), embeddings, split=split)["probabilities"]
        result[variant] = {
            "top1": top1(predicted),
            "changed_predictions": int(np.sum(np.argmax(predicted, 1) != np.argmax(reference["probabilities"], 1))),
            "max_abs_difference": float(np.max(np.abs(predicted - reference["probabilities"]))),
        }
    return result


def run(quick=False, repeats=None, run_dir=None, embeddings=None, split="test", parts=("head", "detector"), out=None):
    """Runs the export benchmark.

    Args:
        quick: fewer repeats (a smoke run; figures indicative only).
        repeats: timed calls per variant (default 20, quick 3).
        run_dir: a training run to export (default: paper-size random models).
        embeddings: with ``run_dir``, an embeddings file for the accuracy of each head variant.
        split: the split of ``embeddings`` evaluated.
        parts: ``"head"`` and / or ``"detector"``.
        out: folder to keep the exported files in (default: a temporary folder).

    Returns:
        dict of figures (milliseconds, megabytes, differences, top-1 %) and settings.
    """
    import keras
    import tensorflow as tf

    repeats = int(repeats or (3 if quick else 20))
    keras.utils.set_random_seed(0)
    result = {"tensorflow": tf.__version__, "keras": keras.__version__, "cpu_count": os.cpu_count(),
              "batch_size": 1, "source": str(run_dir) if run_dir else "paper-size models, random weights"}
    if run_dir:
        from stadnet_keras.inference import load_run

        artifacts = load_run(run_dir)
        models = {"head": artifacts.head, "detector": artifacts.static_detector}
    else:
        from stadnet_keras.models import build_stadnet_head, build_static_detector

        models = {}
        if "head" in parts:
            models["head"] = build_stadnet_head(**PAPER_HEAD)
        if "detector" in parts:
            models["detector"] = build_static_detector(crop_size=224, weights=None)
    with tempfile.TemporaryDirectory(prefix="stadnet_bench_export_") as temporary:
        folder = Path(out) if out else Path(temporary)
        folder.mkdir(parents=True, exist_ok=True)
        for part in parts:
            variants = list(VARIANTS) if part == "head" or not quick else ["savedmodel", "tflite", "onnx"]
            result[part] = measure_part(models[part], part, folder, repeats, variants)
        if run_dir and embeddings and "head" in parts:
            result["accuracy"] = accuracy_cost(models["head"], folder, embeddings, split, list(VARIANTS))
    return result


def _print(result):
    print(f"exported models vs Keras predict_on_batch, batch 1 ({result['source']}; {result['cpu_count']} CPU cores, "
          f"TensorFlow {result['tensorflow']})")
    for part in ("head", "detector"):
        if part not in result:
            continue
        figures = result[part]
        print(f"{part} ({figures['parameters']:,} parameters): keras {figures['keras']['median_ms']:.2f} ms")
        for variant in VARIANTS:
            item = figures.get(variant)
            if item is None:
                continue
            if "error" in item:
                print(f"  {variant:>20}: failed: {item['error']}")
                continue
            print(f"  {variant:>20}: {item['median_ms']:8.2f} ms  ({item['speedup_vs_keras']:.2f}x keras)  "
                  f"{item['size_mb']:7.1f} MB  export {item['export_s']:5.1f} s  scaled diff {item['max_scaled_difference']:.1e}")
    if "accuracy" in result:
        accuracy = result["accuracy"]
        print(f"top-1 on {accuracy['split']} ({accuracy['videos']} videos): keras {accuracy['keras_top1']:.1f} %")
        for variant in VARIANTS:
            if variant in accuracy:
                item = accuracy[variant]
                print(f"  {variant:>20}: {item['top1']:.1f} %  ({item['changed_predictions']} predictions changed, "
                      f"max |diff| {item['max_abs_difference']:.1e})")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few repeats")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--run", default=None, help="export this training run instead of paper-size random models")
    parser.add_argument("--embeddings", default=None, help="with --run: embeddings HDF5 for the accuracy of each variant")
    parser.add_argument("--split", default="test")
    parser.add_argument("--parts", default="head,detector", help="comma-separated: head, detector")
    parser.add_argument("--out", default=None, help="keep the exported files in this folder")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    result = run(quick=args.quick, repeats=args.repeats, run_dir=args.run, embeddings=args.embeddings, split=args.split,
                 parts=tuple(part for part in args.parts.split(",") if part), out=args.out)
    _print(result)
    if args.json:
        from stadnet_keras.io import atomic_write_json

        atomic_write_json(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
