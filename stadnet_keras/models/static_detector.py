"""The static hand gesture detector ``g_sta`` (paper §7, Eq. 10).

See ``docs/architecture.md#static-detector``.

One hand crop in, two things out: a 1024-d embedding (the last fully connected layer,
what StaDNet's recurrent part consumes) and the per-frame static gesture probabilities.

    image S×S×3 in [0, 1] ─► rescale to [−1, 1] ─► Inception V3 (no top, average pool)
        ─► Dense(1024, relu, "embedding") ─► dropout ─► Dense(n, softmax, "static_gesture")

The detector is a ``keras.Model`` subclass built functionally in ``__init__`` (the
keras-hub "backbone" pattern): ``get_config()`` returns the constructor arguments, so a
saved detector carries its crop size and class names, and reloading never downloads
ImageNet weights (the archive already holds the trained weights). The crop side is
``crop_size`` (:data:`stadnet_keras.parameters.CROP_SIZE` by default); detectors saved
before it had that name hold ``input_size``, which still loads.
"""

from __future__ import annotations

import os

import keras

from stadnet_keras.parameters import CROP_SIZE, EMBEDDING_DIM, STATIC_DROPOUT, check_crop_side

#: OpenSign's 10 static classes: 9 ASL signs and "none" (paper §4, Fig. 13).
STATIC_CLASSES = ("A", "F", "D", "L", "7", "5", "V", "W", "Y", "none")


def _resolve_weights(weights):
    """Maps the user's ``weights`` argument to (backbone weights, path to load after)."""
    if weights is None:
        return None, None
    if isinstance(weights, os.PathLike):
        weights = os.fspath(weights)
    if not isinstance(weights, str):
        raise ValueError(
            "`weights` must be 'imagenet', None/'none' or a path to a weights file. "
            f"Received: weights={weights!r}"
        )
    if weights.lower() == "none":
        return None, None
    if weights == "imagenet":
        return "imagenet", None
    if not os.path.exists(weights):
        raise ValueError(
            "`weights` must be 'imagenet', None/'none' or an existing weights file "
            f"(.weights.h5, .keras, or an Inception V3 no-top .h5). Received: weights={weights!r}"
        )
    return None, weights


def _holds_detector_weights(path):
    """True for weights of a whole detector (``.keras``, or a Keras 3 ``.weights.h5`` with
    the nested backbone), False for backbone-only files (e.g. Keras' legacy
    ``inception_v3_..._notop.h5`` or ``backbone.save_weights(...)``)."""
    if str(path).endswith(".keras"):
        return True
    from stadnet_keras.data.hdf5 import open_hdf5

    with open_hdf5(path, what="weights file") as handle:
        if "layer_names" in handle.attrs:  # legacy (Keras 2) topological weights file
            return False
        return "layers" in handle and "functional" in handle["layers"]


