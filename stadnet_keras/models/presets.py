"""Presets: a trained StaDNet in one folder (or ``.zip``) that one call loads, in the spirit of keras-hub.

See ``docs/architecture.md#presets``. A preset holds what recognising gestures needs and
nothing of the training: the head and the static detector (each as a Keras config and
its weights), the class names, the preprocessing settings, the depth estimators and
what the preset is (versions, where it came from, its metrics)::

    PRESET/
      metadata.json               format "stadnet-keras preset", preset_version, model_class,
                                  stadnet_keras / keras versions, backend, date_saved,
                                  parameter_count; from a run also part, source,
                                  training_data, metrics
      config.json                 the head: keras.saving.serialize_keras_object(StaDNetHead)
      model.weights.h5            the head's weights (pose statistics included: pose_normalization)
      static_detector.json        the static detector's config (optional: a head-only preset)
      static_detector.weights.h5  its weights
      class_names.json            dynamic class names, index = label
      preprocessing.json          sequence_length, crop_size, layout, pose_dim, embedding_dim,
                                  static_class_names, pose_normalization, depth
      depth/                      the depth estimators (stadnet_keras.depth.estimators layout:
                                  depth_estimators.json, neck.keras, left_hand.keras,
                                  right_hand.keras; optional: readers then use the shipped ones)

A ``.zip`` of that folder (its files at the archive's root, or in one folder inside) is
a preset too: it is unpacked into a temporary folder while it is read. Presets load from
a local path only, with nothing downloaded (no ``hf://`` or ``kaggle://`` handles).

:func:`save_preset` writes one (atomically: the folder appears complete or not at all);
:class:`Preset` reads one, with the same reader methods as a run directory
(``load_head``, ``load_static_detector``, ``class_names``, ``layout``,
``depth_estimators``), so ``stadnet predict`` / ``stream`` take a preset wherever they
take ``--run``. Every missing or unreadable piece, or a preset of a newer
``preset_version``, is a one-line ``ValueError`` naming the preset and ending with
``Received:``.

Example:
```python
head.save_to_preset("presets/mine", static_detector=detector, class_names=names)
head = StaDNetHead.from_preset("presets/mine")
full = StaDNet.from_preset("presets/mine")          # head + detector, images in
```
"""

from __future__ import annotations

import datetime
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import keras

from stadnet_keras.io import atomic_directory, atomic_path, atomic_write_json, read_json
from stadnet_keras.pose.descriptors import LAYOUTS

#: ``metadata.json``'s ``format``: what tells a preset from any other folder
PRESET_FORMAT = "stadnet-keras preset"
#: the layout version this package writes and the newest it reads
PRESET_VERSION = 1
METADATA_FILE = "metadata.json"
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.weights.h5"
DETECTOR_CONFIG_FILE = "static_detector.json"
DETECTOR_WEIGHTS_FILE = "static_detector.weights.h5"
CLASS_NAMES_FILE = "class_names.json"
PREPROCESSING_FILE = "preprocessing.json"
DEPTH_DIR = "depth"
#: the registered name of the head class (``config.json``'s ``registered_name``)
HEAD_CLASS = "stadnet_keras>StaDNetHead"
#: the files every preset holds (the detector and the depth estimators are optional)
REQUIRED_FILES = (METADATA_FILE, CONFIG_FILE, WEIGHTS_FILE, CLASS_NAMES_FILE, PREPROCESSING_FILE)
#: the keys of ``metadata.json`` that :func:`save_preset` writes itself (never taken from ``metadata``)
OWN_METADATA = ("format", "preset_version", "model_class", "stadnet_keras_version", "keras_version", "backend",
                "date_saved", "parameter_count")


def _is_head(model) -> bool:
    """A StaDNetHead or its config (told by the registered name: this module never imports the models it stores)."""
    if isinstance(model, dict):
        return model.get("registered_name") == HEAD_CLASS
    return keras.saving.get_registered_name(type(model)) == HEAD_CLASS


