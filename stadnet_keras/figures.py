"""Figures of an evaluation: normalised confusion heat-map and training curves.

Figures are built on :class:`matplotlib.figure.Figure` objects with the Agg canvas
(no ``pyplot``, no global state, no display needed), returned to the caller, and
optionally written as PNG through a temporary file and a rename.

Reference:
    Mazhar, Ramdani, Cherubini, Sensors 2021: "Training curves ... The network is
    trained in four phases, distinguished by the vertical lines" (Figure
    ``train_plot_249``) and the normalised confusion matrices of IsoGD (249 classes)
    and Praxis (14 classes).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize, PowerNorm
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from stadnet_keras.io import atomic_path

#: Up to this many classes the heat-map prints cell values and class names.
ANNOTATE_MAX_CLASSES = 30

#: ``gid`` of the vertical phase-boundary lines in :func:`plot_training_curves`.
PHASE_BOUNDARY_GID = "phase_boundary"

HISTORY_COLUMNS = ("epoch", "phase", "loss", "accuracy", "val_loss", "val_accuracy", "lr")


def _new_figure(width: float, height: float) -> Figure:
    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def save_figure(figure: Figure, path, dpi: int = 150) -> Path:
    """Write ``figure`` as a PNG at ``path`` atomically (temporary file, then rename).

    Args:
        figure: the figure.
        path: destination ``.png``; parent folders are created.
        dpi: resolution.

    Returns:
        The path written.
    """
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=dpi, format="png", facecolor="white")
    return Path(path)


def tick_step(num_classes: int, max_ticks: int = 25) -> int:
    """Smallest "round" step (1, 2, 5, 10, 20, 25, 50, ...) giving at most ``max_ticks`` ticks."""
    for magnitude in (1, 10, 100, 1000, 10000):
        for base in (1, 2, 2.5, 5):
            step = int(base * magnitude)
            if step >= 1 and math.ceil(num_classes / step) <= max_ticks:
                return step
    return max(1, num_classes // max_ticks)


def plot_confusion_matrix(
    matrix,
    class_names=None,
    path=None,
    title: str | None = None,
    annotate: bool | None = None,
    tick_every: int | None = None,
    cmap: str = "Blues",
    dpi: int = 150,
) -> Figure:
    """Heat-map of a row-normalised confusion matrix (rows = true, columns = predicted).

    Small matrices (at most :data:`ANNOTATE_MAX_CLASSES` classes) print each cell's
    value (zeros off the diagonal are left blank; a class without samples, i.e. an
    all-zero row, shows "n/a" on its diagonal) and use the class names as tick labels. Large ones (IsoGD's 249 classes)
    print no cell text and put thin ticks every ``tick_every`` classes (a round number
    chosen for about 25 ticks), labelled with the 0-based class index. Both have a
    colour bar on ``[0, 1]``.

    Args:
        matrix: ``(C, C)`` normalised confusion matrix, values in ``[0, 1]``.
        class_names: optional ``C`` names (used as tick labels when annotated).
        path: optional PNG destination.
        title: figure title.
        annotate: force cell text on or off (default: by size).
        tick_every: tick spacing for large matrices (default: automatic).
        cmap: matplotlib colour map name.
        dpi: resolution of the PNG.

    Returns:
        The :class:`~matplotlib.figure.Figure` (one heat-map axes plus a colour bar).

    Example:
        >>> figure = plot_confusion_matrix(np.eye(10), class_names=list("ABCDEFGHIJ"))
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1] or matrix.shape[0] < 1:
        raise ValueError(
            f"`matrix` must be a square (C, C) confusion matrix. Received: array of shape {matrix.shape}"
        )
    num_classes = matrix.shape[0]
    if class_names is not None and len(class_names) != num_classes:
        raise ValueError(f"`class_names` must have {num_classes} entries. Received: {len(class_names)} names")
    annotate = num_classes <= ANNOTATE_MAX_CLASSES if annotate is None else bool(annotate)
    if annotate:
        side = min(14.0, max(5.5, 0.55 * num_classes + 2.5))
    else:
        side = min(14.0, max(7.0, 0.04 * num_classes + 1.0))
    figure = _new_figure(side + 1.4, side)
    axes = figure.add_subplot(1, 1, 1)
    # Small confusions (a few % of a class) vanish on a linear scale with hundreds of
    # classes: large matrices use a square-root colour scale (the bar shows true values).
    norm = Normalize(vmin=0.0, vmax=1.0) if annotate else PowerNorm(gamma=0.5, vmin=0.0, vmax=1.0)
    image = axes.imshow(matrix, cmap=cmap, norm=norm, interpolation="nearest", aspect="equal")
    colour_axes = axes.inset_axes([1.03, 0.0, 0.035, 1.0])
    colour_bar = figure.colorbar(image, cax=colour_axes)
    scale = "" if annotate else ", square-root colour scale"
    colour_bar.set_label(f"fraction of the true class (row-normalised{scale})")
    axes.set_xlabel("predicted class")
    axes.set_ylabel("true class")
    if title:
        axes.set_title(title)
    if annotate:
        names = [str(name) for name in class_names] if class_names is not None else [str(i) for i in range(num_classes)]
        positions = np.arange(num_classes)
        axes.set_xticks(positions, labels=names, rotation=45, ha="right", rotation_mode="anchor")
        axes.set_yticks(positions, labels=names)
        font_size = max(6.0, min(10.0, 110.0 / num_classes))
        empty_rows = matrix.sum(axis=1) == 0
        for row in range(num_classes):
            if empty_rows[row]:  # no video of this class: no recall to show
                axes.text(row, row, "n/a", ha="center", va="center", fontsize=font_size, color="0.5")
                continue
            for column in range(num_classes):
                value = matrix[row, column]
                if value == 0 and row != column:
                    continue
                colour = "white" if value > 0.5 else "black"
                axes.text(column, row, f"{value:.2f}", ha="center", va="center", fontsize=font_size, color=colour)
        axes.set_xticks(positions[:-1] + 0.5, minor=True)
        axes.set_yticks(positions[:-1] + 0.5, minor=True)
        axes.grid(which="minor", color="0.85", linewidth=0.5)
        axes.tick_params(which="minor", length=0)
    else:
        step = int(tick_every) if tick_every else tick_step(num_classes)
        ticks = np.arange(0, num_classes, step)
        axes.set_xticks(ticks, labels=[str(t) for t in ticks], rotation=90)
        axes.set_yticks(ticks, labels=[str(t) for t in ticks])
        axes.tick_params(width=0.5, length=3, labelsize=7)
        axes.set_xlabel(f"predicted class (0-based index, ticks every {step})")
        axes.set_ylabel(f"true class (0-based index, ticks every {step})")
        for spine in axes.spines.values():
            spine.set_linewidth(0.5)
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure


def _parse_float(text) -> float:
    if text is None:
        return math.nan
    text = str(text).strip()
    if not text or text.lower() in ("nan", "none", "null"):
        return math.nan
    return float(text)


def read_history(path) -> dict:
    """Read a run's ``history.csv`` (``epoch,phase,loss,accuracy,val_loss,val_accuracy,lr``).

    Rows are sorted by epoch; when an epoch appears more than once (a resumed run that
    repeated it) the last row wins. Empty cells become NaN.

    Args:
        path: the CSV file.

    Returns:
        Dict of column -> array: ``epoch`` int64, ``phase`` str, the others float64.
    """
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as stream:
        reader = csv.DictReader(stream)
        missing = [column for column in ("epoch", "phase") if column not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(
                f"{path}: history must have columns {','.join(HISTORY_COLUMNS)}. Received: {reader.fieldnames}"
            )
        rows = {}
        for line_number, row in enumerate(reader, start=2):
            try:
                epoch = int(float(row["epoch"]))
                values = {name: _parse_float(row.get(name)) for name in HISTORY_COLUMNS[2:]}
            except (TypeError, ValueError):
                raise ValueError(f"{path}, line {line_number}: expected numbers. Received: {row}") from None
            rows[epoch] = (str(row["phase"] or ""), values)
    epochs = np.array(sorted(rows), dtype=np.int64)
    history = {"epoch": epochs, "phase": np.array([rows[e][0] for e in epochs], dtype=str)}
    for name in HISTORY_COLUMNS[2:]:
        history[name] = np.array([rows[e][1][name] for e in epochs], dtype=np.float64)
    return history


def phase_segments(epochs, phases) -> list[tuple[str, float, float]]:
    """Contiguous runs of equal phase: ``[(name, first_epoch, last_epoch), ...]``."""
    epochs = np.asarray(epochs)
    phases = np.asarray(phases, dtype=str)
    if epochs.size == 0:
        return []
    starts = np.concatenate([[0], np.nonzero(phases[1:] != phases[:-1])[0] + 1])
    ends = np.concatenate([starts[1:] - 1, [epochs.size - 1]])
    return [(str(phases[s]), float(epochs[s]), float(epochs[e])) for s, e in zip(starts, ends)]


def phase_boundaries(epochs, phases) -> np.ndarray:
    """x positions of the phase boundaries: midway between the last epoch of a phase
    and the first epoch of the next (``e - 0.5`` for consecutive epochs)."""
    segments = phase_segments(epochs, phases)
    return np.array([(previous[2] + current[1]) / 2.0 for previous, current in zip(segments[:-1], segments[1:])])


def plot_training_curves(history, path=None, title: str | None = None, dpi: int = 150) -> Figure:
    """Loss and accuracy (train and validation) per epoch, with the training phases.

    Two stacked axes share the epoch axis: loss on top, accuracy below; solid lines
    are training, dashed lines validation. A grey dashed vertical line marks each phase
    boundary (see :func:`phase_boundaries`; the lines carry ``gid`` =
    :data:`PHASE_BOUNDARY_GID`) and each phase's name is written at the top of its span.

    Args:
        history: path to ``history.csv`` or the dict returned by :func:`read_history`.
        path: optional PNG destination.
        title: figure title.
        dpi: resolution of the PNG.

    Returns:
        The :class:`~matplotlib.figure.Figure`; ``figure.axes[0]`` is loss,
        ``figure.axes[1]`` accuracy.
    """
    if not isinstance(history, dict):
        history = read_history(history)
    epochs = np.asarray(history["epoch"])
    if epochs.size == 0:
        raise ValueError("history must have at least one epoch. Received: an empty history")
    phases = np.asarray(history.get("phase", [""] * epochs.size), dtype=str)
    figure = _new_figure(9.0, 6.5)
    loss_axes = figure.add_subplot(2, 1, 1)
    accuracy_axes = figure.add_subplot(2, 1, 2, sharex=loss_axes)
    marker = "o" if epochs.size <= 30 else None
    panels = ((loss_axes, "loss", "loss"), (accuracy_axes, "accuracy", "accuracy"))
    for axes, key, label in panels:
        for column, style, name in ((key, "-", "train"), (f"val_{key}", "--", "validation")):
            values = np.asarray(history.get(column, np.full(epochs.size, np.nan)), dtype=np.float64)
            if np.any(np.isfinite(values)):
                axes.plot(epochs, values, style, marker=marker, markersize=3, linewidth=1.4, label=f"{name} {label}")
        axes.set_ylabel(label)
        axes.grid(True, color="0.9", linewidth=0.6)
        if axes.lines:
            axes.legend(loc="best", fontsize=8, framealpha=0.9)
    accuracy_axes.set_xlabel("epoch")
    segments = phase_segments(epochs, phases)
    boundaries = phase_boundaries(epochs, phases)
    for axes in (loss_axes, accuracy_axes):
        for x in boundaries:
            axes.axvline(x, color="0.45", linestyle="--", linewidth=1.0, gid=PHASE_BOUNDARY_GID)
    if len(segments) > 1 or (segments and segments[0][0]):
        transform = blended_transform_factory(loss_axes.transData, loss_axes.transAxes)
        for name, first, last in segments:
            loss_axes.text(
                (first + last) / 2.0, 1.01, name, transform=transform, ha="center", va="bottom",
                fontsize=9, color="0.25", gid="phase_name",
            )
    span = float(epochs[-1] - epochs[0])
    margin = max(0.5, 0.02 * span)
    loss_axes.set_xlim(epochs[0] - margin, epochs[-1] + margin)
    if title:
        figure.suptitle(title)
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure
