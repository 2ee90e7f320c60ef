"""Write the notebooks of this folder, without outputs (the form kept in git).

    .venv/bin/python notebooks/build_notebooks.py            # rewrite notebooks/*.ipynb
    .venv/bin/python notebooks/build_notebooks.py --check    # exit 1 if a notebook differs

Edit the cells here, not in Jupyter, and rerun the script. The notebooks are plain
``nbformat`` v4 documents: no outputs, no execution counts, fixed cell ids, so a rebuild
gives the same bytes. ``tests/test_notebooks.py`` checks that the stored notebooks are
what this script writes and executes every notebook in smoke mode.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent

KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}
LANGUAGE_INFO = {"name": "python", "pygments_lexer": "ipython3"}


def _text(source: str) -> str:
    return textwrap.dedent(source).strip("\n")


def md(source: str) -> dict:
    return nbformat.v4.new_markdown_cell(_text(source))


def code(source: str, tags=None) -> dict:
    cell = nbformat.v4.new_code_cell(_text(source))
    if tags:
        cell.metadata["tags"] = list(tags)
    return cell


def parameters(source: str) -> dict:
    return code(source, tags=["parameters"])


# ----------------------------------------------------------------------------- shared cells

REPORT_SETUP = """
from pathlib import Path

import numpy as np
from IPython.display import Markdown, display

import notebook_utils as nbu
"""

CLASSIFICATION_CHECK = """
# Cross-check: recompute top-1 and top-5 from the per-video predictions written by `stadnet evaluate`.
predictions = nbu.read_predictions(evaluation_dir / "predictions.csv")
labelled = predictions["labels"] >= 0
recomputed_top1 = float(np.mean(predictions["predicted"][labelled] == predictions["labels"][labelled]))
recomputed_top5 = float(np.mean([label in top5 for label, top5, keep in
                                 zip(predictions["labels"], predictions["top5"], labelled) if keep]))
assert abs(recomputed_top1 - metrics["top1_accuracy"]) < 1e-9, (recomputed_top1, metrics["top1_accuracy"])
assert abs(recomputed_top5 - metrics["top5_accuracy"]) < 1e-9, (recomputed_top5, metrics["top5_accuracy"])
class_names = nbu.display_names(nbu.read_json(run_dir / "class_names.json"), synth_dir)
chance = 1.0 / len(class_names)
print(f"{int(labelled.sum())} labelled test videos, {len(class_names)} classes: top-1 {nbu.percent(recomputed_top1)} %, "
      f"top-5 {nbu.percent(recomputed_top5)} % (recomputed from predictions.csv), chance {nbu.percent(chance)} %")
if len(class_names) <= 5:
    print("(with 5 classes or fewer, top-5 accuracy is 100 % by construction)")
"""

CONFUSION_AND_CURVES = """
from stadnet_keras import figures, metrics as metrics_lib

counts = metrics_lib.confusion_counts(predictions["labels"][labelled], predictions["predicted"][labelled], len(class_names))
confusion = metrics_lib.normalize_confusion(counts)
figure = figures.plot_confusion_matrix(
    confusion, class_names, path=OUT / "confusion.png",
    title=f"{TITLE}: normalised confusion matrix, test split" + (" [SYNTHETIC data]" if SYNTHETIC else "")
          + f"\\n{int(labelled.sum())} videos, {len(class_names)} classes, top-1 {nbu.percent(recomputed_top1)} %",
)
nbu.show(figure)

history = figures.read_history(run_dir / "history.csv")
figure = figures.plot_training_curves(
    history, path=OUT / "training_curves.png",
    title=f"{TITLE}: training curves, dashed vertical lines = phase boundaries" + (" [SYNTHETIC data]" if SYNTHETIC else ""),
)
nbu.show(figure)
phases = [
    {"phase": name, "first_epoch": int(first), "last_epoch": int(last), "epochs": int(last - first + 1),
     "val_accuracy_at_end": float(history["val_accuracy"][history["epoch"] == last][0])}
    for name, first, last in figures.phase_segments(history["epoch"], history["phase"])
]
phases_md = nbu.markdown_table(
    ("phase", "epochs", "first epoch", "last epoch", "validation top-1 % at its end"),
    [(p["phase"], p["epochs"], p["first_epoch"], p["last_epoch"], nbu.percent(p["val_accuracy_at_end"])) for p in phases],
    align="lrrrr",
)
display(Markdown(phases_md))
"""


# ----------------------------------------------------------------------------- 01 IsoGD

NB01 = [
    md("""
    # 01 · ChaLearn LAP IsoGD: Table 1, confusion heat-map, training curves

    The paper's IsoGD results (Mazhar, Ramdani, Cherubini, *Sensors* 2021, §Results):

    - **Table 1**: top-1 accuracy on the validation and test splits beside the challenge
      entries (StaDNet 86.69 % / 86.75 %);
    - the **confusion heat-map** of the test split (249 classes, figure `confusion_matrix_isogd`);
    - the **training curves**, four phases separated by vertical lines (figure `train_plot_249`);
    - top-5, mean class accuracy and the thresholded score (p(true class) > 0.65), which
      the paper does not report but `stadnet evaluate` does.

    **Real data.** Train first (days on a GPU), e.g. `make train-chalearn DATA=/data/IsoGD SPLIT=paper`,
    or `stadnet prepare` → `embed` → `train --config chalearn` (see the project README), then
    set `RUN` to the run directory. The notebook runs `stadnet evaluate` on the test split
    when the run has no evaluation yet. `DATA` (optional) adds the split sizes of your copy.

    **No data (default).** The notebook builds a tiny run on the synthetic IsoGD-format set
    (`stadnet synth`: 4 classes, a few videos each) and says so in its first output line.
    Those numbers only show that the code runs; they are **not** a reproduction of the paper.
    """),
    parameters("""
    RUN = None              # trained IsoGD run: a `stadnet train` run directory (head.keras, history.csv, ...)
                            # or a folder holding it in train/ (e.g. runs/chalearn). None: the smoke version
    DATA = None             # optional IsoGD root (train/ valid/ test/ and *_list.txt): split sizes beside the paper's
    SPLIT_SCHEME = "paper"  # how DATA is split for those sizes: "paper" (pooled, re-split, seed 7) or "official"
    SMOKE = None            # None: smoke version exactly when RUN is None; True: always the synthetic smoke version
    WORK_DIR = None         # smoke pipeline folder (default runs/notebooks/smoke; a `make demo` output folder works too)
    OUT_DIR = None          # table.json, results.md and the figures (default runs/notebooks/01_chalearn_isogd)
    """),
    code(REPORT_SETUP + """
