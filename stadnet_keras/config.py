"""Dataclass configs of the StaDNet pipeline, loaded from YAML presets.

A config is a tree of dataclasses (`StaDNetConfig` -> `PreparationConfig`,
`StaticDetectorConfig`, `DepthConfig`, `DataConfig`, `ModelConfig`, `TrainingConfig` ->
`PretrainConfig`, `PhaseEpochsConfig`, `CheckpointConfig`). One document states the whole
pipeline once: `prepare` (crop size, frames per clip, layout, backend, workers) is read by
`stadnet prepare`, `static_detector` by `train-static` and `embed`, `depth` by `prepare`,
`predict` and `stream`, and `data` / `model` / `training` by `stadnet train`. Every one of
those commands takes `--config PRESET_OR_FILE` and `--set key=value`; an option given
explicitly on the command line wins over the config. Presets live in
`stadnet_keras/configs/<name>.yaml` (`chalearn`, `praxis`, `demo`); any YAML file with the
same keys works too. Values can be overridden with dotted keys
(`training.phases.head=5`), each value read as YAML (`[8, 8]`, `true`, `null`, `1e-3`) and
converted to the field's type. Unknown keys and wrong types raise `ValueError` naming the
key and listing the valid ones.

Example:
```python
from stadnet_keras.config import load_config
config = load_config("demo", overrides=["training.batch_size=4", "model.rnn_units=[8, 8]"])
config.training.phases.head   # epochs of the first transfer phase
```
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Union

import yaml

from stadnet_keras import parameters
from stadnet_keras.io import read_text_file

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
PRESETS = ("chalearn", "praxis", "demo")
STRATEGIES = ("default", "mirrored", "multi_worker")
CELLS = ("lstm", "gru")
LAYOUTS = ("paper", "released")
#: `prepare.crop_encoding` (as `stadnet_keras.data.crops_codec.ENCODINGS`; config.py imports only the package's leaves)
CROP_ENCODINGS = ("lzf", "jpeg", "png")


def _run_setting(default=None, factory=None):
    """A field `stadnet prepare` sets from its options and other sections: not a config-file key."""
    return field(**({"default_factory": factory} if factory else {"default": default}), metadata={"run": True})


@dataclass
class PreparationConfig:
    """How `stadnet prepare` turns videos into a features file.

    See ``docs/architecture.md#preparation`` (and ``#sequences`` for ``T`` and the padding).

    The `prepare` section of a config file (the first eight fields) and the run settings
    (the rest, not config-file keys), checked together when built (one-line errors naming
    the key); what changes features is recorded (`data.provenance.preparation_settings`).

    Args:
        crop_size: side `S` of the square hand crops, pixels (>= 75, Inception V3's
            minimum). The static detector takes crops of this size unless
            `static_detector.input_size` says otherwise. `stadnet prepare --size`.
        sequence_length: frames per clip `T` (symmetric pad / trim).
        layout: 97-d layout of the pose vectors: `paper` or `released`.
        backend: pose backend when a video has no OpenPose JSON (`mediapipe`); also the
            default of `stadnet predict --backend` and `stadnet stream --backend`.
        min_frames: shorter videos fail with `too_short`.
        workers: worker processes of `stadnet prepare`, or `auto` (from the cores and the
            free memory, `stadnet_keras.workers.resolve_workers`).
        crop_encoding: how the hand crops are stored: `lzf` (uint8 arrays), `jpeg` or
            `png` (one image per crop, `stadnet_keras.data.crops_codec`).
        jpeg_quality: JPEG quality (1..100) of `crop_encoding: jpeg`.
        pose_root, static_labels: run settings: roots of OpenPose JSON folders (`None`: the
            record's `pose_dir` or the backend) and of per-frame static label CSVs; made absolute.
        depth_weights: run setting: depth estimator folder (`None`: the shipped ones); made absolute.
        filter, mediapipe: run settings: keyword arguments of the skeleton filter and the backend.
        person: run setting: whom to follow: `"center"`, `"largest"`, `"left"`, `"right"`, the
            rank from the image's left, or `None` (full-frame MediaPipe, no choice).
        embed: run setting of `prepare --embed` (`data.prepare_embed.embed_settings`), else `None`.
    """

    crop_size: int = parameters.CROP_SIZE
    sequence_length: int = parameters.SEQUENCE_LENGTH
    layout: str = "paper"
    backend: str = "mediapipe"
    min_frames: int = 5
    workers: int | str = 1
    crop_encoding: str = "lzf"
    jpeg_quality: int = 90
    pose_root: Optional[str] = _run_setting()
    static_labels: Optional[str] = _run_setting()
    depth_weights: Optional[str] = _run_setting()
    filter: dict = _run_setting(factory=dict)
    mediapipe: dict = _run_setting(factory=dict)
    person: Union[str, int, None] = _run_setting("center")
    embed: Optional[dict] = _run_setting()

    def __post_init__(self):
        _check_preparation(self)


@dataclass
class StaticDetectorConfig:
    """The static hand gesture detector: `stadnet train-static` and `stadnet embed`.

    Args:
        input_size: crop side the detector takes (`null`: the crop size of its training
            data, i.e. a features file's `S`, else `prepare.crop_size`). A features file
            whose crops differ is an error, never a silent resize.
        weights: initial Inception V3 weights: `none` (random, the default: nothing is
            downloaded), `imagenet` (Keras downloads them on first use) or a path.
        epochs: training epochs (0: save the initial detector untrained).
        batch_size: crops per training batch.
        learning_rate: Adam learning rate.
        run_eagerly: no graph tracing (debugging, a few tiny steps).
        embed_batch_size: frames per detector call in `stadnet embed`.
        frame_stride: features files: train on the crops of every k-th frame only
            (neighbouring frames are near copies; validation keeps every frame).
        bn_recalibration_batches: training batches over which the BatchNorm statistics
            are re-estimated after training (0: off).
        batch_norm_momentum: the momentum of the BatchNorm moving statistics while the
            detector trains (`null`: Inception V3's 0.99); the saved detector keeps 0.99.
            A short run from scratch needs a lower one (0.9) or the recalibration pass.
        graph_optimizer: TensorFlow's graph optimizer (grappler) on the training step
            (`false` saves its 3 s on a short CPU run; keep it on a GPU).
    """

    input_size: Optional[int] = None
    weights: Optional[str] = "none"
    epochs: int = 10
    batch_size: int = 32
    learning_rate: float = 1e-4
    run_eagerly: bool = False
    embed_batch_size: int = 64
    frame_stride: int = 1
    bn_recalibration_batches: int = 50
    batch_norm_momentum: Optional[float] = None
    graph_optimizer: bool = True


@dataclass
class DepthConfig:
    """The depth estimators f_n, f_l, f_r (§5.1.3, §5.2.2).

    Args:
        weights: folder of trained estimators (`null`: the shipped `weights/depth`).
    """

    weights: Optional[str] = None


@dataclass
class DataConfig:
    """Where the training data comes from.

    Args:
        embeddings: embeddings HDF5 file(s) (one path or a list); samples of every file are
            pooled. `stadnet train --embeddings` overrides it.
        features: the features HDF5 the embeddings were computed from (recorded only).
        static_detector: the static detector `.keras` used for the embeddings (copied into
            the run directory as `static_detector.keras` when given).
        train_split: value of the `split` field used for training.
        valid_split: value of the `split` field used for validation (the 249-class phases).
        validation_fraction: fraction of the pre-training subset held out for validation
            (the paper's 0.2); also used to carve a validation set out of the training
            split when the file has no `valid_split` samples.
        shuffle_buffer: tf.data shuffle buffer (samples) for the training stream.
    """

    embeddings: Any = None
    features: Optional[str] = None
    static_detector: Optional[str] = None
    train_split: str = "train"
    valid_split: str = "valid"
    validation_fraction: float = 0.2
    shuffle_buffer: int = 1024


@dataclass
class ModelConfig:
    """StaDNet head hyper-parameters (`build_stadnet_head` arguments, the same defaults:
    both read `stadnet_keras.parameters`).

    `sequence_length`, `embedding_dim` and `pose_dim` may be `null`: they are then taken
    from the embeddings file; when set they must match it.
    """

    sequence_length: Optional[int] = parameters.SEQUENCE_LENGTH
    embedding_dim: Optional[int] = parameters.EMBEDDING_DIM
    pose_dim: Optional[int] = parameters.POSE_DIM
    pose_units: int = parameters.POSE_UNITS
    fusion_units: int = parameters.FUSION_UNITS
    rnn_units: tuple[int, ...] = parameters.RNN_UNITS
    cell: str = parameters.CELL
    dynamic_units: int = parameters.DYNAMIC_UNITS
    fusion_dropout: float = parameters.FUSION_DROPOUT
    dropout: float = parameters.DROPOUT
    use_mask: bool = False


@dataclass
class PretrainConfig:
    """Pre-training on the `top_k` most frequent classes (the paper: 47, lr 1e-5).

    Args:
        enabled: run the pre-training stage before the transfer to all classes.
        top_k: number of most frequent training classes kept.
        learning_rate: Adam learning rate of the pre-training.
        decay: old-Keras decay of the pre-training optimizer (`lr / (1 + decay * t)`).
        epochs: epochs of the pre-training stage (the whole head is trainable).
    """

    enabled: bool = True
    top_k: int = 47
    learning_rate: float = 1e-5
    decay: float = 0.0
    epochs: int = 10


@dataclass
class PhaseEpochsConfig:
    """Epochs of each of the four transfer phases (0 skips a phase)."""

    head: int = 5
    last_rnn: int = 5
    all_rnn: int = 5
    all: int = 5


@dataclass
class CheckpointConfig:
    """What is saved in `RUN/checkpoints/`.

    Args:
        save_last: write `last.keras` after every epoch (needed by `--resume`).
        save_best: write `best.keras` whenever `monitor` improves (transfer phases only:
            the pre-training model has other classes).
        monitor: the logged metric that decides `best.keras`.
        mode: `max` or `min` for `monitor`.
        export: which head becomes `RUN/head.keras` (used by evaluate and predict):
            `best` (the `best.keras` checkpoint, chosen on validation, as the paper
            tunes on its validation split) or `last` (the final epoch).
    """

    save_last: bool = True
    save_best: bool = True
    monitor: str = "val_accuracy"
    mode: str = "max"
    export: str = "best"


@dataclass
class TrainingConfig:
    """Optimisation and schedule.

    Args:
        seed: `keras.utils.set_random_seed` seed (weights, dropout, shuffling, subsets).
        batch_size: global batch size (split over replicas by `tf.distribute`).
        learning_rate: Adam learning rate of the four transfer phases (paper: 1e-3).
        decay: old-Keras `decay` (paper: 1e-3), i.e.
            `InverseTimeDecay(learning_rate, decay_steps=1, decay_rate=decay)`; every phase
            gets a fresh optimizer, so the iteration count restarts at each phase.
        steps_per_epoch: batches per epoch (`null`: one pass over the training split).
        validation_steps: validation batches per epoch (`null`: the whole split).
        pretrain: the pre-training stage.
        phases: epochs of the phases `head`, `last_rnn`, `all_rnn`, `all`.
        train_cnn: unlock the static detector CNN in phase `all` (full model only; the head
            trained on precomputed embeddings has no CNN).
        init_from: a `.keras` head to start from instead of pre-training (transfer: its
            `dynamic_fc` and `dynamic_gesture` are replaced, then the four phases run).
        strategy: `default`, `mirrored` (all local GPUs) or `multi_worker` (`TF_CONFIG`).
        peer_timeout: `multi_worker` only: seconds a worker waits for the others in one
            collective step (a gradient all-reduce, a metric read) before it stops with a
            one-line error naming the lost peer (`null`: for ever, TensorFlow's default).
        checkpoint: checkpoint options.
        jit_compile: XLA compilation of the train step (`null`: Keras' "auto").
        run_eagerly: run the train step eagerly (debugging; tiny models in tests).
        verbose: Keras `fit` verbosity: 0 silent, 1 a progress bar per batch, 2 one line per
            epoch, or `auto` (1 in a terminal, 2 in a log); `stadnet train --progress` wins.
    """

    seed: int = 7
    batch_size: int = 32
    learning_rate: float = 1e-3
    decay: float = 1e-3
    steps_per_epoch: Optional[int] = None
    validation_steps: Optional[int] = None
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    phases: PhaseEpochsConfig = field(default_factory=PhaseEpochsConfig)
    train_cnn: bool = False
    init_from: Optional[str] = None
    strategy: str = "default"
    peer_timeout: Optional[float] = 300.0
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    jit_compile: Optional[bool] = None
    run_eagerly: bool = False
    verbose: Union[int, str] = "auto"


@dataclass
class StaDNetConfig:
    """The whole pipeline configuration (one YAML document)."""

    name: str = "custom"
    prepare: PreparationConfig = field(default_factory=PreparationConfig)
    static_detector: StaticDetectorConfig = field(default_factory=StaticDetectorConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)

    def to_dict(self) -> dict:
        """Plain nested dict of the config-file keys (tuples as lists), ready for YAML/JSON."""
        return _to_plain(_config_dict(self))

    def to_yaml(self) -> str:
        """The resolved config as YAML text (loads back with `config_from_dict`)."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)


def _config_dict(value):
    """`dataclasses.asdict` of the config-file keys only."""
    if dataclasses.is_dataclass(value):
        return {item.name: _config_dict(getattr(value, item.name)) for item in _config_fields(type(value))}
    return value


def _to_plain(value):
    if isinstance(value, dict):
        return {key: _to_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_plain(item) for item in value]
    return value


def _config_fields(cls):
    """The fields of a config dataclass that a config file states (not `PreparationConfig`'s run settings)."""
    return [item for item in dataclasses.fields(cls) if not item.metadata.get("run")]


def _leaves(cls, prefix: str = ""):
    """`(dotted key, annotation)` of every leaf field of a config dataclass."""
    hints = typing.get_type_hints(cls)
    for item in _config_fields(cls):
        kind = hints[item.name]
        if dataclasses.is_dataclass(kind):
            yield from _leaves(kind, f"{prefix}{item.name}.")
        else:
            yield f"{prefix}{item.name}", kind


def valid_keys(cls=StaDNetConfig, prefix: str = "") -> list[str]:
    """All dotted leaf keys of a config dataclass, e.g. `training.phases.head`."""
    return [key for key, _ in _leaves(cls, prefix)]


def _coerce(value, kind, key: str):
    """Convert a YAML value to the annotated field type, or raise ValueError."""
    origin = typing.get_origin(kind)
    args = typing.get_args(kind)
    if kind is Any:
        return value
    if origin is typing.Union:
        if value is None and type(None) in args:
            return None
        errors = []
        for option in args:
            if option is type(None):
                continue
            try:
                return _coerce(value, option, key)
            except ValueError as error:
                errors.append(str(error))
        raise ValueError(errors[0] if errors else f"config key {key!r}: bad value. Received: {value!r}")
    if origin is tuple:
        if isinstance(value, (int, float, str)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"config key {key!r} expects a list. Received: {value!r}")
        item_kind = args[0] if args else Any
        return tuple(_coerce(item, item_kind, key) for item in value)
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "on", "off"):
            return value.lower() in ("true", "yes", "on")
        raise ValueError(f"config key {key!r} expects true or false. Received: {value!r}")
    if kind is int:
        if isinstance(value, bool):
            raise ValueError(f"config key {key!r} expects an integer. Received: {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                pass
        raise ValueError(f"config key {key!r} expects an integer. Received: {value!r}")
    if kind is float:
        if isinstance(value, bool):
            raise ValueError(f"config key {key!r} expects a number. Received: {value!r}")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):  # PyYAML reads "1e-3" (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
        raise ValueError(f"config key {key!r} expects a number. Received: {value!r}")
    if kind is str:
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            return str(value)
        raise ValueError(f"config key {key!r} expects a string. Received: {value!r}")
    return value


def _build(cls, mapping, prefix: str = ""):
    if mapping is None:
        mapping = {}
    if not isinstance(mapping, dict):
        raise ValueError(
            f"config section {prefix.rstrip('.') or '<root>'!r} expects a mapping. Received: {mapping!r}"
        )
    hints = typing.get_type_hints(cls)
    names = {item.name for item in _config_fields(cls)}
    unknown = sorted(set(mapping) - names)
    if unknown:
        key = f"{prefix}{unknown[0]}"
        raise ValueError(
            f"unknown config key {key!r}; valid keys: {', '.join(valid_keys(StaDNetConfig))}. "
            f"Received: {key}"
        )
    values = {}
    for name, value in mapping.items():
        kind = hints[name]
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(kind):
            values[name] = _build(kind, value, f"{key}.")
        else:
            values[name] = _coerce(value, kind, key)
    return cls(**values)


@dataclass(frozen=True)
class Range:
    """The allowed values of a numeric config field (bounds inclusive unless `open_*`).

    Args:
        minimum, maximum: bounds (None: unbounded).
        integer: the field holds integers (counts, sizes) rather than real numbers.
        open_minimum, open_maximum: exclude the bound itself (`> 0`, `< 1`).
        note: why, appended to the error (`"Inception V3's minimum"`).
    """

    minimum: float | None = None
    maximum: float | None = None
    integer: bool = True
    open_minimum: bool = False
    open_maximum: bool = False
    note: str = ""

    def contains(self, value) -> bool:
        """True when `value` is a finite number inside the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return False
        if self.minimum is not None and (value <= self.minimum if self.open_minimum else value < self.minimum):
            return False
        return self.maximum is None or (value < self.maximum if self.open_maximum else value <= self.maximum)

    def describe(self) -> str:
        """`"an integer >= 1"`, `"a finite number > 0"`, `"a number in [0, 1)"`."""
        kind = "an integer" if self.integer else "a finite number"
        low, high = _bound_text(self.minimum), _bound_text(self.maximum)
        if self.minimum is not None and self.maximum is not None:
            text = f"{kind} in {'(' if self.open_minimum else '['}{low}, {high}{')' if self.open_maximum else ']'}"
        elif self.minimum is not None:
            text = f"{kind} {'>' if self.open_minimum else '>='} {low}"
        elif self.maximum is not None:
            text = f"{kind} {'<' if self.open_maximum else '<='} {high}"
        else:
            text = kind
        return text + (f" ({self.note})" if self.note else "")


def _bound_text(value) -> str:
    return "" if value is None else (str(int(value)) if float(value).is_integer() else f"{value:g}")


_COUNT, _NON_NEGATIVE = Range(1), Range(0)
_CROP_NOTE = "Inception V3's minimum"
_POSITIVE_RATE, _DECAY = Range(0, integer=False, open_minimum=True), Range(0, integer=False)
_FRACTION = Range(0, 1, integer=False, open_maximum=True)
#: The allowed range of every numeric field (one table; `tests/faults/test_config_ranges.py`
#: fails for a numeric field without an entry). `null` stays allowed where the field is
#: Optional; list fields are checked element by element.
FIELD_RANGES = {
    "prepare.crop_size": Range(parameters.MIN_CROP_SIZE, note=_CROP_NOTE),
    "prepare.sequence_length": _COUNT,
    "prepare.min_frames": _COUNT,
    "prepare.workers": Range(1, note="or auto"),
    "prepare.jpeg_quality": Range(1, 100),
    "static_detector.input_size": Range(parameters.MIN_CROP_SIZE, note=f"{_CROP_NOTE}; or null"),
    "static_detector.epochs": _NON_NEGATIVE,
    "static_detector.batch_size": _COUNT,
    "static_detector.learning_rate": _POSITIVE_RATE,
    "static_detector.embed_batch_size": _COUNT,
    "static_detector.frame_stride": _COUNT,
    "static_detector.bn_recalibration_batches": _NON_NEGATIVE,
    "static_detector.batch_norm_momentum": Range(0, 1, integer=False, open_maximum=True, note="or null"),
    "data.validation_fraction": _FRACTION,
    "data.shuffle_buffer": _COUNT,
    "model.sequence_length": _COUNT,
    "model.embedding_dim": _COUNT,
    "model.pose_dim": _COUNT,
    "model.pose_units": _COUNT,
    "model.fusion_units": _COUNT,
    "model.rnn_units": _COUNT,
    "model.dynamic_units": _COUNT,
    "model.fusion_dropout": _FRACTION,
    "model.dropout": _FRACTION,
    "training.seed": Range(0, 2**32 - 1),
    "training.batch_size": _COUNT,
    "training.learning_rate": _POSITIVE_RATE,
    "training.decay": _DECAY,
    "training.steps_per_epoch": Range(1, note="or null: one pass over the training split"),
    "training.validation_steps": Range(1, note="or null: the whole split"),
    "training.pretrain.top_k": _COUNT,
    "training.pretrain.learning_rate": _POSITIVE_RATE,
    "training.pretrain.decay": _DECAY,
    "training.pretrain.epochs": _NON_NEGATIVE,
    "training.phases.head": _NON_NEGATIVE,
    "training.phases.last_rnn": _NON_NEGATIVE,
    "training.phases.all_rnn": _NON_NEGATIVE,
    "training.phases.all": _NON_NEGATIVE,
    "training.verbose": Range(0, 2, note="or auto"),
    "training.peer_timeout": Range(0, integer=False, open_minimum=True, note="seconds, or null: wait for ever"),
}


def _is_numeric(kind) -> bool:
    """True for an annotation that admits numbers (`int`, `float`, Optional / Union / tuple of them)."""
    if kind in (int, float):
        return True
    return any(_is_numeric(item) for item in typing.get_args(kind) if item is not type(None))


def numeric_keys() -> list[str]:
    """Dotted keys of every numeric field of the config dataclasses (each needs a :data:`FIELD_RANGES` entry)."""
    return [key for key, kind in _leaves(StaDNetConfig) if _is_numeric(kind)]


def _field_value(config, key: str):
    node = config
    for part in key.split("."):
        node = getattr(node, part)
    return node


def _check_ranges(config, section: str = "") -> None:
    """One-line `ValueError` for the first numeric field outside its :data:`FIELD_RANGES` range
    (with `section`, e.g. `"prepare."`, only that section's keys, `config` being the section)."""
    for key, allowed in FIELD_RANGES.items():
        if not key.startswith(section):
            continue
        value = _field_value(config, key[len(section):])
        if value is None or isinstance(value, str):  # null where Optional; choices (verbose: auto) are checked apart
            continue
        items = [(f"{key}[{index}]", item) for index, item in enumerate(value)] if isinstance(value, tuple) else [(key, value)]
        for name, item in items:
            if not allowed.contains(item):
                raise ValueError(f"{name} must be {allowed.describe()}. Received: {item!r}")


def _validate(config: StaDNetConfig) -> StaDNetConfig:
    _check_ranges(config)
    training = config.training
    if training.strategy not in STRATEGIES:
        raise ValueError(
            f"config key 'training.strategy' must be one of {', '.join(STRATEGIES)}. "
            f"Received: {training.strategy!r}"
        )
    if config.model.cell not in CELLS:
        raise ValueError(f"config key 'model.cell' must be one of {', '.join(CELLS)}. Received: {config.model.cell!r}")
    if not config.model.rnn_units:
        raise ValueError("config key 'model.rnn_units' needs at least one recurrent block. Received: []")
    if training.checkpoint.export not in ("best", "last"):
        raise ValueError(f"config key 'training.checkpoint.export' must be best or last. Received: {training.checkpoint.export!r}")
    if training.checkpoint.mode not in ("max", "min"):
        raise ValueError(f"config key 'training.checkpoint.mode' must be max or min. Received: {training.checkpoint.mode!r}")
    if training.verbose not in (0, 1, 2, "auto"):
        raise ValueError(f"config key 'training.verbose' must be 0, 1, 2 or auto. Received: {training.verbose!r}")
    return config  # the prepare section checked itself when it was built (_check_preparation)


def _check_preparation(prepare: PreparationConfig) -> None:
    """The one check of a :class:`PreparationConfig`, run when it is built (the run settings' paths made absolute)."""
    _check_ranges(prepare, "prepare.")
    if isinstance(prepare.workers, str) and prepare.workers != "auto":
        raise ValueError(f"prepare.workers must be an integer >= 1 or auto. Received: {prepare.workers!r}")
    if prepare.layout not in LAYOUTS:
        raise ValueError(f"config key 'prepare.layout' must be one of {', '.join(LAYOUTS)}. Received: {prepare.layout!r}")
    if prepare.crop_encoding not in CROP_ENCODINGS:
        raise ValueError(f"config key 'prepare.crop_encoding' must be one of {', '.join(CROP_ENCODINGS)}. "
                         f"Received: {prepare.crop_encoding!r}")
    for name in ("pose_root", "static_labels", "depth_weights"):
        value = getattr(prepare, name)
        if value is not None:
            setattr(prepare, name, str(Path(value).absolute()))


def detector_weights(value):
    """`static_detector.weights` / `--weights` as `build_static_detector` takes it (`none` -> None)."""
    return None if value is None or str(value).lower() == "none" else str(value)


def config_from_dict(mapping: dict) -> StaDNetConfig:
    """Build and validate a `StaDNetConfig` from a nested dict (missing keys = defaults)."""
    return _validate(_build(StaDNetConfig, mapping))


def preset_path(name_or_path) -> Path:
    """Path of a preset name (`chalearn`, `praxis`, `demo`) or of an existing YAML file."""
    text = str(name_or_path)
    if text in PRESETS or (CONFIG_DIR / f"{text}.yaml").exists():
        return CONFIG_DIR / f"{text}.yaml"
    path = Path(text).expanduser()
    if path.is_file():
        return path
    raise ValueError(
        f"config {text!r} is neither a preset ({', '.join(PRESETS)}) nor a YAML file. Received: {text}"
    )


def parse_override(item: str) -> tuple[str, Any]:
    """`"training.phases.head=3"` -> `("training.phases.head", 3)` (value read as YAML)."""
    if "=" not in item:
        raise ValueError(f"override must look like key=value (e.g. training.batch_size=8). Received: {item!r}")
    key, text = item.split("=", 1)
    key = key.strip()
    try:
        value = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError as error:
        raise ValueError(f"override {key!r}: value is not valid YAML ({error}). Received: {text!r}") from None
    return key, value


def apply_overrides(mapping: dict, overrides) -> dict:
    """Set dotted keys in a nested dict (copy); unknown keys raise ValueError."""
    result = _to_plain(mapping)
    leaf_keys = set(valid_keys(StaDNetConfig))
    for item in overrides or ():
        key, value = parse_override(item) if isinstance(item, str) else item
        if key not in leaf_keys:
            raise ValueError(
                f"unknown config key {key!r}; valid keys: {', '.join(sorted(leaf_keys))}. Received: {key}"
            )
        parts = key.split(".")
        node = result
        for part in parts[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = {}
                node[part] = child
            node = child
        node[parts[-1]] = value
    return result


def load_config(name_or_path="demo", overrides=None) -> StaDNetConfig:
    """Load a preset (by name) or a YAML file, then apply `key=value` overrides.

    Args:
        name_or_path: `chalearn`, `praxis`, `demo`, a path to a YAML file, or None for
            the dataclass defaults (what a command uses without `--config`).
        overrides: iterable of `"dotted.key=value"` strings (values read as YAML) or
            `(key, value)` pairs.

    Returns:
        A validated `StaDNetConfig`.

    Example:
    ```python
    config = load_config("chalearn", ["training.batch_size=16"])
    ```
    """
    if name_or_path is None:
        return config_from_dict(apply_overrides({}, overrides))
    path = preset_path(name_or_path)
    text = read_text_file(path, "config")  # one line naming the line and byte that is not UTF-8
    try:
        mapping = yaml.safe_load(text) or {}
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: not valid YAML ({error}). Received: {path.name}") from None
    if not isinstance(mapping, dict):
        raise ValueError(f"{path}: expected a YAML mapping at the top level. Received: {type(mapping).__name__}")
    return config_from_dict(apply_overrides(mapping, overrides))
