"""Helpers for the notebooks in ``notebooks/`` (reports next to the paper's numbers).

The notebooks show results beside the paper's tables and figures. Each one has a
``parameters`` cell (papermill convention). Given a trained run or real data it reports
on those. Without them it runs a **smoke version** on the synthetic set
(:func:`smoke_pipeline`) and says so in its first output line. This module holds what
the notebooks share:

- :func:`mode_line`: the first output line (smoke or real data);
- :func:`smoke_pipeline`: a tiny synth → prepare → train-static → embed → train →
  evaluate run in ``WORK_DIR``, using the ``stadnet`` commands a user would type. Steps
  whose output already exists are skipped, so several notebooks (and the test) share
  one run. The layout is that of ``make demo`` (``synth/``, ``features.h5``,
  ``static/``, ``embeddings.h5``, ``train/``, ``evaluation/``), so a demo output folder
  can be passed as ``WORK_DIR``;
- :func:`find_run` / :func:`find_evaluation` / :func:`ensure_evaluation`: locate a run
  directory and its ``stadnet evaluate`` output;
- :func:`zero_stream_copy`: a copy of an embeddings file with one stream zeroed (for the
  stream ablation);
- :func:`write_report`: write a notebook's tables as ``table.json`` + ``results.md``;
- the paper's numbers that :mod:`stadnet_keras.evaluation.tables` does not hold
  (static detector, depth estimators).

Nothing here imports Keras or TensorFlow at module level. Commands are run in-process
through :func:`stadnet_keras.cli.main`.

Example:
```python
import notebook_utils as nbu
smoke = nbu.smoke_pipeline("runs/notebooks/smoke")
print(nbu.read_json(smoke.evaluation_dir / "metrics.json")["top1_accuracy"])
```
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np

from stadnet_keras.pipeline import PipelineLayout, Step, plan, run_steps
from stadnet_keras.training.run_directory import RunDirectory

#: The project checkout (``notebooks/`` and ``runs/`` live here).
PROJECT_ROOT = Path(__file__).resolve().parents[1]
#: Real test material next to the checkout (never part of a fresh clone).
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"
#: Default root of the notebooks' work and output folders (``runs/`` is git-ignored).
DEFAULT_ROOT = PROJECT_ROOT / "runs" / "notebooks"

SMOKE_PREFIX = "SMOKE RUN"
REAL_PREFIX = "REAL DATA"

#: The static hand gesture detector in the paper (Results; figure ``confusion_hand``).
PAPER_STATIC = {
    "method": "StaDNet static detector (paper, reported)",
    "data": "OpenSign test set",
    "accuracy_percent": 98.9,
    "test_images": 4190,
    "classes": 10,
}

#: Mean squared errors of the paper's depth estimators (§5.1.3 and §5.2.2). The paper
#: says its depth "is a relative value and not in metric units".
PAPER_DEPTH_MSE = {"neck": 8.34e-4, "left": 4.50e-4, "right": 6.83e-4}

#: The settings of the smoke run (small enough for a 2-core CPU in about a minute).
SMOKE_SETTINGS = {
    "classes": "2x2",
    "videos_per_class": 2,
    "valid_per_class": 1,
    "test_per_class": 1,
    "min_frames": 10,
    "max_frames": 16,
    "sequence_length": 16,
    "size": 75,
    "static_epochs": 1,
    "seed": 0,
    # epochs of `stadnet train --config demo` (pre-training, then the four phases)
    "pretrain_epochs": 2,
    "phases": {"head": 3, "last_rnn": 2, "all_rnn": 2, "all": 3},
}


# ----------------------------------------------------------------------------- small helpers


SYNTHETIC_SET = "the synthetic set (stadnet synth)"


SMOKE_NOTE = "These numbers are NOT a reproduction of the paper; they only show that the code runs end to end."


def mode_line(smoke: bool, what: str, detail: str = "", on: str = SYNTHETIC_SET, note: str = SMOKE_NOTE) -> str:
    """The first output line of a notebook.

    Args:
        smoke: True for the smoke version.
        what: what the notebook reports (e.g. ``"Table 1, ChaLearn IsoGD"``).
        detail: where the data come from (run directory, data path, ...).
        on: what the smoke version runs on (default: the synthetic set).
        note: the sentence after it (must say that it is not a reproduction).

    Returns:
        ``"SMOKE RUN on the synthetic set (stadnet synth): ... NOT a reproduction of the
        paper ..."`` or ``"REAL DATA: ..."``.
    """
    if smoke:
        text = f"{SMOKE_PREFIX} on {on}: {what}. {note}"
    else:
        text = f"{REAL_PREFIX}: {what}."
    return text + (f" {detail}" if detail else "")


def read_json(path, default=None):
    """Parse a JSON file; ``default`` when it does not exist."""
    path = Path(path)
    if not path.is_file():
        return default
    return json.loads(path.read_text(encoding="utf-8"))


def _atomic_text(path: Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(text, encoding="utf-8")
    os.replace(temporary, path)
    return path


def _json_default(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def write_report(out_dir, table: dict, markdown: str) -> dict:
    """Write a notebook's tables: ``OUT/table.json`` (values) and ``OUT/results.md`` (text).

    Args:
        out_dir: output folder (created).
        table: JSON-serialisable dict (NumPy scalars and paths are converted).
        markdown: the same tables as Markdown.

    Returns:
        ``{"table": path, "markdown": path}``.
    """
    out_dir = Path(out_dir)
    table_path = _atomic_text(out_dir / "table.json", json.dumps(table, indent=2, default=_json_default) + "\n")
    markdown_path = _atomic_text(out_dir / "results.md", markdown.rstrip("\n") + "\n")
    return {"table": table_path, "markdown": markdown_path}


def markdown_table(header, rows, align: str | None = None) -> str:
    """A Markdown table (``align``: one ``l``/``r`` per column; default text left, rest right)."""
    from stadnet_keras.evaluation.tables import _markdown_table

    return _markdown_table(header, rows, align)


def percent(fraction, digits: int = 2) -> str:
    """``0.25 -> "25.00"``; None / NaN -> ``"—"``."""
    if fraction is None or not math.isfinite(float(fraction)):
        return "—"
    return f"{100.0 * float(fraction):.{digits}f}"


def shared_data(*parts) -> Path | None:
    """``../shared/data/<parts>`` when it exists, else None."""
    path = SHARED_DATA.joinpath(*parts)
    return path if path.exists() else None


def output_dir(name: str, out_dir=None) -> Path:
    """A notebook's output folder: ``out_dir`` or ``runs/notebooks/<name>`` (created)."""
    path = Path(out_dir) if out_dir else DEFAULT_ROOT / name
    path.mkdir(parents=True, exist_ok=True)
    return path


