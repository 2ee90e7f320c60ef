"""Train the static hand gesture detector ``g_sta`` on crops: the work of ``stadnet train-static``.

Two kinds of training data:

- a **folder per class**: ``ROOT/<label>/*.jpg|jpeg|png|bmp`` (files directly in
  ``ROOT`` and hidden folders are ignored) of **photos of people** or of **ready hand
  crops** (``photos``, ``--photos auto|people|crops``; ``auto``, the default, decides per
  image: one within 2 % of square with no body in it is a crop). The hand of a photo of
  people is found and cropped as the video pipeline does
  (:mod:`stadnet_keras.data.hand_photos`): the crops go to ``OUT/hand_crops/``, a table
  of them to ``OUT/hand_crops.csv``, and the photos with no hand found to
  ``OUT/failures.csv`` and standard error. A ready crop is used as it is: zero-padded to
  a square, then resized to ``--input-size``; a PNG's alpha channel, when present, marks
  the background (alpha < 128);
- a **features HDF5** (``stadnet prepare``) with per-frame static labels
  ``static_left``, ``static_right`` ``(N, T) i2`` (−1 = unknown): every frame and hand
  with a label ≥ 0 (and ``hand_present`` set, when the file has it) is one crop. Class
  names come from the ``static_class_names`` attribute.

Augmentation (training crops only): small rotations (``--max-rotation``, degrees),
brightness / contrast changes, and random backgrounds (solid colour, smooth noise or
a gradient) painted over the *background mask*: the alpha channel when given, else the
pixels that are exactly zero (outside the rotated hand crop, zero padding, and the
corners a rotation uncovers). Horizontal flips are off by default because left and
right hands matter (``--flip`` turns them on). The augmentation and the batches
(:mod:`stadnet_keras.training.augmentation`), the BatchNorm handling
(:mod:`stadnet_keras.training.batch_norm`) and the compile settings
(:mod:`stadnet_keras.training.compiling`) have their own modules; this one holds the data
sources and the training run.

Validation: the file's ``valid`` split for an HDF5 file (``test`` samples are never
used), otherwise a stratified random ``--validation-split``. ``frame_stride`` (features
files) trains on the crops of every k-th frame only: neighbouring frames of a clip are
near copies, so an epoch costs k times less for nearly the same variety (the reported
validation keeps every frame). The output folder gets:

- ``static_detector.keras`` — the trained detector (class names in its config), written
  last, so its presence means the run finished;
- ``metrics.json`` — accuracy, per-class accuracy, raw and normalised confusion, sizes,
  settings, training history, and the evaluated items with their predicted classes;
- ``confusion.csv`` — the row-normalised confusion matrix (rows = true class);
- ``confusion.png`` — the same as a heat map;
- ``history.csv`` — per-epoch loss / accuracy.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import threading
from pathlib import Path

import numpy as np

from stadnet_keras import figures, metrics as metrics_lib
from stadnet_keras.data.hand_photos import CROPS_FOLDER, check_photo_mode
from stadnet_keras.io import atomic_path, atomic_write_text
from stadnet_keras.parameters import CROP_SIZE, EMBEDDING_DIM, STATIC_DROPOUT
from stadnet_keras.training.augmentation import Augmentation, background_mask, crop_dataset_class, random_background
from stadnet_keras.training.batch_norm import RECALIBRATION_BATCH, override_batch_norm_momentum, recalibrate_batch_norm
from stadnet_keras.training.compiling import FusedAdam, compile_for_fit, without_graph_optimizer
from stadnet_keras.training.progress import keras_verbosity
from stadnet_keras.video import read_image

logger = logging.getLogger(__name__)

#: the public names: Augmentation, background_mask and the BatchNorm and grappler helpers live in
#: augmentation.py, batch_norm.py and compiling.py and are importable from here too
__all__ = ["Augmentation", "FeaturesSource", "FolderSource", "IMAGENET_NOTOP_FILE", "background_mask", "build_detector",
           "every_kth_frame", "open_source", "override_batch_norm_momentum", "random_background",
           "recalibrate_batch_norm", "train_static_detector", "without_graph_optimizer"]

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp")
VALID_SPLITS = ("valid", "validation", "val")


# ---------------------------------------------------------------------------------------
# Data sources
# ---------------------------------------------------------------------------------------


def _square(image):
    """Zero-pads an image (H, W, C) to a centred square."""
    height, width = image.shape[:2]
    side = max(height, width)
    if height == width:
        return image
    padded = np.zeros((side, side) + image.shape[2:], image.dtype)
    top, left = (side - height) // 2, (side - width) // 2
    padded[top : top + height, left : left + width] = image
    return padded


def _resize(image, size):
    import cv2

    if image.shape[0] == size and image.shape[1] == size:
        return image
    interpolation = cv2.INTER_AREA if image.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(image, (size, size), interpolation=interpolation)


class FolderSource:
    """Images in ``root/<label>/*`` (one folder per class, sorted names = class order).

    :meth:`from_files` makes one of given images (the hand crops of photos of people).
    """

    def __init__(self, root):
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.root}: image folder not found")
        class_names, paths, labels = [], [], []
        for folder in sorted(entry for entry in self.root.iterdir() if entry.is_dir() and not entry.name.startswith(".")):
            images = sorted(path for path in folder.iterdir() if path.suffix.lower() in IMAGE_EXTENSIONS)
            if not images:
                continue
            label = len(class_names)
            class_names.append(folder.name)
            paths.extend(images)
            labels.extend([label] * len(images))
        if len(class_names) < 2:
            raise ValueError(
                f"{self.root}: need at least 2 class folders holding images (*.jpg, *.png, …). "
                f"Received: {len(class_names)} ({class_names})"
            )
        self.class_names = tuple(class_names)
        self.paths = paths
        self.labels = np.asarray(labels, "int64")
        self.description = str(self.root)

    @classmethod
    def from_files(cls, root, class_names, paths, labels, description=None):
        """A source of the images ``paths`` (inside ``root``) with class indices ``labels``.

        Raises:
            ValueError: fewer than 2 classes hold an image.

        Example:
        >>> FolderSource.from_files("crops/", ("fist", "palm"), ["crops/fist/1.png", "crops/palm/2.png"], [0, 1])  # doctest: +SKIP
        """
        source = cls.__new__(cls)
        source.root = Path(root)
        source.class_names = tuple(class_names)
        source.paths = [Path(path) for path in paths]
        source.labels = np.asarray(labels, "int64").reshape(-1)
        source.description = str(description if description is not None else root)
        if len(source.paths) != len(source.labels):
            raise ValueError(f"{source.description}: one label per image is needed. "
                             f"Received: {len(source.paths)} images, {len(source.labels)} labels")
        used = sorted({source.class_names[label] for label in source.labels.tolist()})
        if len(used) < 2:
            raise ValueError(f"{source.description}: need images of at least 2 classes. Received: {len(used)} ({used})")
        return source

    def __len__(self):
        return len(self.paths)

    def item_name(self, index):
        """The image's path relative to the root."""
        return self.paths[index].relative_to(self.root).as_posix()

    def load(self, index, size):
        """Returns ``(image (S, S, 3) uint8 RGB, background mask (S, S) bool)``."""
        rgb, alpha = read_image(self.paths[index])
        if alpha is not None:
            alpha = _resize(_square(alpha), size)
        image = _resize(_square(rgb), size)
        return image, background_mask(image, alpha)

    def split(self, validation_split, rng):
        """Stratified random split: indices (train, validation)."""
        train, valid = [], []
        for label in range(len(self.class_names)):
            members = rng.permutation(np.flatnonzero(self.labels == label))
            count = int(round(len(members) * validation_split))
            if validation_split > 0 and len(members) >= 2:
                count = min(max(count, 1), len(members) - 1)
            valid.extend(members[:count].tolist())
            train.extend(members[count:].tolist())
        return np.sort(np.asarray(train, "int64")), np.sort(np.asarray(valid, "int64"))


#: h5py chunk cache per crop dataset while the static detector reads a features file
#: (each of ``left`` / ``right``): the demo's 104 videos of 75-px crops are 70 MB a hand
CROP_CHUNK_CACHE_BYTES = 256 * 2**20


class FeaturesSource:
    """Labelled hand crops of a features HDF5 (per-frame ``static_left`` / ``static_right``)."""

    def __init__(self, path):
        from stadnet_keras.data.hdf5 import open_hdf5

        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: features file not found")
        with open_hdf5(self.path, what="features file") as handle:
            for name in ("left", "right", "static_left", "static_right"):
                if name not in handle:
                    raise ValueError(
                        f"{self.path}: training the static detector needs per-frame static labels; "
                        f"dataset {name!r} is missing. Received: datasets {sorted(handle)}"
                    )
            count, steps = handle["left"].shape[:2]
            static_labels = np.stack([handle["static_left"][...], handle["static_right"][...]], axis=-1)
            if static_labels.shape != (count, steps, 2):
                raise ValueError(
                    f"{self.path}: 'static_left'/'static_right' must be (N, T) = {(count, steps)}. "
                    f"Received: {handle['static_left'].shape}, {handle['static_right'].shape}"
                )
            usable = static_labels >= 0
            if "hand_present" in handle:
                usable &= handle["hand_present"][...].astype(bool)
            splits = None
            if "split" in handle:
                splits = np.asarray([value.decode() if isinstance(value, bytes) else str(value) for value in handle["split"][...]])
            names = handle.attrs.get("static_class_names")
        sample, frame, side = np.nonzero(usable)
        if len(sample) == 0:
            raise ValueError(f"{self.path}: no frame has a static label >= 0 with its hand present. Received: 0 labelled crops")
        self.sample, self.frame, self.side = sample, frame, side
        self.labels = static_labels[sample, frame, side].astype("int64")
        if names is not None:
            names = json.loads(names.decode() if isinstance(names, bytes) else names) if isinstance(names, (str, bytes)) else list(names)
        else:
            from stadnet_keras.models.static_detector import STATIC_CLASSES

            top = int(self.labels.max()) + 1
            names = list(STATIC_CLASSES) if top <= len(STATIC_CLASSES) else [str(index) for index in range(top)]
        if int(self.labels.max()) >= len(names):
            raise ValueError(
                f"{self.path}: static label {int(self.labels.max())} has no name in static_class_names "
                f"({len(names)} names). Received: static_class_names={names}"
            )
        self.class_names = tuple(str(name) for name in names)
        self.splits = splits
        self.description = str(self.path)
        self._handle = None
        self._opening = threading.Lock()  # the batches are read by several threads

    def __len__(self):
        return len(self.labels)

    def item_name(self, index):
        """``"<sample>:<frame>:<left|right>"``."""
        return f"{self.sample[index]}:{self.frame[index]}:{'left' if self.side[index] == 0 else 'right'}"

    def load(self, index, size):
        """Returns ``(image (S, S, 3) uint8 RGB, background mask (S, S) bool)``."""
        with self._opening:
            if self._handle is None:  # opened once; the two crop datasets looked up once (JPEG / PNG decoded)
                from stadnet_keras.data.crops_codec import crop_dataset
                from stadnet_keras.data.hdf5 import open_hdf5

                # a whole video's crops are one chunk: with h5py's 1 MiB cache a shuffled batch
                # decompressed a chunk for every crop (1.6 ms each at 75 px, 51 ms a batch); this
                # cache keeps the chunks already read, so each is decompressed about once an epoch
                self._handle = open_hdf5(self.path, what="features file", cache_bytes=CROP_CHUNK_CACHE_BYTES,
                                         cache_slots=100_003)
                self._crops = (crop_dataset(self._handle, "left"), crop_dataset(self._handle, "right"))
        dataset = self._crops[int(self.side[index])]
        image = _resize(np.asarray(dataset[self.sample[index], self.frame[index]]), size)
        return image, background_mask(image)

    def split(self, validation_split, rng):
        """The file's ``valid`` split when it has one (``test`` excluded), else a random
        split by video (so frames of one video never fall on both sides)."""
        samples = self.sample
        if self.splits is not None:
            split_of_crop = self.splits[samples]
            is_valid = np.isin(split_of_crop, VALID_SPLITS)
            is_train = split_of_crop == "train"
            if is_valid.any() and is_train.any():
                return np.flatnonzero(is_train), np.flatnonzero(is_valid)
            candidates = ~np.isin(split_of_crop, ("test",))
        else:
            candidates = np.ones(len(samples), bool)
        videos = np.unique(samples[candidates])
        shuffled = rng.permutation(videos)
        count = int(round(len(videos) * validation_split))
        if validation_split > 0 and len(videos) >= 2:
            count = min(max(count, 1), len(videos) - 1)
        valid_videos = shuffled[:count]
        in_valid = np.isin(samples, valid_videos)
        return np.flatnonzero(candidates & ~in_valid), np.flatnonzero(candidates & in_valid)

    def close(self):
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def every_kth_frame(source, indices, stride: int):
    """The items of ``indices`` whose frame is a multiple of ``stride`` (features sources;
    an image folder has no frames: ``indices`` unchanged).

    Example:
    >>> every_kth_frame(source, np.arange(len(source)), 3)  # doctest: +SKIP
    """
    indices = np.asarray(indices, "int64")
    if int(stride) <= 1 or not hasattr(source, "frame"):
        return indices
    return indices[source.frame[indices] % int(stride) == 0]


def open_source(data):
    """A :class:`FolderSource` for a folder, a :class:`FeaturesSource` for an HDF5 file."""
    data = Path(data)
    if data.is_dir():
        return FolderSource(data)
    if data.suffix.lower() in (".h5", ".hdf5") or data.is_file():
        return FeaturesSource(data)
    raise FileNotFoundError(f"{data}: neither an image folder nor a features HDF5 file")


def _photo_source(source, out, crop_size, photos, cropper, verbose):
    """``(FolderSource of the hand crops, HandCrops)`` of a folder of photos (``out/hand_crops/``)."""
    from stadnet_keras.data.hand_photos import HandPhotoCropper, crop_hand_photos

    own = cropper is None
    cropper = HandPhotoCropper(crop_size, photos) if own else cropper
    if cropper.size != int(crop_size):
        raise ValueError(f"the photo cropper cuts {cropper.size}-px crops but the detector takes {int(crop_size)} px. "
                         f"Received: cropper.size={cropper.size}, crop_size={int(crop_size)}")
    try:
        crops = crop_hand_photos(source.paths, source.labels, source.class_names, source.root, out, cropper,
                                 progress=bool(verbose))
    finally:
        if own:
            cropper.close()
    if verbose:
        summary = crops.summary()
        rate = "" if summary["hit_rate"] is None else f", hand found in {summary['hit_rate']:.0%} of the photos"
        logger.info(f"{len(crops.paths)} crops of {summary['images']} images ({summary['body']} of a person, "
                    f"{summary['hand']} of a hand alone, {summary['crop']} ready crops{rate}) in {crops.root}")
    return FolderSource.from_files(crops.root, source.class_names, crops.paths, crops.labels,
                                   description=source.description), crops


#: the Keras file of the Inception V3 ImageNet weights without the top (what ``weights="imagenet"`` downloads)
IMAGENET_NOTOP_FILE = "inception_v3_weights_tf_dim_ordering_tf_kernels_notop.h5"


def build_detector(crop_size, weights=None, **kwargs):
    """:func:`~stadnet_keras.models.static_detector.build_static_detector`, with a one-line
    error when ``weights="imagenet"`` cannot be downloaded (offline).

    Args:
        crop_size: crop side ``S``.
        weights: ``"imagenet"``, None / ``"none"`` or a weights path.
        **kwargs: more :func:`build_static_detector` arguments.

    Returns:
        The detector.

    Raises:
        ValueError: the ImageNet weights download failed; the message says how to pass a
            local file instead.

    Example:
    ```python
    detector = build_detector(75, weights=None, num_classes=3)
    ```
    """
    from stadnet_keras.models.static_detector import build_static_detector

    try:
        return build_static_detector(crop_size=crop_size, weights=weights, **kwargs)
    except Exception as error:  # keras.utils.get_file raises a bare Exception("URL fetch failure ...")
        if weights != "imagenet" or not ("URL fetch failure" in str(error) or isinstance(error, OSError)):
            raise
        reason = " ".join(str(error).split())
        reason = reason.split(" -- ", 1)[-1][-200:]  # keras: "URL fetch failure on URL: code -- reason"
        raise ValueError(
            f"--weights imagenet needs the Keras download of the Inception V3 ImageNet weights ({IMAGENET_NOTOP_FILE}, "
            f"87 MB), which failed (offline?); download it once elsewhere and pass --weights /path/to/{IMAGENET_NOTOP_FILE} "
            f"(or put it in ~/.keras/models/), or train from scratch with --weights none. Received: {reason}"
        ) from None


def train_static_detector(
    data,
    out,
    crop_size=CROP_SIZE,
    weights="imagenet",
    epochs=10,
    batch_size=32,
    learning_rate=1e-4,
    validation_split=0.2,
    seed=0,
    augment=True,
    flip=False,
    max_rotation=15.0,
    brightness=0.3,
    background_probability=0.5,
    embedding_dim=EMBEDDING_DIM,
    dropout=STATIC_DROPOUT,
    verbose="auto",
    run_eagerly=False,
    bn_recalibration_batches=50,
    frame_stride=1,
    batch_norm_momentum=None,
    graph_optimizer=True,
    photos="auto",
    cropper=None,
    **kwargs,
):
    """Trains the static detector on an image folder or a features HDF5 (module docs).

    Args:
        data: ``ROOT`` with one folder of images per class (photos of people or hand
            crops), or a features ``.h5`` file with ``static_left`` / ``static_right`` labels.
        out: output folder (created).
        crop_size: crop side ``S`` (≥ 75).
        weights: ``"imagenet"``, None / ``"none"`` or a weights path (see
            :func:`build_static_detector`).
        epochs, batch_size, learning_rate: Adam training settings.
        validation_split: fraction held out when the data has no ``valid`` split.
        seed: seed of the split, the augmentation and Keras.
        augment: apply :class:`Augmentation` to training crops.
        flip, max_rotation, brightness, background_probability: augmentation settings.
        embedding_dim, dropout: detector settings.
        verbose: Keras ``fit`` verbosity, or ``"auto"``: a progress bar per batch in a
            terminal, one line per epoch otherwise (:func:`keras_verbosity`); a line
            stating the crops, epochs and steps is printed first unless 0.
        run_eagerly: run Keras eagerly (no graph tracing: faster for a handful of steps,
            slower for real training).
        bn_recalibration_batches: after training, re-estimate the BatchNorm statistics over
            this many training batches (:func:`recalibrate_batch_norm`); 0 turns it off.
        frame_stride: features files: train on the crops of every ``frame_stride``-th
            frame only (module docs); 1 keeps every frame. The per-epoch validation during
            ``fit`` (only with several epochs) uses the same frames; ``metrics.json``
            evaluates every validation crop after the BatchNorm pass.
        batch_norm_momentum: BatchNorm momentum while training (None: Inception V3's
            0.99; :func:`override_batch_norm_momentum`); the saved detector keeps 0.99.
        graph_optimizer: run TensorFlow's graph optimizer (grappler) on the traced steps;
            False skips it (:func:`without_graph_optimizer`).
        photos: what an image folder holds: ``"auto"`` (decided per image), ``"people"``
            (photos of people: the hand is found and cropped) or ``"crops"`` (ready
            crops, used as they are); :mod:`stadnet_keras.data.hand_photos`.
        cropper: the :class:`~stadnet_keras.data.hand_photos.HandPhotoCropper` of an
            image folder (``None``: one with ``photos``, ``crop_size`` and the default
            backend, person and depth weights).
        **kwargs: ``input_size``, the old name of ``crop_size``.

    Returns:
        The metrics dict written to ``metrics.json``.

    Example:
    ```python
    train_static_detector("photos/", "runs/static", crop_size=224, epochs=20)
    ```
    """
    import keras

    crop_size = kwargs.pop("input_size", crop_size)
    if kwargs:
        raise TypeError(f"train_static_detector() got unexpected keyword arguments. Received: {sorted(kwargs)}")
    out = Path(out)
    verbose = keras_verbosity(verbose)
    if int(epochs) < 1 or int(batch_size) < 1:
        raise ValueError(f"`epochs` and `batch_size` must be at least 1. Received: epochs={epochs}, batch_size={batch_size}")
    if int(frame_stride) < 1:
        raise ValueError(f"`frame_stride` must be at least 1. Received: frame_stride={frame_stride}")
    if batch_norm_momentum is not None and not 0.0 <= float(batch_norm_momentum) < 1.0:
        raise ValueError(f"`batch_norm_momentum` must be in [0, 1) or None. Received: batch_norm_momentum={batch_norm_momentum}")
    if not 0.0 <= float(validation_split) < 1.0:
        raise ValueError(f"`validation_split` must be in [0, 1). Received: validation_split={validation_split}")
    source = open_source(data)
    photo_crops = None
    try:
        if isinstance(source, FolderSource) and check_photo_mode(photos) != "crops":
            source, photo_crops = _photo_source(source, out, crop_size, photos, cropper, verbose)
        rng = np.random.default_rng(seed)
        train_indices, valid_indices = source.split(float(validation_split), rng)
        all_train = len(train_indices)
        train_indices = every_kth_frame(source, train_indices, frame_stride)
        if len(train_indices) == 0:
            raise ValueError(f"{source.description}: no training crops after the split. Received: {len(source)} crops")
        keras.utils.set_random_seed(int(seed))
        detector = build_detector(
            crop_size,
            weights=weights,
            num_classes=len(source.class_names),
            embedding_dim=embedding_dim,
            dropout=dropout,
            class_names=source.class_names,
        )
        classifier = keras.Model(detector.input, detector.output["static_gesture"], name="static_classifier")
        compile_for_fit(  # optimizer and metric variables built up front: fit traces its step once
            classifier,
            FusedAdam(learning_rate),
            "sparse_categorical_crossentropy",
            ["accuracy"],
            jit_compile=False,
            run_eagerly=bool(run_eagerly),
        )
        dataset_class = crop_dataset_class()
        augmentation = (
            Augmentation(max_rotation=max_rotation, brightness=brightness,
                         background_probability=background_probability, flip=flip)
            if augment else None
        )
        train_data = dataset_class(source, train_indices, batch_size, detector.crop_size, augmentation, shuffle=True,
                                   seed=seed, full_batches="drop")
        # validation sees the same 1-in-k frames as training (neighbouring frames are near copies): the final
        # evaluation after the BN pass (metrics.json) and, only with several epochs, the per-epoch check
        # during fit (after one epoch it would repeat the final evaluation)
        valid_strided = every_kth_frame(source, valid_indices, frame_stride)
        monitored = valid_strided if int(epochs) > 1 else []
        valid_data = dataset_class(source, monitored, batch_size, detector.crop_size) if len(monitored) else None
        if verbose:
            kept = "" if len(train_indices) == all_train else f" (1 frame in {int(frame_stride)}: {len(train_indices)} of {all_train})"
            checked = "" if len(valid_strided) == len(valid_indices) else f" ({len(valid_strided)} checked)"
            logger.info(f"{len(train_indices)} training crops{kept}, {len(valid_indices)} validation crops{checked}, "
                        f"{len(source.class_names)} classes, {int(detector.crop_size)} px, weights {weights or 'none'}; "
                        f"{int(epochs)} epoch{'' if int(epochs) == 1 else 's'} of {len(train_data)} step"
                        f"{'' if len(train_data) == 1 else 's'}")
        # graph_optimizer=False: grappler off for the train and predict steps
        with contextlib.nullcontext() if graph_optimizer else without_graph_optimizer():
            with override_batch_norm_momentum(detector, batch_norm_momentum):
                history = classifier.fit(train_data, validation_data=valid_data, epochs=int(epochs), verbose=verbose)
            if bn_recalibration_batches:
                # the same crops as `bn_recalibration_batches` training batches, in calls of at least
                # RECALIBRATION_BATCH crops: the pass runs eagerly, where each call costs ~0.45 s of overhead
                # besides ~4 ms per 75-px crop (20 calls of 32 took 13 s, 5 of 128 take 5 s)
                per_call = max(int(batch_size), RECALIBRATION_BATCH)
                recalibrate_batch_norm(
                    detector,
                    dataset_class(source, train_indices, per_call, detector.crop_size, None, shuffle=True, seed=seed + 1),
                    math.ceil(int(bn_recalibration_batches) * int(batch_size) / per_call),
                )

            evaluated_on = "validation" if len(valid_indices) else "train"
            eval_indices = valid_strided if len(valid_strided) else valid_indices if len(valid_indices) else train_indices
            eval_data = dataset_class(source, eval_indices, batch_size, detector.crop_size, full_batches="pad")
            probabilities = classifier.predict(eval_data, verbose=0)[: len(eval_indices)]
        true_labels = source.labels[eval_indices]
        predicted = probabilities.argmax(axis=-1)
        num_classes = len(source.class_names)
        counts = metrics_lib.confusion_counts(true_labels, predicted, num_classes)
        normalised = metrics_lib.normalize_confusion(counts)
        accuracy = float((predicted == true_labels).mean())

        out.mkdir(parents=True, exist_ok=True)

        epochs_run = len(history.history.get("loss", []))
        history_lines = ["epoch," + ",".join(history.history)]
        for epoch in range(epochs_run):
            history_lines.append(f"{epoch + 1}," + ",".join(f"{float(values[epoch]):.6g}" for values in history.history.values()))
        atomic_write_text(out / "history.csv", "\n".join(history_lines) + "\n")
        metrics = {
            "accuracy": accuracy,
            "evaluated_on": evaluated_on,
            "num_train": int(len(train_indices)),
            "num_valid": int(len(valid_indices)),
            "num_evaluated": int(len(eval_indices)),
            "class_names": list(source.class_names),
            "per_class_accuracy": {
                name: (float(normalised[index, index]) if counts[index].sum() else None)
                for index, name in enumerate(source.class_names)
            },
            "confusion_counts": counts.tolist(),
            "confusion_normalised": normalised.tolist(),
            "data": source.description,
            "input_size": int(detector.crop_size),  # the key notebooks and old metrics.json files read
            "weights": None if weights is None else str(weights),
            "epochs": epochs_run,
            "batch_size": int(batch_size),
            "learning_rate": float(learning_rate),
            "augment": bool(augment),
            "bn_recalibration_batches": int(bn_recalibration_batches),
            "frame_stride": int(frame_stride),
            "batch_norm_momentum": None if batch_norm_momentum is None else float(batch_norm_momentum),
            "graph_optimizer": bool(graph_optimizer),
            "flip": bool(flip),
            "seed": int(seed),
            "history": {key: [float(value) for value in values] for key, values in history.history.items()},
            "evaluated_items": [source.item_name(int(index)) for index in eval_indices],
            "evaluated_predictions": predicted.astype(int).tolist(),
        }
        if photo_crops is not None:
            metrics["photos"] = {"mode": photos, "crops": CROPS_FOLDER, **photo_crops.summary()}
        atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
        atomic_write_text(out / "confusion.csv", metrics_lib.confusion_csv(normalised, source.class_names, digits=6))
        figures.plot_confusion_matrix(
            normalised, class_names=list(source.class_names), path=out / "confusion.png",
            title=f"static detector, {evaluated_on} accuracy {accuracy:.1%} (n={len(eval_indices)})",
        )
        with atomic_path(out / "static_detector.keras") as temporary:  # last: it marks the run as done
            detector.save(temporary)
        return metrics
    finally:
        if hasattr(source, "close"):
            source.close()
