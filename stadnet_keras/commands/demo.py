"""``stadnet demo`` (``make demo``): the whole StaDNet pipeline end to end on a small synthetic set.

synth -> prepare -> train-static -> embed -> train (pre-training + four phases) ->
evaluate -> predict one held-out clip with ``--render``: the plan of
:func:`stadnet_keras.pipeline.plan` with the ``demo`` preset (75-px crops, a static
detector trained from scratch, tiny widths). Every step is the ``stadnet`` command a user
would type (printed before it runs), so the demo doubles as a recipe. Steps whose output
already exists are skipped, so an interrupted demo resumes.

Synthetic figures are a smoke test of the code, never a reproduction of the paper.

Example:
    ``stadnet demo --out demo_output``   (``--quick``: a smaller, faster run)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

#: ``stadnet train --set`` of ``--quick``: one epoch per stage
QUICK_TRAINING = ("training.pretrain.epochs=1", "training.phases.head=1", "training.phases.last_rnn=1",
                  "training.phases.all_rnn=1", "training.phases.all=1")


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet demo``."""
    parser.add_argument("--out", default="demo_output", help="output folder (default demo_output)")
    parser.add_argument("--videos-per-class", type=int, default=16, help="synthetic training videos per class (default 16)")
    parser.add_argument("--size", type=int, default=None,
                        help="hand crop side (default: the demo preset's prepare.crop_size, 75, which keeps the CPU demo short)")
    parser.add_argument("--static-epochs", type=int, default=None,
                        help="epochs of the static detector (default: the demo preset's static_detector.epochs, 1)")
    parser.add_argument("--quick", action="store_true", help="a smaller, faster demo (for tests)")
    parser.add_argument("--dry-run", action="store_true", help="print the commands without running them")


def demo_plan(args):
    """The demo's :func:`~stadnet_keras.pipeline.plan` for the parsed arguments."""
    from stadnet_keras.pipeline import plan

    synth = {"classes": "2x2", "subjects": 40, "videos-per-class": 3 if args.quick else args.videos_per_class,
             "valid-per-class": 1 if args.quick else 4, "test-per-class": 1 if args.quick else 6}
    settings = []
    if args.size is not None:
        settings.append(f"prepare.crop_size={args.size}")
    if args.quick or args.static_epochs is not None:
        settings.append(f"static_detector.epochs={1 if args.quick else args.static_epochs}")
    return plan(args.out, config="demo", settings=settings, synth=synth, data_format="manifest",
                train_settings=QUICK_TRAINING if args.quick else (), dataset="custom", predict_clip=True)


def run(args) -> int:
    """Runs the demo; prints where the table, figures and overlay are."""
    import json

    from stadnet_keras.pipeline import PipelineLayout, StepFailed, run_steps

    layout = PipelineLayout(Path(args.out))
    steps = demo_plan(args)
    started = time.perf_counter()
    try:
        run_steps(steps, dry_run=args.dry_run)
    except StepFailed as error:
        print(f"stadnet demo: {error} (`make demo`)", file=sys.stderr)
        return error.code
    if args.dry_run:
        return 0
    from stadnet_keras.render import save_png
    from stadnet_keras.video import read_video

    png = layout.work_dir / "prediction.png"
    frames, _ = read_video(layout.overlay)
    save_png(png, frames[len(frames) // 2])  # the README picture: the overlay's middle frame
    evaluation = layout.evaluation_dir
    metrics = json.loads((evaluation / "metrics.json").read_text()) if (evaluation / "metrics.json").exists() else {}
    classes = (layout.synth / "classes.txt").read_text().split()
    print("\n== demo finished in %.0f s" % (time.perf_counter() - started))
    for name, path in [("results table", evaluation / "results.md"), ("confusion matrix", evaluation / "confusion.png"),
                       ("training curves", evaluation / "training_curves.png"), ("overlay video", layout.overlay),
                       ("overlay frame", png), ("prediction JSON", layout.prediction)]:
        print(f"   {name:18s} {path}")
    if metrics:
        top1 = metrics.get("top1", metrics.get("top1_accuracy"))
        print(f"   test top-1 accuracy {top1} on {len(classes)} synthetic classes (chance {1 / len(classes):.2f});"
              " synthetic figures are a smoke test, not a reproduction of the paper")
    print("   " + overlay_note(layout))
    return 0


def overlay_note(layout) -> str:
    """Which clip the overlay shows and why, with its true and predicted labels."""
    import json

    prediction = json.loads(layout.prediction.read_text())
    clip = Path(prediction["video"])
    top = prediction["dynamic"][0]
    verdict = ""
    if prediction.get("true_label") is not None:
        verdict = f", true {prediction['true_label']} ({'right' if prediction['correct'] else 'wrong'})"
    return (f"overlay clip {clip.relative_to(layout.synth) if clip.is_relative_to(layout.synth) else clip}: the first "
            f"clip of the test list, fixed before training (not picked by its result); predicted {top['label']} "
            f"({top['probability']:.2f}){verdict}")