SMOKE = (RUN is None) if SMOKE is None else bool(SMOKE)
TITLE = "IsoGD"
print(nbu.mode_line(SMOKE, "Table 1 (ChaLearn LAP IsoGD), confusion heat-map and training curves",
                    "" if SMOKE else f"Run: {RUN}"))
OUT = nbu.output_dir("01_chalearn_isogd", OUT_DIR)
if SMOKE:
    smoke = nbu.smoke_pipeline(WORK_DIR)
    run_dir, synth_dir = smoke.run_dir, smoke.synth
    evaluation_dir = nbu.ensure_evaluation(run_dir, "test", "chalearn", out=smoke.evaluation_dir)
else:
    run_dir = nbu.find_run(RUN)
    synth_dir = nbu.find_synth(run_dir)
    evaluation_dir = nbu.ensure_evaluation(run_dir, "test", "chalearn")
metrics = nbu.read_json(evaluation_dir / "metrics.json")
SYNTHETIC = SMOKE or bool(metrics.get("synthetic"))
if SYNTHETIC and not SMOKE:
    print("NOTE: `stadnet evaluate` marks this run's data as SYNTHETIC: not a reproduction of the paper")
print(f"run directory: {run_dir}\\nevaluation:    {evaluation_dir}\\noutputs:       {OUT}")
"""),
    md("""
    ## The data

    The paper pools all labelled IsoGD videos and re-splits them at random (35,930 train,
    6,000 validation, 6,000 test); the challenge entries of Table 1 use the official lists
    (35,878 / 5,784 / 6,271). Compare a run only with rows of the same split scheme.
    """),
    code("""
from stadnet_keras.data.isogd import load_isogd
from stadnet_keras.data.records import split_summary

PAPER_SPLITS = {"paper (StaDNet)": {"train": 35930, "valid": 6000, "test": 6000},
                "official (challenge)": {"train": 35878, "valid": 5784, "test": 6271}}
if DATA:
    data_source, data_split = Path(DATA), SPLIT_SCHEME
elif SMOKE:
    data_source, data_split = synth_dir, "official"
else:
    data_source, data_split = None, None
split_sizes = split_summary(load_isogd(data_source, split=data_split)) if data_source else {}
column = f"this data ({'synthetic, ' if SMOKE and not DATA else ''}split={data_split})" if data_source else "this data"
rows = [(name, split_sizes.get(name, "—"), *(sizes[name] for sizes in PAPER_SPLITS.values()))
        for name in ("train", "valid", "test")]
display(Markdown(nbu.markdown_table(("split", column, *PAPER_SPLITS), rows)))
"""),
    md("""
    ## Table 1

    Reported rows are copied from the paper; the last row is this run (top-1 on its
    validation and test splits, from `stadnet evaluate`).
    """),
    code("""
from stadnet_keras.evaluation import tables

top1 = metrics.get("top1_by_split", {})
split_scheme = metrics.get("split_scheme") or "unknown"
run_label = f"stadnet-keras (this run{', SYNTHETIC set' if SYNTHETIC else ''}, split={split_scheme})"
table1_md = tables.isogd_table(top1.get("valid"), top1.get("test"), split_scheme, label=run_label)
display(Markdown(table1_md))
metrics_md = tables.metrics_table(metrics)
display(Markdown(metrics_md))
"""),
    code(CLASSIFICATION_CHECK),
    md("""
    ## Confusion heat-map and training curves

    Rows are true classes, normalised to 1 (the paper's figure shows 249 classes at 86.75 %
    on the diagonal). The training curves mark the phases of the transfer schedule:
    pre-training on the most frequent classes, then `head` → `last_rnn` → `all_rnn` → `all`
    (the paper's four phases, ~2,700 epochs; its pre-training on 47 classes took ~66,000
    epochs to 95.45 % validation accuracy).
    """),
    code(CONFUSION_AND_CURVES),
    code("""
PAPER_TRAINING = {"pretrain_classes": 47, "pretrain_valid_percent": 95.45, "pretrain_epochs_approx": 66000,
                  "phases": 4, "epochs_approx": 2700, "prediction_ms_per_video": 57.17}
table = {
    "notebook": "01_chalearn_isogd",
    "smoke": SMOKE,
    "mode_line": nbu.mode_line(SMOKE, "Table 1 (ChaLearn LAP IsoGD), confusion heat-map and training curves"),
    "paper_rows": [{"method": row.method, "valid_percent": row.valid, "test_percent": row.test}
                   for row in tables.ISOGD_REPORTED],
    "paper_training": PAPER_TRAINING,
    "this_run": {
        "method": run_label, "split_scheme": split_scheme, "evaluated_split": metrics["split"],
        "top1_valid": top1.get("valid"), "top1_test": top1.get("test"),
        "top1": metrics["top1_accuracy"], "top5": metrics["top5_accuracy"],
        "mean_class_accuracy": metrics["mean_class_accuracy"],
        "thresholded_accuracy": metrics["thresholded_accuracy"], "threshold": metrics.get("threshold"),
        "num_samples": metrics["num_samples"], "num_classes": metrics["num_classes"], "chance": chance,
        "recomputed_top1": recomputed_top1, "recomputed_top5": recomputed_top5,
    },
    "split_sizes": {"this_data": split_sizes, "paper": PAPER_SPLITS, "source": str(data_source) if data_source else None},
    "phases": phases,
    "run": nbu.run_summary(run_dir),
    "evaluation_dir": str(evaluation_dir),
    "figures": {"confusion": "confusion.png", "training_curves": "training_curves.png"},
}
report_md = "\\n\\n".join([
    "# 01 · ChaLearn LAP IsoGD", table["mode_line"], "## Table 1 (top-1 %)", table1_md,
    "## Metrics of the evaluated split", metrics_md, "## Training phases", phases_md,
])
written = nbu.write_report(OUT, table, report_md)
print("wrote", ", ".join(str(path) for path in written.values()))
"""),
]


# ----------------------------------------------------------------------------- 02 Praxis

NB02 = [
    md("""
    # 02 · Praxis gestures: Table 2, confusion matrix, training curves

    The paper's Praxis results (§Results): 14 correctly performed dynamic gestures, 1,247
    videos, **99.60 %** top-1 on 501 test videos against 76.61 % for Negin et al.
    (**Table 2**), the normalised confusion matrix (figure `confusion_matrix_praxis`) and the
    training curves (figure `training_curve_praxis`).

    **Real data.** Write a manifest CSV `video,label[,split][,subject][,pose_dir]` for the
    Praxis videos, train with `make train-praxis DATA=manifest.csv` (or `stadnet prepare
    --manifest` → `embed` → `train --config praxis`), then set `RUN` to the run directory and
    `DATA` to the manifest (for the data summary).

    **No data (default).** A smoke version on the tiny synthetic run (shared with notebook 01),
    laid out as Table 2; its first output line says so. Not a reproduction of the paper.
    """),
    parameters("""
    RUN = None        # trained Praxis run: a `stadnet train` run directory (or a folder holding it in train/)
    DATA = None       # optional Praxis manifest CSV (video,label[,split][,subject][,pose_dir]) for the data summary
    SMOKE = None      # None: smoke version exactly when RUN is None; True: always the synthetic smoke version
    WORK_DIR = None   # smoke pipeline folder (default runs/notebooks/smoke; a `make demo` output folder works too)
    OUT_DIR = None    # table.json, results.md and the figures (default runs/notebooks/02_praxis)
    """),
    code(REPORT_SETUP + """
