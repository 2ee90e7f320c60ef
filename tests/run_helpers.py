"""A tiny training run directory (real Keras models, tiny sizes) for inference and streaming tests."""

import numpy as np

CLASS_NAMES = ["circle-5", "circle-A", "swipe-5", "swipe-A"]
SIZE = 75
EMBEDDING_DIM = 16


def tiny_depth_estimators():
    """Real ``DepthEstimators`` with tiny MLPs whose kernels are zero: a constant 1.4 m where valid."""
    from stadnet_keras.depth.estimators import DepthEstimators, build_depth_estimator

    models = [build_depth_estimator(dim, hidden_units=(8, 8), output_bias=1.4, name=name)
              for dim, name in ((97, "neck"), (54, "left"), (54, "right"))]
    for model in models:
        for layer in model.layers:
            if getattr(layer, "kernel", None) is not None:
                layer.kernel.assign(np.zeros(layer.kernel.shape, "float32"))
    return DepthEstimators(*models)


def make_tiny_run(root, class_names=CLASS_NAMES, size=SIZE, embedding_dim=EMBEDDING_DIM, seed=0):
    """Write ``root/run`` through :class:`RunDirectory`'s write side (head.keras,
    static_detector.keras, class_names.json, data.json, config.yaml) and ``root/depth``;
    return ``{"run", "depth_dir", "depth", "detector", "head"}``."""
    import keras

    from stadnet_keras.config import load_config
    from stadnet_keras.models.stadnet import build_stadnet_head
    from stadnet_keras.models.static_detector import build_static_detector
    from stadnet_keras.training.run_directory import RunDirectory

    run = RunDirectory(root / "run").create()
    keras.utils.set_random_seed(seed)
    detector = build_static_detector(crop_size=size, weights=None, embedding_dim=embedding_dim)
    head = build_stadnet_head(len(class_names), sequence_length=40, embedding_dim=embedding_dim, pose_units=8,
                              fusion_units=8, rnn_units=(8,), dynamic_units=8)
    detector_path = root / "static_detector.keras"
    detector.save(detector_path)
    run.copy_static_detector(detector_path)
    run.export_head(head)
    run.write_class_names(class_names)
    run.write_data({"embeddings": [], "static_detector": str(detector_path), "layout": "paper"})
    config = load_config("demo", overrides=["model.pose_units=8", "model.fusion_units=8", "model.rnn_units=[8]",
                                            "model.dynamic_units=8", f"model.embedding_dim={embedding_dim}"])
    run.write_config(config)
    depth = tiny_depth_estimators()
    depth_dir = depth.save(root / "depth")
    return {"run": run.path, "depth_dir": depth_dir, "depth": depth, "detector": detector, "head": head}
