"""Fused vs pose-only vs hands-only on a finished demo run (does the model learn from both inputs?).

    python benchmarks/ablation.py --demo demo_output [--seeds 7]

The ablated arms are the same code with one stream zeroed at train and test time: a copy
of the demo's embeddings file with ``pose`` (or both hand embeddings and the static
probabilities) set to zero, trained with the fused run's own ``config.yaml`` and
evaluated on the same test split. On the synthetic set (2 trajectories x 2 hand shapes)
each stream alone can reach at most 50 %; chance is 25 %.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _evaluate(run_dir: Path, out: Path) -> dict:
    from stadnet_keras.cli import main

    if main(["evaluate", "--run", str(run_dir), "--split", "test", "--out", str(out), "--dataset", "custom",
             "--timing-repeats", "1"]):
        raise SystemExit(f"evaluate failed for {run_dir}")
    return json.loads((out / "metrics.json").read_text())


def _top1(metrics: dict) -> float:
    for key in ("top1", "top1_accuracy", "accuracy"):
        if key in metrics:
            return float(metrics[key])
    return float(metrics["metrics"]["top1"])


def run(demo="demo_output", seeds=(7,), out=None) -> dict:
    from stadnet_keras.cli import main
    from stadnet_keras.data.embed import zero_stream_copy
    from stadnet_keras.training.run_directory import RunDirectory

    demo = Path(demo)
    fused = RunDirectory(demo / "train")
    fused_run = fused.path
    embeddings = demo / "embeddings.h5"
    if not fused.has_model() or not embeddings.exists():
        raise SystemExit(f"{demo}: run `make demo` first (needs a trained train/ run and embeddings.h5)")
    out = Path(out or demo / "ablation")
    results = {"fused": [], "pose_only": [], "hands_only": []}
    for seed in seeds:
        for arm, zeroed in (("fused", None), ("pose_only", "hands"), ("hands_only", "pose")):
            if arm == "fused" and seed == seeds[0]:
                run_dir = fused_run
            else:
                source = embeddings if zeroed is None else zero_stream_copy(embeddings, out / f"{arm}.h5", zeroed)
                run_dir = out / f"{arm}_seed{seed}"
                if not RunDirectory(run_dir).file(RunDirectory.HEAD).exists():
                    code = main(["train", "--config", str(fused.config_path()), "--run", str(run_dir),
                                 "--embeddings", str(source), "--set", f"training.seed={seed}",
                                 "--set", "training.verbose=0"])
                    if code:
                        raise SystemExit(f"training {arm} failed")
            results[arm].append(_top1(_evaluate(run_dir, out / f"evaluation_{arm}_seed{seed}")))
    classes = fused.class_names()
    summary = {arm: {"top1": values, "mean": sum(values) / len(values)} for arm, values in results.items()}
    summary["chance"] = 1.0 / len(classes)
    summary["classes"] = classes
    from stadnet_keras.io import atomic_write_json

    atomic_write_json(out / "ablation.json", summary)
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", default="demo_output")
    parser.add_argument("--seeds", default="7", help="comma-separated training seeds")
    args = parser.parse_args(argv)
    summary = run(args.demo, tuple(int(seed) for seed in args.seeds.split(",")))
    print("| arm | test top-1 (seeds) | mean |\n|---|---|---|")
    for arm in ("fused", "pose_only", "hands_only"):
        values = ", ".join(f"{value:.3f}" for value in summary[arm]["top1"])
        print(f"| {arm} | {values} | {summary[arm]['mean']:.3f} |")
    print(f"| chance | | {summary['chance']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
