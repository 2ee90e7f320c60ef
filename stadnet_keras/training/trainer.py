"""Train the StaDNet head on an embeddings file: pre-training, transfer, four phases.

`train(config, run_dir)` runs the paper's schedule (§8-§9, ``docs/architecture.md#training``) on precomputed
hand embeddings (`stadnet embed`):

1. `pretrain` (optional): the head with `top_k` outputs (47) on the training samples of
   the `top_k` most frequent classes, a stratified `validation_fraction` (0.2) held out,
   Adam at `pretrain.learning_rate` (1e-5); every head layer trainable.
2. transfer: `replace_classifier` gives new `dynamic_fc` + `dynamic_gesture` for all
   classes, every other weight kept.
3. phases `head`, `last_rnn`, `all_rnn`, `all` (`fit_phases`), Adam lr 1e-3 with the
   old-Keras decay 1e-3, a fresh optimizer per phase, on the `train` split, validated on
   the `valid` split.

All stages share one global epoch counter (0-based in `history.csv`). The run directory
(`RUN/`) is written through :class:`~stadnet_keras.training.run_directory.RunDirectory`,
the contract its readers (evaluate, predict, stream, notebooks, benchmarks) share:

- `config.yaml` (resolved config), `run.json` (`seed`, `version`, `git_commit`,
  `started`, `command`, `resumed`), `data.json` (files used, `pose_mean` / `pose_std`,
  `layout`, the file `attributes` with its provenance, sample counts, the pre-training
  classes), `class_names.json`;
- `history.csv`: `epoch,phase,loss,accuracy,val_loss,val_accuracy,lr`, one row per epoch;
- `checkpoints/epoch-NNNN/` after every epoch, committed as one step (one rename):
  `last.keras` (with the optimizer state), `best.keras` (best `val_accuracy` of the
  transfer phases), `state.json` (`phase`, `phase_index` in `schedule`, `epoch` = epochs
  completed, `transferred`, `best`, `best_epoch`) and `random.json` (Python, NumPy and
  Keras seed-generator state); `checkpoints/last.keras` / `best.keras` are links to the
  committed ones, `checkpoints/pretrain.keras` the pre-trained head before the transfer;
  `train(..., resume=True)` restarts from the newest committed checkpoint in the right
  phase and epoch, with its optimizer (so the decay continues) and its random state, so a
  resumed run ends bit-identical to one that was never interrupted (one embeddings file:
  several are interleaved by a `tf.data` sampler whose state is not saved);
- `state.json`: a copy of the committed state, `finished` at the end;
- the hidden temporary files a killed run left are removed when the next `train` on the
  run starts (`RunDirectory.clean_temporary`);
- `head.keras`: the final head; `static_detector.keras` when `data.static_detector` is set.

Distribution: `training.strategy` `default`, `mirrored` (`tf.distribute.MirroredStrategy`,
all local GPUs, also runs on one CPU) or `multi_worker`
(`tf.distribute.MultiWorkerMirroredStrategy`, cluster from `TF_CONFIG`); models are built,
loaded and compiled inside `strategy.scope()`, every `fit` takes the steps one process
takes on the same global batch, only the chief writes files, and a lost worker stops the
others with a one-line :class:`~stadnet_keras.training.strategy.PeerLostError` after
`training.peer_timeout` at most (:mod:`stadnet_keras.training.strategy`). The random state
saved with each checkpoint is :mod:`stadnet_keras.training.random_state`'s.
"""

from __future__ import annotations

import contextlib
import copy
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import keras
import numpy as np

from stadnet_keras.config import StaDNetConfig
from stadnet_keras.training.compiling import compile_for_fit
from stadnet_keras.training.phases import (
    PRETRAIN,
    Phase,
    current_learning_rate,
    fit_phases,
    make_optimizer,
    phase_boundaries,
    phase_schedule,
    phase_trainable_names,
    set_phase_trainable,
)
from stadnet_keras.training.progress import PhaseHeadings, keras_verbosity
from stadnet_keras.training.random_state import capture_random_state, restore_random_state
from stadnet_keras.training.run_directory import HISTORY_COLUMNS, RunDirectory, load_keras, read_history
from stadnet_keras.training.strategy import is_chief, make_strategy, peer_failure

__all__ = ["HISTORY_COLUMNS", "RunRecorder", "TrainingData", "capture_random_state", "is_chief", "load_training_data",
           "make_dataset", "make_strategy", "read_history", "restore_random_state", "schedule_for", "train"]


