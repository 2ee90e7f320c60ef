"""``make demo``: the whole StaDNet pipeline end to end on a small synthetic set.

synth -> prepare -> train-static -> embed -> train (pre-training + four phases) ->
evaluate -> predict one held-out clip with ``--render``. Every step is the ``stadnet``
command a user would type (printed before it runs), so the demo doubles as a recipe.
Steps whose output already exists are skipped, so an interrupted demo resumes.

Synthetic figures are a smoke test of the code, never a reproduction of the paper.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path


def _step(title: str, argv: list[str], done: Path | None = None) -> None:
    from stadnet_keras.cli import main

    print(f"\n== {title}\n$ stadnet {shlex.join(argv)}", flush=True)
    if done is not None and done.exists():
        print(f"   (skipped: {done} exists)")
        return
    started = time.perf_counter()
    code = main(argv)
    if code:
        raise SystemExit(f"demo: step '{title}' failed with exit code {code}; rerun `make demo` to resume")
    print(f"   ({time.perf_counter() - started:.0f} s)", flush=True)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m stadnet_keras.commands.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="demo_output", help="output folder (default demo_output)")
    parser.add_argument("--videos-per-class", type=int, default=16, help="synthetic training videos per class")
    parser.add_argument("--size", type=int, default=75, help="hand crop side (75 keeps the CPU demo short)")
    parser.add_argument("--static-epochs", type=int, default=4, help="epochs of the static detector")
    parser.add_argument("--quick", action="store_true", help="a smaller, faster demo (for tests)")
    return parser


def configure_parser(parser: argparse.ArgumentParser) -> None:  # pragma: no cover - used via `make demo`
    for action in build_parser()._actions[1:]:
        parser._add_action(action)


def run(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    synth, features, detector_dir = out / "synth", out / "features.h5", out / "static"
    embeddings, train_run, evaluation = out / "embeddings.h5", out / "train", out / "evaluation"
    videos = 3 if args.quick else args.videos_per_class
    _step("1/7 synthetic IsoGD-format set", ["synth", "--out", str(synth), "--classes", "2x2", "--subjects", "40",
                                             "--videos-per-class", str(videos), "--valid-per-class", "4" if not args.quick else "1",
                                             "--test-per-class", "6" if not args.quick else "1"],
          done=synth / "test_list.txt")
    classes = (synth / "classes.txt").read_text().split()
    _step("2/7 prepare: pose -> filter -> depth -> x_dyn + hand crops -> HDF5",
          ["prepare", "--manifest", str(synth / "manifest.csv"), "--static-labels", str(synth / "static_labels"),
           "--size", str(args.size), "--out", str(features), "--no-progress"], done=features)
    _step("3/7 static hand gesture detector (Inception V3, from scratch on the synthetic crops)",
          ["train-static", str(features), "--out", str(detector_dir), "--input-size", str(args.size),
           "--weights", "none", "--epochs", str(1 if args.quick else args.static_epochs), "--batch-size", "32"],
          done=detector_dir / "static_detector.keras")
    _step("4/7 embeddings of every crop", ["embed", str(features), "--detector", str(detector_dir / "static_detector.keras"),
                                          "--out", str(embeddings), "--no-progress"], done=embeddings)
    settings = ["--set", f"data.static_detector={detector_dir / 'static_detector.keras'}"]
    if args.quick:
        settings += ["--set", "training.pretrain.epochs=1", "--set", "training.phases.head=1",
                     "--set", "training.phases.last_rnn=1", "--set", "training.phases.all_rnn=1",
                     "--set", "training.phases.all=1"]
    _step("5/7 train StaDNet: pre-training on the top classes, transfer, four phases",
          ["train", "--config", "demo", "--run", str(train_run), "--embeddings", str(embeddings), *settings],
          done=train_run / "head.keras")
    test_clip = (synth / "test_list.txt").read_text().split()[0]
    clip_pose = synth / "pose" / Path(test_clip).with_suffix("")
    _step("6/7 evaluate on the held-out test split (and time one clip end to end)",
          ["evaluate", "--run", str(train_run), "--split", "test", "--out", str(evaluation), "--dataset", "custom",
           "--videos", str(synth / test_clip), "--pose-root", str(clip_pose.parent)],
          done=evaluation / "results.md")
    rendered = out / "prediction.webm"
    _step("7/7 predict one held-out clip end to end, with an overlay video",
          ["predict", str(synth / test_clip), "--run", str(train_run), "--pose-dir", str(clip_pose),
           "--render", str(rendered), "--output", str(out / "prediction.json"), "--no-static"])
    from stadnet_keras.render import save_png
    from stadnet_keras.video import read_video

    png = out / "prediction.png"
    frames, _ = read_video(rendered)
    save_png(png, frames[len(frames) // 2])  # the README picture: the overlay's middle frame
    metrics = json.loads((evaluation / "metrics.json").read_text()) if (evaluation / "metrics.json").exists() else {}
    print("\n== demo finished in %.0f s" % (time.perf_counter() - started))
    for name, path in [("results table", evaluation / "results.md"), ("confusion matrix", evaluation / "confusion.png"),
                       ("training curves", evaluation / "training_curves.png"), ("overlay video", rendered),
                       ("overlay frame", png), ("prediction JSON", out / "prediction.json")]:
        print(f"   {name:18s} {path}")
    if metrics:
        top1 = metrics.get("top1", metrics.get("top1_accuracy"))
        print(f"   test top-1 accuracy {top1} on {len(classes)} synthetic classes (chance {1 / len(classes):.2f});"
              " synthetic figures are a smoke test, not a reproduction of the paper")
    return 0


def main(argv=None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