SMOKE = (RUN is None) if SMOKE is None else bool(SMOKE)
TITLE = "Praxis"
print(nbu.mode_line(SMOKE, "Table 2 (Praxis gestures), normalised confusion matrix and training curves",
                    "" if SMOKE else f"Run: {RUN}"))
OUT = nbu.output_dir("02_praxis", OUT_DIR)
if SMOKE:
    smoke = nbu.smoke_pipeline(WORK_DIR)
    run_dir, synth_dir = smoke.run_dir, smoke.synth
    evaluation_dir = nbu.ensure_evaluation(run_dir, "test", out=smoke.evaluation_dir)
else:
    run_dir = nbu.find_run(RUN)
    synth_dir = nbu.find_synth(run_dir)
    evaluation_dir = nbu.ensure_evaluation(run_dir, "test", "praxis")
metrics = nbu.read_json(evaluation_dir / "metrics.json")
SYNTHETIC = SMOKE or bool(metrics.get("synthetic"))
if SYNTHETIC and not SMOKE:
    print("NOTE: `stadnet evaluate` marks this run's data as SYNTHETIC: not a reproduction of the paper")
print(f"run directory: {run_dir}\\nevaluation:    {evaluation_dir}\\noutputs:       {OUT}")
"""),
    md("""
    ## The data

    Videos and classes per split of the manifest (`DATA`; in the smoke version, the
    manifest that `stadnet synth` writes) beside the paper's numbers.
    """),
    code("""
from stadnet_keras.data.manifest import load_manifest
from stadnet_keras.data.records import split_summary

PAPER_DATA = {"videos": 1247, "classes": 14, "test_videos": 501}
manifest = Path(DATA) if DATA else (synth_dir / "manifest.csv" if SMOKE else None)
if manifest is not None:
    records, manifest_classes = load_manifest(manifest)
    data_summary = {"videos": len(records), "classes": len(manifest_classes), "splits": split_summary(records)}
else:
    data_summary = {}
rows = [("videos", data_summary.get("videos", "—"), PAPER_DATA["videos"]),
        ("classes", data_summary.get("classes", "—"), PAPER_DATA["classes"]),
        ("test videos", data_summary.get("splits", {}).get("test", "—"), PAPER_DATA["test_videos"])]
rows += [(f"{name} videos", count, "—") for name, count in data_summary.get("splits", {}).items() if name != "test"]
display(Markdown(nbu.markdown_table(("", f"this data ({manifest})" if manifest else "this data", "paper"), rows)))
"""),
    md("""
    ## Table 2

    Reported rows are copied from the paper; the last row is this run's top-1 test accuracy.
    """),
    code("""
from stadnet_keras.evaluation import tables

top1 = metrics.get("top1_by_split", {})
split_scheme = metrics.get("split_scheme") or "manifest"
run_label = f"stadnet-keras (this run{', SYNTHETIC set' if SYNTHETIC else ''}, split={split_scheme})"
table2_md = tables.praxis_table(top1.get("test", metrics["top1_accuracy"]), split_scheme, label=run_label)
display(Markdown(table2_md))
metrics_md = tables.metrics_table(metrics)
display(Markdown(metrics_md))
"""),
    code(CLASSIFICATION_CHECK),
    md("""
    ## Normalised confusion matrix and training curves

    Rows are true classes, normalised to 1; the curves show the transfer phases (the paper
    notes the same schedule and optimiser as for IsoGD, with smaller layers for Praxis).
    """),
    code(CONFUSION_AND_CURVES),
    code("""
