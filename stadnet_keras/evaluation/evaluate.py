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

The embeddings file is read with h5py one batch at a time, so memory does not grow
with the number of videos.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from stadnet_keras import figures, metrics as metrics_lib
from stadnet_keras.evaluation import tables, timing as timing_lib
from stadnet_keras.io import atomic_write_text

#: Model files tried in order inside a run directory.
MODEL_CANDIDATES = ("head.keras", "checkpoints/best.keras", "checkpoints/last.keras")
#: data.json keys that may name the embeddings file.
EMBEDDINGS_KEYS = ("embeddings", "embeddings_path", "embeddings_file")
#: Output name of the dynamic gesture probabilities.
DYNAMIC_OUTPUT = "dynamic_gesture"
#: Splits shown in the Valid / Test columns of the results tables.
TABLE_SPLITS = ("valid", "test")


# ----------------------------------------------------------------------------- run directory


def find_model(run_dir) -> Path:
    """``RUN/head.keras``, else ``RUN/checkpoints/best.keras``, else ``last.keras``."""
    run_dir = Path(run_dir)
    for candidate in MODEL_CANDIDATES:
        if (run_dir / candidate).is_file():
            return run_dir / candidate
    raise FileNotFoundError(
        f"{run_dir}: no trained model found; expected one of {', '.join(MODEL_CANDIDATES)}. "
        f"Received: {sorted(p.name for p in run_dir.iterdir()) if run_dir.is_dir() else 'no such directory'}"
    )


def load_head(path):
    """Load a saved head (or full) model with ``safe_mode=True``, without compiling it.

    The model modules are imported first when present, so their registered custom
    layers (e.g. ``pose_normalization``) deserialise.
    """
    import importlib

    import keras

    for module in ("stadnet_keras.models.stadnet", "stadnet_keras.models.static_detector"):
        try:
            importlib.import_module(module)
        except ImportError:
            pass
    return keras.saving.load_model(str(path), compile=False, safe_mode=True)


def read_json(path, default=None):
    """Parse a JSON file; ``default`` when it does not exist."""
    path = Path(path)
    if not path.is_file():
        return default
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not valid JSON ({error}). Received: {path.read_text(encoding='utf-8')[:80]!r}") from None


def _resolve_path(value, run_dir: Path) -> Path:
    path = Path(str(value)).expanduser()
    if path.is_absolute():
        return path
    for base in (run_dir, Path.cwd()):
        if (base / path).exists():
            return base / path
    return run_dir / path


def resolve_embeddings(run_dir, embeddings=None, split: str = "test") -> list[Path]:
    """The embeddings HDF5 file(s) to evaluate.

    ``embeddings`` if given (a path or a list of paths), else the file(s) named in
    ``RUN/data.json`` under ``embeddings`` (also ``embeddings_path`` /
    ``embeddings_file``): a path, a list of paths (samples of all files are pooled, as
    in training), ``{"path": ...}`` or a per-split mapping. Relative paths are taken from
    the run directory, then the working directory.

    Returns:
        List of existing paths (at least one).
    """
    run_dir = Path(run_dir)
    if embeddings is not None:
        values = list(embeddings) if isinstance(embeddings, (list, tuple)) else [embeddings]
        paths = [Path(value).expanduser() for value in values]
    else:
        data = read_json(run_dir / "data.json", default={}) or {}
        value = next((data[key] for key in EMBEDDINGS_KEYS if data.get(key)), None)
        if isinstance(value, dict):
            value = value.get(split) or value.get("path") or value.get("all")
        if not value:
            raise ValueError(
                f"{run_dir / 'data.json'}: no embeddings file named (keys {', '.join(EMBEDDINGS_KEYS)}); "
                f"pass --embeddings. Received: keys {sorted(data)}"
            )
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        paths = [_resolve_path(item, run_dir) for item in values]
    if not paths:
        raise ValueError("no embeddings file given. Received: an empty list")
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(f"embeddings file not found: {path}")
    return [path.resolve() for path in paths]


