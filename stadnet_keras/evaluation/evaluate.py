"""Evaluate a trained run directory: predictions, metrics, tables and figures.

:func:`evaluate_run` loads the run's head model, predicts the dynamic gesture of every
video of one split of an embeddings HDF5 file, and writes into ``OUT``:

- ``metrics.json``: scalar metrics, top-1 per split, timings, devices, provenance;
- ``per_class.csv``: support, accuracy and most confused class of every class;
- ``classification_report.json``: precision, recall, F1 and support per class
  (scikit-learn's ``classification_report``);
- ``confusion.csv`` (row-normalised) and ``confusion_counts.csv``; ``confusion.png``;
- ``predictions.csv``: one row per video (label, prediction, probabilities, top 5);
- ``training_curves.png`` from ``RUN/history.csv`` (when the run has one);
- ``results.md``: the paper's Table 1 / Table 2 with this run's row (:mod:`.tables`).

The run directory is read through :class:`~stadnet_keras.training.run_directory.RunDirectory`
and the embeddings file through :class:`~stadnet_keras.data.hdf5.SampleFile`, one batch
at a time, so memory does not grow with the number of videos. Which paper table applies,
whether the data are synthetic and how they were split are the file's provenance
attributes (``dataset``, ``synthetic``, ``split_scheme``), written by ``stadnet
prepare`` and carried over by ``stadnet embed``; ``metrics.json`` repeats them under
``provenance``.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from stadnet_keras import figures, metrics as metrics_lib
from stadnet_keras.data.hdf5 import SampleFile
from stadnet_keras.evaluation import tables, timing as timing_lib
from stadnet_keras.io import atomic_write_text
from stadnet_keras.training.run_directory import RunDirectory

#: Output name of the dynamic gesture probabilities.
DYNAMIC_OUTPUT = "dynamic_gesture"
#: Splits shown in the Valid / Test columns of the results tables.
TABLE_SPLITS = ("valid", "test")


# ----------------------------------------------------------------------------- inputs


def embeddings_files(run: RunDirectory, embeddings=None) -> list[Path]:
    """The embeddings file(s) to evaluate: ``embeddings`` (a path or a list), else the
    files the run was trained on (:meth:`RunDirectory.embeddings`).

    Raises:
        ValueError: an empty list or a file that does not exist.
    """
    if embeddings is None:
        return run.embeddings()
    values = list(embeddings) if isinstance(embeddings, (list, tuple)) else [embeddings]
    if not values:
        raise ValueError("no embeddings file given. Received: an empty list")
    paths = [Path(value).expanduser() for value in values]
    for path in paths:
        if not path.is_file():
            raise ValueError(f"{path}: embeddings file not found. Received: --embeddings {path}")
    return [path.resolve() for path in paths]


def embeddings_provenance(paths) -> dict:
    """The provenance attributes of the embeddings file(s) (``dataset``, ``synthetic``,
    ``split_scheme``, ``crop_size``, ``layout``, ``version``, ``detector``,
    ``source_features``; see :mod:`stadnet_keras.data.hdf5`).

    Raises:
        ValueError: a file without provenance (an older format: re-run ``stadnet embed``),
            or pooled files that disagree on ``dataset``, ``synthetic`` or ``split_scheme``.
    """
    found = []
    for path in paths:
        with SampleFile(path, kind="embeddings") as data:
            found.append(data.provenance())
    for path, other in zip(paths[1:], found[1:]):
        for key in ("dataset", "synthetic", "split_scheme"):
            if other[key] != found[0][key]:
                raise ValueError(
                    f"{path}: {key}={other[key]!r} differs from {paths[0]}'s {found[0][key]!r}; evaluate files of "
                    f"one data set together. Received: {key}={other[key]!r}"
                )
    return found[0]


def model_input_names(model) -> list[str]:
    """Names of a Keras model's inputs (the keys its ``predict`` dict needs)."""
    return [str(tensor.name).split(":")[0] for tensor in model.inputs]


def _select_output(result, model):
    if isinstance(result, dict):
        if DYNAMIC_OUTPUT in result:
            return result[DYNAMIC_OUTPUT]
        if len(result) == 1:
            return next(iter(result.values()))
        raise ValueError(f"model has no '{DYNAMIC_OUTPUT}' output. Received: outputs {sorted(result)}")
    if isinstance(result, (list, tuple)):
        names = list(getattr(model, "output_names", []) or [])
        if DYNAMIC_OUTPUT in names:
            return result[names.index(DYNAMIC_OUTPUT)]
        if len(result) == 1:
            return result[0]
        raise ValueError(f"model has no '{DYNAMIC_OUTPUT}' output. Received: outputs {names}")
    return result