table = {
    "notebook": "02_praxis",
    "smoke": SMOKE,
    "mode_line": nbu.mode_line(SMOKE, "Table 2 (Praxis gestures), normalised confusion matrix and training curves"),
    "paper_rows": [{"method": row.method, "test_percent": row.test} for row in tables.PRAXIS_REPORTED],
    "paper_data": PAPER_DATA,
    "this_run": {
        "method": run_label, "split_scheme": split_scheme, "evaluated_split": metrics["split"],
        "top1_test": top1.get("test", metrics["top1_accuracy"]), "top1": metrics["top1_accuracy"],
        "top5": metrics["top5_accuracy"], "mean_class_accuracy": metrics["mean_class_accuracy"],
        "thresholded_accuracy": metrics["thresholded_accuracy"], "threshold": metrics.get("threshold"),
        "num_samples": metrics["num_samples"], "num_classes": metrics["num_classes"], "chance": chance,
        "recomputed_top1": recomputed_top1, "recomputed_top5": recomputed_top5,
    },
    "data": {"manifest": str(manifest) if manifest else None, **data_summary},
    "phases": phases,
    "run": nbu.run_summary(run_dir),
    "evaluation_dir": str(evaluation_dir),
    "figures": {"confusion": "confusion.png", "training_curves": "training_curves.png"},
}
report_md = "\\n\\n".join([
    "# 02 · Praxis gestures", table["mode_line"], "## Table 2 (top-1 % on the test split)", table2_md,
    "## Metrics of the evaluated split", metrics_md, "## Training phases", phases_md,
])
written = nbu.write_report(OUT, table, report_md)
print("wrote", ", ".join(str(path) for path in written.values()))
"""),
]


# ----------------------------------------------------------------------------- 03 static detector

NB03 = [
    md("""
    # 03 · Static hand gesture detector: accuracy and normalised confusion matrix

    The paper reports **98.9 %** top-1 accuracy of its static hand gesture detector on a
    test set of **4,190** OpenSign hand images, **10** classes (A, F, D, L, 7, 5, V, W, Y,
    none), with a normalised confusion matrix (figure `confusion_hand`, from Mazhar et al.
    2019). OpenSign is not public.

    **Real data.** Train on a folder with one sub-folder of hand images per class:
    `stadnet train-static DATA --out runs/static --weights imagenet --epochs 20`, then set
    `STATIC_RUN` to that output folder (its `metrics.json` and confusion are shown here).

    **No data (default), smoke version:** a tiny Inception V3 (from scratch, 75 px, 2 epochs)
    is trained here on the real photos in `../shared/data/gesture_photos` (40 photos of
    different people, 4 classes: call, four, rock, none) when that folder exists, otherwise
    the smoke pipeline's detector trained on the synthetic hand crops is shown. The first
    output lines say which. Neither is a reproduction of the paper.
    """),
    parameters("""
    STATIC_RUN = None   # a `stadnet train-static` output folder (metrics.json, static_detector.keras). None: smoke
    PHOTOS = "auto"     # smoke: folder of class sub-folders of images; "auto": ../shared/data/gesture_photos if present;
                        # None: use the synthetic crops of the smoke pipeline
    CROP_SIZE = 75      # smoke training: image side in pixels (>= 75)
    EPOCHS = 2          # smoke training: epochs
    SMOKE = None        # None: smoke version exactly when STATIC_RUN is None
    WORK_DIR = None     # smoke pipeline folder (default runs/notebooks/smoke; a `make demo` output folder works too)
    OUT_DIR = None      # table.json, results.md and the figure (default runs/notebooks/03_static_hand_gestures)
    """),
    code(REPORT_SETUP + """
SMOKE = (STATIC_RUN is None) if SMOKE is None else bool(SMOKE)
photos = nbu.shared_data("gesture_photos") if PHOTOS == "auto" else (Path(PHOTOS) if PHOTOS else None)
if not SMOKE:
    source = "given run"
elif photos is not None and photos.is_dir():
    source = "gesture_photos"
else:
    source = "synthetic crops"
WHAT = "static hand gesture detector, accuracy and normalised confusion matrix"
if source == "gesture_photos":
    MODE = nbu.mode_line(True, WHAT, on=f"a few real photos ({photos}), with a tiny detector trained here")
else:
    MODE = nbu.mode_line(SMOKE, WHAT, "" if SMOKE else f"Detector run: {STATIC_RUN}")
print(MODE)
OUT = nbu.output_dir("03_static_hand_gestures", OUT_DIR)
if source == "given run":
    static_dir = Path(STATIC_RUN)
    print(f"showing the detector trained in {static_dir}")
elif source == "gesture_photos":
    static_dir = OUT / "static_photos"
    print(f"training a tiny detector on REAL photos: {photos} (one folder per class), from scratch, "
          f"{CROP_SIZE} px, {EPOCHS} epochs, 25 % stratified validation")
else:
    smoke = nbu.smoke_pipeline(WORK_DIR)
    static_dir = smoke.static_dir
    print(f"no photo folder: showing the smoke pipeline's detector, trained on SYNTHETIC hand crops ({static_dir})")
"""),
    code("""
if source == "gesture_photos" and not (static_dir / "metrics.json").is_file():
    from stadnet_keras.training.static import train_static_detector

    train_static_detector(photos, static_dir, crop_size=CROP_SIZE, weights=None, epochs=EPOCHS, batch_size=8,
                          validation_split=0.25, seed=0, run_eagerly=True, verbose=0)
static = nbu.read_json(static_dir / "metrics.json")
counts = np.asarray(static["confusion_counts"], np.int64)
recomputed = float(np.trace(counts) / counts.sum())
assert abs(recomputed - static["accuracy"]) < 1e-9, (recomputed, static["accuracy"])
names = static["class_names"]
present = counts.sum(axis=1) > 0
majority = float(counts.sum(axis=1).max() / counts.sum())   # always answering the most frequent class
print(f"{static['evaluated_on']} accuracy {nbu.percent(static['accuracy'])} % on {static['num_evaluated']} images "
      f"({static['num_train']} trained), {len(names)} classes ({int(present.sum())} with test images): "
      f"chance {nbu.percent(1 / len(names))} %, majority-class baseline {nbu.percent(majority)} %")
"""),
    md("""
    ## Accuracy beside the paper
    """),
    code("""
this_label = {"gesture_photos": "this run: tiny detector on real photos (smoke)",
              "synthetic crops": "this run: tiny detector on SYNTHETIC crops (smoke)",
              "given run": "this run"}[source]
rows = [
    (nbu.PAPER_STATIC["method"], nbu.PAPER_STATIC["data"], nbu.PAPER_STATIC["classes"],
     nbu.PAPER_STATIC["test_images"], f"{nbu.PAPER_STATIC['accuracy_percent']:.1f}"),
    (this_label, f"{static['data']} ({static['evaluated_on']})", len(names), static["num_evaluated"],
     f"{100 * static['accuracy']:.1f}"),
]
accuracy_md = nbu.markdown_table(("detector", "data", "classes", "test images", "top-1 %"), rows, align="llrrr")
display(Markdown(accuracy_md))
per_class_md = nbu.markdown_table(
    ("class", "test images", "accuracy %"),
    [(name, int(counts[index].sum()), nbu.percent(static["per_class_accuracy"][name]))
     for index, name in enumerate(names)],
)
display(Markdown(per_class_md))
"""),
    code("""
from stadnet_keras import figures

normalised = np.asarray(static["confusion_normalised"], np.float64)
figure = figures.plot_confusion_matrix(
    normalised, names, path=OUT / "confusion.png",
    title=f"static detector, {static['evaluated_on']} accuracy {100 * static['accuracy']:.1f} % "
          f"(n={static['num_evaluated']})" + (f"\\n[smoke: {source}]" if SMOKE else ""),
)
nbu.show(figure)
"""),
    code("""
table = {
    "notebook": "03_static_hand_gestures",
    "smoke": SMOKE,
    "mode_line": MODE,
    "source": source,
    "paper": nbu.PAPER_STATIC,
    "this_run": {
        "label": this_label, "static_dir": str(static_dir), "data": static["data"],
        "evaluated_on": static["evaluated_on"], "accuracy": static["accuracy"], "recomputed_accuracy": recomputed,
        "num_evaluated": static["num_evaluated"], "num_train": static["num_train"], "class_names": names,
        "confusion_counts": counts.tolist(), "per_class_accuracy": static["per_class_accuracy"],
        "chance": 1 / len(names), "majority_baseline": majority, "input_size": static.get("input_size"), "epochs": static.get("epochs"),
        "weights": static.get("weights"),
    },
    "figures": {"confusion": "confusion.png"},
}
report_md = "\\n\\n".join(["# 03 · Static hand gesture detector", table["mode_line"],
                          f"Source: {source}.", "## Accuracy", accuracy_md, "## Per class", per_class_md])
written = nbu.write_report(OUT, table, report_md)
print("wrote", ", ".join(str(path) for path in written.values()))
"""),
]


# ----------------------------------------------------------------------------- 04 depth estimators

NB04 = [
    md("""
    # 04 · Depth estimators f_n, f_l, f_r: errors beside the paper's

    The paper regresses the depth of the Neck (f_n) and of each hand (f_l, f_r) from the 2D
    upper-body skeleton with 9-layer networks trained on OpenSign (Kinect V2 RGB-D), with mean
    squared errors **8.34e-4** (f_n), **4.50e-4** (f_l) and **6.83e-4** (f_r). It also says the
    estimate "is a relative value and not in metric units".

    The shipped estimators (`weights/depth`) were trained on physically generated poses in
    **metres** (OpenSign is not public; see `weights/depth/README.md`). Their errors are in m²
    and cannot be compared number-for-number with the paper's (different units, different
    data). This notebook shows:

    - the held-out errors recorded in `weights/depth/metrics.json` beside the paper's MSE;
    - predicted vs true depth on **fresh** generated poses (another seed), and the error
      as a function of the distance.

    **Real data.** Set `PAIRS` to an HDF5 file of (skeleton, depth) pairs from an RGB-D
    camera (the format of `stadnet train-depth --pairs`, described in `weights/depth/README.md`)
    to evaluate the estimators on it instead of generated poses. `WEIGHTS` selects other
    estimators (a `stadnet train-depth` output folder).
    """),
    parameters("""
    PAIRS = None       # HDF5 (skeleton, depth) pairs from an RGB-D camera to evaluate on. None: fresh generated poses
    WEIGHTS = None     # depth estimator folder (None: the shipped weights/depth)
    N_POSES = 3000     # fresh generated poses (smoke version)
    SEED = 20240601    # their seed (the weights were trained on seed 0)
    SMOKE = None       # None: smoke (generated poses) exactly when PAIRS is None
    OUT_DIR = None     # table.json, results.md and the figures (default runs/notebooks/04_depth_estimators)
    """),
    code(REPORT_SETUP + """
SMOKE = (PAIRS is None) if SMOKE is None else bool(SMOKE)
MODE = nbu.mode_line(SMOKE, "depth estimators f_n, f_l, f_r against the paper's MSE",
                     "" if SMOKE else f"Pairs: {PAIRS}", on="freshly generated poses (stadnet_keras.depth.synthetic)",
                     note="These errors are NOT a reproduction of the paper (other data, other units); they measure "
                          "the shipped weights on the generator they were trained on.")
print(MODE)
if SMOKE:
    print(f"evaluated on {N_POSES} freshly GENERATED poses (seed {SEED}), not on RGB-D recordings")
OUT = nbu.output_dir("04_depth_estimators", OUT_DIR)

from stadnet_keras.depth.estimators import default_weights_directory, load_depth_estimators

weights_dir = Path(WEIGHTS) if WEIGHTS else default_weights_directory()
estimators = load_depth_estimators(weights_dir)
shipped = nbu.read_json(weights_dir / "metrics.json", default={}) or {}
print(f"estimators: {weights_dir} (layout {estimators.layout}, default depth {estimators.default_depth:.3f} m)")
"""),
    md("""
    ## Recorded held-out errors beside the paper's MSE

    `metrics.json` holds the errors on the held-out 10 % of the training pairs. The paper's
    MSE are in its own relative units; √MSE is printed to show their scale.
    """),
    code("""
ESTIMATORS = ("neck", "left", "right")
TITLES = {"neck": "f_n (Neck)", "left": "f_l (left hand)", "right": "f_r (right hand)"}
recorded = shipped.get("estimators", {})
rows = []
for key in ESTIMATORS:
    paper_mse = nbu.PAPER_DEPTH_MSE[key]
    entry = recorded.get(key, {})
    rows.append((TITLES[key], f"{paper_mse:.2e}", f"{paper_mse ** 0.5:.4f}",
                 f"{entry['mse_m2']:.2e}" if entry else "—", f"{entry['rmse_cm']:.1f}" if entry else "—",
                 f"{entry['mae_cm']:.1f}" if entry else "—", f"{100 * entry['median_relative_error']:.1f}" if entry else "—",
                 f"{entry['constant_mean_rmse_cm']:.1f}" if entry else "—", entry.get("n_test", "—")))
recorded_md = nbu.markdown_table(
    ("estimator", "paper MSE (relative units)", "paper √MSE", "shipped MSE m²", "RMSE cm", "MAE cm",
     "median rel. %", "constant-mean RMSE cm", "held-out rows"), rows)
display(Markdown(recorded_md))
display(Markdown("**Caveat:** different units (the paper: relative, not metric; here: metres of camera Z) and "
                 "different data (OpenSign RGB-D vs generated poses); only the orders of magnitude of the two "
                 "columns can be read side by side, not their ratio."))
"""),
    md("""
    ## Fresh poses: predicted vs true depth, error vs distance

    Each estimator is applied to the rows where it has its joints (the rule used in
    training: f_n needs the Neck and two of Nose / shoulders, f_l / f_r that side's
    shoulder, elbow and wrist).
    """),
    code("""
from stadnet_keras.depth.synthetic import generate_depth_pairs
from stadnet_keras.training.depth import load_pairs, regression_metrics

TARGETS = {"neck": "neck_depth", "left": "left_hand_depth", "right": "right_hand_depth"}
INPUTS = {"neck": "x_n", "left": "x_l", "right": "x_r"}
pairs = load_pairs(PAIRS if PAIRS else generate_depth_pairs(N_POSES, seed=SEED), layout=estimators.layout)
raw = estimators.predict_vectors(pairs["x_n"], pairs["x_l"], pairs["x_r"])
evaluation, points = {}, {}
for key in ESTIMATORS:
    valid = pairs["valid"][key]
    target = pairs[TARGETS[key]][valid].astype(np.float64)
    prediction = np.clip(raw[key][valid], *estimators.depth_range).astype(np.float64)
    evaluation[key] = {"rows": int(valid.sum()), "of": int(valid.size),
                       **regression_metrics(target, prediction, baseline=estimators.default_depth)}
    points[key] = (target, prediction)