@keras.saving.register_keras_serializable(package="stadnet_keras")
class StaticDetector(keras.Model):
    """Static hand gesture detector ``g_sta``: Inception V3 + embedding + softmax.

    Prefer :func:`build_static_detector`, which has the same arguments.

    Args:
        crop_size: side ``S`` of the square input crops, at least 75 (``input_size``,
            its old name, is accepted too: detectors saved before the rename hold it).
        num_classes: number of static classes. ``None`` means ``len(class_names)``
            when class names are given, else 10 (``STATIC_CLASSES``).
        weights: ``"imagenet"`` (Keras downloads the Inception V3 ImageNet weights),
            ``None`` / ``"none"`` (random initialisation), or a path, loaded after the
            model is built: a ``.keras`` file or ``.weights.h5`` of a whole detector,
            or weights of the Inception V3 backbone alone (e.g. Keras'
            ``inception_v3_weights_tf_dim_ordering_tf_kernels_notop.h5``, for offline
            use), told apart by the file's layout.
        embedding_dim: width of the ``embedding`` layer (1024 in the paper).
        dropout: dropout rate between the embedding and the classifier.
        class_names: optional names of the static classes (stored in the config).
        name: model name.

    Call returns a dict ``{"embedding": (B, embedding_dim), "static_gesture": (B, n)}``.
    Inputs are RGB crops scaled to ``[0, 1]`` (divide uint8 images by 255).

    Example:
    ```python
    detector = StaticDetector(crop_size=75, num_classes=4, weights=None)
    outputs = detector(np.zeros((2, 75, 75, 3), "float32"))
    outputs["embedding"].shape  # (2, 1024)
    ```

    Reference:
    - Mazhar, Ramdani, Cherubini, "A Deep Learning Framework for Recognizing both
      Static and Dynamic Gestures", Sensors 2021, §7; Szegedy et al. 2016 (Inception V3).
    """

    def __init__(
        self,
        crop_size=CROP_SIZE,
        num_classes=None,
        weights=None,
        embedding_dim=EMBEDDING_DIM,
        dropout=STATIC_DROPOUT,
        class_names=None,
        name="static_detector",
        **kwargs,
    ):
        crop_size = check_crop_side(kwargs.pop("input_size", crop_size), "crop_size")
        if class_names is not None:
            class_names = tuple(str(class_name) for class_name in class_names)
            if num_classes is None:
                num_classes = len(class_names)
            if len(class_names) != int(num_classes):
                raise ValueError(
                    f"`class_names` must have `num_classes`={num_classes} entries. "
                    f"Received: {len(class_names)} class names {list(class_names)}"
                )
        if num_classes is None:
            num_classes = len(STATIC_CLASSES)
        num_classes = int(num_classes)
        if num_classes < 1:
            raise ValueError(f"`num_classes` must be at least 1. Received: num_classes={num_classes}")
        if not 0.0 <= float(dropout) < 1.0:
            raise ValueError(f"`dropout` must be in [0, 1). Received: dropout={dropout}")
        backbone_weights, weights_path = _resolve_weights(weights)

        # === Functional model ===
        image = keras.Input(shape=(crop_size, crop_size, 3), name="image")
        scaled = keras.layers.Rescaling(scale=2.0, offset=-1.0, name="rescale")(image)
        backbone = keras.applications.InceptionV3(
            include_top=False,
            weights=backbone_weights,
            input_shape=(crop_size, crop_size, 3),
            pooling="avg",
        )
        features = backbone(scaled)
        embedding = keras.layers.Dense(embedding_dim, activation="relu", name="embedding")(features)
        hidden = keras.layers.Dropout(dropout, name="embedding_dropout")(embedding)
        probabilities = keras.layers.Dense(num_classes, activation="softmax", name="static_gesture")(hidden)
        super().__init__(
            inputs=image,
            outputs={"embedding": embedding, "static_gesture": probabilities},
            name=name,
            **kwargs,
        )

        # === Config ===
        self.crop_size = crop_size
        self.num_classes = num_classes
        self.embedding_dim = int(embedding_dim)
        self.dropout = float(dropout)
        self.class_names = class_names

        if weights_path is not None:
            self._load_weights_file(weights_path, backbone)

    @property
    def input_size(self):
        """The old name of ``crop_size``."""
        return self.crop_size

    def _load_weights_file(self, path, backbone):
        target = self if _holds_detector_weights(path) else backbone
        try:
            target.load_weights(path)
        except Exception as error:  # noqa: BLE001 - re-raised with the file name
            what = "the static detector" if target is self else "its Inception V3 backbone"
            raise ValueError(
                f"{path}: could not load it as weights of {what} ({error}). Received: weights={path!r}"
            ) from error

    def get_config(self):
        # Weights are not part of the config: a saved model restores its own weights.
        return {
            "crop_size": self.crop_size,
            "num_classes": self.num_classes,
            "embedding_dim": self.embedding_dim,
            "dropout": self.dropout,
            "class_names": list(self.class_names) if self.class_names is not None else None,
            "name": self.name,
            "trainable": self.trainable,
        }

    @classmethod
    def from_config(cls, config):
        return cls(**config)


def build_static_detector(
    crop_size=CROP_SIZE,
    num_classes=None,
    weights="imagenet",
    embedding_dim=EMBEDDING_DIM,
    dropout=STATIC_DROPOUT,
    class_names=None,
    name="static_detector",
    **kwargs,
):
    """Builds the static hand gesture detector ``g_sta``.

    Args:
        crop_size: side ``S`` of the square hand crops (224 in the released code; ≥ 75).
        num_classes: number of static classes; ``None`` means ``len(class_names)`` if
            given, else 10 (``STATIC_CLASSES``).
        weights: ``"imagenet"`` (downloaded by Keras on first use), ``None`` or a path
            to a weights file (whole detector, or the Inception V3 backbone alone).
        embedding_dim: width of the ``embedding`` layer (1024).
        dropout: dropout rate before the classifier.
        class_names: optional class names, kept in the model's config.
        name: model name.
        **kwargs: more :class:`StaticDetector` arguments (``input_size``, the old name of
            ``crop_size``).

    Returns:
        A :class:`StaticDetector` (a ``keras.Model``): input ``(B, S, S, 3)`` in
        ``[0, 1]``, outputs ``{"embedding": (B, embedding_dim), "static_gesture": (B, n)}``.

    Example:
    ```python
    detector = build_static_detector(crop_size=75, num_classes=4, weights=None)
    ```
    """
    return StaticDetector(
        crop_size=crop_size,
        num_classes=num_classes,
        weights=weights,
        embedding_dim=embedding_dim,
        dropout=dropout,
        class_names=class_names,
        name=name,
        **kwargs,
    )


def static_class_names(detector):
    """Names of a detector's static classes: its ``class_names``, else ``STATIC_CLASSES``
    when it has 10 classes, else ``"0"``, ``"1"``, ….

    Args:
        detector: a :class:`StaticDetector` or any model with a ``static_gesture`` output.

    Returns:
        tuple of str, one per output column.
    """
    names = getattr(detector, "class_names", None)
    if names:
        return tuple(names)
    num_classes = int(detector.get_layer("static_gesture").units)
    if num_classes == len(STATIC_CLASSES):
        return STATIC_CLASSES
    return tuple(str(index) for index in range(num_classes))
