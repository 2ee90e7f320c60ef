"""Streaming ``tf.data`` readers for features and embeddings HDF5 files.

Both readers yield ``(inputs, labels)`` batches where ``inputs`` is a dict keyed by the
model input names:

- :func:`features_dataset` → ``left_hand``, ``right_hand`` ``(B, T, S, S, 3)`` float32 in
  ``[0, 1]`` (crops divided by 255; ``scale_images=False`` keeps uint8) and ``pose``
  ``(B, T, 129)`` float32 — for :func:`stadnet_keras.models.build_stadnet`;
- :func:`embeddings_dataset` → ``left_embedding``, ``right_embedding`` ``(B, T, 1024)``
  float32 and ``pose`` — for ``build_stadnet_head``.

``pose`` is the raw ``x_dyn``: the models z-score it themselves with the file's
``pose_mean`` / ``pose_std`` attributes. ``labels`` is ``(B, C)`` one-hot float32
(``label_mode="one_hot"``, default), ``(B,)`` int32 (``"sparse"``), or absent
(``label_mode=None``: the dataset yields ``inputs`` only, for prediction). With labels,
samples whose label is ``-1`` (unknown) are left out. With ``targets_as_dict=True`` labels
come as ``{"dynamic_gesture": labels}`` (plus ``static_left`` / ``static_right`` per-frame
sparse labels of a features file when ``static_targets=True``).

Selection: ``split`` (a name or a list of names), ``classes`` (original 0-based labels;
only those samples are read and their labels become the position in ``classes``), or an
explicit ``indices`` array (e.g. from :func:`holdout_indices`).

Memory: samples are read lazily, one HDF5 chunk per field, by a generator that opens its
own ``h5py`` handle each epoch; only the per-video labels, splits and lengths (a few
bytes per video) are held, so memory does not grow with the number of videos
(``benchmarks/bench_readers.py`` measures it). Shuffling permutes the *indices* each
epoch with ``numpy.random.default_rng([seed, epoch])`` — no shuffle buffer.

Example:
>>> train = embeddings_dataset("embeddings.h5", batch_size=16, split="train")  # doctest: +SKIP
>>> head.fit(train, validation_data=embeddings_dataset("embeddings.h5", split="valid", shuffle=False))  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from stadnet_keras.data.hdf5_reader import SampleFile
from stadnet_keras.data.records import stratified_holdout, top_classes

FEATURE_INPUTS = {"left_hand": "left", "right_hand": "right", "pose": "pose"}
EMBEDDING_INPUTS = {"left_embedding": "left_embedding", "right_embedding": "right_embedding", "pose": "pose"}
LABEL_MODES = ("one_hot", "sparse", None)


def select_indices(path, split=None, classes: Sequence[int] | None = None, labelled_only: bool = True) -> np.ndarray:
    """Sorted sample indices of a file matching ``split`` and ``classes`` (:meth:`SampleFile.indices`).

    Args:
        path: features or embeddings file.
        split: split name or list of names (``None``: every split).
        classes: original labels to keep (``None``: every class).
        labelled_only: drop samples with label ``-1``.
    """
    with SampleFile(path) as data:
        return data.indices(split=split, classes=classes, labelled_only=labelled_only)


def top_classes_in_file(path, k: int, split: str = "train") -> list[int]:
    """The ``k`` classes with most samples of ``split`` in a file (ties: lower index), ascending."""
    with SampleFile(path) as data:
        labels = data.labels[data.splits == split]
    return top_classes(labels, k)


def holdout_indices(path, indices, fraction: float = 0.2, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Split ``indices`` into ``(train, held_out)`` with a per-class hold-out of ``fraction``.

    The paper's pre-training validation: ``holdout_indices(path, select_indices(path,
    "train", top47), 0.2)``.
    """
    indices = np.asarray(indices, np.int64)
    with SampleFile(path) as data:
        labels = data.labels[indices]
    mask = stratified_holdout(labels, fraction, seed=seed)
    return indices[~mask], indices[mask]


