"""The training run directory: the one contract between `stadnet train` and its readers.

`stadnet train` writes a run directory through :class:`RunDirectory`; `stadnet
evaluate`, `stadnet predict` / `stream` (`inference.load_run`), the notebooks and the
benchmarks read it through the same class, so its file names, what each holds and the
order in which a model is looked for are stated here and nowhere else.

```
RUN/
  config.yaml              the resolved StaDNetConfig of the run
  run.json                 provenance: seed, package version, git commit, start time,
                           command, strategy, replicas, resumptions; `learning`: the
                           exported head against chance and the first epochs
  class_names.json         dynamic class names, index = 0-based label
  data.json                the data the run used: embeddings files, static_detector
                           (absolute path of the detector given to the run), layout,
                           pose statistics, sample counts, the embeddings file's
                           attributes (provenance included), the pre-training classes
  state.json               phase, epoch, best, finished (a copy of the committed
                           checkpoint's state, plus `finished` at the end of the run)
  history.csv              epoch,phase,loss,accuracy,val_loss,val_accuracy,lr
  checkpoints/epoch-NNNN/  the committed checkpoint after NNNN epochs: the commit point
                           of `--resume` (one folder, published by one rename)
      last.keras           the model after that epoch (optimizer included)
      best.keras           best monitored value of the transfer phases so far (a hard
                           link to the earlier checkpoint's file when it did not improve)
      state.json           phase, phase_index, epoch, transferred, best, best_epoch, schedule
      random.json          Python, NumPy and Keras random state (dropout seed generators)
  checkpoints/last.keras   the committed last.keras (a hard link, for readers)
  checkpoints/best.keras   the committed best.keras (a hard link, for readers)
  checkpoints/pretrain.keras  the pre-trained head before the transfer (never read back)
  head.keras               the exported head (a StaDNetHead) when the run finishes
  static_detector.keras    a copy of the detector, when the run was given one
  evaluation/<split>/      `stadnet evaluate` output (its default place)
```

**Which model is read** (:data:`MODEL_ORDER`, one order for every reader): `head.keras`
(the exported head of a finished run), else `checkpoints/best.keras` (the best
validation checkpoint of an unfinished run), else `checkpoints/last.keras` (an
unfinished run before any best checkpoint). `checkpoints/pretrain.keras` is never used:
it classifies the pre-training subset only. **Which detector**: `static_detector.keras`
in the run, else the file `data.json` names under `static_detector`. **A preset instead
of a run** (`--run PRESET`): :func:`open_run` gives a
:class:`~stadnet_keras.models.presets.Preset`, which has the same reader methods.

**Checkpoints and `--resume`.** After every epoch the trainer writes the model, the best
model, the state and the random state into a hidden temporary folder and publishes it as
`checkpoints/epoch-NNNN/` by one rename (:meth:`RunDirectory.commit_checkpoint`): a kill
at any point leaves either the previous checkpoint or the new one, complete, and the
newest complete folder wins (:meth:`RunDirectory.latest_checkpoint`). Only then are the
readers' links `checkpoints/last.keras`, `checkpoints/best.keras`, the top-level
`state.json` updated and the older folders removed; `history.csv` is written before the
commit and cut back to the committed epochs on resume. A run written before this layout
(a plain `checkpoints/last.keras` + `state.json`) still resumes from those files.
:meth:`RunDirectory.clean_temporary` removes the hidden temporary files a killed run left
(its own name patterns only).

Every file is written atomically (`stadnet_keras.io`); every missing or unreadable piece
is a one-line `ValueError` naming the run and what is missing, ending with `Received:`;
a `.keras` file that is not a Keras archive, or holds another model than expected, is
reported as such (:func:`load_keras`).
Nothing here imports Keras at module level (models are loaded on demand).

Example:
```python
from stadnet_keras.training.run_directory import RunDirectory
run = RunDirectory("runs/demo/train")
head = run.load_head()                 # head.keras, else checkpoints/best.keras, else last.keras
detector = run.load_static_detector()  # static_detector.keras, else data.json's static_detector
names = run.class_names(num_classes=head.num_classes)
```
"""