# --------------------------------------------------------------------------- data
@dataclass
class TrainingData:
    """What the trainer reads from the embeddings file(s).

    Attributes:
        files: embeddings files.
        class_names: dynamic class names (index = 0-based label).
        sequence_length, embedding_dim, pose_dim: sample shapes.
        pose_mean, pose_std: `(pose_dim,)` statistics of the training split.
        train, valid: per-file sample indices of the transfer phases.
        valid_source: where the validation samples come from.
        pretrain_classes: original labels of the pre-training classes (ascending; their
            position is the pre-training label), or None.
        pretrain_train, pretrain_valid: per-file sample indices of the pre-training.
        attributes: the first file's attributes (`T`, `S`, `layout`, `fps`, `config`, ...)
            without `pose_mean`, `pose_std` and `class_names`.
    """

    files: list
    class_names: list
    sequence_length: int
    embedding_dim: int
    pose_dim: int
    pose_mean: np.ndarray
    pose_std: np.ndarray
    train: list
    valid: list
    valid_source: str
    pretrain_classes: list | None = None
    pretrain_train: list = field(default_factory=list)
    pretrain_valid: list = field(default_factory=list)
    attributes: dict = field(default_factory=dict)

    @property
    def num_classes(self) -> int:
        return len(self.class_names)


def _embedding_files(value) -> list[Path]:
    if value is None or value == [] or value == "":
        raise ValueError(
            "no embeddings file: set data.embeddings in the config or pass --embeddings EMB.h5. Received: None"
        )
    items = [value] if isinstance(value, (str, os.PathLike)) else list(value)
    files = [Path(item).expanduser().resolve() for item in items]
    for path in files:
        if not path.is_file():
            raise ValueError(f"{path}: embeddings file not found. Received: {path}")
    return files


def _check_dim(path, key, configured, found):
    if configured is not None and int(configured) != int(found):
        raise ValueError(
            f"{path}: the file has {key.split('.')[-1]}={found} but the config sets {key}={configured}. "
            f"Received: {configured}"
        )
    return int(found)


def load_training_data(config: StaDNetConfig, files) -> TrainingData:
    """Inspect the embeddings file(s) and choose the samples of every stage.

    Raises `ValueError` naming the file when shapes disagree with the config, class
    names differ between files, or a stage would have no samples.
    """
    from stadnet_keras.data.hdf5 import SampleFile
    from stadnet_keras.data.readers import holdout_indices, select_indices
    from stadnet_keras.data.records import top_classes

    data_config, training = config.data, config.training
    files = _embedding_files(files)
    class_names, shapes, pose_stats, first_attrs = None, None, None, None
    labels_per_file, splits_per_file = [], []
    for path in files:
        with SampleFile(path, kind="embeddings") as data:  # checks the schema and the provenance
            attrs = data.attrs
            file_shapes = data.sample_shape("left_embedding") + data.sample_shape("pose")[1:]
            labels_per_file.append(data.labels.astype(np.int64))
            splits_per_file.append(np.asarray(data.splits).astype(str))
        if first_attrs is None:
            first_attrs = {key: value for key, value in attrs.items() if key not in ("pose_mean", "pose_std", "class_names")}
        names = list(attrs.get("class_names") or [])
        if class_names is None:
            class_names, shapes = names, file_shapes
        elif names != class_names:
            raise ValueError(f"{path}: class_names differ from those of {files[0]} (prepare every file with the same "
                             f"`stadnet prepare --classes` list). Received: {names[:5]}...")
        elif file_shapes != shapes:
            raise ValueError(f"{path}: sample shapes (T, D, P)={file_shapes} differ from {files[0]}'s {shapes}. Received: {file_shapes}")
        has_train = bool(np.any(splits_per_file[-1] == data_config.train_split))
        if pose_stats is None or (has_train and not pose_stats[2]):
            pose_stats = (np.asarray(attrs["pose_mean"], np.float32), np.asarray(attrs["pose_std"], np.float32), has_train)
    first = files[0]
    sequence_length = _check_dim(first, "model.sequence_length", config.model.sequence_length, shapes[0])
    embedding_dim = _check_dim(first, "model.embedding_dim", config.model.embedding_dim, shapes[1])
    pose_dim = _check_dim(first, "model.pose_dim", config.model.pose_dim, shapes[2])
    all_labels = np.concatenate(labels_per_file)
    if not class_names:
        class_names = [str(index) for index in range(int(all_labels.max(initial=-1)) + 1)]
    pose_mean, pose_std = pose_stats[0], pose_stats[1]

    train = [select_indices(path, split=data_config.train_split) for path in files]
    valid = [select_indices(path, split=data_config.valid_split) for path in files]
    valid_source = f"split {data_config.valid_split!r}"
    if sum(len(item) for item in train) == 0:
        raise ValueError(
            f"{first}: no labelled sample in split {data_config.train_split!r}. "
            f"Received: splits {sorted(set(np.concatenate(splits_per_file).tolist()))}"
        )
    if sum(len(item) for item in valid) == 0 and data_config.validation_fraction > 0:
        pairs = [holdout_indices(path, indices, data_config.validation_fraction, seed=training.seed) for path, indices in zip(files, train)]
        train = [pair[0] for pair in pairs]
        valid = [pair[1] for pair in pairs]
        valid_source = f"{data_config.validation_fraction:g} of split {data_config.train_split!r} (no {data_config.valid_split!r} samples)"
    result = TrainingData(
        files=files,
        class_names=[str(name) for name in class_names],
        sequence_length=sequence_length,
        embedding_dim=embedding_dim,
        pose_dim=pose_dim,
        pose_mean=pose_mean,
        pose_std=pose_std,
        train=train,
        valid=valid,
        valid_source=valid_source,
        attributes=first_attrs,
    )
    pretrain = training.pretrain
    if pretrain.enabled and pretrain.epochs > 0 and not training.init_from:
        train_labels = np.concatenate([labels[splits == data_config.train_split] for labels, splits in zip(labels_per_file, splits_per_file)])
        classes = top_classes(train_labels, min(int(pretrain.top_k), int(np.unique(train_labels[train_labels >= 0]).size)))
        pairs = []
        for path in files:
            indices = select_indices(path, split=data_config.train_split, classes=classes)
            if len(indices) == 0:
                pairs.append((indices, indices))
            else:
                pairs.append(holdout_indices(path, indices, data_config.validation_fraction, seed=training.seed))
        result.pretrain_classes = [int(label) for label in classes]
        result.pretrain_train = [pair[0] for pair in pairs]
        result.pretrain_valid = [pair[1] for pair in pairs]
    return result


def make_dataset(files, indices_per_file, batch_size, classes=None, shuffle=True, seed=0, initial_epoch=0,
                 targets_as_dict=False, strategy_name="default", repeat=False):
    """A `tf.data.Dataset` of `(inputs, sparse labels)` over the chosen samples of the files.

    One file: its reader dataset. Several files: the reader datasets interleaved at random,
    batch by batch, in proportion to their sizes. The length (batches per epoch) is set, so
    Keras knows the epoch size; `repeat=True` (for `steps_per_epoch`) streams forever
    instead. None when no sample is selected.
    """
    import tensorflow as tf

    from stadnet_keras.data.readers import embeddings_dataset

    parts, sizes = [], []
    for path, indices in zip(files, indices_per_file):
        if len(indices) == 0:
            continue
        parts.append(
            embeddings_dataset(
                path,
                batch_size=int(batch_size),
                indices=np.asarray(indices),
                classes=classes,
                shuffle=shuffle,
                seed=seed,
                label_mode="sparse",
                targets_as_dict=targets_as_dict,
                initial_epoch=initial_epoch,
                repeat=repeat,
            )
        )
        sizes.append(len(indices))
    if not parts:
        return None
    if len(parts) == 1:
        dataset = parts[0]
    else:
        weights = [size / sum(sizes) for size in sizes]
        dataset = tf.data.Dataset.sample_from_datasets(parts, weights=weights, seed=seed, stop_on_empty_dataset=False)
    # The readers' generator datasets have an unknown length; Keras 3 then counts one extra
    # optimizer iteration per epoch (the step that hits the end of the data), which would
    # shift the decay and Adam's bias correction. A known length avoids it.
    if not repeat:
        batches = sum(-(-size // int(batch_size)) for size in sizes)
        dataset = dataset.apply(tf.data.experimental.assert_cardinality(batches))
    if strategy_name == "multi_worker":
        # every worker reads the whole stream (the same seeded order) and keeps its slice of each
        # batch: the single process's batches, split over the workers (a generator has no files to shard)
        options = tf.data.Options()
        options.experimental_distribute.auto_shard_policy = tf.data.experimental.AutoShardPolicy.DATA
        dataset = dataset.with_options(options)
    return dataset


# --------------------------------------------------------------------------- schedule
def schedule_for(config: StaDNetConfig) -> list[Phase]:
    """The run's stages: `pretrain` (when it runs) then the four transfer phases."""
    training = config.training
    stages = []
    if training.pretrain.enabled and training.pretrain.epochs > 0 and not training.init_from:
        stages.append(Phase(PRETRAIN, int(training.pretrain.epochs)))
    return stages + phase_schedule(training.phases)


def _metric(logs, name):
    """`accuracy` / `val_accuracy` etc., also when Keras prefixes the output name."""
    if name in logs:
        return float(logs[name])
    prefix, _, base = name.rpartition("_") if name.startswith("val_") else ("", "", name)
    for key, value in logs.items():
        if prefix:
            if key.startswith("val_") and key.endswith(f"_{base}"):
                return float(value)
        elif not key.startswith("val_") and key.endswith(f"_{name}"):
            return float(value)
    return None


class RunRecorder(keras.callbacks.Callback):
    """After every epoch: a `history.csv` row, then the checkpoint (model, best model,
    state, random state) committed as one step by :meth:`RunDirectory.commit_checkpoint`
    (the commit point of the epoch for `--resume`).

    Args:
        run: the :class:`RunDirectory` (or its path).
        schedule: `[(phase, start_epoch, end_epoch), ...]` of the whole run.
        state: the state dict (updated in place and written).
        checkpoint: a `CheckpointConfig`.
        chief: write files (False on non-chief workers).
    """

    def __init__(self, run, schedule, state, checkpoint, chief=True):
        super().__init__()
        self.run = run if isinstance(run, RunDirectory) else RunDirectory(run)
        self.names = [stage[0] for stage in schedule]
        self.state = state
        self.checkpoint = checkpoint
        self.chief = chief
        self.phase = None
        self.rows = self.run.history()

    def set_phase(self, phase, index):
        self.phase = phase

    def on_epoch_end(self, epoch, logs=None):
        logs = dict(logs or {})
        row = {
            "epoch": int(epoch),
            "phase": self.phase,
            "loss": _metric(logs, "loss"),
            "accuracy": _metric(logs, "accuracy"),
            "val_loss": _metric(logs, "val_loss"),
            "val_accuracy": _metric(logs, "val_accuracy"),
            "lr": current_learning_rate(self.model.optimizer),
        }
        self.rows = [item for item in self.rows if item["epoch"] < epoch] + [row]
        random_state = capture_random_state(self.model)
        improved = False
        monitored = _metric(logs, self.checkpoint.monitor)
        if self.phase != PRETRAIN and self.checkpoint.save_best and monitored is not None:
            best = self.state.get("best")
            improved = best is None or (monitored > best if self.checkpoint.mode == "max" else monitored < best)
        # the next state, committed with the model: nothing of it is kept unless the commit succeeds
        state = dict(self.state)
        if improved:
            state.update(best=monitored, best_epoch=int(epoch))
        state.update(phase=self.phase, phase_index=self.names.index(self.phase), epoch=int(epoch) + 1,
                     updated=time.strftime("%Y-%m-%dT%H:%M:%S"))
        if self.chief:
            self.run.write_history(self.rows)  # cut back to the committed epochs on resume
            self.run.commit_checkpoint(state, self.model, improved=improved, random_state=random_state,
                                       save_last=self.checkpoint.save_last)
        self.state.update(state)


def _model_targets_as_dict(model) -> bool:
    return isinstance(model.output, dict)


def _build_head(config: StaDNetConfig, data: TrainingData, num_classes: int):
    from stadnet_keras.models.stadnet import build_stadnet_head

    model = config.model
    return build_stadnet_head(
        num_classes=int(num_classes),
        sequence_length=data.sequence_length,
        embedding_dim=data.embedding_dim,
        pose_dim=data.pose_dim,
        pose_units=model.pose_units,
        fusion_units=model.fusion_units,
        rnn_units=tuple(model.rnn_units),
        cell=model.cell,
        dynamic_units=model.dynamic_units,
        fusion_dropout=model.fusion_dropout,
        dropout=model.dropout,
        use_mask=model.use_mask,
        pose_mean=data.pose_mean,
        pose_std=data.pose_std,
    )


def _resume_model(run: RunDirectory, state: dict, config: StaDNetConfig):
    """`(model, optimizer)` of the committed checkpoint's `last.keras`, the optimizer that of the phase it stopped in.

    A :class:`~stadnet_keras.models.stadnet.StaDNetHead` is rebuilt from its constructor
    arguments, which leave out the per-layer trainability of the phase it was saved in.
    So the phase's trainability is set again and a fresh optimizer is built on exactly
    those variables before the checkpoint's optimizer state (iterations, Adam moments)
    is loaded into it from the same file: the learning-rate decay continues where the
    interrupted run stopped.
    """
    training = config.training
    files = run.resume_files()
    model = load_keras(files["last"], "checkpoint", kind="head")
    random_state = run.random_state()
    phase = state.get("phase")
    if phase is None:
        if random_state is not None:
            restore_random_state(random_state, model)
        return model, None
    set_phase_trainable(model, phase, train_cnn=training.train_cnn)
    if phase == PRETRAIN:
        optimizer = make_optimizer(training.pretrain.learning_rate, training.pretrain.decay)
    else:
        optimizer = make_optimizer(training.learning_rate, training.decay)
    compile_for_fit(model, optimizer, "sparse_categorical_crossentropy", ["accuracy"])
    model.load_weights(os.fspath(files["last"]))
    if random_state is not None:  # last: loading drew new dropout seeds from Python's generator
        restore_random_state(random_state, model)
    return model, optimizer


def _write_run_files(run: RunDirectory, config: StaDNetConfig, data: TrainingData, strategy, resume: bool,
                     completed: int, command: str) -> None:
    """The files a run holds before its first epoch: config, provenance, class names,
    the detector copy, data.json and the history (cut to the committed epochs on resume)."""
    run.create()
    run.write_config(config)
    run.write_provenance(int(config.training.seed), command, config.training.strategy,
                         int(strategy.num_replicas_in_sync), resume_epoch=completed if resume else None)
    run.write_class_names(data.class_names)
    pretrain_info = None
    if data.pretrain_classes is not None:
        pretrain_info = {
            "top_k": len(data.pretrain_classes),
            "classes": data.pretrain_classes,
            "class_names": [data.class_names[label] for label in data.pretrain_classes],
            "train_samples": int(sum(len(item) for item in data.pretrain_train)),
            "valid_samples": int(sum(len(item) for item in data.pretrain_valid)),
            "validation_fraction": config.data.validation_fraction,
        }
    detector = config.data.static_detector
    if detector:
        run.copy_static_detector(Path(detector).expanduser())
    run.write_data({
        "embeddings": [os.fspath(path) for path in data.files],
        "features": config.data.features,
        "static_detector": os.fspath(Path(detector).expanduser().resolve()) if detector else None,
        "num_classes": data.num_classes,
        "sequence_length": data.sequence_length,
        "embedding_dim": data.embedding_dim,
        "pose_dim": data.pose_dim,
        "layout": data.attributes["layout"],
        "attributes": data.attributes,
        "pose_mean": [float(value) for value in data.pose_mean],
        "pose_std": [float(value) for value in data.pose_std],
        "train_split": config.data.train_split,
        "valid_source": data.valid_source,
        "train_samples": int(sum(len(item) for item in data.train)),
        "valid_samples": int(sum(len(item) for item in data.valid)),
        "pretrain": pretrain_info,
    })
    # on resume, rows after the last committed epoch belong to an interrupted epoch
    run.write_history([row for row in run.history() if row["epoch"] < completed] if resume else [])


# --------------------------------------------------------------------------- train
def train(config: StaDNetConfig, run_dir, resume: bool = False, embeddings=None, callbacks=None, command=None,
          wait: bool = False) -> dict:
    """Run (or resume) a training run into `run_dir`, holding the run directory's lock.

    Args:
        config: the resolved `StaDNetConfig`.
        run_dir: the run directory (created).
        resume: continue the run in `run_dir` from `checkpoints/last.keras` and
            `state.json`; without it, a directory that already holds a run is an error.
        embeddings: embeddings file(s), overriding `config.data.embeddings`.
        callbacks: extra Keras callbacks for every stage.
        command: the command line recorded in `run.json` (default: `sys.argv`).
        wait: when another process trains into `run_dir` (it holds `RUN.lock`, see
            :class:`stadnet_keras.locks.OutputLock`), wait for it instead of raising
            :class:`~stadnet_keras.locks.LockedError` ("RUN is locked by train (pid N on
            HOST) since TIME").

    Returns:
        dict with `run_dir`, `epoch` (epochs completed), `history` (rows of
        `history.csv`), `boundaries` (`(phase, start, end)` of the stages run by this
        call), `finished`, `best` (best monitored value) and `model` (the trained head).

    Example:
    ```python
    from stadnet_keras.config import load_config
    from stadnet_keras.training import train
    train(load_config("demo"), "runs/demo", embeddings="embeddings.h5")
    ```
    """
    from stadnet_keras.locks import OutputLock

    run = RunDirectory(run_dir)
    if embeddings is not None:
        config = copy.deepcopy(config)
        items = [embeddings] if isinstance(embeddings, (str, os.PathLike)) else list(embeddings)
        config.data.embeddings = [os.fspath(item) for item in items]
    peer_timeout = config.training.peer_timeout
    strategy = make_strategy(config.training.strategy, peer_timeout=peer_timeout)
    chief = is_chief(strategy)  # non-chief workers write nothing: only the chief locks the run
    with OutputLock(run.path, command="train", wait=wait) if chief else contextlib.nullcontext():
        try:
            return _train(config, run, resume, callbacks, command, strategy, chief)
        except Exception as error:
            lost = peer_failure(error, strategy, run.path, lambda: (run.state() or {}).get("epoch", 0), peer_timeout)
            if lost is None:
                raise
            raise lost from error


def _train(config: StaDNetConfig, run: RunDirectory, resume: bool, callbacks, command, strategy, chief: bool) -> dict:
    """:func:`train` once the run directory is locked."""
    from stadnet_keras.models.stadnet import replace_classifier

    run_dir = run.path
    state = run.state()
    if resume:
        if state is None:
            raise ValueError(f"{run_dir}: nothing to resume (no state.json). Received: --resume")
        if state.get("epoch", 0) > 0 and run.resume_files()["last"] is None:
            raise ValueError(
                f"{run.latest_checkpoint() or run.file(RunDirectory.LAST)}: checkpoint missing (last.keras), cannot "
                f"resume. Received: state epoch {state.get('epoch')}"
            )
    else:
        if state is not None:
            raise ValueError(
                f"{run_dir}: already holds a run (state.json); use --resume or another --run. Received: {run_dir}"
            )
        state = {"phase": None, "phase_index": -1, "epoch": 0, "transferred": False, "best": None, "finished": False}
    if chief:
        run.clean_temporary()  # what a killed run of this directory left (its own temporary names only)

    training = config.training
    keras.utils.set_random_seed(int(training.seed))
    data = load_training_data(config, config.data.embeddings)
    schedule = schedule_for(config)
    bounds = phase_boundaries(schedule)
    state["schedule"] = [list(item) for item in bounds]
    completed = int(state.get("epoch", 0))
    detector = config.data.static_detector
    if detector:
        detector_path = Path(detector).expanduser()
        if not detector_path.is_file():
            raise ValueError(f"{detector_path}: static detector not found. Received: data.static_detector={detector}")
    if training.init_from and not Path(training.init_from).expanduser().is_file():
        raise ValueError(f"{training.init_from}: init_from model not found. Received: training.init_from={training.init_from}")

    if chief:
        _write_run_files(run, config, data, strategy, resume, completed,
                         command if command is not None else " ".join(sys.argv))

    # ---------------------------------------------------------------- model
    resume_optimizer = None
    with strategy.scope():
        if completed > 0:
            model, resume_optimizer = _resume_model(run, state, config)
        elif schedule and schedule[0].name == PRETRAIN:
            model = _build_head(config, data, len(data.pretrain_classes))
        elif training.init_from:
            source = load_keras(Path(training.init_from).expanduser(), "init_from head", kind="head")
            model = replace_classifier(source, data.num_classes)
            state["transferred"] = True
        else:
            model = _build_head(config, data, data.num_classes)
            state["transferred"] = True

    recorder = RunRecorder(run, bounds, state, training.checkpoint, chief=chief)
    extra = list(callbacks or [])
    verbose = keras_verbosity(training.verbose)
    if chief:  # the stage name, its epochs and what it unlocks, as each stage starts (whatever Keras prints)
        extra.append(PhaseHeadings(bounds, lambda model, phase: phase_trainable_names(model, phase, training.train_cnn)))
    boundaries = []
    finished = True
    seed = int(training.seed)
    compile_kwargs = {} if training.jit_compile is None else {"jit_compile": bool(training.jit_compile)}
    if training.run_eagerly:
        compile_kwargs["run_eagerly"] = True

    # ---------------------------------------------------------------- pretrain
    if schedule and schedule[0].name == PRETRAIN and completed < schedule[0].epochs and not state.get("transferred"):
        train_ds = make_dataset(data.files, data.pretrain_train, training.batch_size, classes=data.pretrain_classes,
                                seed=seed, initial_epoch=completed, targets_as_dict=_model_targets_as_dict(model),
                                strategy_name=training.strategy, repeat=training.steps_per_epoch is not None)
        valid_ds = make_dataset(data.files, data.pretrain_valid, training.batch_size, classes=data.pretrain_classes,
                                shuffle=False, targets_as_dict=_model_targets_as_dict(model),
                                strategy_name=training.strategy)
        pretrain = training.pretrain
        result = fit_phases(
            model, train_ds, valid_ds, schedule[:1],
            lambda phase: make_optimizer(pretrain.learning_rate, pretrain.decay),
            callbacks=[recorder] + extra, initial_epoch=completed, first_epoch=0,
            train_cnn=training.train_cnn, strategy=strategy, steps_per_epoch=training.steps_per_epoch,
            validation_steps=training.validation_steps if valid_ds is not None else None,
            resume_optimizer=resume_optimizer, verbose=verbose, compile_kwargs=compile_kwargs,
        )
        boundaries += result.boundaries
        completed = result.epoch
        resume_optimizer = None
        finished = result.completed
    first_epoch = schedule[0].epochs if schedule and schedule[0].name == PRETRAIN else 0

    # ---------------------------------------------------------------- transfer + phases
    if finished and not state.get("transferred"):
        if chief:
            classes = len(data.pretrain_classes or [])
            if getattr(model, "num_classes", classes) != classes:  # the committed checkpoint is the pre-trained head
                raise RuntimeError(f"{run.file(RunDirectory.PRETRAIN)}: the model to save has {model.num_classes} "
                                   f"outputs, the pre-training {classes}. Received: {model.name!r}")
            run.save_model(model, RunDirectory.PRETRAIN)
        with strategy.scope():
            model = replace_classifier(model, data.num_classes)
        state["transferred"] = True
        resume_optimizer = None
    if finished:
        targets_as_dict = _model_targets_as_dict(model)
        train_ds = make_dataset(data.files, data.train, training.batch_size, seed=seed,
                                initial_epoch=max(completed, first_epoch), targets_as_dict=targets_as_dict,
                                strategy_name=training.strategy, repeat=training.steps_per_epoch is not None)
        valid_ds = make_dataset(data.files, data.valid, training.batch_size, shuffle=False,
                                targets_as_dict=targets_as_dict, strategy_name=training.strategy)
        phases = [phase for phase in schedule if phase.name != PRETRAIN]
        result = fit_phases(
            model, train_ds, valid_ds, phases,
            lambda phase: make_optimizer(training.learning_rate, training.decay),
            callbacks=[recorder] + extra, initial_epoch=completed, first_epoch=first_epoch,
            train_cnn=training.train_cnn, strategy=strategy, steps_per_epoch=training.steps_per_epoch,
            validation_steps=training.validation_steps if valid_ds is not None else None,
            resume_optimizer=resume_optimizer, verbose=verbose, compile_kwargs=compile_kwargs,
        )
        boundaries += result.boundaries
        completed = result.epoch
        finished = result.completed

    state["epoch"] = max(completed, int(state.get("epoch", 0)))
    state["finished"] = bool(finished and completed >= (bounds[-1][2] if bounds else 0))
    if chief:
        if config.training.checkpoint.export == "best" and run.file(RunDirectory.BEST).exists():
            run.export_head()
        else:
            run.export_head(model)
        run.write_state(state)
    return {
        "run_dir": run_dir,
        "epoch": completed,
        "history": run.history(),
        "boundaries": boundaries,
        "finished": state["finished"],
        "best": state.get("best"),
        "model": model,
    }