def epoch_order(indices, epoch: int, seed: int, shuffle: bool) -> np.ndarray:
    """The sample order of one epoch (a permutation of ``indices`` when shuffling)."""
    indices = np.asarray(indices, np.int64)
    if not shuffle:
        return indices
    return indices[np.random.default_rng([int(seed), int(epoch)]).permutation(len(indices))]


class SampleStream:
    """Per-sample NumPy stream of a file: the engine behind the ``tf.data`` readers.

    Args:
        path: the HDF5 file.
        inputs: ``{input name: dataset name}``.
        indices: samples to read (default: all labelled ones, or all when ``label_mode=None``).
        classes: original labels kept; labels are remapped to their position in it.
        split: split filter (ignored when ``indices`` is given).
        label_mode: ``"one_hot"``, ``"sparse"`` or ``None``.
        shuffle: permute the indices each epoch.
        seed: shuffle seed.
        initial_epoch: epoch number of the first pass (to continue a resumed run's order).
        static_targets: also yield per-frame ``static_left`` / ``static_right`` labels.
        extra_fields: further datasets added to the inputs dict under their own names.
    """

    def __init__(self, path, inputs, indices=None, classes=None, split=None, label_mode="one_hot", shuffle=True,
                 seed=0, initial_epoch=0, static_targets=False, extra_fields=()):
        if label_mode not in LABEL_MODES:
            raise ValueError(f"label_mode must be one of {LABEL_MODES}. Received: {label_mode!r}")
        self.path = Path(path)
        self.inputs = dict(inputs)
        self.label_mode = label_mode
        self.shuffle = bool(shuffle)
        self.seed = int(seed)
        self.epoch = int(initial_epoch)
        self.static_targets = bool(static_targets)
        self.extra_fields = tuple(extra_fields)
        with SampleFile(self.path) as data:
            attrs = data.attrs
            missing = [name for name in list(self.inputs.values()) + list(self.extra_fields) if name not in data]
            if static_targets:
                missing += [name for name in ("static_left", "static_right") if name not in data]
            if missing:
                raise ValueError(f"{self.path}: the file has no dataset(s) {missing}. Received: {sorted(data.handle.keys())}")
            self.shapes = {name: data.sample_shape(name) for name in list(self.inputs.values()) + list(self.extra_fields)}
            self.dtypes = {name: data.handle[name].dtype for name in self.shapes}
            self.sequence_length = int(attrs["T"])
            labels = data.labels.astype(np.int64)
            self.class_names = list(attrs.get("class_names") or [])
            if indices is None:
                indices = data.indices(split=split, classes=classes, labelled_only=label_mode is not None)
            indices = np.asarray(indices, np.int64)
            if indices.size and (indices.min() < 0 or indices.max() >= len(labels)):
                raise ValueError(f"{self.path}: sample indices must be in 0..{len(labels) - 1}. Received: {indices.min()}..{indices.max()}")
            self.classes = None if classes is None else [int(c) for c in classes]
            if self.classes is not None:
                lookup = np.full(max(max(self.classes), int(labels.max(initial=0))) + 1, -1, np.int64)
                lookup[self.classes] = np.arange(len(self.classes))
                mapped = np.where(labels >= 0, lookup[np.maximum(labels, 0)], -1)
                self.num_classes = len(self.classes)
            else:
                mapped = labels
                self.num_classes = len(self.class_names) if self.class_names else int(labels.max(initial=-1)) + 1
            if label_mode is not None:
                bad = indices[mapped[indices] < 0]
                if bad.size:
                    raise ValueError(
                        f"{self.path}: samples {bad[:5].tolist()} have no label in the selected classes. "
                        f"Received: indices with label -1 or outside `classes`"
                    )
            self.labels = mapped.astype(np.int32)
            self.indices = indices

    def __len__(self) -> int:
        return int(self.indices.size)

    def label_array(self, index: int):
        label = int(self.labels[index])
        if self.label_mode == "sparse":
            return np.int32(label)
        one_hot = np.zeros(self.num_classes, np.float32)
        one_hot[label] = 1.0
        return one_hot

    def __call__(self) -> Iterator:
        """Yield ``inputs`` or ``(inputs, labels)`` for one epoch (then advance the epoch counter)."""
        order = epoch_order(self.indices, self.epoch, self.seed, self.shuffle)
        self.epoch += 1
        fields = list(self.inputs.values()) + list(self.extra_fields)
        if self.static_targets:
            fields += ["static_left", "static_right"]
        with SampleFile(self.path) as data:
            for index in order:
                sample = data.read(index, fields)
                inputs = {name: sample[field] for name, field in self.inputs.items()}
                for field in self.extra_fields:
                    inputs[field] = sample[field]
                if self.label_mode is None:
                    yield inputs
                    continue
                label = self.label_array(index)
                if self.static_targets:
                    yield inputs, {"dynamic_gesture": label, "static_left": sample["static_left"].astype(np.int32),
                                   "static_right": sample["static_right"].astype(np.int32)}
                else:
                    yield inputs, label