rows = [(TITLES[key], f"{e['rows']} / {e['of']}", f"{e['mse_m2']:.2e}", f"{e['rmse_cm']:.1f}", f"{e['mae_cm']:.1f}",
         f"{e['median_abs_cm']:.1f}", f"{100 * e['median_relative_error']:.1f}", f"{e['constant_mean_rmse_cm']:.1f}")
        for key, e in evaluation.items()]
fresh_md = nbu.markdown_table(("estimator", "rows used", "MSE m²", "RMSE cm", "MAE cm", "median abs. cm",
                               "median rel. %", "constant-mean RMSE cm"), rows)
display(Markdown(fresh_md))
"""),
    code("""
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from stadnet_keras.figures import save_figure

BIN_EDGES = np.arange(0.5, 5.01, 0.5)
figure = Figure(figsize=(13, 4.2), layout="constrained")
FigureCanvasAgg(figure)
for column, key in enumerate(ESTIMATORS):
    axes = figure.add_subplot(1, 3, column + 1)
    target, prediction = points[key]
    axes.scatter(target, prediction, s=3, alpha=0.25, color="tab:blue", rasterized=True)
    low, high = float(min(target.min(), prediction.min())), float(max(target.max(), prediction.max()))
    axes.plot([low, high], [low, high], color="0.3", linewidth=1, linestyle="--", label="prediction = truth")
    axes.set_xlabel("true depth (m)")
    axes.set_ylabel("predicted depth (m)")
    axes.set_title(f"{TITLES[key]}: RMSE {evaluation[key]['rmse_cm']:.1f} cm")
    axes.set_aspect("equal")
    axes.legend(loc="upper left", fontsize=8)
figure.suptitle("Predicted vs true depth" + (f" on {N_POSES} fresh GENERATED poses (seed {SEED})" if SMOKE else f" on {PAIRS}"))
save_figure(figure, OUT / "scatter.png")
nbu.show(figure)

by_distance = {}
figure = Figure(figsize=(7.5, 4.2), layout="constrained")
FigureCanvasAgg(figure)
axes = figure.add_subplot(1, 1, 1)
for key in ESTIMATORS:
    target, prediction = points[key]
    error = prediction - target
    bins = []
    for low, high in zip(BIN_EDGES[:-1], BIN_EDGES[1:]):
        selected = (target >= low) & (target < high)
        if selected.sum() >= 10:
            bins.append({"low_m": float(low), "high_m": float(high), "rows": int(selected.sum()),
                         "rmse_cm": float(np.sqrt(np.mean(error[selected] ** 2)) * 100),
                         "median_abs_cm": float(np.median(np.abs(error[selected])) * 100)})
    by_distance[key] = bins
    centres = [(b["low_m"] + b["high_m"]) / 2 for b in bins]
    axes.plot(centres, [b["rmse_cm"] for b in bins], marker="o", label=f"{TITLES[key]} RMSE")
    axes.plot(centres, [b["median_abs_cm"] for b in bins], marker=".", linestyle=":", color=axes.lines[-1].get_color(),
              label=f"{TITLES[key]} median |error|")
axes.set_xlabel("true depth (m), 0.5 m bins")
axes.set_ylabel("error (cm)")
axes.grid(True, color="0.9")
axes.legend(fontsize=8)
axes.set_title("Depth error vs distance" + (" (generated poses)" if SMOKE else ""))
save_figure(figure, OUT / "error_vs_distance.png")
nbu.show(figure)
"""),
    code("""
table = {
    "notebook": "04_depth_estimators",
    "smoke": SMOKE,
    "mode_line": MODE,
    "paper_mse": nbu.PAPER_DEPTH_MSE,
    "paper_units": "relative (the paper: 'a relative value and not in metric units')",
    "weights": str(weights_dir),
    "shipped": {key: {name: recorded[key][name] for name in ("mse_m2", "rmse_cm", "mae_cm", "median_relative_error",
                                                             "constant_mean_rmse_cm", "n_test") if name in recorded[key]}
                for key in ESTIMATORS if key in recorded},
    "shipped_units": shipped.get("units", {}),
    "fresh": {"source": str(PAIRS) if PAIRS else f"generate_depth_pairs({N_POSES}, seed={SEED})",
              "n_poses": int(pairs["x_n"].shape[0]), "estimators": evaluation, "by_distance": by_distance},
    "figures": {"scatter": "scatter.png", "error_vs_distance": "error_vs_distance.png"},
}
report_md = "\\n\\n".join(["# 04 · Depth estimators", table["mode_line"],
                          "## Recorded held-out errors beside the paper's MSE", recorded_md,
                          "Different units and data: the paper's MSE is in relative units on OpenSign; ours in m² "
                          "on generated poses.",
                          f"## Fresh poses ({table['fresh']['source']})", fresh_md])
written = nbu.write_report(OUT, table, report_md)
print("wrote", ", ".join(str(path) for path in written.values()))
"""),
]


# ----------------------------------------------------------------------------- 05 stream ablation

NB05 = [
    md("""
    # 05 · Stream ablation: fused vs pose-only vs hands-only (and live spotting)

    StaDNet fuses two streams: the upper-body pose `x_dyn` and the two hand crops (through
    the static detector's embeddings). The ablation trains the **same code with one stream
    set to zero at training and test time**: the trainer has no switch for it, so the
    corresponding arrays of a copy of the embeddings file are zeroed (`pose` for hands-only;
    `left_embedding`, `right_embedding` and the static probabilities for pose-only) and the
    run is repeated on that copy with the fused run's own `config.yaml` (same seed, same
    schedule). The paper reports no ablation.

    The synthetic classes combine an arm trajectory with a hand shape, so by design neither
    stream alone separates them: on a T×S grid, pose alone can tell the trajectory but not
    the hand shape (accuracy at most about 1/S, 50 % on 2×2), hands alone the shape but not
    the trajectory (about 1/T), and only the fused model can reach 100 %. Chance is 1 / (T·S).
    ("About": the hand crops may leak a little of the motion, e.g. through the forearm angle.)

    Then, if cheap, the fused run is used **live**: a synthetic continuous stream is pushed
    frame by frame through `StreamRecognizer` (motion-energy spotting, one static-detector
    call per frame, the head once per spotted gesture).

    **Real data.** Set `RUN` to a trained run; its embeddings file (from `RUN/data.json`) is
    copied twice and two more full trainings are run with its config, which on IsoGD takes
    as long as the original training. Live spotting needs synthetic class names and is
    skipped otherwise.
    """),
    parameters("""
    RUN = None          # trained run to ablate (the fused arm). None: the smoke pipeline's run on the synthetic set
    SMOKE = None        # None: smoke version exactly when RUN is None
    WORK_DIR = None     # smoke pipeline folder (default runs/notebooks/smoke; a `make demo` output folder works too)
    OUT_DIR = None      # ablation runs, table.json, results.md, figures (default runs/notebooks/05_stream_ablation)
    STREAM = True       # also run the live-spotting demonstration on a synthetic stream
    STREAM_CLIPS = 4    # gestures in that stream
    STREAM_SEED = 100   # its seed
    """),
    code(REPORT_SETUP + """
