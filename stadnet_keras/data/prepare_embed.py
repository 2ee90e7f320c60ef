"""``stadnet prepare --embed DETECTOR``: embeddings written as the crops are made, no crop on disk.

``prepare`` normally stores both hand crops of every frame (the features file) and
``stadnet embed`` later runs the static detector over them. With ``--embed`` the
detector runs inside each prepare worker, on the crops of one video as soon as they
are cut (one batched call per hand and video, zero-padded to ``batch_size`` frames as
``stadnet embed`` pads them), and the part, the store and ``OUT`` hold the embeddings
schema (:func:`stadnet_keras.data.hdf5.embeddings_layout`): ``left_embedding``,
``right_embedding``, ``static_left`` / ``static_right`` probabilities, ``pose``,
``hand_present``, ``label``, ``length``, ``video``, ``split``, ``fps`` (and
``static_left_label`` / ``static_right_label`` with ``--static-labels``), with the
attributes ``stadnet embed`` writes (``kind = "embeddings"``, ``format_version`` 2,
provenance, ``detector`` = the detector's path, ``source_features = ""``: there is no
features file). ``stadnet train --embeddings OUT`` takes it as it is. The values equal
``prepare`` then ``embed`` on the same clips within float tolerance (the same crops
through the same model; tested).

Resume, shards and merge work as for features: the detector (path, SHA-256, batch
size) is part of the prepare settings (``PreparationConfig.embed``), so a rerun with another
detector is refused instead of mixing embeddings, and shards of one run merge.

The detector is handed to the workers as a picklable *embedder*: any object whose
``load()`` returns the loaded Keras model, such as :class:`DetectorFile` (its path and a
picklable loader: the models stage is not imported here, the caller passes the loader
that registers its layers). Each worker loads it once.

Example:
    ``stadnet prepare --folder clips/ --out embeddings.h5 --embed static/static_detector.keras``
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from stadnet_keras.data.embed import embed_frames
from stadnet_keras.data.hdf5 import POSE_DIM, embeddings_layout, embeddings_schema
from stadnet_keras.io import file_sha256
from stadnet_keras.parameters import check_crop_size


def embed_settings(detector, path, class_names: Sequence[str], batch_size: int = 64) -> dict:
    """``PreparationConfig.embed`` for a loaded detector saved at ``path``.

    Args:
        detector: the loaded static detector (outputs ``embedding`` and ``static_gesture``).
        path: its ``.keras`` file (recorded with its SHA-256: another file is another run).
        class_names: the names of its static classes.
        batch_size: frames per detector call (``static_detector.embed_batch_size``).

    Returns:
        ``{"detector", "sha256", "batch_size", "embedding_dim", "num_static",
        "static_class_names", "input_size"}``.

    Raises:
        ValueError: the detector lacks the two outputs, the names do not match its
            classes, or ``batch_size < 1``.
    """
    outputs = getattr(detector, "output", None)
    if not isinstance(outputs, dict) or not {"embedding", "static_gesture"} <= set(outputs):
        raise ValueError(f"{path}: a static detector must output 'embedding' and 'static_gesture'. Received: {outputs!r}")
    num_static = int(outputs["static_gesture"].shape[-1])
    names = [str(name) for name in class_names]
    if len(names) != num_static:
        raise ValueError(f"{path}: {num_static} static classes but {len(names)} class names. Received: {names}")
    if int(batch_size) < 1:
        raise ValueError(f"--embed batch size must be at least 1. Received: {batch_size}")
    return {"detector": str(Path(path).resolve()), "sha256": file_sha256(path), "batch_size": int(batch_size),
            "embedding_dim": int(outputs["embedding"].shape[-1]), "num_static": num_static,
            "static_class_names": names, "input_size": int(detector.input_shape[1])}


def check_embed_crop_size(crop_size: int, detector, path) -> None:
    """``prepare --embed``: the crops prepare cuts must be the detector's input side
    (:func:`stadnet_keras.parameters.check_crop_size`, one line naming both and ``--size``)."""
    size = int(detector.input_shape[1])
    check_crop_size(crop_size, "prepare (--size / prepare.crop_size)", size, f"the detector {path}",
                    f"give --size {size} (or --set prepare.crop_size={size})")


def embedded_schema(config) -> dict:
    """The embeddings schema of parts, store and output of ``prepare --embed`` (``config`` a PreparationConfig)."""
    embed = config.embed
    return embeddings_schema(config.sequence_length, embed["embedding_dim"], embed["num_static"], POSE_DIM,
                             static_labels=bool(config.static_labels))


def embedded_attributes(config, features_attrs: dict) -> dict:
    """The attributes of ``prepare --embed``'s output: those ``stadnet embed`` writes for ``features_attrs``."""
    embed = config.embed
    _schema, attrs = embeddings_layout(
        "prepare --embed", features_attrs, embed["embedding_dim"], embed["num_static"],
        static_class_names=embed["static_class_names"], detector=embed["detector"], source_features="",
        static_labels=bool(config.static_labels),
    )
    return attrs