def _tf():
    import tensorflow as tf

    return tf


def _make_dataset(stream: SampleStream, batch_size: int, drop_remainder: bool, repeat: bool, prefetch: int | None,
                  image_inputs: Sequence[str], float_inputs: Sequence[str], targets_as_dict: bool):
    tf = _tf()
    signature = {}
    for name, field in list(stream.inputs.items()) + [(f, f) for f in stream.extra_fields]:
        dtype = stream.dtypes[field]
        signature[name] = tf.TensorSpec(tuple(stream.shapes[field]), tf.string if dtype.kind == "O" else tf.as_dtype(dtype))
    if stream.label_mode is None:
        output_signature = signature
    else:
        label_spec = (tf.TensorSpec((stream.num_classes,), tf.float32) if stream.label_mode == "one_hot"
                      else tf.TensorSpec((), tf.int32))
        if stream.static_targets:
            frames = tf.TensorSpec((stream.sequence_length,), tf.int32)
            label_spec = {"dynamic_gesture": label_spec, "static_left": frames, "static_right": frames}
        output_signature = (signature, label_spec)
    dataset = tf.data.Dataset.from_generator(stream, output_signature=output_signature)
    if repeat:
        dataset = dataset.repeat()
    dataset = dataset.batch(int(batch_size), drop_remainder=drop_remainder)
    if not repeat:
        # A generator's length is unknown to tf.data; Keras then runs one extra (empty)
        # step per epoch, which advances the optimizer's iteration count (and with it the
        # old-Keras decay and Adam's bias correction). State the number of batches.
        samples = len(stream)
        batches = samples // int(batch_size) if drop_remainder else -(-samples // int(batch_size))
        dataset = dataset.apply(tf.data.experimental.assert_cardinality(batches))

    def convert(inputs):
        inputs = dict(inputs)
        for name in image_inputs:
            inputs[name] = tf.cast(inputs[name], tf.float32) / 255.0
        for name in float_inputs:
            inputs[name] = tf.cast(inputs[name], tf.float32)
        return inputs

    if stream.label_mode is None:
        dataset = dataset.map(convert)
    else:
        def convert_pair(inputs, labels):
            if targets_as_dict and not isinstance(labels, dict):
                labels = {"dynamic_gesture": labels}
            return convert(inputs), labels

        dataset = dataset.map(convert_pair)
    if prefetch != 0:
        dataset = dataset.prefetch(tf.data.AUTOTUNE if prefetch is None else int(prefetch))
    return dataset