SMOKE = (RUN is None) if SMOKE is None else bool(SMOKE)
print(nbu.mode_line(SMOKE, "stream ablation (fused vs pose-only vs hands-only) and live spotting",
                    "" if SMOKE else f"Run: {RUN}"))
OUT = nbu.output_dir("05_stream_ablation", OUT_DIR)
if SMOKE:
    smoke = nbu.smoke_pipeline(WORK_DIR)
    fused_run, synth_dir = smoke.run_dir, smoke.synth
    fused_evaluation = nbu.ensure_evaluation(fused_run, "test", out=smoke.evaluation_dir)
else:
    fused_run = nbu.find_run(RUN)
    synth_dir = nbu.find_synth(fused_run)
    fused_evaluation = nbu.ensure_evaluation(fused_run, "test")
SYNTHETIC = SMOKE or bool((nbu.read_json(fused_evaluation / "metrics.json") or {}).get("synthetic"))
if SYNTHETIC and not SMOKE:
    print("NOTE: `stadnet evaluate` marks this run's data as SYNTHETIC: not a reproduction of the paper")
data = nbu.read_json(fused_run / "data.json")
embeddings = [Path(path) for path in (data["embeddings"] if isinstance(data["embeddings"], list) else [data["embeddings"]])]
print(f"fused run: {fused_run}\\nits embeddings: {', '.join(map(str, embeddings))}\\noutputs: {OUT}")
"""),
    code("""
from stadnet_keras.evaluation.evaluate import evaluate_run

ARMS = {"pose_only": "hands", "hands_only": "pose"}   # arm -> the stream that is zeroed
arm_metrics = {"fused": nbu.read_json(fused_evaluation / "metrics.json")}
arm_files = {"fused": embeddings}
for arm, zeroed in ARMS.items():
    copies = [OUT / (f"embeddings_{arm}.h5" if len(embeddings) == 1 else f"embeddings_{arm}_{index}.h5")
              for index in range(len(embeddings))]
    for source, copy in zip(embeddings, copies):
        if not copy.is_file():
            nbu.zero_stream_copy(source, copy, zeroed)
    arm_files[arm] = copies
    arm_run = OUT / arm
    if not (arm_run / "head.keras").is_file():
        nbu.run_command(["train", "--config", fused_run / "config.yaml", "--run", arm_run, "--embeddings", *copies])
    if not (arm_run / "evaluation" / "metrics.json").is_file():
        evaluate_run(arm_run, split="test", out=arm_run / "evaluation", timing_repeats=0)
    arm_metrics[arm] = nbu.read_json(arm_run / "evaluation" / "metrics.json")
"""),
    code("""
from stadnet_keras.data.synthetic import SHAPES, TRAJECTORIES

num_classes = int(arm_metrics["fused"]["num_classes"])
chance = 1.0 / num_classes
synthetic_names = nbu.synthetic_class_names(synth_dir) if synth_dir else None
grid = None   # the synthetic class grid: trajectories x hand shapes
if synthetic_names and all("-" in name for name in synthetic_names):
    pairs = {tuple(name.split("-", 1)) for name in synthetic_names}
    trajectories = [name for name in TRAJECTORIES if name in {pair[0] for pair in pairs}]
    shapes = [name for name in SHAPES if name in {pair[1] for pair in pairs}]
    if len(trajectories) * len(shapes) == len(pairs) == num_classes:
        grid = {"trajectories": trajectories, "shapes": shapes}
ceiling = {"fused": 1.0 if grid else None,
           "pose_only": 1.0 / len(grid["shapes"]) if grid else None,
           "hands_only": 1.0 / len(grid["trajectories"]) if grid else None}
ZEROED = {"fused": "—", "pose_only": "hands (left/right embeddings, static probabilities)", "hands_only": "pose (x_dyn)"}
arms = []
for arm in ("fused", "pose_only", "hands_only"):
    m = arm_metrics[arm]
    arms.append({"arm": arm, "zeroed": ZEROED[arm], "top1_test": m["top1_accuracy"],
                 "top1_valid": m.get("top1_by_split", {}).get("valid"), "num_test": m["num_samples"],
                 "design_ceiling": ceiling[arm], "embeddings": [str(path) for path in arm_files[arm]],
                 "run_dir": m["run_dir"]})
ablation_md = nbu.markdown_table(
    ("arm", "stream zeroed", "valid top-1 %", "test top-1 %", "test videos", "design ceiling %", "chance %"),
    [(a["arm"], a["zeroed"], nbu.percent(a["top1_valid"]), nbu.percent(a["top1_test"]), a["num_test"],
      nbu.percent(a["design_ceiling"]), nbu.percent(chance)) for a in arms],
    align="llrrrrr",
)
display(Markdown(ablation_md))
print(f"chance level: {nbu.percent(chance)} % ({num_classes} classes)"
      + ("; with a few test videos and a few epochs, differences between arms are noise" if SMOKE else ""))
"""),
    md("""
    ## Live spotting on a synthetic stream

    Rest periods separate the gestures; a segment opens when the smoothed motion energy of
    the scale-normalised skeleton rises above the start threshold and closes when it stays
    below the stop threshold. Green bands: true gestures; orange: spotted segments, with
    the head's label.
    """),
    code("""