def _is_detector(model) -> bool:
    """A static detector's interface (one S x S x 3 image input; layers embedding and static_gesture), or a model config."""
    if isinstance(model, dict):
        return "class_name" in model and "config" in model
    names = {layer.name for layer in getattr(model, "layers", [])}
    shapes = [tuple(tensor.shape[1:]) for tensor in getattr(model, "inputs", None) or []]
    return {"embedding", "static_gesture"} <= names and len(shapes) == 1 and len(shapes[0]) == 3 and shapes[0][-1] == 3


def is_preset(path) -> bool:
    """Whether ``path`` is meant as a preset: named ``*.preset`` or ``*.zip`` (existing or not), or a
    folder holding ``metadata.json`` or ``config.json`` (a run directory holds ``config.yaml``, none of these)."""
    path = Path(path).expanduser()
    if path.suffix.lower() in (".preset", ".zip"):
        return True
    return path.is_dir() and any((path / name).is_file() for name in (METADATA_FILE, CONFIG_FILE))


# --------------------------------------------------------------------------- writing
def _depth_files(folder: Path) -> list[Path]:
    from stadnet_keras.depth.estimators import CONFIG_FILE as DEPTH_CONFIG, MODEL_FILES

    names = [DEPTH_CONFIG, *MODEL_FILES.values()]
    missing = [name for name in names if not (folder / name).is_file()]
    if missing:
        raise ValueError(f"{folder}: not a depth-estimator folder (written by `stadnet train-depth`). "
                         f"Received: missing {', '.join(missing)}")
    return [folder / name for name in names + ["metrics.json"] if (folder / name).is_file()]


def _write_depth(depth_estimators, folder: Path) -> None:
    """``depth/``: a ``DepthEstimators`` saved, or a depth-estimator folder's files copied (provenance kept)."""
    if hasattr(depth_estimators, "save"):
        depth_estimators.save(folder)
        return
    files = _depth_files(Path(depth_estimators).expanduser())
    folder.mkdir()
    for path in files:
        shutil.copy2(path, folder / path.name)


def _write_model(model, folder: Path, config_name: str, weights_name: str) -> None:
    atomic_write_json(folder / config_name, keras.saving.serialize_keras_object(model))
    model.save_weights(os.fspath(folder / weights_name))


