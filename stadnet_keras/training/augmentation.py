"""The static detector's training crops: background mask, augmentation and the batches ``fit`` reads.

A crop's *background mask* is the alpha channel when an image has one, else the pixels
that are exactly zero (outside the rotated hand crop, zero padding, and the corners a
rotation uncovers). :class:`Augmentation` rotates a training crop, paints a random
background (solid colour, smooth noise or a gradient) over that mask and changes its
brightness and contrast; horizontal flips are off by default because left and right
hands matter. :func:`crop_dataset_class` gives the ``keras.utils.PyDataset`` that reads and
augments the batches of a source (:mod:`stadnet_keras.training.static`) in threads,
every batch with the same shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stadnet_keras.batching import pad_rows


def background_mask(image, alpha=None):
    """Background pixels of a crop: ``alpha < 128`` when an alpha channel is given, else
    the pixels whose three channels are exactly zero.

    Args:
        image: ``(S, S, 3)`` uint8.
        alpha: optional ``(S, S)`` uint8 alpha channel.

    Returns:
        ``(S, S)`` bool, True = background.
    """
    if alpha is not None:
        return np.asarray(alpha) < 128
    return ~np.asarray(image).any(axis=-1)


@dataclass
class Augmentation:
    """Random changes applied to training crops.

    Args:
        max_rotation: rotations drawn uniformly in ``±max_rotation`` degrees.
        brightness: gain drawn in ``1 ± brightness`` and offset in ``±brightness·64``.
        background_probability: chance of painting a random background over the mask.
        flip: mirror horizontally with probability 0.5 (off: left / right hands matter).
    """

    max_rotation: float = 15.0
    brightness: float = 0.3
    background_probability: float = 0.5
    flip: bool = False

    @staticmethod
    def rotate(image, mask, angle):
        """Rotates a crop and its background mask by ``angle`` degrees about the centre;
        the uncovered corners become background."""
        import cv2

        size = image.shape[0]
        matrix = cv2.getRotationMatrix2D((size / 2 - 0.5, size / 2 - 0.5), float(angle), 1.0)
        image = cv2.warpAffine(image, matrix, (size, size), flags=cv2.INTER_LINEAR, borderValue=0)
        mask = cv2.warpAffine(mask.astype("uint8"), matrix, (size, size), flags=cv2.INTER_NEAREST, borderValue=1) > 0
        return image, mask

    def __call__(self, image, mask, rng):
        """Returns the augmented ``(S, S, 3)`` uint8 crop."""
        size = image.shape[0]
        if self.max_rotation > 0:
            image, mask = self.rotate(image, mask, rng.uniform(-self.max_rotation, self.max_rotation))
        if mask.any() and rng.random() < self.background_probability:
            image = np.where(mask[..., None], random_background(size, rng), image)
        if self.brightness > 0:
            gain = rng.uniform(1 - self.brightness, 1 + self.brightness)
            offset = rng.uniform(-self.brightness, self.brightness) * 64
            image = np.clip(image.astype("float32") * gain + offset, 0, 255).astype("uint8")
        if self.flip and rng.random() < 0.5:
            image = image[:, ::-1]
        return np.ascontiguousarray(image)


def random_background(size, rng):
    """A random ``(size, size, 3)`` uint8 background: solid colour, smooth colour noise
    or a linear gradient between two colours."""
    import cv2

    kind = rng.integers(3)
    if kind == 0:
        return np.broadcast_to(rng.integers(0, 256, 3, dtype=np.uint8), (size, size, 3)).copy()
    if kind == 1:
        coarse = rng.integers(0, 256, (max(2, size // 16), max(2, size // 16), 3), dtype=np.uint8)
        return cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)
    start, stop = rng.uniform(0, 255, 3), rng.uniform(0, 255, 3)
    direction = rng.uniform(-1, 1, 2)
    yy, xx = np.mgrid[0:size, 0:size] / max(size - 1, 1)
    weight = direction[0] * xx + direction[1] * yy
    weight = (weight - weight.min()) / max(float(np.ptp(weight)), 1e-6)
    return (start + weight[..., None] * (stop - start)).astype("uint8")


def crop_dataset_class():
    """The ``keras.utils.PyDataset`` class of the static detector's crop batches (Keras imported on first use)."""
    import keras

    class StaticCropDataset(keras.utils.PyDataset):
        """Batches ``(images float32 in [0, 1], labels int32)`` read lazily from a source."""

        def __init__(self, source, indices, batch_size, size, augmentation=None, shuffle=False, seed=0, workers=2,
                     full_batches=None):
            # batches are read and augmented by `workers` threads ahead of the training step (the decoding
            # and augmentation release the GIL); each batch draws from its own generator, seeded by
            # (seed, epoch, batch), so the result does not depend on which thread made it.
            # full_batches: "drop" leaves out the last partial batch (training: shuffled anew each epoch),
            # "pad" fills it with zero images (prediction: slice the outputs); either way every call has
            # the same shape and Keras traces its step function once (a second trace of Inception V3
            # costs more than the step itself)
            super().__init__(workers=int(workers), use_multiprocessing=False)
            self.source, self.indices = source, np.asarray(indices, "int64")
            self.batch_size, self.size = int(batch_size), int(size)
            self.full_batches = full_batches if len(self.indices) >= self.batch_size or full_batches == "pad" else None
            self.augmentation, self.shuffle, self.seed = augmentation, shuffle, int(seed)
            self.epoch = 0
            self.order = np.random.default_rng([self.seed, 0]).permutation(self.indices) if shuffle else self.indices

        def __len__(self):
            if self.full_batches == "drop":
                return len(self.indices) // self.batch_size
            return math.ceil(len(self.indices) / self.batch_size)

        def __getitem__(self, batch_index):
            chosen = self.order[batch_index * self.batch_size : (batch_index + 1) * self.batch_size]
            rng = np.random.default_rng([self.seed, self.epoch, int(batch_index)])
            images = np.zeros((len(chosen), self.size, self.size, 3), "float32")
            labels = self.source.labels[chosen].astype("int32")
            for slot, index in enumerate(chosen):
                image, mask = self.source.load(int(index), self.size)
                if self.augmentation is not None:
                    image = self.augmentation(image, mask, rng)
                images[slot] = image.astype("float32") / 255.0
            if self.full_batches == "pad":
                return pad_rows(images, self.batch_size), pad_rows(labels, self.batch_size)
            return images, labels

        def on_epoch_end(self):
            self.epoch += 1
            if self.shuffle:
                self.order = np.random.default_rng([self.seed, self.epoch]).permutation(self.indices)

    return StaticCropDataset
