"""Features HDF5 -> embeddings HDF5 with a static detector: the work of ``stadnet embed``.

The embeddings file is described in ``docs/architecture.md#embeddings-file``.

For every frame and hand of a features file, the static detector ``g_sta`` gives the
hand embedding (what the StaDNet head is trained on) and the static gesture
probabilities. Output datasets:

- ``left_embedding``, ``right_embedding`` ``(N, T, E) float16``;
- ``static_left``, ``static_right`` ``(N, T, n_static) float16`` probabilities;
- copies of ``pose``, ``label``, ``length``, ``video``, ``split``, ``hand_present``,
  ``fps`` and of the per-frame static *labels* when the source has them, renamed
  ``static_left_label`` / ``static_right_label`` (the names ``static_left`` /
  ``static_right`` hold probabilities here);
- the attributes of :func:`stadnet_keras.data.hdf5.embeddings_writer`, the one writer
  of the schema: the features file's (``T``, ``S``, ``layout``, class names, pose
  statistics and provenance: ``dataset``, ``synthetic``, ``split_scheme``,
  ``crop_size``), ``static_class_names`` naming the detector's probability columns (the
  source's names, which the copied labels index, move to ``static_label_class_names``),
  ``embedding_dim``, ``num_static``, the provenance ``detector`` (path) and
  ``source_features``, and ``done`` / ``complete``.

A features file without provenance attributes (written before ``format_version`` 2) is
refused with a one-line error asking to re-run ``stadnet prepare``.

**Absent hands.** A frame whose ``hand_present`` flag is 0, or whose crop is all zero,
gets a zero embedding and zero probabilities. The full model (``build_stadnet``) does
the same for all-zero crops, and prepared features store absent hands as zero crops,
so the head trained on these embeddings sees what the full model computes.

**Resumable and atomic.** Work goes to ``OUT.partial``; samples are processed in
fixed chunks, and after each chunk is written the attribute ``done`` (number of
samples finished, in file order) is updated and the file flushed. Rerunning the same
command continues from ``done``; the finished file is renamed to ``OUT``. An existing
``OUT`` is left alone unless ``--overwrite``.

**Fingerprinted.** The partial file records what it is made from: ``detector_sha256``
(the detector file's SHA-256, or a digest of the loaded detector's weights) and
``source_fingerprint`` (the features file's size and modification time). A rerun with
another detector, or after the features file changed, refuses to continue it (one
line; ``--restart`` discards it), so one file never mixes two detectors' outputs.

**One run per output.** The run holds ``OUT.lock``
(:class:`~stadnet_keras.locks.OutputLock`; ``wait`` waits for another holder), then
removes the temporaries killed writes of ``OUT`` left, and an unreadable partial file
(a kill in the middle of a flush); a readable partial is the journal and is continued.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import shutil
from pathlib import Path

import numpy as np

from stadnet_keras.batching import pad_rows
from stadnet_keras.data.crops_codec import crop_dataset
from stadnet_keras.data.hdf5 import open_hdf5
from stadnet_keras.data.hdf5_reader import SampleFile
from stadnet_keras.data.hdf5_writer import embeddings_writer
from stadnet_keras.io import atomic_path, file_sha256, partial_path

logger = logging.getLogger(__name__)

#: datasets copied verbatim from the features file (when present)
COPIED_DATASETS = ("pose", "label", "length", "video", "split", "hand_present", "fps")
#: per-frame static labels of the features file, renamed in the embeddings file
RENAMED_DATASETS = {"static_left": "static_left_label", "static_right": "static_right_label"}


def _predict_batch(detector, batch):
    """One detector call on a full batch; returns (embeddings, probabilities) float32."""
    outputs = detector.predict_on_batch(batch)
    return np.asarray(outputs["embedding"], "float32"), np.asarray(outputs["static_gesture"], "float32")


def _detector_dims(detector):
    outputs = detector.output
    if not isinstance(outputs, dict) or not {"embedding", "static_gesture"} <= set(outputs):
        raise ValueError(
            f"{detector.name}: a static detector must output a dict with 'embedding' and "
            f"'static_gesture'. Received: outputs {outputs!r}"
        )
    return int(outputs["embedding"].shape[-1]), int(outputs["static_gesture"].shape[-1]), int(detector.input_shape[1])


def frames_to_embed(images, present=None):
    """``(M,)`` bool: frames with a non-zero crop and (when given) ``present`` true."""
    images = np.asarray(images)
    keep = images.reshape(images.shape[0], -1).any(axis=1)
    if present is not None:
        keep &= np.asarray(present).reshape(images.shape[0]).astype(bool)
    return keep


def embed_frames(detector, images, present=None, batch_size=64):
    """Embeds a stack of hand crops with the static detector.

    Frames that are absent (``present`` false) or all zero get zero embeddings and zero
    probabilities and are not run through the detector. Batches are padded with zero
    images to ``batch_size``, so the detector always sees the same batch shape.

    Args:
        detector: a static detector (``build_static_detector``).
        images: ``(M, S, S, 3)`` uint8 crops, or floats already in ``[0, 1]``.
        present: optional ``(M,)`` booleans (``hand_present``).
        batch_size: frames per detector call.

    Returns:
        ``(embeddings (M, E) float32, probabilities (M, n_static) float32)``.

    Example:
    ```python
    embeddings, probabilities = embed_frames(detector, features["left"][0])
    ```
    """
    embedding_dim, num_static, size = _detector_dims(detector)
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[1:] != (size, size, 3):
        raise ValueError(
            f"embed_frames: expected crops of shape (M, {size}, {size}, 3) for this detector. "
            f"Received: shape {images.shape}"
        )
    count = images.shape[0]
    keep = frames_to_embed(images, present)
    embeddings = np.zeros((count, embedding_dim), "float32")
    probabilities = np.zeros((count, num_static), "float32")
    indices = np.flatnonzero(keep)
    scale = 1.0 / 255.0 if images.dtype == np.uint8 else 1.0
    for start in range(0, len(indices), batch_size):
        selected = indices[start : start + batch_size]
        batch = pad_rows(images[selected].astype("float32") * scale, batch_size)
        batch_embeddings, batch_probabilities = _predict_batch(detector, batch)
        embeddings[selected] = batch_embeddings[: len(selected)]
        probabilities[selected] = batch_probabilities[: len(selected)]
    return embeddings, probabilities


def detector_sha256(detector, path=None) -> str:
    """The ``detector_sha256`` attribute: what identifies the detector a partial embeddings file was started with.

    Args:
        detector: the loaded static detector.
        path: the file it was loaded from (``stadnet embed``'s ``--detector``), if any.

    Returns:
        ``"sha256:<hex>"`` of the file's bytes (:func:`~stadnet_keras.io.file_sha256`),
        else ``"weights-sha256:<hex>"`` of the loaded weights (:func:`weights_sha256`).
    """
    return f"sha256:{file_sha256(path)}" if path is not None else weights_sha256(detector)


def weights_sha256(model) -> str:
    """``"weights-sha256:<hex>"`` of a loaded model's weights (names, shapes and values, in order)."""
    digest = hashlib.sha256()
    for weight in model.weights:
        value = np.ascontiguousarray(np.asarray(weight))
        digest.update(f"{weight.path}:{value.dtype.str}:{value.shape}".encode("utf-8"))
        digest.update(value.tobytes())
    return f"weights-sha256:{digest.hexdigest()}"


def features_fingerprint(path) -> str:
    """``"<size>:<mtime_ns>"`` of the features file (a partial file made from another version is refused)."""
    status = os.stat(path)
    return f"{status.st_size}:{status.st_mtime_ns}"


def _check_partial_fingerprints(partial, wanted: dict) -> None:
    """Refuse to continue ``partial`` when it was started from another detector or features file.

    A partial without the attributes (an older version) is continued; an unreadable one is
    removed (a run killed in the middle of a flush): it is started again.
    """
    if not partial.exists():
        return
    try:
        with open_hdf5(partial, what="unfinished embeddings file") as handle:
            stored = {key: handle.attrs.get(key) for key in wanted}
    except ValueError:
        logger.warning(f"{partial}: unreadable unfinished file (a run killed while writing it); starting again")
        partial.unlink()
        return
    what = {"detector_sha256": "another detector", "source_fingerprint": "another version of the features file"}
    for key, value in wanted.items():
        previous = stored[key]
        previous = previous.decode("utf-8") if isinstance(previous, bytes) else previous
        if previous is not None and str(previous) != str(value):
            raise ValueError(
                f"{partial}: this unfinished embeddings file was started with {what[key]}; rerun with --restart to "
                f"discard it and start again. Received: {key} {value}, the file has {previous}"
            )


def _validate_features(source, path):
    left, right = crop_dataset(source, "left"), crop_dataset(source, "right")  # JPEG / PNG crops decoded
    if left.ndim != 5 or left.shape != right.shape or left.shape[-1] != 3:
        raise ValueError(
            f"{path}: 'left' and 'right' must both be (N, T, S, S, 3). "
            f"Received: left {left.shape}, right {right.shape}"
        )
    if source["hand_present"].shape != left.shape[:2] + (2,):
        raise ValueError(
            f"{path}: 'hand_present' must be (N, T, 2) = {left.shape[:2] + (2,)}. "
            f"Received: {source['hand_present'].shape}"
        )
    return left.shape[0], left.shape[1], left.shape[2]


def _embed_block(detector, source, start, stop, steps, size, batch_size):
    """The embeddings-file fields of samples ``start:stop`` and the (embedded, absent) frame counts."""
    block = {name: (source[name].asstr() if source[name].dtype.kind == "O" else source[name])[start:stop]
             for name in COPIED_DATASETS}
    for name, new_name in RENAMED_DATASETS.items():
        if name in source:
            block[new_name] = source[name][start:stop]
    number, embedded = stop - start, 0
    for column, side in enumerate(("left", "right")):
        flat = crop_dataset(source, side)[start:stop].reshape(number * steps, size, size, 3)
        present = block["hand_present"][:, :, column].reshape(-1)
        embeddings, probabilities = embed_frames(detector, flat, present, batch_size)
        embedded += int(frames_to_embed(flat, present).sum())
        block[f"{side}_embedding"] = embeddings.reshape(number, steps, -1).astype("float16")
        block[f"static_{side}"] = probabilities.reshape(number, steps, -1).astype("float16")
    return block, embedded, 2 * number * steps - embedded


def embed_features(
    features_path,
    detector,
    out_path,
    batch_size=64,
    overwrite=False,
    stop_after=None,
    samples_per_chunk=None,
    progress=True,
    static_class_names=None,
    detector_label=None,
    detector_file=None,
    restart=False,
    wait=False,
):
    """Writes the embeddings file of a features file (resumable; see the module docs).

    The file is written by :func:`stadnet_keras.data.hdf5.embeddings_writer` (the one
    writer of the embeddings schema), resumable: ``OUT.partial`` holds the finished
    chunks, and a rerun continues it when it was started from the same features file and
    detector.

    Args:
        features_path: features HDF5 (``left``, ``right``, ``pose``, … see
            ``docs/architecture.md#features-file``).
        detector: a loaded static detector model (``stadnet embed`` loads the
            ``.keras`` file; this module stays below the models stage).
        out_path: embeddings HDF5 to write.
        batch_size: frames per detector call.
        overwrite: recompute even if ``out_path`` exists (and discard a partial file).
        stop_after: stop once at least this many *new* samples are done (the partial
            file stays; rerunning resumes). None = run to the end.
        samples_per_chunk: samples read, embedded and written together (default: about
            four detector batches of frames).
        progress: show a progress bar on stderr.
        static_class_names: names of the detector's static classes, stored in the file
            (default: ``detector.class_names``, else ``"0"``, ``"1"``, …).
        detector_label: how the file names the detector, its ``detector`` provenance
            attribute (default: its model name; ``stadnet embed`` gives the file's path).
        detector_file: the file ``detector`` was loaded from (``stadnet embed``: ``--detector``):
            its SHA-256 identifies the detector's weights, recorded as ``detector_sha256``
            (:func:`detector_sha256`; without it, :func:`weights_sha256` of ``detector``).
        restart: discard a partial file of an earlier run instead of continuing it.
        wait: when another run holds ``OUT``'s lock, wait for it (else
            :class:`~stadnet_keras.locks.LockedError`).

    Returns:
        dict with ``path`` (``out_path``, or the partial file when stopped early),
        ``complete``, ``done``, ``samples``, ``frames_embedded``, ``frames_absent``
        (counts for this call).

    Raises:
        ValueError: the features file fails :func:`~stadnet_keras.data.hdf5.check_file`
            (e.g. an older format without provenance), its crops do not fit the detector,
            or a partial file was started from other inputs (another detector, another
            version of the features file).
        LockedError: another run is writing ``out_path``.

    Example:
    ```python
    detector = keras.saving.load_model("RUN/static_detector.keras", safe_mode=True)
    embed_features("features.h5", detector, "embeddings.h5")
    ```
    """
    from stadnet_keras.locks import OutputLock

    features_path = Path(features_path)
    out_path = Path(out_path)
    if not features_path.exists():
        raise FileNotFoundError(f"{features_path}: features file not found")
    with OutputLock(out_path, command="embed", wait=wait):
        return _embed_locked(features_path, detector, out_path, batch_size, overwrite, stop_after, samples_per_chunk,
                             progress, static_class_names, detector_label, detector_file, restart)


def _embed_locked(features_path: Path, detector, out_path: Path, batch_size, overwrite, stop_after, samples_per_chunk,
                  progress, static_class_names, detector_label, detector_file, restart):
    """:func:`embed_features` once ``out_path``'s lock is held."""
    from stadnet_keras.io import remove_leftover_temporaries
    from stadnet_keras.progress import progress_bar

    remove_leftover_temporaries(out_path)
    if out_path.exists() and not overwrite:
        with SampleFile(out_path) as finished:
            count = len(finished)
        return {"path": out_path, "complete": True, "done": count, "samples": count,
                "frames_embedded": 0, "frames_absent": 0}
    if (overwrite or restart) and partial_path(out_path).exists():
        partial_path(out_path).unlink()

    if isinstance(detector, (str, os.PathLike)):
        raise ValueError(
            f"embed_features: pass the loaded static detector, not its path (stadnet embed loads it). Received: {detector}"
        )
    embedding_dim, num_static, detector_size = _detector_dims(detector)
    if static_class_names is None:
        static_class_names = getattr(detector, "class_names", None) or [str(index) for index in range(num_static)]
    detector_label = detector_label or f"<model {detector.name}>"
    batch_size = int(batch_size)
    if batch_size < 1:
        raise ValueError(f"`batch_size` must be at least 1. Received: batch_size={batch_size}")

    fingerprints = {"detector_sha256": detector_sha256(detector, detector_file),
                    "source_fingerprint": features_fingerprint(features_path)}
    _check_partial_fingerprints(partial_path(out_path), fingerprints)
    frames_embedded = frames_absent = 0
    with SampleFile(features_path, kind="features") as features:
        source = features.handle
        count, steps, size = _validate_features(source, features_path)
        if size != detector_size:
            raise ValueError(
                f"{features_path}: crops are {size}×{size} but the detector expects "
                f"{detector_size}×{detector_size}. Received: S={size}"
            )
        writer = embeddings_writer(
            out_path, count, features.attrs, embedding_dim, num_static, static_class_names=static_class_names,
            detector=detector_label, source_features=str(features_path.resolve()),
            static_labels=all(name in source for name in RENAMED_DATASETS), resumable=True,
        )
        for key, value in fingerprints.items():
            writer.set_attr(key, value)
        writer.file.flush()
        chunk = int(samples_per_chunk or max(1, math.ceil(2 * batch_size / steps)))
        done = start_done = writer.done
        try:
            bar = progress_bar(total=count, initial=done, unit="video", desc="embed", enabled=progress)
            while done < count and (stop_after is None or done - start_done < stop_after):
                end = min(count, done + chunk)
                block, embedded, absent = _embed_block(detector, source, done, end, steps, size, batch_size)
                writer.write_block(done, **block)
                frames_embedded += embedded
                frames_absent += absent
                bar.update(end - done)
                done = end
            bar.close()
        except BaseException:
            writer.abort()  # keeps OUT.partial: rerunning continues from `done`
            raise
    complete = done >= count
    path = writer.close(pose_statistics=False) if complete else writer.suspend()
    return {
        "path": path,
        "complete": complete,
        "done": done,
        "samples": count,
        "frames_embedded": frames_embedded,
        "frames_absent": frames_absent,
    }


# --------------------------------------------------------------------------- stream ablation

#: Datasets of an embeddings file that carry each stream.
STREAM_DATASETS = {
    "pose": ("pose",),
    "hands": ("left_embedding", "right_embedding", "static_left", "static_right"),
}


def zero_stream_copy(embeddings, out, stream: str) -> Path:
    """Copy an embeddings HDF5 file with one input stream set to zero.

    ``stream="pose"`` zeroes ``pose`` (``x_dyn``) and sets the ``pose_mean`` /
    ``pose_std`` attributes to 0 / 1 (the statistics of an all-zero stream), so the
    model's ``pose_normalization`` passes exact zeros. ``stream="hands"`` zeroes
    ``left_embedding``, ``right_embedding`` and the static probabilities. Everything
    else (labels, splits, lengths, the other stream, attributes) is copied unchanged,
    so training on the copy with the same config is "the same code with one stream
    zeroed at train and test time". Written to a temporary file, then renamed.

    Args:
        embeddings: source embeddings HDF5.
        out: destination path.
        stream: ``"pose"`` or ``"hands"``.

    Returns:
        ``out`` as a Path.
    """
    if stream not in STREAM_DATASETS:
        raise ValueError(f"`stream` must be one of {', '.join(STREAM_DATASETS)}. Received: stream={stream!r}")
    embeddings, out = Path(embeddings), Path(out)
    if not embeddings.is_file():
        raise FileNotFoundError(f"embeddings file not found: {embeddings}")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as temporary:
        shutil.copyfile(embeddings, temporary)
        _zero_datasets(temporary, embeddings, stream)
    return out


def _zero_datasets(temporary, embeddings, stream):
    with open_hdf5(temporary, "r+", what="embeddings file") as handle:
        names = [name for name in STREAM_DATASETS[stream] if name in handle]
        if not names:
            raise ValueError(f"{embeddings}: no dataset of stream {stream!r}. Received: datasets {sorted(handle.keys())}")
        for name in names:
            dataset = handle[name]
            chunk = dataset.chunks[0] if dataset.chunks else dataset.shape[0]
            for start in range(0, dataset.shape[0], max(1, chunk)):
                stop = min(dataset.shape[0], start + max(1, chunk))
                dataset[start:stop] = np.zeros((stop - start,) + dataset.shape[1:], dataset.dtype)
        if stream == "pose":
            for key, value in (("pose_mean", 0.0), ("pose_std", 1.0)):
                if key in handle.attrs:
                    handle.attrs[key] = np.full(np.shape(handle.attrs[key]), value, np.float32)
        handle.attrs["ablation_zeroed"] = json.dumps(names)
