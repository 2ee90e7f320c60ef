"""Learned depth estimators f_n, f_l, f_r (§5.1.3, §5.2.2) and their physically generated pairs.

* :mod:`stadnet_keras.depth.synthetic` (NumPy): 3D upper-body generator and pinhole
  projection, ``generate_depth_pairs``, ``build_pose``, ``place_pose``,
  ``project_upper_body``.
* :mod:`stadnet_keras.depth.estimators` (Keras): ``build_depth_estimator``,
  ``DepthEstimators``, ``load_depth_estimators``.

Training them (``train_depth_estimators``, ``stadnet train-depth``) is
:mod:`stadnet_keras.training.depth`.

Names are imported lazily so that ``import stadnet_keras.depth.synthetic`` does not load
Keras.
"""

from stadnet_keras.exports import lazy_exports

_EXPORTS = {
    "KINECT_V2": "synthetic",
    "PinholeCamera": "synthetic",
    "Anthropometry": "synthetic",
    "generate_depth_pairs": "synthetic",
    "build_pose": "synthetic",
    "place_pose": "synthetic",
    "project_upper_body": "synthetic",
    "build_depth_estimator": "estimators",
    "DepthEstimators": "estimators",
    "load_depth_estimators": "estimators",
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, {name: '.' + module for name, module in _EXPORTS.items()})