streaming = None
if STREAM and grid:
    from stadnet_keras.data.synthetic_stream import make_synthetic_stream
    from stadnet_keras.spotting import Segment, match_segments, segment_scores
    from stadnet_keras.inference.live import StreamRecognizer

    stream = make_synthetic_stream(clips=STREAM_CLIPS, seed=STREAM_SEED, rest_frames=(12, 16), min_frames=12,
                                   max_frames=20, trajectories=grid["trajectories"], shapes=grid["shapes"],
                                   classes=f"{len(grid['trajectories'])}x{len(grid['shapes'])}")
    recognizer = StreamRecognizer.from_run(fused_run, fps=stream.fps, frame_height=stream.frames.shape[1],
                                           backend=None, keep_images=False)
    results, events = [], []
    for rgb, person in zip(stream.frames, stream.keypoints()):
        frame_results, closed = recognizer.push(rgb, person)
        results += frame_results
        events += closed
    frame_results, closed = recognizer.finish()
    results += frame_results
    events += closed
    run_names = nbu.display_names(recognizer.class_names, synth_dir)
    spotted = [Segment(event.start, event.end) for event in events]
    scores = segment_scores(spotted, stream.segments, min_iou=0.5)
    matches = match_segments(spotted, stream.segments, min_iou=0.5)
    correct = [run_names[events[i].index] == stream.class_names[stream.labels[j]] for i, j, _ in matches]
    latency = recognizer.latency_summary()
    streaming = {
        "clips": STREAM_CLIPS, "seed": STREAM_SEED, "frames": len(stream), "fps": stream.fps,
        "truth": stream.truth(),
        "events": [{"start": e.start, "end": e.end, "label": run_names[e.index], "score": e.score} for e in events],
        "spotting": scores, "matched_accuracy": float(np.mean(correct)) if correct else None,
        "frame_ms_median": latency["frame_ms"]["median"], "report_delay_frames_median": latency["report_delay_frames"]["median"],
    }
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stadnet_keras.figures import save_figure

    figure = Figure(figsize=(12, 3.8), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    frames = np.array([r.frame for r in results])
    axes.plot(frames, [r.energy for r in results], color="tab:blue", linewidth=1.2, label="motion energy (px/s)")
    axes.axhline(recognizer.spotting.start_threshold, color="tab:red", linestyle="--", linewidth=0.8, label="start threshold")
    axes.axhline(recognizer.spotting.stop_threshold, color="tab:purple", linestyle=":", linewidth=0.8, label="stop threshold")
    top = max(r.energy for r in results) * 1.15 + 1
    for segment, label in zip(stream.segments, stream.labels):
        axes.axvspan(segment.start - 0.5, segment.end + 0.5, ymin=0.0, ymax=0.5, color="tab:green", alpha=0.25)
        axes.text((segment.start + segment.end) / 2, top * 0.05, stream.class_names[label], ha="center", fontsize=8,
                  color="darkgreen")
    for event in events:
        axes.axvspan(event.start - 0.5, event.end + 0.5, ymin=0.5, ymax=1.0, color="tab:orange", alpha=0.3)
        axes.text((event.start + event.end) / 2, top * 0.9, f"{run_names[event.index]} ({event.score:.2f})",
                  ha="center", fontsize=8, color="saddlebrown")
    axes.set_ylim(0, top)
    axes.set_xlabel("frame (10 fps)")
    axes.set_ylabel("energy")
    axes.set_title(f"Live spotting: precision {scores['precision']:.2f}, recall {scores['recall']:.2f} (IoU >= 0.5); "
                   "green = true gestures, orange = spotted" + (" [SYNTHETIC data]" if SYNTHETIC else ""))
    axes.legend(loc="center right", fontsize=8)
    save_figure(figure, OUT / "stream_spotting.png")
    nbu.show(figure)
    print(f"{len(events)} spotted / {len(stream.segments)} true gestures; precision {scores['precision']:.2f}, "
          f"recall {scores['recall']:.2f}; matched-segment accuracy "
          f"{nbu.percent(streaming['matched_accuracy'])} %; median {latency['frame_ms']['median']:.1f} ms per frame")
else:
    print("live spotting skipped" + ("" if STREAM else " (STREAM = False)")
          + ("" if grid else ": the run's classes are not a synthetic trajectory x hand-shape grid"))
"""),
    code("""
table = {
    "notebook": "05_stream_ablation",
    "smoke": SMOKE,
    "mode_line": nbu.mode_line(SMOKE, "stream ablation (fused vs pose-only vs hands-only) and live spotting"),
    "fused_run": str(fused_run),
    "config": str(fused_run / "config.yaml"),
    "num_classes": num_classes,
    "chance": chance,
    "grid": grid,
    "arms": arms,
    "streaming": streaming,
    "figures": {"stream_spotting": "stream_spotting.png"} if streaming else {},
}
report_md = "\\n\\n".join(["# 05 · Stream ablation", table["mode_line"],
                          "## Test accuracy with one stream zeroed at train and test time", ablation_md,
                          f"Chance level: {nbu.percent(chance)} % ({num_classes} classes)."])
written = nbu.write_report(OUT, table, report_md)
print("wrote", ", ".join(str(path) for path in written.values()))
"""),
]


NOTEBOOKS = {
    "01_chalearn_isogd": NB01,
    "02_praxis": NB02,
    "03_static_hand_gestures": NB03,
    "04_depth_estimators": NB04,
    "05_stream_ablation": NB05,
}


def build(name: str) -> nbformat.NotebookNode:
    """The notebook ``name`` without outputs, with stable cell ids."""
    notebook = nbformat.v4.new_notebook()
    notebook.metadata["kernelspec"] = dict(KERNELSPEC)
    notebook.metadata["language_info"] = dict(LANGUAGE_INFO)
    cells = []
    for index, cell in enumerate(NOTEBOOKS[name]):
        cell = nbformat.from_dict(dict(cell))
        cell["id"] = f"{name[:2]}-{index:02d}"
        cells.append(cell)
    notebook.cells = cells
    nbformat.validate(notebook)
    return notebook


def render(name: str) -> str:
    """The file text of notebook ``name``."""
    return nbformat.writes(build(name)) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when a notebook differs")
    parser.add_argument("--out", type=Path, default=HERE, help="folder to write to (default: this folder)")
    args = parser.parse_args(argv)
    stale = []
    for name in NOTEBOOKS:
        path = args.out / f"{name}.ipynb"
        text = render(name)
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(path.name)
            continue
        args.out.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path}")
    if stale:
        print(f"out of date: {', '.join(stale)} (run notebooks/build_notebooks.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