def embed_video(detector, arrays: dict, batch_size: int) -> dict:
    """The embeddings-file fields of one prepared video (the padded arrays of ``VideoProcessor``).

    Returns:
        ``pose``, ``hand_present``, ``length``, ``fps``, ``video`` as given, the two
        embeddings and the two probability arrays ``(T, ·)`` float16, and the static
        labels renamed ``static_left_label`` / ``static_right_label`` when present.
    """
    copied = ("pose", "hand_present", "length", "fps", "video", "video_fingerprint")
    result = {name: arrays[name] for name in copied if name in arrays}
    for column, side in enumerate(("left", "right")):
        embeddings, probabilities = embed_frames(detector, arrays[side], arrays["hand_present"][:, column], batch_size)
        result[f"{side}_embedding"] = embeddings.astype(np.float16)
        result[f"static_{side}"] = probabilities.astype(np.float16)
        if f"static_{side}" in arrays:
            result[f"static_{side}_label"] = arrays[f"static_{side}"]
    return result


class EmbeddingProcessor:
    """A ``VideoProcessor`` whose videos come out as embeddings (one per worker process).

    Args:
        processor: the :class:`~stadnet_keras.data.prepare_video.VideoProcessor`.
        embedder: picklable; ``embedder.load()`` returns the static detector (loaded once, on first use).

    Raises:
        ValueError: (first video) the detector's input side differs from the crops.
    """

    def __init__(self, processor, embedder):
        self.processor = processor
        self.config = processor.config
        self.embedder = embedder
        self._detector = None

    @property
    def detector(self):
        if self._detector is None:
            detector = self.embedder.load()
            check_embed_crop_size(self.config.crop_size, detector, self.config.embed["detector"])
            self._detector = detector
        return self._detector

    def __call__(self, record) -> dict:
        arrays = self.processor(record)
        return embed_video(self.detector, arrays, int(self.config.embed["batch_size"]))

    def close(self) -> None:
        self.processor.close()


class DetectorFile:
    """The static detector of ``prepare --embed``, as the prepare workers receive it (picklable: a path and a loader).

    Args:
        path: the detector's ``.keras`` file (``stadnet train-static``).
        loader: picklable ``loader(path)`` -> the loaded model (a module-level function or a
            :func:`functools.partial` of one), run once in each process that calls :meth:`load`.
        class_names_of: ``class_names_of(detector)`` -> the names of its static classes.

    ``stadnet prepare`` gives the package's ``.keras`` loader, which registers the custom
    layers first, and the models stage's class names
    (:func:`stadnet_keras.commands.prepare.static_detector_file`).

    Raises:
        ValueError: no file at ``path``.

    Example:
    >>> embedder = static_detector_file("static/static_detector.keras")  # doctest: +SKIP
    >>> detector = embedder.load()                                       # in each worker, once
    """

    def __init__(self, path, loader, class_names_of):
        self.path = str(Path(path).resolve())
        self.loader = loader
        self.class_names_of = class_names_of
        if not Path(self.path).is_file():
            raise ValueError(f"{path}: static detector file not found (--embed). Received: a path that does not exist")

    def load(self):
        """The loaded detector (in the process that calls it; once)."""
        if getattr(self, "_model", None) is None:
            self._model = self.loader(self.path)
        return self._model

    def __getstate__(self):
        return {"path": self.path, "loader": self.loader, "class_names_of": self.class_names_of}  # a worker loads its own copy

    def settings(self, batch_size: int, crop_size: int) -> dict:
        """``PreparationConfig.embed`` for this detector (loads it once here to read its widths and classes).

        Raises:
            ValueError: its input side differs from ``crop_size``.
        """
        detector = self.load()
        check_embed_crop_size(crop_size, detector, self.path)
        return embed_settings(detector, self.path, self.class_names_of(detector), batch_size)