def show(figure_or_path, dpi: int = 100):
    """Display a matplotlib Figure or a PNG file in the notebook as a PNG image.

    The figure is rendered here (not through a matplotlib backend), so it shows the same
    whatever the kernel's backend; outside IPython nothing happens.
    """
    try:
        from IPython.display import Image, display
    except ImportError:  # pragma: no cover - plain Python
        return
    if isinstance(figure_or_path, (str, Path)):
        display(Image(filename=str(figure_or_path)))
        return
    import io

    buffer = io.BytesIO()
    figure_or_path.savefig(buffer, format="png", dpi=dpi, facecolor="white")
    display(Image(data=buffer.getvalue(), format="png"))


# ----------------------------------------------------------------------------- smoke pipeline


#: The folders of a smoke (or ``make demo``) pipeline run: ``synth``, ``features``,
#: ``static_dir``, ``static_detector``, ``embeddings``, ``run_dir``, ``evaluation_dir``,
#: ``complete()`` (the layout of :mod:`stadnet_keras.pipeline`).
SmokeRun = PipelineLayout


def default_work_dir(work_dir=None) -> Path:
    """``work_dir`` or ``runs/notebooks/smoke``."""
    return Path(work_dir) if work_dir else DEFAULT_ROOT / "smoke"


def run_command(argv, log=print) -> None:
    """Run ``stadnet ARGV`` in this process (printed first) through the pipeline's executor.

    Raises:
        stadnet_keras.pipeline.StepFailed: a non-zero exit (a ``RuntimeError``, one line).
    """
    argv = tuple(str(item) for item in argv)
    run_steps([Step(f"stadnet {argv[0]}", argv, None)], log=log)


