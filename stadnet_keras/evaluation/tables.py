"""``results.md``: this run's numbers beside the paper's Table 1 (IsoGD) and Table 2 (Praxis).

Percentages are printed with two decimals like the paper; inputs are fractions in
``[0, 1]`` (as in ``metrics.json``). Missing values print as an em dash.

Reference:
    Mazhar, Ramdani, Cherubini, Sensors 2021, Table 1 (``results_table``: Chalearn
    2016 / IsoGD, Method | Valid % | Test %) and Table 2 (``praxis_table``: System |
    Accuracy % (dynamic gestures)).
"""

from __future__ import annotations

import math
from typing import Iterable, NamedTuple

from stadnet_keras.io import atomic_write_text
from stadnet_keras.evaluation.timing import PAPER_DEVICE, PAPER_TIMING_MS

DATASETS = ("chalearn", "praxis", "custom")


class ReportedRow(NamedTuple):
    """A row copied from the paper's tables (percentages as printed there)."""

    method: str
    valid: float | None
    test: float | None


#: Table 1 of the paper (Chalearn 2016 / IsoGD), in the paper's order.
ISOGD_REPORTED = (
    ReportedRow("*StaDNet* (paper, reported)", 86.69, 86.75),
    ReportedRow("FOANet (Narayana et al.)", 80.96, 82.07),
    ReportedRow("Miao et al. (ASU)", 64.40, 67.71),
    ReportedRow("SYSU_IEEE", 59.70, 67.02),
    ReportedRow("Lostoy", 62.02, 65.97),
    ReportedRow("Wang et al. (AMRL)", 60.81, 65.59),
)

#: Table 2 of the paper (Praxis gestures, dynamic gestures accuracy, test set).
PRAXIS_REPORTED = (
    ReportedRow("*StaDNet* (paper, reported)", None, 99.60),
    ReportedRow("Negin et al.", None, 76.61),
)

#: The paper's prediction time and the hardware it names.
PAPER_TIMING = ("per video, excluding pre-processing (paper, reported)", PAPER_TIMING_MS, PAPER_DEVICE)

SYNTHETIC_NOTE = (
    "> **Synthetic data: these numbers are NOT a reproduction of the paper.** They come from "
    "the synthetic IsoGD-format set (`stadnet synth`), a smoke test of the pipeline. Only a "
    "run on the real IsoGD / Praxis data can be compared with the reported rows."
)


def format_percent(fraction) -> str:
    """``0.8675 -> "86.75"``; ``None`` or NaN -> ``"—"``."""
    if fraction is None:
        return "—"
    value = float(fraction)
    if not math.isfinite(value):
        return "—"
    return f"{100.0 * value:.2f}"


def _format_reported(value) -> str:
    return "—" if value is None else f"{value:.2f}"


def run_label(split_scheme: str | None = None) -> str:
    """Name of this run's row, e.g. ``"stadnet-keras (this run, split=paper)"``."""
    return f"stadnet-keras (this run, split={split_scheme or 'unknown'})"


def _markdown_table(header: Iterable[str], rows: Iterable[Iterable[str]], align: str | None = None) -> str:
    """Markdown table; ``align`` has one letter per column, ``l`` or ``r`` (default: text
    left, the rest right)."""
    header = list(header)
    align = align or "l" + "r" * (len(header) - 1)
    rule = "|" + "|".join(":---" if letter == "l" else "---:" for letter in align) + "|"
    lines = ["| " + " | ".join(header) + " |", rule]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def isogd_table(valid=None, test=None, split_scheme: str | None = "paper", label: str | None = None) -> str:
    """Markdown table laid out like the paper's Table 1, with this run's row last.

    Args:
        valid: this run's top-1 accuracy on the validation split (fraction) or None.
        test: this run's top-1 accuracy on the test split (fraction) or None.
        split_scheme: how the data were split (``"paper"``, ``"official"``, ...).
        label: this run's row name (default :func:`run_label`).

    Returns:
        Markdown text (no trailing newline).

    Example:
        >>> print(isogd_table(0.5, 0.25, "official").splitlines()[-1])
        | **stadnet-keras (this run, split=official)** | 50.00 | 25.00 |
    """
    rows = [(row.method, _format_reported(row.valid), _format_reported(row.test)) for row in ISOGD_REPORTED]
    rows.append((f"**{label or run_label(split_scheme)}**", format_percent(valid), format_percent(test)))
    return _markdown_table(("Method", "Valid %", "Test %"), rows)


def praxis_table(accuracy=None, split_scheme: str | None = None, label: str | None = None) -> str:
    """Markdown table laid out like the paper's Table 2, with this run's row last.

    Args:
        accuracy: this run's top-1 test accuracy (fraction) or None.
        split_scheme: how the data were split.
        label: this run's row name (default :func:`run_label`).

    Returns:
        Markdown text.
    """
    rows = [(row.method, _format_reported(row.test)) for row in PRAXIS_REPORTED]
    rows.append((f"**{label or run_label(split_scheme)}**", format_percent(accuracy)))
    return _markdown_table(("System", "Accuracy % (dynamic gestures)"), rows)


def splits_table(top1_by_split: dict, split_scheme: str | None = None, label: str | None = None) -> str:
    """This run's top-1 accuracy per evaluated split (for custom data sets)."""
    name = f"**{label or run_label(split_scheme)}**"
    rows = [(name, split, format_percent(value)) for split, value in top1_by_split.items()]
    return _markdown_table(("Method", "Split", "Top-1 %"), rows, align="llr")


