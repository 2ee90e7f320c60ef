"""Keras models of StaDNet (paper §7; ``docs/architecture.md#models``).

- :func:`build_static_detector` — the static hand gesture detector ``g_sta``.
- :class:`StaDNet` (:func:`build_stadnet`) — the full model (hand crops + pose → dynamic
  and static gestures); :meth:`StaDNet.from_head` builds it from a trained head.
- :class:`StaDNetHead` (:func:`build_stadnet_head`) — the same dynamic part on
  precomputed embeddings.
- :func:`load_weights_by_name`, :func:`replace_classifier` — weight transfer.
- :class:`Preset`, :func:`save_preset` (:mod:`.presets`) — a trained model as one folder
  that ``StaDNetHead.from_preset`` / ``StaDNet.from_preset`` load.

Importing this package registers the custom layers (package ``"stadnet_keras"``), which
``keras.saving.load_model(..., safe_mode=True)`` needs; ``import stadnet_keras`` does it as
soon as Keras is imported.
"""

from stadnet_keras.models.stadnet import (
    FrameDistributed,
    FrameMask,
    FramePresence,
    PoseNormalization,
    StaDNet,
    StaDNetHead,
    build_stadnet,
    build_stadnet_head,
    load_weights_by_name,
    replace_classifier,
)
from stadnet_keras.models.presets import Preset, save_preset
from stadnet_keras.models.static_detector import (
    STATIC_CLASSES,
    StaticDetector,
    build_static_detector,
    static_class_names,
)

__all__ = [
    "STATIC_CLASSES",
    "FrameDistributed",
    "FrameMask",
    "FramePresence",
    "PoseNormalization",
    "Preset",
    "StaDNet",
    "StaDNetHead",
    "StaticDetector",
    "build_stadnet",
    "build_stadnet_head",
    "build_static_detector",
    "load_weights_by_name",
    "replace_classifier",
    "save_preset",
    "static_class_names",
]