def _find_key(tree, keys, kinds=(str,)):
    """First value of any of ``keys`` in nested dicts (depth first) whose type is one of
    ``kinds`` (non-empty for strings), else None."""
    if isinstance(tree, dict):
        for key in keys:
            value = tree.get(key)
            if isinstance(value, kinds) and value != "":
                return value
        for value in tree.values():
            found = _find_key(value, keys, kinds)
            if found is not None:
                return found
    return None


def _read_config(run_dir: Path) -> dict:
    path = run_dir / "config.yaml"
    if not path.is_file():
        return {}
    import yaml

    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: not valid YAML ({error}). Received: unreadable config") from None
    return loaded if isinstance(loaded, dict) else {}


def _file_config(attributes) -> dict:
    text = attributes.get("config")
    if isinstance(text, bytes):
        text = text.decode("utf-8")
    try:
        loaded = json.loads(text) if text else {}
    except (TypeError, json.JSONDecodeError):
        return {}
    return loaded if isinstance(loaded, dict) else {}


def _kind_of(name) -> str | None:
    text = str(name).lower()
    if "praxis" in text:
        return "praxis"
    if "isogd" in text or "chalearn" in text:
        return "chalearn"
    return None


def _describe_dataset(dataset, sources) -> tuple[str, bool, str | None]:
    """(dataset kind, synthetic?, split scheme) from the argument and the run's files.

    ``sources`` holds ``data`` (``RUN/data.json``), ``config`` (``RUN/config.yaml``) and
    ``file`` (the embeddings file's ``config`` attribute, whose ``source`` entry is the
    data-source description written by ``stadnet prepare``: ``kind``, ``root``, ``split``).

    - kind: ``dataset`` if given; else ``source.kind`` (``isogd`` -> chalearn), the run
      config's ``name`` (``chalearn`` / ``praxis``), a ``dataset`` entry; else custom.
    - synthetic: a boolean ``synthetic`` entry anywhere; else the source root holds the
      ``synth.json`` that ``stadnet synth`` writes; else "synth" in the names seen.
    - split scheme: a ``split_scheme`` entry; else ``source.split`` (``paper`` / ``official``).
    """
    file_config = sources.get("file") or {}
    source = file_config.get("source") if isinstance(file_config.get("source"), dict) else {}
    config = sources.get("config") or {}
    names = [
        source.get("kind"),
        config.get("name") if isinstance(config.get("name"), str) else None,
        _find_key(sources, ("dataset", "dataset_name")),
    ]
    section = _find_key(config, ("dataset",), kinds=(dict,))
    if section:
        names.append(_find_key(section, ("name", "kind", "type")))
    names = [str(name) for name in names if name]
    if dataset is not None:
        kind = dataset
    else:
        kind = next((found for found in map(_kind_of, names) if found), "custom")
    flag = _find_key(sources, ("synthetic",), kinds=(bool, np.bool_))
    if flag is not None:
        synthetic = bool(flag)
    else:
        root = source.get("root")
        if not root and source.get("path"):  # a manifest: its folder holds synth.json
            root = Path(str(source["path"])).parent
        synthetic = bool(root) and (Path(str(root)) / "synth.json").is_file()
        synthetic = synthetic or any("synth" in name.lower() for name in names)
    scheme = _find_key(sources, ("split_scheme",))
    if scheme is None and isinstance(source.get("split"), str):
        scheme = source["split"]
    return kind, synthetic, (str(scheme) if scheme is not None else None)


# ----------------------------------------------------------------------------- HDF5 reading


def _read_strings(dataset) -> np.ndarray:
    if dataset.dtype.kind in ("S", "O") or dataset.dtype.kind == "U":
        try:
            return np.array(dataset.asstr()[...], dtype=str)
        except (TypeError, AttributeError):
            pass
    values = dataset[...]
    return np.array([v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in values], dtype=str)