def smoke_training_settings(settings: dict | None = None) -> list[str]:
    """``key=value`` settings of the smoke training (epochs, eager execution, quiet)."""
    settings = {**SMOKE_SETTINGS, **(settings or {})}
    values = {"training.pretrain.epochs": settings["pretrain_epochs"], "training.run_eagerly": "true",
              "training.verbose": 0}
    values.update({f"training.phases.{name}": epochs for name, epochs in settings["phases"].items()})
    return [f"{key}={value}" for key, value in values.items()]


def smoke_plan(work_dir=None, settings: dict | None = None) -> list:
    """The :func:`stadnet_keras.pipeline.plan` of the smoke run (see :func:`smoke_pipeline`)."""
    settings = {**SMOKE_SETTINGS, **(settings or {})}
    synth = {"classes": settings["classes"], "videos-per-class": settings["videos_per_class"],
             "valid-per-class": settings["valid_per_class"], "test-per-class": settings["test_per_class"],
             "min-frames": settings["min_frames"], "max-frames": settings["max_frames"], "seed": settings["seed"]}
    pipeline_settings = [f"prepare.crop_size={settings['size']}", f"prepare.sequence_length={settings['sequence_length']}",
                         f"static_detector.epochs={settings['static_epochs']}", "static_detector.run_eagerly=true"]
    return plan(default_work_dir(work_dir).resolve(), config="demo", settings=pipeline_settings, synth=synth,
                data_format="isogd", train_settings=smoke_training_settings(settings), dataset="chalearn",
                evaluate_options=["--timing-repeats", "5"], progress=False)


def smoke_pipeline(work_dir=None, settings: dict | None = None, log=print) -> SmokeRun:
    """Build (or reuse) the tiny synthetic pipeline run in ``work_dir``.

    Steps (:func:`smoke_plan`, run by :func:`stadnet_keras.pipeline.run_steps`, each
    skipped when its done-marker exists): ``stadnet synth`` (4 classes = 2 trajectories x
    2 hand shapes) → ``prepare`` (IsoGD format, OpenPose JSON of the set, 75 px crops,
    16 frames) → ``train-static`` (Inception V3 from scratch, 1 epoch, eager) → ``embed``
    → ``train --config demo`` (pre-training + the four phases, few epochs, eager: a
    handful of steps runs faster without graph tracing) → ``evaluate`` (test split,
    Table 1 layout).

    Args:
        work_dir: folder of the run (default ``runs/notebooks/smoke``). A ``make demo``
            output folder has the same layout and is reused as it is.
        settings: overrides of :data:`SMOKE_SETTINGS`.
        log: where progress lines go.

    Returns:
        :class:`SmokeRun` (paths of every step's output).

    Raises:
        stadnet_keras.pipeline.StepFailed: a step failed (one line naming it).
    """
    smoke = SmokeRun(default_work_dir(work_dir).resolve())
    smoke.work_dir.mkdir(parents=True, exist_ok=True)
    if smoke.complete():
        return smoke
    started = time.perf_counter()
    run_steps(smoke_plan(work_dir, settings), log=log)
    log(f"smoke pipeline ready in {smoke.work_dir} ({time.perf_counter() - started:.0f} s)")
    return smoke


def synthetic_class_names(synth_dir) -> list[str] | None:
    """Names of the synthetic classes (``classes.txt`` of ``stadnet synth``), label order."""
    path = Path(synth_dir) / "classes.txt"
    return path.read_text(encoding="utf-8").split() if path.is_file() else None


def find_synth(run_dir) -> Path | None:
    """The ``stadnet synth`` folder beside a run in the ``make demo`` layout
    (``RUN/../synth/classes.txt``), else None."""
    synth = Path(run_dir).parent / "synth"
    return synth if (synth / "classes.txt").is_file() and (synth / "synth.json").is_file() else None