from __future__ import annotations

import csv
import io
import os
import re
import shutil
import subprocess
import time
import zipfile
from pathlib import Path

from stadnet_keras.io import (
    atomic_directory,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    leftover_temporaries,
    publish,
    read_json,
    remove_directory,
    remove_paths,
    temporary_beside,
)

#: Columns of `history.csv`.
HISTORY_COLUMNS = ("epoch", "phase", "loss", "accuracy", "val_loss", "val_accuracy", "lr")
#: The models a reader looks for, in this order (relative to the run directory).
MODEL_ORDER = ("head.keras", "checkpoints/best.keras", "checkpoints/last.keras")
#: Inputs of a StaDNet head (precomputed embeddings), by name.
HEAD_INPUTS = ("left_embedding", "right_embedding", "pose")
_CHECKPOINT_NAME = re.compile(r"^epoch-(\d{4,})$")


def _reached(step: str) -> None:
    """A named point of the checkpoint save sequence (a no-op; fault-injection tests patch it)."""


def git_commit(directory=None) -> str:
    """`git rev-parse HEAD` of the package's checkout, or `"unknown"`."""
    directory = Path(directory) if directory else Path(__file__).resolve().parent
    try:
        result = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=directory, capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = result.stdout.strip()
    return commit if result.returncode == 0 and commit else "unknown"


def read_history(path) -> list[dict]:
    """Rows of a `history.csv` as dicts (`epoch` int, metrics float, empty = None); [] when absent."""
    path = Path(path)
    if not path.exists():
        return []
    rows = []
    with path.open(newline="") as stream:
        for row in csv.DictReader(stream):
            parsed = {"epoch": int(row["epoch"]), "phase": row["phase"]}
            for key in HISTORY_COLUMNS[2:]:
                value = row.get(key, "")
                parsed[key] = float(value) if value not in ("", None) else None
            rows.append(parsed)
    return rows


def history_text(rows) -> str:
    """`history.csv` text of `rows` (dicts with the :data:`HISTORY_COLUMNS`; None = empty)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({key: ("" if row.get(key) is None else row.get(key)) for key in HISTORY_COLUMNS})
    return buffer.getvalue()


def _plain_json(value):
    """`json.dumps` fallback for the NumPy values and bytes of HDF5 attributes."""
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return str(value)


def describe_inputs(model) -> str:
    """`"left_embedding (40, 1024), pose (40, 129)"`: a model's inputs by name and shape (batch left out)."""
    return ", ".join(f"{tensor.name} {tuple(tensor.shape[1:])}" for tensor in model.inputs)


def _check_kind(model, path, what: str, kind: str | None) -> None:
    """One-line error when `model` is not the `kind` (`head`, `detector`) of model `what` needs."""
    names = [tensor.name for tensor in model.inputs]
    if kind == "head":
        from stadnet_keras.models.stadnet import StaDNetHead

        if isinstance(model, StaDNetHead) or sorted(names) == sorted(HEAD_INPUTS):
            return
        expected = ("the StaDNetHead that `stadnet train` saves (inputs left_embedding (T, D), right_embedding (T, D), "
                    "pose (T, P))")
    elif kind == "detector":
        shapes = [tuple(tensor.shape[1:]) for tensor in model.inputs]
        if len(shapes) == 1 and len(shapes[0]) == 3 and shapes[0][-1] == 3:
            return
        expected = "a static hand gesture detector (one image input (S, S, 3))"
    else:
        return
    raise ValueError(f"{path}: expected {expected} as the {what}. Received: {type(model).__name__} {model.name!r} "
                     f"with inputs {describe_inputs(model)}")