def save_preset(path, model, static_detector=None, class_names=None, layout: str = "paper", depth_estimators=None,
                metadata: dict | None = None) -> Path:
    """Write a preset (the module docstring's layout) from a head or a full StaDNet.

    Args:
        path: the preset folder to write (replaced as a whole when it exists), or a
            ``.zip`` file (the same files at the archive's root).
        model: a :class:`~stadnet_keras.models.stadnet.StaDNetHead`, or a
            :class:`~stadnet_keras.models.stadnet.StaDNet` (its head, :meth:`StaDNet.to_head`,
            and its static detector are written).
        static_detector: the detector whose embeddings the head was trained on (default:
            a full model's own; a head without one gives a head-only preset).
        class_names: the dynamic class names (default ``"0"``, ``"1"``, ...).
        layout: the 97-d layout of the pose vectors the model was trained on.
        depth_estimators: a :class:`~stadnet_keras.depth.estimators.DepthEstimators`, or
            the folder of one (copied); None leaves them out (readers use the shipped ones).
        metadata: more entries for ``metadata.json`` (``part``, ``source``,
            ``training_data``, ``metrics``, ...), JSON values.

    Returns:
        ``path``.

    Raises:
        ValueError: not a head or full model, class names that do not match its
            outputs, an unknown layout, or a detector whose embeddings the head cannot take.
    """
    from stadnet_keras import __version__
    from stadnet_keras.models.static_detector import static_class_names

    path = Path(path).expanduser()
    head = model
    if hasattr(model, "to_head"):  # a StaDNet
        static_detector = model.static_detector if static_detector is None else static_detector
        head = model.to_head()
    if not _is_head(head):
        raise ValueError(f"save_preset: expected a StaDNetHead or a StaDNet. Received: {type(model).__name__} "
                         f"{getattr(model, 'name', '')!r}")
    names = [str(index) for index in range(head.num_classes)] if class_names is None else [str(n) for n in class_names]
    if len(names) != head.num_classes:
        raise ValueError(f"save_preset: expected {head.num_classes} class names (one per output of the head). "
                         f"Received: {len(names)} names")
    if layout not in LAYOUTS:
        raise ValueError(f"save_preset: `layout` must be one of {', '.join(LAYOUTS)}. Received: layout={layout!r}")
    crop_size = None
    if static_detector is not None:
        embedding = int(static_detector.get_layer("embedding").units)
        if embedding != head.embedding_dim:
            raise ValueError(f"save_preset: the head takes {head.embedding_dim}-d embeddings, the static detector makes "
                             f"{embedding}-d ones. Received: static detector {static_detector.name!r}")
        crop_size = int(static_detector.input_shape[1])
    preprocessing = {
        "sequence_length": head.sequence_length,
        "crop_size": crop_size,
        "layout": layout,
        "pose_dim": head.pose_dim,
        "embedding_dim": head.embedding_dim,
        "static_class_names": None if static_detector is None else list(static_class_names(static_detector)),
        "pose_normalization": "inside the head (layer pose_normalization: the training split's pose_mean / pose_std)",
        "depth": DEPTH_DIR if depth_estimators is not None else None,
    }
    counts = {"head": int(head.count_params())}
    if static_detector is not None:
        counts["static_detector"] = int(static_detector.count_params())
    own = {
        "format": PRESET_FORMAT, "preset_version": PRESET_VERSION, "model_class": type(head).__name__,
        "stadnet_keras_version": __version__, "keras_version": keras.__version__, "backend": keras.backend.backend(),
        "date_saved": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "parameter_count": counts,
    }
    document = {**own, **{key: value for key, value in (metadata or {}).items() if key not in OWN_METADATA}}

    def write(folder: Path) -> None:
        _write_model(head, folder, CONFIG_FILE, WEIGHTS_FILE)
        if static_detector is not None:
            _write_model(static_detector, folder, DETECTOR_CONFIG_FILE, DETECTOR_WEIGHTS_FILE)
        if depth_estimators is not None:
            _write_depth(depth_estimators, folder / DEPTH_DIR)
        atomic_write_json(folder / CLASS_NAMES_FILE, names)
        atomic_write_json(folder / PREPROCESSING_FILE, preprocessing)
        atomic_write_json(folder / METADATA_FILE, document)

    if path.suffix.lower() == ".zip":
        with tempfile.TemporaryDirectory(prefix="stadnet_preset_") as folder, atomic_path(path) as temporary:
            write(Path(folder))
            with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
                for item in sorted(Path(folder).rglob("*")):
                    if item.is_file():
                        archive.write(item, item.relative_to(folder).as_posix())
    else:
        with atomic_directory(path) as folder:
            write(folder)
    return path