def metrics_table(metrics: dict) -> str:
    """Top-1, top-5, mean class accuracy, thresholded score and counts of one split."""
    threshold = metrics.get("threshold", 0.65)
    rows = [
        ("evaluated split", metrics.get("split", "—")),
        ("videos", metrics.get("num_samples", "—")),
        ("classes (in the model / present in the split)", f"{metrics.get('num_classes', '—')} / {metrics.get('num_classes_present', '—')}"),
        ("top-1 accuracy %", format_percent(metrics.get("top1_accuracy"))),
        ("top-5 accuracy %", format_percent(metrics.get("top5_accuracy"))),
        ("mean class accuracy % (mean per-class recall)", format_percent(metrics.get("mean_class_accuracy"))),
        (
            f"thresholded exact match % (p(true class) > {threshold:g} and argmax)",
            format_percent(metrics.get("thresholded_accuracy")),
        ),
    ]
    if metrics.get("num_unlabelled"):
        rows.append(("videos without a label (left out)", metrics["num_unlabelled"]))
    return _markdown_table(("Metric", "Value"), rows)


def _timing_value(timing, key, default=None):
    if isinstance(timing, dict):
        return timing.get(key, default)
    return getattr(timing, key, default)


def timings_table(timings: Iterable = ()) -> str:
    """The paper's 57.17 ms beside this run's timings (``TimingResult`` or their dicts)."""
    description, milliseconds, device = PAPER_TIMING
    rows = [(description, f"{milliseconds:.2f}", "—", device)]
    for timing in timings:
        repeats = _timing_value(timing, "repeats")
        warmup = _timing_value(timing, "warmup", 0)
        rows.append(
            (
                _timing_value(timing, "method", "—"),
                f"{float(_timing_value(timing, 'median_ms')):.2f}",
                f"{repeats} (after {warmup} warm-up)",
                _timing_value(timing, "device", "—"),
            )
        )
    return _markdown_table(("Measurement", "Median ms / video", "Timed calls", "Device"), rows, align="lrrl")


def results_markdown(
    metrics: dict,
    dataset: str = "chalearn",
    split_scheme: str | None = None,
    synthetic: bool = False,
    top1_by_split: dict | None = None,
    timings: Iterable = (),
    title: str | None = None,
    notes: Iterable[str] = (),
) -> str:
    """The whole ``results.md`` text.

    Args:
        metrics: scalar metrics of the evaluated split (``metrics.json`` content;
            keys of :func:`~stadnet_keras.metrics.classification_metrics`
            plus ``split``).
        dataset: ``"chalearn"`` (Table 1), ``"praxis"`` (Table 2) or ``"custom"``.
        split_scheme: how the data were split, named in this run's row.
        synthetic: the data are the synthetic set: adds the NOT-a-reproduction note.
        top1_by_split: ``{"valid": fraction, "test": fraction}`` for the table columns
            (default: the evaluated split's top-1 only).
        timings: :class:`~stadnet_keras.evaluation.timing.TimingResult` objects or dicts.
        title: first heading.
        notes: extra lines appended under "Notes".

    Returns:
        Markdown text ending with a newline.
    """
    if dataset not in DATASETS:
        raise ValueError(f"`dataset` must be one of {', '.join(DATASETS)}. Received: dataset={dataset!r}")
    split = metrics.get("split", "test")
    if top1_by_split is None:
        top1_by_split = {split: metrics.get("top1_accuracy")}
    sections = [f"# {title or 'StaDNet evaluation'}", ""]
    if synthetic:
        sections += [SYNTHETIC_NOTE, ""]
    if dataset == "chalearn":
        sections += [
            "## ChaLearn LAP IsoGD (layout of the paper's Table 1, top-1 accuracy)",
            "",
            isogd_table(top1_by_split.get("valid"), top1_by_split.get("test"), split_scheme),
            "",
            "Reported rows are copied from the paper's Table 1. The challenge entries use the official "
            "IsoGD validation / test split; the paper's StaDNet pooled all labelled videos and re-split "
            "them at random (`split=paper`, subjects mixed across splits). Compare a run with the rows "
            "of the same split scheme.",
            "",
        ]
    elif dataset == "praxis":
        sections += [
            "## Praxis gestures (layout of the paper's Table 2, top-1 test accuracy)",
            "",
            praxis_table(top1_by_split.get("test"), split_scheme),
            "",
            "Reported rows are copied from the paper's Table 2 (501 test videos, 14 dynamic gestures).",
            "",
        ]
    else:
        sections += ["## This run (custom data set; no published results to compare with)", "", splits_table(top1_by_split, split_scheme), ""]
    sections += [f"## Metrics on the `{split}` split", "", metrics_table(metrics), ""]
    sections += [
        "## Prediction time per video",
        "",
        timings_table(timings),
        "",
        "The paper's number excludes pre-processing; the authors' code times one `predict` of the head "
        "on precomputed embeddings, which is what the `head ... predict` row measures (in Keras 3 "
        "`predict` builds a data pipeline on every call; `predict_on_batch` shows the model alone). "
        "End-to-end rows include pose, depth, crops and the CNN. Compare timings only on the same device.",
        "",
    ]
    notes = list(notes)
    if notes:
        sections += ["## Notes", ""] + [f"- {note}" for note in notes] + [""]
    return "\n".join(sections)


def write_results(path, metrics: dict, **kwargs) -> None:
    """Write :func:`results_markdown` to ``path`` atomically (same arguments)."""
    atomic_write_text(path, results_markdown(metrics, **kwargs))