def load_keras(path, what: str = "model", kind: str | None = None, compile: bool = False):
    """Load a `.keras` file (`safe_mode=True`) with one-line errors that say what is wrong.

    Args:
        path: the `.keras` file.
        what: what the file is, for the messages (`"head"`, `"static detector"`, ...).
        kind: `"head"` (inputs `left_embedding`, `right_embedding`, `pose`) or
            `"detector"` (one `S x S x 3` image input) to check the model against; None
            checks nothing.
        compile: compile the loaded model (its saved optimizer state included).

    Returns:
        The model.

    Raises:
        ValueError: the file is missing, is not a Keras archive (truncated, random bytes),
            cannot be loaded, or holds another kind of model (its inputs are named).

    Example:
    >>> head = load_keras("RUN/head.keras", "head", kind="head")   # doctest: +SKIP
    """
    import keras  # importing it registers the package's classes (stadnet_keras.SERIALIZABLE_MODULES)

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: {what} not found. Received: {'a directory' if path.is_dir() else 'a missing file'}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: the {what} is not a Keras .keras archive (corrupt or truncated file). "
                         f"Received: {path.stat().st_size} bytes that are not a zip archive")
    try:
        model = keras.saving.load_model(os.fspath(path), compile=compile, safe_mode=True)
    except Exception as error:  # noqa: BLE001 (Keras raises many kinds for a damaged archive)
        reason = " ".join(str(error).split())[:300] or type(error).__name__
        raise ValueError(f"{path}: the {what} cannot be loaded (corrupt .keras archive, or not a model of "
                         f"stadnet-keras). Received: {type(error).__name__}: {reason}") from None
    _check_kind(model, path, what, kind)
    return model


def _load_keras(path, what: str = "model", kind: str | None = None):
    return load_keras(path, what, kind)


def open_run(path):
    """The reader of `--run PATH`: a :class:`RunDirectory`, or for a preset folder or `.zip`
    (:func:`stadnet_keras.models.presets.is_preset`) a :class:`~stadnet_keras.models.presets.Preset`.

    Both give `load_head()`, `load_static_detector()`, `class_names(num_classes)`, `layout()`,
    `depth_estimators()`, `depth_weights()`, `source()`, `model_files()`, `model_metadata()`
    and `path`, so inference and export take either.

    Example:
    >>> run = open_run("exports/head.preset")   # doctest: +SKIP
    >>> run.load_head().num_classes             # doctest: +SKIP
    4
    """
    from stadnet_keras.models.presets import Preset, is_preset

    return Preset(path) if is_preset(path) else RunDirectory(path)


def _link_or_copy(source, path) -> Path:
    """Publish `path` as a hard link to `source` (a copy where links are not supported), atomically."""
    temporary = temporary_beside(path)
    try:
        temporary.unlink()
        try:
            os.link(source, temporary)
        except OSError:
            shutil.copyfile(source, temporary)
        publish(temporary, path)
    finally:
        if temporary.exists() or temporary.is_symlink():
            temporary.unlink()
    return Path(path)