def split_indices(handle, split: str) -> np.ndarray:
    """Sorted row indices of ``split`` in an open HDF5 file (``"all"``: every row)."""
    if "label" not in handle:
        raise ValueError(f"{handle.filename}: no 'label' dataset. Received: datasets {sorted(handle.keys())}")
    count = handle["label"].shape[0]
    if split == "all":
        return np.arange(count)
    if "split" not in handle:
        raise ValueError(
            f"{handle.filename}: no 'split' dataset to select split {split!r}; use split='all'. "
            f"Received: datasets {sorted(handle.keys())}"
        )
    splits = _read_strings(handle["split"])
    return np.nonzero(splits == split)[0]


def _read_rows(dataset, indices: np.ndarray) -> np.ndarray:
    start, stop = int(indices[0]), int(indices[-1]) + 1
    if stop - start == indices.size:
        return dataset[start:stop]
    if stop - start <= 4 * indices.size:
        return dataset[start:stop][indices - start]
    return dataset[indices.tolist()]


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


def read_inputs(handle, names, indices) -> dict:
    """Model inputs for ``indices`` (float datasets as float32)."""
    batch = {}
    for name in names:
        if name not in handle:
            raise ValueError(
                f"{handle.filename}: no dataset {name!r} for the model input of that name. "
                f"Received: datasets {sorted(handle.keys())}"
            )
        values = _read_rows(handle[name], indices)
        batch[name] = values.astype(np.float32) if np.issubdtype(values.dtype, np.floating) else values
    return batch


def predict_split(model, embeddings, split: str = "test", batch_size: int = 64) -> dict:
    """Predict every video of ``split`` of one or more embeddings files, batch by batch.

    Args:
        model: Keras head model (inputs named like the files' datasets).
        embeddings: path of an embeddings HDF5, or a list of them (pooled in order).
        split: ``"train"``, ``"valid"``, ``"test"`` or ``"all"``.
        batch_size: videos per ``predict_on_batch`` call.

    Returns:
        Dict with ``files`` (path per video), ``indices`` (row in its file),
        ``probabilities`` ``(N, C)`` float64, ``labels`` ``(N,)`` int64 (-1 = unknown)
        and ``videos`` ``(N,)`` str.
    """
    import h5py

    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
        raise ValueError(f"`batch_size` must be a positive integer. Received: batch_size={batch_size!r}")
    paths = list(embeddings) if isinstance(embeddings, (list, tuple)) else [embeddings]
    names = model_input_names(model)
    outputs, all_indices, all_labels, all_videos, all_files, available = [], [], [], [], [], set()
    for path in paths:
        with h5py.File(path, "r") as handle:
            indices = split_indices(handle, split)
            if "split" in handle:
                available |= set(_read_strings(handle["split"]))
            if indices.size == 0:
                continue
            all_indices.append(indices)
            all_labels.append(handle["label"][...][indices].astype(np.int64))
            videos = _read_strings(handle["video"])[indices] if "video" in handle else np.array([str(i) for i in indices])
            all_videos.append(videos)
            all_files.append(np.full(indices.size, str(path)))
            for start in range(0, indices.size, batch_size):
                batch = read_inputs(handle, names, indices[start : start + batch_size])
                prediction = model.predict_on_batch(timing_lib.model_input(batch, model))
                outputs.append(np.asarray(_select_output(prediction, model), dtype=np.float64))
    if not outputs:
        where = paths[0] if len(paths) == 1 else f"{len(paths)} embeddings files"
        raise ValueError(f"{where}: no videos in split {split!r}. Received: splits {sorted(available)}")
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
    }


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


