"""Test helpers for tests/data (importable by spawned worker processes as ``tests.data.helpers``)."""

from __future__ import annotations

import numpy as np


class ConstantDepth:
    """A picklable stand-in for the depth estimators: every depth is ``depth`` metres."""

    def __init__(self, depth: float = 1.5):
        self.depth = float(depth)

    def predict(self, body_ref):
        frames = np.asarray(body_ref).shape[0]
        value = np.full(frames, self.depth, np.float32)
        return {"neck": value, "left": value.copy(), "right": value.copy()}


class BodyScaledDepth:
    """Depth from the shoulder width (a crude but pose-dependent estimator, picklable)."""

    def predict(self, body_ref):
        body = np.asarray(body_ref, np.float32)
        both = (body[:, 2, 2] > 0) & (body[:, 5, 2] > 0)
        width = np.linalg.norm(body[:, 2, :2] - body[:, 5, :2], axis=-1)
        depth = np.where(both & (width > 1), 1060.0 * 0.36 / np.maximum(width, 1.0), 1.5).astype(np.float32)
        return {"neck": depth, "left": depth.copy(), "right": depth.copy()}


def random_features(path, num_samples=10, size=8, sequence_length=6, splits=None, labels=None, seed=0,
                    class_names=("a", "b", "c"), static=False, video_prefix="v"):
    """Write a small features file of random content; returns the arrays written."""
    from stadnet_keras.data.hdf5 import features_writer

    rng = np.random.default_rng(seed)
    labels = np.asarray(labels if labels is not None else rng.integers(0, len(class_names), num_samples), np.int32)
    splits = list(splits) if splits is not None else ["train"] * num_samples
    arrays = {
        "pose": rng.normal(size=(num_samples, sequence_length, 129)).astype(np.float32),
        "left": rng.integers(0, 256, size=(num_samples, sequence_length, size, size, 3), dtype=np.uint8),
        "right": rng.integers(0, 256, size=(num_samples, sequence_length, size, size, 3), dtype=np.uint8),
        "hand_present": rng.integers(0, 2, size=(num_samples, sequence_length, 2), dtype=np.uint8),
        "label": labels,
        "length": rng.integers(1, sequence_length + 4, size=num_samples).astype(np.int16),
        "video": np.array([f"{video_prefix}/{index:03d}.avi" for index in range(num_samples)], object),
        "split": np.array(splits, object),
        "fps": np.full(num_samples, 10.0, np.float32),
    }
    if static:
        arrays["static_left"] = rng.integers(-1, 10, size=(num_samples, sequence_length)).astype(np.int16)
        arrays["static_right"] = rng.integers(-1, 10, size=(num_samples, sequence_length)).astype(np.int16)
    with features_writer(path, num_samples, size, class_names, sequence_length=sequence_length, fps=10.0,
                         static_labels=static) as writer:
        for index in range(num_samples):
            writer.write(index, **{name: value[index] for name, value in arrays.items()})
    return arrays


class CrashOnceDepth(BodyScaledDepth):
    """Kills its worker process the first time it is used (marker file), then behaves normally."""

    def __init__(self, marker):
        self.marker = str(marker)

    def predict(self, body_ref):
        import os

        if not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(3)
        return super().predict(body_ref)