class RunDirectory:
    """A training run directory (see the module docstring for its files).

    Args:
        path: the run directory (it need not exist yet for the write side).

    Example:
    >>> run = RunDirectory("runs/demo/train")  # doctest: +SKIP
    >>> run.model_path().name                  # doctest: +SKIP
    'head.keras'
    """

    CONFIG = "config.yaml"
    RUN_INFO = "run.json"
    CLASS_NAMES = "class_names.json"
    DATA = "data.json"
    STATE = "state.json"
    HISTORY = "history.csv"
    CHECKPOINTS = "checkpoints"
    LAST = "checkpoints/last.keras"
    BEST = "checkpoints/best.keras"
    PRETRAIN = "checkpoints/pretrain.keras"
    RANDOM = "random.json"
    HEAD = "head.keras"
    STATIC_DETECTOR = "static_detector.keras"
    EVALUATION = "evaluation"

    def __init__(self, path):
        self.path = Path(path).expanduser()

    def __repr__(self) -> str:
        return f"RunDirectory({os.fspath(self.path)!r})"

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def file(self, name: str) -> Path:
        """`RUN/<name>` (one of the class's file names)."""
        return self.path / name

    @classmethod
    def find(cls, path) -> "RunDirectory":
        """The run at `path`, else at `path/train` (the layout of `make demo`, `stadnet paper`
        and the notebooks); a run counts when it holds a model of :data:`MODEL_ORDER`.

        Raises:
            ValueError: neither holds a trained model.
        """
        path = Path(path).expanduser()
        for candidate in (cls(path), cls(path / "train")):
            if candidate.has_model():
                return candidate
        raise ValueError(
            f"{path}: not a training run (no {', '.join(MODEL_ORDER)} here or in train/). Received: {cls(path)._listing()}"
        )

    # ------------------------------------------------------------------ errors
    def _listing(self) -> str:
        if not self.path.is_dir():
            return "no such directory"
        return "files " + str(sorted(item.name for item in self.path.iterdir()))

    def _check_directory(self) -> None:
        if not self.path.is_dir():
            raise ValueError(f"{self.path}: not a training run directory (written by `stadnet train`). Received: no such directory")

    def _existing(self, name: str, what: str) -> Path:
        self._check_directory()
        path = self.file(name)
        if not path.is_file():
            raise ValueError(
                f"{self.path}: no {name} ({what}, written by `stadnet train`). Received: {self._listing()}"
            )
        return path

    # ------------------------------------------------------------------ models
    def has_model(self) -> bool:
        """True when one of the files of :data:`MODEL_ORDER` exists."""
        return any(self.file(name).is_file() for name in MODEL_ORDER)

    def model_path(self) -> Path:
        """The first of `head.keras`, `checkpoints/best.keras`, `checkpoints/last.keras` that exists.

        Raises:
            ValueError: the directory holds none of them.
        """
        self._check_directory()
        for name in MODEL_ORDER:
            if self.file(name).is_file():
                return self.file(name)
        raise ValueError(
            f"{self.path}: no trained model; expected {', '.join(MODEL_ORDER)} (run `stadnet train`). "
            f"Received: {self._listing()}"
        )

    def load_head(self):
        """The run's :class:`~stadnet_keras.models.stadnet.StaDNetHead` (:meth:`model_path`),
        loaded with `safe_mode=True`, not compiled.

        Raises:
            ValueError: no model, or the file holds another kind of model.
        """
        from stadnet_keras.models.stadnet import StaDNetHead

        path = self.model_path()
        model = _load_keras(path, "head", kind="head")
        if not isinstance(model, StaDNetHead):
            raise ValueError(
                f"{path}: expected the StaDNetHead that `stadnet train` saves (a model saved by an older "
                f"stadnet-keras: train the run again). Received: {type(model).__name__} {model.name!r} "
                f"with inputs {describe_inputs(model)}"
            )
        return model

    def static_detector_path(self) -> Path:
        """`RUN/static_detector.keras`, else the detector file `data.json` names.

        Raises:
            ValueError: neither exists.
        """
        self._check_directory()
        copied = self.file(self.STATIC_DETECTOR)
        if copied.is_file():
            return copied
        recorded = self.data(required=False).get("static_detector")
        if recorded and Path(str(recorded)).expanduser().is_file():
            return Path(str(recorded)).expanduser()
        raise ValueError(
            f"{self.path}: no static detector (needed to embed hand crops): no {self.STATIC_DETECTOR}, and data.json "
            f"names {'no detector' if not recorded else repr(str(recorded)) + ', which does not exist'} "
            f"(copy the detector the embeddings came from to {copied}, or train the run again with "
            f"`stadnet train ... --set data.static_detector=PATH`). Received: {self._listing()}"
        )

    def load_static_detector(self):
        """The run's static detector (:meth:`static_detector_path`), `safe_mode=True`, not compiled."""
        return _load_keras(self.static_detector_path(), "static detector", kind="detector")

    # ------------------------------------------------------------------ metadata
    def class_names(self, num_classes: int | None = None) -> list[str]:
        """`class_names.json`: the dynamic class names, index = label.

        Args:
            num_classes: when given, the number of names expected (the head's outputs).

        Raises:
            ValueError: missing, not a list of strings, or not `num_classes` long.
        """
        path = self._existing(self.CLASS_NAMES, "the dynamic class names")
        names = read_json(path, "class_names.json")
        if not isinstance(names, list) or (num_classes is not None and len(names) != int(num_classes)):
            size = len(names) if isinstance(names, list) else type(names).__name__
            expected = f"{int(num_classes)} " if num_classes is not None else ""
            raise ValueError(f"{path}: expected a list of {expected}class names (one per model output). Received: {size}")
        return [str(name) for name in names]

    def config_path(self) -> Path:
        """`RUN/config.yaml` (the resolved config; `stadnet train --config RUN/config.yaml` repeats the run)."""
        return self._existing(self.CONFIG, "the resolved config")

    def config(self, overrides=()):
        """The run's :class:`~stadnet_keras.config.StaDNetConfig` (`config.yaml`), the one reader of it.

        Args:
            overrides: `key=value` strings applied on top (`stadnet train --resume --set ...`).
        """
        from stadnet_keras.config import load_config

        return load_config(os.fspath(self.config_path()), overrides)

    def data(self, required: bool = True) -> dict:
        """`data.json`: the data the run used (`{}` when absent and not `required`)."""
        if not required and not self.file(self.DATA).is_file():
            return {}
        document = read_json(self._existing(self.DATA, "the data the run used"), "data.json")
        if not isinstance(document, dict):
            raise ValueError(f"{self.file(self.DATA)}: expected a JSON object. Received: {type(document).__name__}")
        return document

    def _data_entry(self, key: str):
        document = self.data()
        if key not in document:
            raise ValueError(f"{self.file(self.DATA)}: no {key!r} entry (written by `stadnet train`). Received: keys {sorted(document)}")
        return document[key]

    def layout(self) -> str:
        """The 97-d layout of the run's pose vectors (`data.json`'s `layout`)."""
        return str(self._data_entry("layout"))

    def embeddings(self) -> list[Path]:
        """The embeddings files the run was trained on (`data.json`'s `embeddings`; relative
        paths are taken from the run directory).

        Raises:
            ValueError: no entry, or a file that no longer exists.
        """
        value = self._data_entry("embeddings")
        items = [value] if isinstance(value, str) else list(value or [])
        if not items or not all(isinstance(item, str) for item in items):
            raise ValueError(f"{self.file(self.DATA)}: 'embeddings' must list the embeddings files. Received: {value!r}")
        paths = [(self.path / Path(item).expanduser()).resolve() for item in items]
        missing = [os.fspath(path) for path in paths if not path.is_file()]
        if missing:
            raise ValueError(
                f"{self.file(self.DATA)}: embeddings file not found (pass --embeddings EMB.h5). Received: {missing[0]}"
            )
        return paths

    def provenance(self) -> dict:
        """`run.json`: seed, package `version`, `git_commit`, `started`, `command`, `strategy`,
        `replicas`, `resumed` (a list of `{at, epoch, command}`)."""
        return read_json(self._existing(self.RUN_INFO, "the run's seed, version and git commit"), "run.json")

    def source(self) -> dict:
        """Where a model of the run came from, for a model card or preset: `path`, `seed`, `git_commit`,
        `trained_with` (package version), `started`, `command` (None where `run.json` has none)."""
        info = self.provenance() if self.file(self.RUN_INFO).is_file() else {}
        return {"path": str(self.path.resolve()), "seed": info.get("seed"), "git_commit": info.get("git_commit"),
                "trained_with": info.get("version"), "started": info.get("started"), "command": info.get("command")}

    def model_files(self) -> dict:
        """`{"head": path, "static_detector": path}`: the files the run's models are read from."""
        return {"head": self.model_path(), "static_detector": self.static_detector_path()}

    def model_metadata(self) -> dict:
        """What a preset says about the run: `source` (:meth:`source`), `training_data` (`data.json`:
        the files, sizes, layout, and the data's `dataset` / `synthetic` / `split_scheme`) and
        `metrics` (each `evaluation/<split>/metrics.json`'s scalars, the last `history.csv` row)."""
        data = self.data(required=False)
        attributes = data.get("attributes") or {}
        keys = ("embeddings", "features", "num_classes", "sequence_length", "embedding_dim", "pose_dim", "layout",
                "train_split", "valid_source", "train_samples", "valid_samples")
        training_data = {key: data[key] for key in keys if key in data}
        training_data.update({key: attributes[key] for key in ("dataset", "synthetic", "split_scheme") if key in attributes})
        scalars = ("num_samples", "num_classes", "top1_accuracy", "top5_accuracy", "mean_class_accuracy",
                   "thresholded_accuracy", "threshold", "dataset", "split_scheme", "synthetic")
        evaluation = {}
        folder = self.path / self.EVALUATION
        for path in sorted(folder.glob("*/metrics.json")) if folder.is_dir() else []:
            report = read_json(path, "evaluation metrics.json")
            if isinstance(report, dict):
                evaluation[path.parent.name] = {key: report[key] for key in scalars if key in report}
        history = self.history()
        return {"source": self.source(), "training_data": training_data,
                "metrics": {"evaluation": evaluation, "last_epoch": history[-1] if history else None}}

    def depth_weights(self) -> Path | None:
        """The depth-estimator folder the run's data were prepared with (`data.json`'s preparation
        settings, `depth_weights`), or None for the shipped ones.

        Raises:
            ValueError: the folder recorded no longer exists.
        """
        settings = ((self.data(required=False).get("attributes") or {}).get("config") or {}).get("prepare") or {}
        recorded = settings.get("depth_weights")
        if not recorded:
            return None
        folder = Path(str(recorded)).expanduser()
        if not folder.is_dir():
            raise ValueError(f"{self.file(self.DATA)}: the run's data were prepared with the depth estimators in "
                             f"{folder}, which no longer exists (copy that folder back). Received: a missing folder")
        return folder

    def depth_estimators(self):
        """None: a run directory holds no depth estimators; readers use their own (`--depth-weights`,
        `depth.weights`, else the shipped ones). A preset's reader returns its own (:func:`open_run`)."""
        return None

    def state(self) -> dict | None:
        """The committed state (`phase`, `phase_index`, `epoch`, `transferred`, `best`, `finished`, ...), or None.

        That of the newest checkpoint (:meth:`latest_checkpoint`); the top-level
        `state.json` when it is at the same epoch (it adds `finished`), or when the run has
        no checkpoint folder (no epoch completed yet, or a run of the older layout).
        """
        path = self.file(self.STATE)
        top = read_json(path, "state.json") if path.is_file() else None
        checkpoint = self.latest_checkpoint()
        if checkpoint is None:
            return top
        saved = read_json(checkpoint / self.STATE, "checkpoint state.json")
        if isinstance(top, dict) and top.get("epoch") == saved.get("epoch"):
            return top
        return saved

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_dir(self, epochs: int) -> Path:
        """`RUN/checkpoints/epoch-NNNN`: the checkpoint after `epochs` completed epochs."""
        return self.path / self.CHECKPOINTS / f"epoch-{int(epochs):04d}"

    def checkpoints(self) -> list[Path]:
        """The complete checkpoint folders (`epoch-NNNN` holding a `state.json`), oldest first."""
        folder = self.path / self.CHECKPOINTS
        if not folder.is_dir():
            return []
        found = [(int(match.group(1)), item) for item in folder.iterdir()
                 if (match := _CHECKPOINT_NAME.match(item.name)) and (item / self.STATE).is_file()]
        return [item for _, item in sorted(found)]

    def latest_checkpoint(self) -> Path | None:
        """The newest complete checkpoint folder (the commit point of `--resume`), or None."""
        found = self.checkpoints()
        return found[-1] if found else None

    def resume_files(self) -> dict:
        """`{"last", "best", "random"}`: the committed checkpoint's files (None when absent).

        From :meth:`latest_checkpoint`, else (a run of the older layout) the plain
        `checkpoints/last.keras` and `checkpoints/best.keras` and no random state.
        """
        checkpoint = self.latest_checkpoint()
        if checkpoint is None:
            files = {"last": self.file(self.LAST), "best": self.file(self.BEST), "random": None}
        else:
            files = {"last": checkpoint / "last.keras", "best": checkpoint / "best.keras", "random": checkpoint / self.RANDOM}
        return {key: (path if path is not None and path.is_file() else None) for key, path in files.items()}

    def random_state(self) -> dict | None:
        """The committed checkpoint's `random.json`, or None."""
        path = self.resume_files()["random"]
        return read_json(path, "checkpoint random.json") if path is not None else None

    def commit_checkpoint(self, state: dict, model, improved: bool = False, random_state: dict | None = None,
                          save_last: bool = True) -> Path:
        """Write the checkpoint of `state["epoch"]` completed epochs as one atomic step.

        The model (`last.keras`), the best model (`best.keras`: this model when
        `improved`, else a hard link to the previous checkpoint's), `random.json` and
        `state.json` are written into a hidden temporary folder, published as
        `checkpoints/epoch-NNNN` by one rename (the commit), then the readers' links
        `checkpoints/last.keras` / `best.keras` and the top-level `state.json` follow and
        older checkpoint folders are removed. A kill at any point leaves the previous
        checkpoint or this one, never a mix.

        Args:
            state: the state to commit (`epoch` = epochs completed).
            model: the model after that epoch.
            improved: the monitored value improved: this model is the new best.
            random_state: what :func:`~stadnet_keras.training.trainer.capture_random_state` returns.
            save_last: write `last.keras` (`training.checkpoint.save_last`; without it the
                run cannot resume).

        Returns:
            The checkpoint folder.
        """
        target = self.checkpoint_dir(int(state["epoch"]))
        previous = self.resume_files()
        with atomic_directory(target) as folder:
            if save_last:
                model.save(folder / "last.keras")
                _reached("model")
            if improved and save_last:
                _link_or_copy(folder / "last.keras", folder / "best.keras")
            elif improved:
                model.save(folder / "best.keras")
            elif previous["best"] is not None:
                _link_or_copy(previous["best"], folder / "best.keras")
            _reached("best")
            if random_state is not None:
                atomic_write_json(folder / self.RANDOM, random_state, indent=None)
            _reached("random")
            atomic_write_json(folder / self.STATE, state)
            _reached("state")
        _reached("commit")
        for name, link in (("last.keras", self.LAST), ("best.keras", self.BEST)):
            if (target / name).is_file():
                _link_or_copy(target / name, self.file(link))
        _reached("links")
        self.write_state(state)
        _reached("state copy")
        for folder in self.checkpoints():
            if folder != target:
                remove_directory(folder)
        _reached("prune")
        return target

    def temporary_files(self) -> list[Path]:
        """The hidden temporary files and folders a killed `stadnet train` left in this run.

        Only the run's own names: the temporaries of each file the run writes
        (:func:`stadnet_keras.io.leftover_temporaries`: `.<stem>.<8 characters>.tmp<suffix>`)
        and `.epoch-NNNN.<8 characters>.tmp` / `.old` checkpoint folders; anything else in
        the directory is left alone.
        """
        found = set()
        for name in (self.CONFIG, self.RUN_INFO, self.CLASS_NAMES, self.DATA, self.STATE, self.HISTORY, self.HEAD,
                     self.STATIC_DETECTOR, self.LAST, self.BEST, self.PRETRAIN):
            found.update(leftover_temporaries(self.file(name)))
        folder = self.path / self.CHECKPOINTS
        if folder.is_dir():  # checkpoint folders being written or removed: `.epoch-NNNN.<8 characters>.tmp` / `.old`
            named = {item.name[1:].split(".")[0] for item in folder.iterdir() if item.name.startswith(".")}
            for name in sorted(item for item in named if _CHECKPOINT_NAME.fullmatch(item)):
                found.update(leftover_temporaries(folder / name))
        return sorted(found)

    def clean_temporary(self) -> list[Path]:
        """Remove :meth:`temporary_files` (call it holding the run's lock); returns what was removed."""
        return remove_paths(self.temporary_files())

    def history(self) -> list[dict]:
        """Rows of `history.csv` (:func:`read_history`); [] when the run has none."""
        return read_history(self.file(self.HISTORY))

    def evaluation_dir(self, split: str = "test") -> Path:
        """`RUN/evaluation/<split>`: where `stadnet evaluate` writes by default."""
        return self.path / self.EVALUATION / str(split)

    # ------------------------------------------------------------------ write side (the trainer)
    def create(self) -> "RunDirectory":
        """Make the directory and `checkpoints/`; returns `self`."""
        (self.path / self.CHECKPOINTS).mkdir(parents=True, exist_ok=True)
        return self

    def write_config(self, config) -> Path:
        """`config.yaml` from a `StaDNetConfig` (its `to_yaml()`)."""
        return atomic_write_text(self.file(self.CONFIG), config.to_yaml())

    def write_provenance(self, seed: int, command: str, strategy: str = "default", replicas: int = 1,
                         resume_epoch: int | None = None) -> dict:
        """Write `run.json`: a new run's seed, package version and git commit, or (with
        `resume_epoch`) one more entry in the `resumed` list of an existing run.

        Returns:
            The document written.
        """
        from stadnet_keras import __version__

        now = time.strftime("%Y-%m-%dT%H:%M:%S")
        path = self.file(self.RUN_INFO)
        if resume_epoch is not None and path.is_file():
            info = read_json(path, "run.json")
            info.setdefault("resumed", []).append({"at": now, "epoch": int(resume_epoch), "command": command})
        else:
            info = {"seed": int(seed), "version": __version__, "git_commit": git_commit(), "started": now,
                    "command": command, "strategy": strategy, "replicas": int(replicas), "resumed": []}
        atomic_write_json(path, info)
        return info

    def record_learning(self, check: dict) -> Path:
        """Put the check of the exported head (:mod:`stadnet_keras.training.learning_check`) in `run.json` as `learning`."""
        path = self.file(self.RUN_INFO)
        info = read_json(path, "run.json") if path.is_file() else {}
        info["learning"] = check
        return atomic_write_json(path, info)

    def write_class_names(self, names) -> Path:
        """`class_names.json`."""
        return atomic_write_json(self.file(self.CLASS_NAMES), [str(name) for name in names])

    def write_data(self, document: dict) -> Path:
        """`data.json` (must hold at least `embeddings`, `static_detector` and `layout`)."""
        missing = [key for key in ("embeddings", "static_detector", "layout") if key not in document]
        if missing:
            raise ValueError(f"{self.file(self.DATA)}: data.json needs the keys {missing}. Received: keys {sorted(document)}")
        return atomic_write_json(self.file(self.DATA), document, default=_plain_json)

    def write_state(self, state: dict) -> Path:
        """`state.json` (written last at every epoch end: the commit point of `--resume`)."""
        return atomic_write_json(self.file(self.STATE), state)

    def write_history(self, rows) -> Path:
        """`history.csv` of `rows`."""
        return atomic_write_text(self.file(self.HISTORY), history_text(rows))

    def copy_static_detector(self, source) -> Path:
        """Copy the detector file into `RUN/static_detector.keras` (once; an existing copy stays)."""
        target = self.file(self.STATIC_DETECTOR)
        if not target.exists():
            with atomic_path(target) as temporary:
                shutil.copy2(source, temporary)
        return target

    def save_model(self, model, name: str) -> Path:
        """`model.save` into `RUN/<name>` (e.g. :attr:`LAST`, :attr:`HEAD`) through a temporary file."""
        path = self.file(name)
        with atomic_path(path) as temporary:
            model.save(temporary, overwrite=True)
        return path

    def export_head(self, model=None) -> Path:
        """`head.keras`: a copy of `checkpoints/best.keras` when `model` is None, else `model`."""
        if model is not None:
            return self.save_model(model, self.HEAD)
        with atomic_path(self.file(self.HEAD)) as temporary:
            shutil.copyfile(self.file(self.BEST), temporary)
        return self.file(self.HEAD)

    def describe(self) -> dict:
        """What the notebooks show of a run: `run_dir`, `seed`, `git_commit`, `version`,
        `command` (from `run.json`) and `epochs_per_phase` (from `history.csv`)."""
        info = self.provenance()
        phases: dict[str, int] = {}
        for row in self.history():
            phases[row["phase"]] = phases.get(row["phase"], 0) + 1
        return {"run_dir": os.fspath(self.path), "seed": info.get("seed"), "git_commit": info.get("git_commit"),
                "version": info.get("version"), "command": info.get("command"), "epochs_per_phase": phases}
