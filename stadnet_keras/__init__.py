"""stadnet-keras: a Keras 3 reproduction of StaDNet (Mazhar, Ramdani, Cherubini, Sensors 2021).

Static hand gestures (per frame, per hand) and dynamic upper-body gestures (per video)
from plain RGB video, through a pose-driven hard spatial attention (2D skeleton ->
learned depth -> hand crops) that feeds a CNN-LSTM.

Example:
>>> from stadnet_keras import build_stadnet_head  # doctest: +SKIP
>>> head = build_stadnet_head(num_classes=249)     # doctest: +SKIP

The public names below are imported lazily, so ``import stadnet_keras`` does not start
TensorFlow until a model is asked for. It does register every Keras class of the package
(package ``"stadnet_keras"``) as soon as Keras is imported, before or after it, so
``import keras, stadnet_keras`` is all ``keras.saving.load_model`` needs for any file the
package saves (:data:`SERIALIZABLE_MODULES`).
"""

from stadnet_keras.exports import import_with, lazy_exports

__version__ = "0.1.0"

_PUBLIC = {
    "PoseSequence": "stadnet_keras.pose.keypoints",
    "read_openpose_dir": "stadnet_keras.pose.openpose",
    "write_openpose_dir": "stadnet_keras.pose.openpose",
    "filter_pose": "stadnet_keras.pose.filter",
    "SkeletonFilter": "stadnet_keras.pose.filter",
    "body_pose_vector": "stadnet_keras.pose.descriptors",
    "hand_pose_vector": "stadnet_keras.pose.descriptors",
    "dynamic_features": "stadnet_keras.pose.descriptors",
    "load_depth_estimators": "stadnet_keras.depth.estimators",
    "video_features": "stadnet_keras.clip",
    "build_static_detector": "stadnet_keras.models.static_detector",
    "build_stadnet": "stadnet_keras.models.stadnet",
    "build_stadnet_head": "stadnet_keras.models.stadnet",
    "StaDNet": "stadnet_keras.models.stadnet",
    "StaDNetHead": "stadnet_keras.models.stadnet",
    "Recognizer": "stadnet_keras.inference",
    "StreamRecognizer": "stadnet_keras.inference",
}

#: the modules whose classes are ``keras.saving.register_keras_serializable(package="stadnet_keras")``
SERIALIZABLE_MODULES = ("stadnet_keras.models", "stadnet_keras.training.compiling")

__getattr__, __dir__, _names = lazy_exports(__name__, _PUBLIC)
__all__ = _names + ["__version__"]
import_with("keras", SERIALIZABLE_MODULES)