def predict_split(model, embeddings, split: str = "test", batch_size: int = 64) -> dict:
    """Predict every video of ``split`` of one or more embeddings files, batch by batch.

    Args:
        model: Keras head model (inputs named like the files' datasets).
        embeddings: path of an embeddings HDF5, or a list of them (pooled in order).
        split: ``"train"``, ``"valid"``, ``"test"`` or ``"all"``.
        batch_size: videos per ``predict_on_batch`` call.

    Returns:
        Dict with ``files`` (path per video), ``indices`` (row in its file),
        ``probabilities`` ``(N, C)`` float64, ``labels`` ``(N,)`` int64 (-1 = unknown),
        ``videos`` ``(N,)`` str and ``splits`` (the split names the files hold).
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
        raise ValueError(f"`batch_size` must be a positive integer. Received: batch_size={batch_size!r}")
    paths = list(embeddings) if isinstance(embeddings, (list, tuple)) else [embeddings]
    names = model_input_names(model)
    outputs, all_indices, all_labels, all_videos, all_files, available = [], [], [], [], [], set()
    for path in paths:
        with SampleFile(path, kind="embeddings") as data:
            indices = data.indices(None if split == "all" else split)
            available |= set(data.splits.tolist())
            if indices.size == 0:
                continue
            all_indices.append(indices)
            all_labels.append(data.labels[indices].astype(np.int64))
            all_videos.append(data.videos[indices])
            all_files.append(np.full(indices.size, str(path)))
            for start in range(0, indices.size, batch_size):
                batch = model_inputs(data, names, indices[start : start + batch_size])
                prediction = model.predict_on_batch(timing_lib.model_input(batch, model))
                outputs.append(np.asarray(_select_output(prediction, model), dtype=np.float64))
    if not outputs:
        where = paths[0] if len(paths) == 1 else f"{len(paths)} embeddings files"
        raise ValueError(f"{where}: no videos in split {split!r} (evaluate another with --split, or prepare the data "
                         f"with held-out splits: `stadnet prepare --folder` draws them, see --split-by / --holdout). "
                         f"Received: splits {sorted(available)}")
    probabilities = np.concatenate(outputs, axis=0)
    count = sum(indices.size for indices in all_indices)
    if probabilities.ndim != 2 or probabilities.shape[0] != count:
        raise ValueError(f"model output must be (videos, classes) = ({count}, C). Received: shape {probabilities.shape}")
    return {
        "files": np.concatenate(all_files),
        "indices": np.concatenate(all_indices),
        "probabilities": probabilities,
        "labels": np.concatenate(all_labels),
        "videos": np.concatenate(all_videos),
        "splits": sorted(available),
    }


def model_inputs(data: SampleFile, names, indices) -> dict:
    """The model inputs ``names`` of rows ``indices`` of an open file (floats as float32)."""
    batch = data.read_rows(indices, names)
    return {name: values.astype(np.float32) if np.issubdtype(values.dtype, np.floating) else values
            for name, values in batch.items()}


# ----------------------------------------------------------------------------- writers


def _csv_text(header, rows) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def _number(value, digits=6) -> str:
    return "" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def per_class_csv(rows: list[dict]) -> str:
    """CSV text of :func:`~stadnet_keras.metrics.per_class_table` rows."""
    header = (
        "class", "name", "support", "correct", "accuracy",
        "most_confused", "most_confused_name", "most_confused_count", "most_confused_fraction",
    )
    body = [
        (
            row["class"], row["name"], row["support"], row["correct"], _number(row["accuracy"]),
            row["most_confused"], row["most_confused_name"], row["most_confused_count"],
            _number(row["most_confused_fraction"]),
        )
        for row in rows
    ]
    return _csv_text(header, body)


def predictions_csv(videos, labels, probabilities, class_names) -> str:
    """One row per video: label, prediction, their probabilities and the top 5."""
    predictions = np.argmax(probabilities, axis=1)
    top5 = np.argsort(-probabilities, axis=1, kind="stable")[:, :5]
    rows = []
    for index in range(labels.shape[0]):
        label = int(labels[index])
        rows.append(
            (
                videos[index], label, class_names[label] if label >= 0 else "", int(predictions[index]),
                class_names[predictions[index]], _number(probabilities[index, label]) if label >= 0 else "",
                _number(probabilities[index, predictions[index]]), " ".join(str(c) for c in top5[index]),
            )
        )
    header = ("video", "label", "label_name", "predicted", "predicted_name", "p_label", "p_predicted", "top5")
    return _csv_text(header, rows)


# ----------------------------------------------------------------------------- evaluation


def evaluate_run(
    run_dir,
    embeddings=None,
    split: str = "test",
    out=None,
    *,
    dataset: str | None = None,
    batch_size: int = 64,
    threshold: float = metrics_lib.PAPER_THRESHOLD,
    timing_repeats: int = 20,
    timing_warmup: int = 3,
    timing_modes=("predict", "predict_on_batch", "fast"),
    end_to_end=None,
    end_to_end_videos=None,
    synthetic: bool | None = None,
) -> dict:
    """Evaluate a run directory on one split of its embeddings file and write the report.

    Args:
        run_dir: the training run directory, read through
            :class:`~stadnet_keras.training.run_directory.RunDirectory` (its head in the
            order ``head.keras``, ``checkpoints/best.keras``, ``checkpoints/last.keras``;
            ``class_names.json``; ``data.json``; ``history.csv``).
        embeddings: embeddings HDF5 (or a list) to use instead of those in ``data.json``.
        split: split to evaluate (``"test"``, ``"valid"``, ``"train"`` or ``"all"``).
        out: output folder (default ``RUN/evaluation/<split>``).
        dataset: ``"chalearn"``, ``"praxis"`` or ``"custom"`` (which paper table);
            default: the embeddings file's ``dataset`` provenance attribute.
        batch_size: videos per prediction batch.
        threshold: threshold of the thresholded exact-match score (0.65 in the paper).
        timing_repeats: timed batch-1 head calls (0 = no timing).
        timing_warmup: untimed calls before them.
        timing_modes: ways of calling the head that are timed (see
            :func:`~stadnet_keras.evaluation.timing.time_head_per_video`): ``predict``
            is the authors' way, ``predict_on_batch`` the model without Keras 3's
            per-call ``predict`` overhead, ``fast`` the head's hoisted maths
            (:class:`~stadnet_keras.models.fast_head.FastHead`).
        end_to_end: optional callable ``video -> prediction`` timed on
            ``end_to_end_videos`` (the whole pipeline, e.g. from ``inference``).
        end_to_end_videos: videos given to ``end_to_end``.
        synthetic: mark the results as coming from synthetic data (default: the
            embeddings file's ``synthetic`` provenance attribute).

    Returns:
        The content written to ``metrics.json``.

    Example:
        >>> result = evaluate_run("runs/chalearn", split="test")  # doctest: +SKIP
        >>> result["top1_accuracy"]  # doctest: +SKIP
    """
    if dataset is not None and dataset not in tables.DATASETS:
        raise ValueError(f"`dataset` must be one of {', '.join(tables.DATASETS)}. Received: dataset={dataset!r}")
    run = RunDirectory(run_dir)
    run_dir = run.path
    model_path = run.model_path()
    embeddings_paths = embeddings_files(run, embeddings)
    origin = embeddings_provenance(embeddings_paths)
    out = Path(out) if out is not None else run.evaluation_dir(split)
    model = run.load_head()

    result = predict_split(model, embeddings_paths, split, batch_size)
    probabilities, labels, videos = result["probabilities"], result["labels"], result["videos"]
    num_classes = probabilities.shape[1]
    available_splits = set(result["splits"])
    embeddings_path = embeddings_paths[0] if len(embeddings_paths) == 1 else f"{len(embeddings_paths)} embeddings files"
    class_names = run.class_names(num_classes)
    if labels.size and labels.max() >= num_classes:
        raise ValueError(
            f"{embeddings_path}: labels go up to {int(labels.max())} but the model has {num_classes} classes "
            f"(evaluate the embeddings the run was trained on, --embeddings, or train a run on these classes). "
            f"Received: labels in [{int(labels.min())}, {int(labels.max())}]"
        )
    labelled = labels >= 0
    if not np.any(labelled):
        raise ValueError(f"{embeddings_path}: split {split!r} has no labelled videos. Received: all labels are -1")
    summary = metrics_lib.classification_metrics(probabilities[labelled], labels[labelled], threshold)
    predictions = np.argmax(probabilities[labelled], axis=1)
    counts = metrics_lib.confusion_counts(labels[labelled], predictions, num_classes)
    normalised = metrics_lib.normalize_confusion(counts)
    per_class = metrics_lib.per_class_table(labels[labelled], predictions, num_classes, class_names)

    top1_by_split = {}
    for table_split in TABLE_SPLITS:
        if table_split == split:
            top1_by_split[split] = summary["top1_accuracy"]
        elif table_split in available_splits:
            other = predict_split(model, embeddings_paths, table_split, batch_size)
            keep = other["labels"] >= 0
            if np.any(keep):
                top1_by_split[table_split] = metrics_lib.top1_accuracy(other["probabilities"][keep], other["labels"][keep])
    if split not in top1_by_split:
        top1_by_split[split] = summary["top1_accuracy"]

    timings = []
    if timing_repeats:
        first_file = result["files"][0]
        rows = result["indices"][result["files"] == first_file][:16]
        with SampleFile(first_file) as data:
            sample_inputs = model_inputs(data, model_input_names(model), rows)
        for mode in timing_modes:
            timings.append(
                timing_lib.time_head_per_video(model, sample_inputs, repeats=timing_repeats, warmup=timing_warmup, mode=mode)
            )
    if end_to_end is not None:
        if not end_to_end_videos:
            raise ValueError("`end_to_end` needs `end_to_end_videos`. Received: no videos")
        timings.append(timing_lib.time_end_to_end(end_to_end, end_to_end_videos))

    kind = origin["dataset"] if dataset is None else dataset
    synthetic = origin["synthetic"] if synthetic is None else bool(synthetic)
    split_scheme = origin["split_scheme"]

    out.mkdir(parents=True, exist_ok=True)
    written = []

    def write_text(name, text):
        atomic_write_text(out / name, text)
        written.append(name)

    write_text("per_class.csv", per_class_csv(per_class))
    report = metrics_lib.classification_report(labels[labelled], predictions, num_classes, class_names)
    write_text("classification_report.json", json.dumps(report, indent=2) + "\n")
    write_text("confusion.csv", metrics_lib.confusion_csv(normalised, class_names, digits=6))
    write_text("confusion_counts.csv", metrics_lib.confusion_csv(counts, class_names))
    write_text("predictions.csv", predictions_csv(videos, labels, probabilities, class_names))
    figures.plot_confusion_matrix(
        normalised, class_names=class_names, path=out / "confusion.png",
        title=f"Normalised confusion matrix, {split} split ({labelled.sum()} videos, {num_classes} classes)",
    )
    written.append("confusion.png")
    history_path = run.file(RunDirectory.HISTORY)
    history_rows = 0
    if history_path.is_file():
        history = figures.read_history(history_path)
        history_rows = int(history["epoch"].size)
        if history_rows:
            figures.plot_training_curves(history, path=out / "training_curves.png", title=f"Training curves: {run_dir.name}")
            written.append("training_curves.png")

    device = timing_lib.device_description()
    notes = [f"model: `{model_path}`"] + [f"embeddings: `{path}`" for path in embeddings_paths]
    notes.append(f"evaluated on: {device}")
    if not history_rows:
        notes.append("no training history (`history.csv`) in the run directory: no training-curve figure")
    if summary["num_classes_present"] < num_classes:
        notes.append(
            f"{num_classes - summary['num_classes_present']} of {num_classes} classes have no video in the "
            f"`{split}` split; mean class accuracy averages over the {summary['num_classes_present']} present"
        )
    report = {
        **summary,
        "split": split,
        "num_unlabelled": int((~labelled).sum()),
        "top1_by_split": top1_by_split,
        "dataset": kind,
        "split_scheme": split_scheme,
        "synthetic": synthetic,
        "provenance": origin,
        "run_dir": str(run_dir),
        "model": str(model_path),
        "embeddings": [str(path) for path in embeddings_paths],
        "device": device,
        "timings": [t.to_dict() for t in timings],
        "output_dir": str(out),
    }
    tables.write_results(
        out / "results.md", report, dataset=kind, split_scheme=split_scheme, synthetic=synthetic,
        top1_by_split=top1_by_split, timings=timings, title=f"StaDNet evaluation: {run_dir.name}", notes=notes,
    )
    written.append("results.md")
    report["files"] = sorted(written + ["metrics.json"])
    atomic_write_text(out / "metrics.json", json.dumps(report, indent=2, sort_keys=True) + "\n")
    return report