# --------------------------------------------------------------------------- reading
class Preset:
    """A preset folder or ``.zip`` (the module docstring's layout), checked when opened.

    Args:
        path: the folder, or a ``.zip`` of it (unpacked into a temporary folder that
            lives as long as this object).

    Raises:
        ValueError: not a preset, a required file missing, a ``preset_version`` newer
            than :data:`PRESET_VERSION`, or unreadable JSON (one line, ending ``Received:``).

    Example:
    >>> preset = Preset("presets/mine")                    # doctest: +SKIP
    >>> head, names = preset.load_head(), preset.class_names()  # doctest: +SKIP
    """

    def __init__(self, path):
        self.path = Path(path).expanduser()
        self._unpacked = None
        self.folder = self._open()
        self.metadata = self._check()

    def __repr__(self) -> str:
        return f"Preset({os.fspath(self.path)!r})"

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def file(self, name: str) -> Path:
        """``PRESET/<name>`` (in the unpacked folder of an archive)."""
        return self.folder / name

    def _listing(self) -> str:
        return "files " + str(sorted(item.name for item in self.folder.iterdir()))

    def _open(self) -> Path:
        if self.path.is_dir():
            return self.path
        if not self.path.is_file():
            raise ValueError(f"{self.path}: preset not found. Received: no such file or directory")
        if not zipfile.is_zipfile(self.path):
            raise ValueError(f"{self.path}: not a preset (a folder, or a .zip of one). Received: a file that is not "
                             "a zip archive")
        self._unpacked = tempfile.TemporaryDirectory(prefix="stadnet_preset_")
        root = Path(self._unpacked.name)
        try:
            with zipfile.ZipFile(self.path) as archive:
                archive.extractall(root)
        except (zipfile.BadZipFile, OSError) as error:
            raise ValueError(f"{self.path}: the preset archive cannot be unpacked. Received: {error}") from None
        inner = [item for item in root.iterdir() if item.is_dir() and (item / METADATA_FILE).is_file()]
        return inner[0] if not (root / METADATA_FILE).is_file() and len(inner) == 1 else root

    def _check(self) -> dict:
        missing = [name for name in REQUIRED_FILES if not self.file(name).is_file()]
        if missing:
            raise ValueError(f"{self.path}: not a complete stadnet-keras preset: no {', '.join(missing)}. "
                             f"Received: {self._listing()}")
        metadata = read_json(self.file(METADATA_FILE), "the preset's metadata.json")
        if not isinstance(metadata, dict) or metadata.get("format") != PRESET_FORMAT:
            found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
            raise ValueError(f"{self.file(METADATA_FILE)}: not the metadata of a stadnet-keras preset (format "
                             f"{PRESET_FORMAT!r}). Received: format={found!r}")
        version = metadata.get("preset_version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            raise ValueError(f"{self.file(METADATA_FILE)}: `preset_version` must be a positive whole number. "
                             f"Received: preset_version={version!r}")
        if version > PRESET_VERSION:
            raise ValueError(f"{self.path}: preset_version {version} is newer than this stadnet-keras reads "
                             f"({PRESET_VERSION}); upgrade stadnet-keras. Received: preset_version={version}")
        return metadata

    def preprocessing(self) -> dict:
        """``preprocessing.json``: ``sequence_length``, ``crop_size``, ``layout``, ``pose_dim``, ``embedding_dim``, ..."""
        document = read_json(self.file(PREPROCESSING_FILE), "the preset's preprocessing.json")
        if not isinstance(document, dict):
            raise ValueError(f"{self.file(PREPROCESSING_FILE)}: expected a JSON object. Received: {type(document).__name__}")
        return document

    def _load_model(self, config_name: str, weights_name: str, what: str, check, expected: str):
        """The model of ``config_name`` + ``weights_name``, built only when ``check(config)`` and checked with ``check(model)``."""
        config = read_json(self.file(config_name), f"the {what}'s config")
        if not check(config):
            found = (config.get("registered_name") or config.get("class_name")) if isinstance(config, dict) else config
            raise ValueError(f"{self.file(config_name)}: the {what} cannot be built from its config: expected the "
                             f"config of {expected}. Received: {str(found)[:100]!r}")
        if not self.file(weights_name).is_file():
            raise ValueError(f"{self.path}: no {weights_name} (the {what}'s weights). Received: {self._listing()}")
        try:
            model = keras.saving.deserialize_keras_object(config, safe_mode=True)
        except Exception as error:  # noqa: BLE001 (Keras raises many kinds for a foreign config)
            reason = " ".join(str(error).split())[:300] or type(error).__name__
            raise ValueError(f"{self.file(config_name)}: the {what} cannot be built from its config. "
                             f"Received: {type(error).__name__}: {reason}") from None
        if not check(model):
            raise ValueError(f"{self.file(config_name)}: expected the config of {expected} as the {what}. "
                             f"Received: {type(model).__name__} {getattr(model, 'name', '')!r}")
        try:
            model.load_weights(os.fspath(self.file(weights_name)))
        except Exception as error:  # noqa: BLE001
            reason = " ".join(str(error).split())[:300] or type(error).__name__
            raise ValueError(f"{self.file(weights_name)}: the {what}'s weights do not load into its config "
                             f"(damaged file, or weights of another model). Received: {type(error).__name__}: {reason}") from None
        return model

    def load_head(self):
        """The :class:`~stadnet_keras.models.stadnet.StaDNetHead` (``config.json`` + ``model.weights.h5``)."""
        return self._load_model(CONFIG_FILE, WEIGHTS_FILE, "head", _is_head, "a StaDNetHead")

    def has_static_detector(self) -> bool:
        """Whether the preset holds a static detector (``static_detector.json``)."""
        return self.file(DETECTOR_CONFIG_FILE).is_file()

    def load_static_detector(self):
        """The static detector (``static_detector.json`` + weights): a
        :class:`~stadnet_keras.models.static_detector.StaticDetector`, or any model with its interface.

        Raises:
            ValueError: a head-only preset.
        """
        if not self.has_static_detector():
            raise ValueError(f"{self.path}: a head-only preset: no {DETECTOR_CONFIG_FILE} (the static detector that "
                             "recognising from video needs; save the preset with `static_detector=`). "
                             f"Received: {self._listing()}")
        return self._load_model(DETECTOR_CONFIG_FILE, DETECTOR_WEIGHTS_FILE, "static detector", _is_detector,
                                "a static detector (one S x S x 3 image input, layers embedding and static_gesture)")

    def class_names(self, num_classes: int | None = None) -> list[str]:
        """``class_names.json`` (``num_classes`` names when given, else any number)."""
        names = read_json(self.file(CLASS_NAMES_FILE), "the preset's class_names.json")
        if not isinstance(names, list) or (num_classes is not None and len(names) != int(num_classes)):
            size = len(names) if isinstance(names, list) else type(names).__name__
            expected = f"{int(num_classes)} " if num_classes is not None else ""
            raise ValueError(f"{self.file(CLASS_NAMES_FILE)}: expected a list of {expected}class names (one per "
                             f"output of the head). Received: {size}")
        return [str(name) for name in names]

    def layout(self) -> str:
        """The 97-d layout of the pose vectors (``preprocessing.json``'s ``layout``)."""
        layout = self.preprocessing().get("layout")
        if layout not in LAYOUTS:
            raise ValueError(f"{self.file(PREPROCESSING_FILE)}: `layout` must be one of {', '.join(LAYOUTS)}. "
                             f"Received: layout={layout!r}")
        return str(layout)

    def depth_weights(self) -> Path | None:
        """The preset's depth-estimator folder (``depth/``), or None when it holds none."""
        folder = self.file(DEPTH_DIR)
        return folder if folder.is_dir() else None

    def source(self) -> dict:
        """Where the preset came from: ``metadata.json``'s ``source`` (the run), and ``preset``, its path."""
        source = self.metadata.get("source")
        return {**(source if isinstance(source, dict) else {}), "preset": str(self.path.resolve())}

    def model_files(self) -> dict:
        """``{"head": model.weights.h5, "static_detector": static_detector.weights.h5}`` (the detector when held)."""
        files = {"head": self.file(WEIGHTS_FILE)}
        if self.has_static_detector():
            files["static_detector"] = self.file(DETECTOR_WEIGHTS_FILE)
        return files

    def model_metadata(self) -> dict:
        """``metadata.json``'s ``source``, ``training_data`` and ``metrics`` (those it holds)."""
        return {key: self.metadata[key] for key in ("source", "training_data", "metrics") if key in self.metadata}

    def depth_estimators(self):
        """The preset's :class:`~stadnet_keras.depth.estimators.DepthEstimators` (``depth/``), or None (none saved)."""
        from stadnet_keras.depth.estimators import DepthEstimators

        folder = self.depth_weights()
        if folder is None:
            return None
        try:
            return DepthEstimators.load(folder)
        except (FileNotFoundError, ValueError) as error:
            raise ValueError(f"{self.path}: the preset's depth estimators cannot be loaded. Received: {error}") from None


__all__ = [
    "PRESET_FORMAT",
    "PRESET_VERSION",
    "Preset",
    "is_preset",
    "save_preset",
]