def _class_names(run_dir: Path, attributes, num_classes: int) -> list[str]:
    names = read_json(run_dir / "class_names.json")
    source = run_dir / "class_names.json"
    if names is None and attributes.get("class_names") is not None:
        text = attributes["class_names"]
        names = json.loads(text.decode("utf-8") if isinstance(text, bytes) else text)
        source = "the embeddings file's class_names attribute"
    if names is None:
        return [str(index) for index in range(num_classes)]
    if not isinstance(names, list) or len(names) != num_classes:
        raise ValueError(
            f"{source}: expected a list of {num_classes} class names (one per model output). "
            f"Received: {len(names) if isinstance(names, list) else type(names).__name__}"
        )
    return [str(name) for name in names]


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
    timing_modes=("predict", "predict_on_batch"),
    end_to_end=None,
    end_to_end_videos=None,
    synthetic: bool | None = None,
) -> dict:
    """Evaluate a run directory on one split of its embeddings file and write the report.

    Args:
        run_dir: the training run directory (``head.keras`` or checkpoints,
            ``class_names.json``, ``data.json``, ``history.csv``, ``config.yaml``).
        embeddings: embeddings HDF5 to use instead of the one in ``data.json``.
        split: split to evaluate (``"test"``, ``"valid"``, ``"train"`` or ``"all"``).
        out: output folder (default ``RUN/evaluation/<split>``).
        dataset: ``"chalearn"``, ``"praxis"`` or ``"custom"`` (which paper table);
            default: from the run's config / data.json, else ``"custom"``.
        batch_size: videos per prediction batch.
        threshold: threshold of the thresholded exact-match score (0.65 in the paper).
        timing_repeats: timed batch-1 head calls (0 = no timing).
        timing_warmup: untimed calls before them.
        timing_modes: ways of calling the head that are timed (see
            :func:`~stadnet_keras.evaluation.timing.time_head_per_video`): ``predict``
            is the authors' way, ``predict_on_batch`` the model without Keras 3's
            per-call ``predict`` overhead.
        end_to_end: optional callable ``video -> prediction`` timed on
            ``end_to_end_videos`` (the whole pipeline, e.g. from ``inference``).
        end_to_end_videos: videos given to ``end_to_end``.
        synthetic: mark the results as coming from synthetic data (default: from the
            run's config / data.json / the file's attributes).

    Returns:
        The content written to ``metrics.json``.

    Example:
        >>> result = evaluate_run("runs/chalearn", split="test")  # doctest: +SKIP
        >>> result["top1_accuracy"]  # doctest: +SKIP
    """
    import h5py

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run directory not found: {run_dir}")
    if dataset is not None and dataset not in tables.DATASETS:
        raise ValueError(f"`dataset` must be one of {', '.join(tables.DATASETS)}. Received: dataset={dataset!r}")
    out = Path(out) if out is not None else run_dir / "evaluation" / split
    model_path = find_model(run_dir)
    embeddings_paths = resolve_embeddings(run_dir, embeddings, split)
    model = load_head(model_path)

    result = predict_split(model, embeddings_paths, split, batch_size)
    probabilities, labels, videos = result["probabilities"], result["labels"], result["videos"]
    num_classes = probabilities.shape[1]
    available_splits = set()
    for path in embeddings_paths:
        with h5py.File(path, "r") as handle:
            if "split" in handle:
                available_splits |= set(_read_strings(handle["split"]))
    with h5py.File(embeddings_paths[0], "r") as handle:
        attributes = dict(handle.attrs)
    embeddings_path = embeddings_paths[0] if len(embeddings_paths) == 1 else f"{len(embeddings_paths)} embeddings files"
    class_names = _class_names(run_dir, attributes, num_classes)
    if labels.size and labels.max() >= num_classes:
        raise ValueError(
            f"{embeddings_path}: labels go up to {int(labels.max())} but the model has {num_classes} classes. "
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
        with h5py.File(first_file, "r") as handle:
            sample_inputs = read_inputs(handle, model_input_names(model), rows)
        for mode in timing_modes:
            timings.append(
                timing_lib.time_head_per_video(model, sample_inputs, repeats=timing_repeats, warmup=timing_warmup, mode=mode)
            )
    if end_to_end is not None:
        if not end_to_end_videos:
            raise ValueError("`end_to_end` needs `end_to_end_videos`. Received: no videos")
        timings.append(timing_lib.time_end_to_end(end_to_end, end_to_end_videos))

    sources = {"data": read_json(run_dir / "data.json", default={}) or {}, "config": _read_config(run_dir),
               "file": {**_file_config(attributes), **{k: v for k, v in attributes.items() if k in ("synthetic", "dataset")}}}
    kind, detected_synthetic, split_scheme = _describe_dataset(dataset, sources)
    synthetic = detected_synthetic if synthetic is None else bool(synthetic)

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
    history_path = run_dir / "history.csv"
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