def sample_dataset(
    path,
    inputs,
    batch_size: int = 8,
    split=None,
    classes: Sequence[int] | None = None,
    indices=None,
    shuffle: bool = True,
    seed: int = 0,
    label_mode: str | None = "one_hot",
    targets_as_dict: bool = False,
    extra_fields: Sequence[str] = (),
    repeat: bool = False,
    drop_remainder: bool = False,
    initial_epoch: int = 0,
    prefetch: int | None = 2,
    image_inputs: Sequence[str] = (),
    float_inputs: Sequence[str] = (),
    static_targets: bool = False,
):
    """``tf.data.Dataset`` of any features or embeddings file; the engine of both readers.

    Args:
        path: the HDF5 file.
        inputs: ``{model input name: dataset name}``.
        batch_size: samples per batch.
        split: split name(s) to read; ``None`` reads every split.
        classes: original labels to keep, in the order that defines the new labels.
        indices: explicit sample indices (overrides ``split``; ``classes`` still remaps labels).
        shuffle: new permutation of the samples every epoch (seeded).
        seed: shuffle seed.
        label_mode: ``"one_hot"``, ``"sparse"`` or ``None`` (inputs only).
        targets_as_dict: labels as ``{"dynamic_gesture": labels}``.
        extra_fields: other datasets (e.g. ``"hand_present"``, ``"length"``) added to the inputs.
        repeat: repeat forever (use with ``steps_per_epoch``).
        drop_remainder: drop the last incomplete batch.
        initial_epoch: first epoch number of the shuffle order.
        prefetch: batches to prefetch (``None``: autotune, ``0``: none).
        image_inputs: inputs cast to float32 and divided by 255.
        float_inputs: inputs cast to float32.
        static_targets: labels become a dict with per-frame ``static_left`` / ``static_right``.

    Returns:
        The dataset; ``dataset.stream`` (the :class:`SampleStream`) tells ``len()``,
        ``num_classes`` and the chosen ``indices``.
    """
    stream = SampleStream(path, inputs, indices=indices, classes=classes, split=split, label_mode=label_mode,
                          shuffle=shuffle, seed=seed, initial_epoch=initial_epoch, static_targets=static_targets,
                          extra_fields=extra_fields)
    dataset = _make_dataset(stream, batch_size, drop_remainder, repeat, prefetch, image_inputs, float_inputs,
                            targets_as_dict or static_targets)
    dataset.stream = stream
    return dataset


def features_dataset(path, batch_size: int = 8, *, scale_images: bool = True, **options):
    """``tf.data.Dataset`` of a features file: inputs ``left_hand``, ``right_hand``, ``pose``.

    Args:
        path: features HDF5 (``stadnet prepare``).
        batch_size: samples per batch.
        scale_images: crops as float32 / 255 (else uint8).
        **options: the selection, order and label arguments of :func:`sample_dataset`
            (``split``, ``classes``, ``indices``, ``shuffle``, ``seed``, ``label_mode``,
            ``targets_as_dict``, ``static_targets``, ``extra_fields``, ``repeat``,
            ``drop_remainder``, ``initial_epoch``, ``prefetch``).

    Returns:
        The dataset (with ``dataset.stream``).
    """
    return sample_dataset(path, FEATURE_INPUTS, batch_size, image_inputs=("left_hand", "right_hand") if scale_images else (),
                          float_inputs=("pose",), **options)


def embeddings_dataset(path, batch_size: int = 32, **options):
    """``tf.data.Dataset`` of an embeddings file: inputs ``left_embedding``, ``right_embedding``, ``pose``.

    Same ``options`` as :func:`features_dataset` (but no ``static_targets``); embeddings
    are cast from float16 to float32.
    """
    return sample_dataset(path, EMBEDDING_INPUTS, batch_size, float_inputs=("left_embedding", "right_embedding", "pose"),
                          **options)


def iterate_batches(path, fields: Sequence[str], batch_size: int = 8, indices=None) -> Iterator[tuple[np.ndarray, dict]]:
    """NumPy batches ``(indices, {field: (B, ...) array})`` in file order, without TensorFlow.

    For passes over a whole file (e.g. computing embeddings), memory bounded by one batch.
    """
    with SampleFile(path) as data:
        order = np.arange(len(data)) if indices is None else np.asarray(indices, np.int64)
        for start in range(0, len(order), int(batch_size)):
            chunk = order[start : start + int(batch_size)]
            yield chunk, data.read_rows(chunk, fields)