def display_names(class_names, synth_dir=None) -> list[str]:
    """Class names for figures: IsoGD-format labels ``"1".."C"`` of a synthetic run are
    replaced by the synthetic names (``circle-5``, ...), other names are kept."""
    names = [str(name) for name in class_names]
    synthetic = synthetic_class_names(synth_dir) if synth_dir else None
    if synthetic and all(name.isdigit() for name in names) and all(1 <= int(name) <= len(synthetic) for name in names):
        return [synthetic[int(name) - 1] for name in names]
    return names


# ----------------------------------------------------------------------------- run directories


def find_run(path) -> Path:
    """The training run directory at ``path``: ``path`` itself when it holds a trained
    head, else ``path/train`` (``make demo`` layout); see
    :meth:`stadnet_keras.training.run_directory.RunDirectory.find`.

    Raises:
        ValueError: no run there.
    """
    return RunDirectory.find(path).path


def run_class_names(run_dir) -> list[str]:
    """The dynamic class names of a run (``class_names.json``, through :class:`RunDirectory`)."""
    return RunDirectory(run_dir).class_names()


def find_evaluation(run_dir, split: str = "test") -> Path | None:
    """A ``stadnet evaluate`` output of ``run_dir`` for ``split``, or None.

    Looked for in ``RUN/evaluation/SPLIT``, ``RUN/evaluation`` and ``RUN/../evaluation``
    (``make demo`` layout); a folder counts when its ``metrics.json`` has that split (and,
    outside the run directory, names a run directory of the same name).
    """
    run_dir = Path(run_dir)
    for candidate in (RunDirectory(run_dir).evaluation_dir(split), run_dir / "evaluation", run_dir.parent / "evaluation"):
        metrics = read_json(candidate / "metrics.json")
        if not metrics or metrics.get("split") != split:
            continue
        inside = candidate.parent in (run_dir, run_dir / "evaluation")
        if inside or Path(str(metrics.get("run_dir", ""))).name == run_dir.name:
            return candidate
    return None


def ensure_evaluation(run_dir, split: str = "test", dataset: str | None = None, out=None, log=print) -> Path:
    """The evaluation folder of ``run_dir`` (:func:`find_evaluation`), made with
    ``stadnet evaluate`` when there is none (or in ``out`` when given and missing)."""
    run_dir = Path(run_dir)
    found = Path(out) if out and (Path(out) / "metrics.json").is_file() else (None if out else find_evaluation(run_dir, split))
    if found is not None:
        return found
    out = Path(out) if out else RunDirectory(run_dir).evaluation_dir(split)
    argv = ["evaluate", "--run", run_dir, "--split", split, "--out", out, "--timing-repeats", 5]
    if dataset:
        argv += ["--dataset", dataset]
    run_command(argv, log)
    return out


def read_predictions(path) -> dict:
    """``predictions.csv`` of ``stadnet evaluate``: ``labels``, ``predicted`` (int arrays),
    ``p_label`` (float), ``top5`` (list of int lists), ``videos``."""
    labels, predicted, p_label, top5, videos = [], [], [], [], []
    with open(path, newline="", encoding="utf-8") as stream:
        for row in csv.DictReader(stream):
            videos.append(row["video"])
            labels.append(int(row["label"]))
            predicted.append(int(row["predicted"]))
            p_label.append(float(row["p_label"]) if row["p_label"] else math.nan)
            top5.append([int(item) for item in row["top5"].split()])
    return {"videos": videos, "labels": np.asarray(labels, np.int64), "predicted": np.asarray(predicted, np.int64),
            "p_label": np.asarray(p_label, np.float64), "top5": top5}


def run_summary(run_dir) -> dict:
    """Seed, version, command, commit and the number of epochs of each phase of a run
    (:meth:`RunDirectory.describe`)."""
    return RunDirectory(run_dir).describe()


# the stream ablation's copy lives with the embeddings schema it edits
from stadnet_keras.data.embed import STREAM_DATASETS, zero_stream_copy  # noqa: E402,F401
