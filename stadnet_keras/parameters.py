"""The pipeline's parameters, each stated once: crop side, Inception V3's minimum, ``T``, widths.

The crop side ``S``, Inception V3's minimum, ``T`` and the head's widths, and the two
checks made on the crop side (:func:`check_crop_side`, :func:`check_crop_size`).

Every stage reads its defaults here: the hand crops (:mod:`stadnet_keras.hands`,
:mod:`stadnet_keras.clip`), the fixed-length sequences (:mod:`stadnet_keras.data.sequences`),
the config dataclasses (:mod:`stadnet_keras.config`, whose defaults a command uses without
``--config``) and the model constructors (:mod:`stadnet_keras.models`). The module imports
nothing, so the NumPy stages and the keras-free config can read it. The YAML presets
(``stadnet_keras/configs/*.yaml``) state every value again on purpose: a preset is a whole
pipeline in one document.

Where the values come from:

- ``CROP_SIZE`` 224: the released code's 224 × 224 hand crops (the paper does not state ``S``);
- ``MIN_CROP_SIZE`` 75: the smallest input of Keras' Inception V3 without its top;
- ``SEQUENCE_LENGTH`` 40: ``T``, frames per clip (paper §6.2);
- ``EMBEDDING_DIM`` 1024: the static detector's embeddings (paper §4, §7) and
  ``FUSION_DROPOUT`` 0.85 after ``fusion_fc`` (paper §10); ``RNN_UNITS`` three blocks of
  1024 as in the released code (there GRU, ``cell="gru"``; the paper's text says LSTM);
  ``POSE_DIM`` 129: ``x_dyn`` (paper §6.1); the other widths are not stated in the paper.

Example:
>>> from stadnet_keras.parameters import CROP_SIZE, SEQUENCE_LENGTH, check_crop_size
>>> CROP_SIZE, SEQUENCE_LENGTH
(224, 40)
>>> check_crop_size(75, "features.h5", CROP_SIZE, "--input-size", "leave --input-size unset")
Traceback (most recent call last):
...
ValueError: features.h5: 75-px hand crops; --input-size: 224 px (crops are never resized silently); leave --input-size unset. Received: crop size 75, detector input 224
"""

from __future__ import annotations

# --------------------------------------------------------------------------- hand crops
#: The side ``S`` of the square hand crops, pixels (``prepare.crop_size``; the detector's input).
CROP_SIZE = 224
#: Inception V3 without its top needs at least ``75 × 75`` inputs.
MIN_CROP_SIZE = 75

# --------------------------------------------------------------------------- sequences
#: Frames per clip ``T`` (symmetric pad / trim, :mod:`stadnet_keras.data.sequences`).
SEQUENCE_LENGTH = 40

# --------------------------------------------------------------------------- static detector
#: Width of the static detector's ``embedding`` layer (the head's ``embedding_dim``).
EMBEDDING_DIM = 1024
#: Dropout between the static detector's embedding and its classifier.
STATIC_DROPOUT = 0.5

# --------------------------------------------------------------------------- StaDNet head
#: Width of ``x_dyn``, the head's pose input.
POSE_DIM = 129
#: Width of ``pose_fc``.
POSE_UNITS = 256
#: Width of ``fusion_fc``.
FUSION_UNITS = 1024
#: Widths of the stacked recurrent blocks ``rnn_1 … rnn_n``.
RNN_UNITS = (1024, 1024, 1024)
#: Recurrent cell: ``lstm`` (paper) or ``gru`` (released code).
CELL = "lstm"
#: Width of ``dynamic_fc``.
DYNAMIC_UNITS = 512
#: Dropout after ``fusion_fc``.
FUSION_DROPOUT = 0.85
#: Dropout after ``dynamic_fc``.
DROPOUT = 0.5


def check_crop_side(size, name: str = "size") -> int:
    """``size`` as an int when it is a whole number of at least :data:`MIN_CROP_SIZE` pixels.

    Args:
        size: a crop side.
        name: the argument, for the message (``"size"``, ``"crop_size"``).

    Raises:
        ValueError: one line naming the argument and Inception V3's minimum.

    Example:
    >>> check_crop_side(96.0)
    96
    >>> check_crop_side(64, "crop_size")
    Traceback (most recent call last):
    ...
    ValueError: `crop_size` must be a whole number of at least 75 pixels (Inception V3's smallest input). Received: crop_size=64
    """
    if isinstance(size, bool) or int(size) != size or int(size) < MIN_CROP_SIZE:
        raise ValueError(f"`{name}` must be a whole number of at least {MIN_CROP_SIZE} pixels (Inception V3's smallest "
                         f"input). Received: {name}={size}")
    return int(size)


def check_crop_size(data_size: int, data_name: str, detector_size: int, detector_name: str, fix: str) -> None:
    """Raise when hand crops and a static detector disagree on the crop side (crops are never resized).

    The one check of every place that pairs crops with a detector: ``train-static`` (a
    features file against ``--input-size``), ``embed`` (a features file against the
    detector), ``prepare --embed`` (``--size`` against the detector), ``predict`` and
    ``stream`` (a given config against the run's detector).

    Args:
        data_size: crop side of the data (a features file's ``S``, a config's crop size).
        data_name: what holds those crops, e.g. ``"features.h5"``.
        detector_size: the detector's input side.
        detector_name: what states it, e.g. ``"--input-size"`` or ``"the detector static.keras"``.
        fix: the option that fixes it, e.g. ``"leave --input-size unset"``.

    Raises:
        ValueError: one line naming both values and the fix.
    """
    if int(data_size) != int(detector_size):
        raise ValueError(
            f"{data_name}: {int(data_size)}-px hand crops; {detector_name}: {int(detector_size)} px (crops are never "
            f"resized silently); {fix}. Received: crop size {int(data_size)}, detector input {int(detector_size)}"
        )
