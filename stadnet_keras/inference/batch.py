"""Batch prediction: many videos in one process, one JSON line per video, resumable.

``stadnet predict FOLDER | VIDEO VIDEO ... | --manifest CSV --run RUN --out results.jsonl``
runs here. The run (full model, static detector, depth estimators) and the pose backend
(MediaPipe Holistic) are loaded once; the videos go through
:meth:`Recognizer.features <stadnet_keras.inference.offline.Recognizer.features>` one by
one (the pose backend's tracking is reset at each video), and every ``video_batch``
videos' padded crops and pose vectors go through the full StaDNet in **one** call, so the
static detector (Inception V3) sees the crops of several videos at once and the head
classifies several videos at once. Each video's numbers are those of a single
``stadnet predict`` of that video (the model is per-sample; only the batch size changes).

The output is JSON lines (:class:`ResultsFile`): each line is flushed and ``fsync``-ed as
soon as its batch is done, so a kill loses at most the batch in flight. Rerunning with the
same ``--out`` skips the videos that already have an ``ok`` line (matched by absolute
path), drops a last line cut short by the kill and, unless ``retry_failed=False``, the
``failed`` lines (those videos are tried again); the file is rewritten atomically
(:func:`stadnet_keras.io.atomic_write_text`) when lines are dropped.

Example:
>>> recognizer = Recognizer.from_run("runs/mine")                              # doctest: +SKIP
>>> items = items_from_paths(["clips/"])                                      # doctest: +SKIP
>>> for line in BatchPredictor(recognizer, video_batch=8).predict(items):     # doctest: +SKIP
...     print(line["video"], line["status"])
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np

from stadnet_keras.batching import pad_rows
from stadnet_keras.data.records import VIDEO_SUFFIXES
from stadnet_keras.failures import VideoFailure, failure_of

STATUSES = ("ok", "failed")
#: longest ``error`` kept on a failed line (characters)
ERROR_LENGTH = 400
#: crops per static-detector call for the frames outside the model's window (padded to it)
DETECTOR_CHUNK = 32


# --------------------------------------------------------------------------- inputs
@dataclasses.dataclass
class BatchItem:
    """One video of a batch.

    Attributes:
        video: the path as the user gave it (folder + relative path, manifest folder +
            the manifest's field); reported as ``video``.
        pose: this video's pose input (OpenPose folder, MMPose / MediaPipe JSON, ``.pose``)
            or ``None`` for the pose backend.
        label: its true class name when a manifest gives one.
        pose_missing: the pose input that was looked for and not found (the video then fails).
    """

    video: str
    pose: str | None = None
    label: str | None = None
    pose_missing: str | None = None

    @property
    def key(self) -> str:
        """What identifies the video across runs: its absolute, normalised path."""
        return video_key(self.video)


def video_key(video) -> str:
    """The absolute, normalised path of ``video`` (how output lines are matched to inputs)."""
    return os.path.normpath(os.path.abspath(str(video)))


def _pose_under(pose_root, relative_stem: str) -> tuple[str | None, str | None]:
    """``(pose input, None)`` under ``pose_root`` for a video, or ``(None, what was looked for)``."""
    from stadnet_keras.pose.formats import pose_input

    if pose_root is None:
        return None, None
    wanted = Path(pose_root) / relative_stem
    found = pose_input(wanted)
    return (str(found), None) if found is not None else (None, str(wanted))


def list_videos(folder, recursive: bool = False) -> list[Path]:
    """Video files (:data:`~stadnet_keras.data.records.VIDEO_SUFFIXES`) of ``folder``, sorted; hidden files skipped."""
    folder = Path(folder)
    candidates = folder.rglob("*") if recursive else folder.iterdir()
    return sorted(path for path in candidates
                  if path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES and not path.name.startswith("."))


def items_from_paths(paths: Sequence, recursive: bool = False, pose_root=None) -> list[BatchItem]:
    """Batch items of video files and folders, in the order given (a folder's videos sorted).

    Args:
        paths: video files and folders of videos.
        recursive: also the videos in sub-folders of a folder.
        pose_root: where the pose of each video is (``ROOT/<path below the folder without
            suffix>`` for a folder's videos, ``ROOT/<stem>`` for a file given alone, as a
            folder or ``.json`` / ``.pose``); ``None``: the pose backend runs.

    Returns:
        One :class:`BatchItem` per video, duplicates (same absolute path) left out.

    Raises:
        ValueError: a path that does not exist, or a folder without videos.
    """
    items, seen = [], set()
    for given in paths:
        path = Path(given)
        if path.is_dir():
            videos = list_videos(path, recursive)
            if not videos:
                raise ValueError(f"{given}: no video files ({' '.join(VIDEO_SUFFIXES)}) in this folder"
                                 f"{' or below' if recursive else ' (--recursive looks below)'}. Received: none")
            found = [(str(video), video.relative_to(path).with_suffix("").as_posix()) for video in videos]
        elif path.is_file():
            found = [(str(given), path.stem)]
        else:
            raise ValueError(f"{given}: video file or folder not found. Received: a path that does not exist")
        for video, relative_stem in found:
            if video_key(video) in seen:
                continue
            seen.add(video_key(video))
            pose, missing = _pose_under(pose_root, relative_stem)
            items.append(BatchItem(video, pose=pose, pose_missing=missing))
    return items


def items_from_manifest(manifest, pose_root=None) -> list[BatchItem]:
    """Batch items of a manifest CSV (:func:`stadnet_keras.data.manifest.load_manifest`: ``video,label[,split][,subject][,pose_dir]``).

    A video's ``video`` is the manifest's field joined to the manifest's folder (as the
    manifest was named); its label (possibly empty) is kept as the true label; its pose is
    ``pose_root/<video without suffix>`` with ``pose_root``, else the row's ``pose_dir``,
    else the pose backend.
    """
    from stadnet_keras.data.manifest import load_manifest

    records, _ = load_manifest(manifest, unknown_labels="keep")
    folder = Path(manifest).parent
    items = []
    for record in records:
        video = record.video if Path(record.video).is_absolute() else str(folder / record.video)
        if pose_root is not None:
            pose, missing = _pose_under(pose_root, record.stem)
        else:
            pose, missing = (str(record.pose_path()) if record.pose_dir else None), None
        items.append(BatchItem(video, pose=pose, label=record.label_name or None, pose_missing=missing))
    return items


def labels_from_manifest(items: list[BatchItem], manifest) -> list[BatchItem]:
    """``items`` with the labels a manifest CSV gives their videos (matched by absolute path); others unchanged."""
    from stadnet_keras.data.manifest import load_manifest

    records, _ = load_manifest(manifest, unknown_labels="keep")
    labels = {video_key(record.path): record.label_name for record in records if record.label_name}
    return [dataclasses.replace(item, label=labels.get(item.key, item.label)) for item in items]


# --------------------------------------------------------------------------- output file
def one_line(error: BaseException) -> str:
    """A failure's reason on one line, at most :data:`ERROR_LENGTH` characters: ``"ValueError: clip.avi: ..."``,
    or for a video that breaks an input rule its code: ``"no_person: clip.avi: ..."``."""
    name = error.reason if isinstance(error, VideoFailure) else type(error).__name__
    text = " ".join(f"{name}: {error}".split())
    return text if len(text) <= ERROR_LENGTH else text[: ERROR_LENGTH - 3] + "..."


def failed_line(item: BatchItem, error: BaseException) -> dict:
    """The JSON line of a video that could not be recognised: ``error`` (:func:`one_line`) and ``reason``, a code of
    :data:`~stadnet_keras.failures.FAILURE_REASONS` (``error`` for anything but a :class:`VideoFailure`)."""
    line = {"video": item.video, "status": "failed", "reason": failure_of(error)["reason"], "error": one_line(error)}
    if item.label is not None:
        line["true_label"] = item.label
    return line


class ResultsFile:
    """A JSON-lines results file that survives a kill: lines appended, flushed and ``fsync``-ed one by one.

    Args:
        path: the ``.jsonl`` file; ``None`` writes to ``stream`` (no resume).
        stream: where lines go without a path (``sys.stdout``).

    Example:
    >>> results = ResultsFile("results.jsonl")                                   # doctest: +SKIP
    >>> done = results.resume(retry_failed=True)     # {key: line} of the videos to skip
    >>> with results:
    ...     results.append({"video": "a.avi", "status": "ok", ...})
    """

    def __init__(self, path=None, stream=None):
        self.path = None if path is None else Path(path)
        self.stream = stream
        self.handle = None
        self.dropped_truncated = False
        self.dropped_failed = 0

    def read(self) -> list[dict]:
        """The complete lines of the file (none if it does not exist); a last line cut short is dropped.

        Raises:
            ValueError: a line other than the last is not a JSON object with ``video`` and ``status``.
        """
        self.dropped_truncated = False
        if self.path is None or not self.path.exists():
            return []
        text = self.path.read_text(encoding="utf-8")
        rows = text.split("\n")
        lines = []
        for number, row in enumerate(rows, start=1):
            if not row.strip():
                continue
            try:
                line = json.loads(row)
                valid = isinstance(line, dict) and "video" in line and line.get("status") in STATUSES
            except json.JSONDecodeError:
                valid = False
            if valid:
                lines.append(line)
            elif number == len(rows) and not text.endswith("\n"):  # the line in flight when the run was killed
                self.dropped_truncated = True
            else:
                raise ValueError(f"{self.path}:{number}: not a result line (a JSON object with 'video' and 'status' "
                                 f"ok|failed); remove that line or the file. Received: {row[:80]!r}")
        return lines

    def resume(self, retry_failed: bool = True) -> dict[str, dict]:
        """Prepare the file for a rerun; returns ``{video key: line}`` of the videos to skip.

        Kept: every ``ok`` line, and the ``failed`` lines when ``retry_failed`` is false. A
        truncated last line and (with ``retry_failed``) the ``failed`` lines are removed by
        rewriting the file atomically, so the file keeps one line per video.
        """
        lines = self.read()
        kept = [line for line in lines if line["status"] == "ok" or not retry_failed]
        self.dropped_failed = len(lines) - len(kept)
        text = self.path.read_text(encoding="utf-8") if lines or self.dropped_truncated else ""
        if self.dropped_failed or self.dropped_truncated or (text and not text.endswith("\n")):
            from stadnet_keras.io import atomic_write_text

            atomic_write_text(self.path, "".join(json.dumps(line) + "\n" for line in kept))
        return {video_key(line["video"]): line for line in kept}

    def __enter__(self) -> "ResultsFile":
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.handle = open(self.path, "a", encoding="utf-8")
        return self

    def __exit__(self, *exc_info) -> None:
        if self.handle is not None:
            self.handle.close()
            self.handle = None

    def append(self, line: dict) -> None:
        """Write one line and make it durable (flush + ``fsync``; stdout: flush)."""
        text = json.dumps(line) + "\n"
        if self.handle is None:
            self.stream.write(text)
            self.stream.flush()
            return
        self.handle.write(text)
        self.handle.flush()
        os.fsync(self.handle.fileno())


# --------------------------------------------------------------------------- prediction
class FixedBatchDetector:
    """A static detector called with ``chunk`` crops every time (inputs padded with zeros, outputs cut back).

    A Keras model traces its predict function again for every new batch size (seconds for
    Inception V3 on a CPU); the frames outside the window differ in number from video to
    video, so batch prediction sends them in chunks of one size.

    Args:
        detector: the model (``predict_on_batch(images) -> {"embedding", "static_gesture"}``).
        chunk: crops per call.
    """

    def __init__(self, detector, chunk: int = DETECTOR_CHUNK):
        self.detector = detector
        self.chunk = int(chunk)

    def predict_on_batch(self, images) -> dict[str, np.ndarray]:
        images = np.asarray(images, np.float32)
        pieces = []
        for start in range(0, len(images), self.chunk):
            piece = images[start : start + self.chunk]
            outputs = self.detector.predict_on_batch(pad_rows(piece, self.chunk))
            pieces.append({name: np.asarray(value)[: len(piece)] for name, value in outputs.items()})
        return {name: np.concatenate([piece[name] for piece in pieces]) for name in pieces[0]}


class BatchPredictor:
    """Recognise many videos with one loaded run, ``video_batch`` videos per model call.

    Args:
        recognizer: a :class:`~stadnet_keras.inference.offline.Recognizer` (its full model,
            static detector, depth estimators, backend name and person choice are used).
        video_batch: videos whose crops go through the model together (>= 1). Every call
            has that many rows (a short last batch is padded with zeros, its padding
            discarded), or as many as there are videos when fewer, so the model is traced once.
        top_k: dynamic gestures listed per video.
        static: keep the per-frame ``static`` list in each line.
        pose_format: format of the items' pose inputs (``auto`` detects it).

    Example:
    >>> predictor = BatchPredictor(Recognizer.from_run("runs/mine"), video_batch=8)   # doctest: +SKIP
    >>> lines = list(predictor.predict(items_from_paths(["clips/"])))              # doctest: +SKIP
    """

    def __init__(self, recognizer, video_batch: int = 8, top_k: int = 5, static: bool = True, pose_format: str = "auto"):
        if int(video_batch) < 1:
            raise ValueError(f"video_batch must be at least 1. Received: {video_batch}")
        self.recognizer = recognizer
        self.video_batch = int(video_batch)
        self.top_k = int(top_k)
        self.static = bool(static)
        self.pose_format = pose_format
        self.backend = None
        self.model_calls = 0
        self.rows = self.video_batch
        self.detector = None if recognizer.static_detector is None else FixedBatchDetector(recognizer.static_detector)

    def close(self) -> None:
        """Release the pose backend (idempotent)."""
        if self.backend is not None:
            self.backend.close()
            self.backend = None

    def __enter__(self) -> "BatchPredictor":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def pose_backend(self):
        """The pose backend, opened on first use and kept for every later video."""
        if self.backend is None:
            from stadnet_keras.pose.backends import get_backend

            self.backend = get_backend(self.recognizer.backend_name, person=self.recognizer.person)
        return self.backend

    def features(self, item: BatchItem):
        """The clip's :class:`~stadnet_keras.clip.VideoFeatures` (raises on a bad video)."""
        if item.pose_missing is not None:
            raise VideoFailure("pose_missing", f"{item.pose_missing}: no pose for this video there (a folder, .json or "
                                               ".pose). Received: a path that does not exist")
        if not Path(item.video).is_file():
            raise VideoFailure("video_missing", f"{item.video}: video file not found. Received: a path that does not exist")
        backend = None if item.pose is not None else self.pose_backend()
        return self.recognizer.features(item.video, pose_dir=item.pose, pose_format=self.pose_format, backend=backend)

    def predict(self, items: Iterable[BatchItem]) -> Iterator[dict]:
        """One JSON line per item (see the README's table), yielded batch by batch in the items' order.

        A video that fails (unreadable file, no pose, no frames, an input rule of
        :mod:`stadnet_keras.input_rules`, ...) gives a ``failed`` line with the reason; the
        others are not affected.
        """
        if isinstance(items, Sequence):
            self.rows = max(1, min(self.video_batch, len(items)))
        pending: list[tuple[BatchItem, object, float]] = []
        lines: list[dict] = []
        for item in items:
            started = time.perf_counter()
            try:
                features = self.features(item)
            except Exception as error:  # noqa: BLE001 - one bad video must not stop the batch
                lines.append(failed_line(item, error))
            else:
                pending.append((item, features, 1000.0 * (time.perf_counter() - started)))
                lines.append(None)  # filled in when its batch runs
            if len(pending) == self.video_batch:
                yield from self._flush(pending, lines)
                pending, lines = [], []
        yield from self._flush(pending, lines)

    def _flush(self, pending, lines) -> Iterator[dict]:
        results = iter(self.predict_features(pending) if pending else [])
        for line in lines:
            yield next(results) if line is None else line

    def predict_features(self, pending: list[tuple[BatchItem, object, float]]) -> list[dict]:
        """Lines of videos whose features are ready, through the model in one call.

        Args:
            pending: ``(item, features, features_ms)`` per video.

        Returns:
            One line per video, in order. If the batched call fails, each video is tried
            alone, so only the videos that fail alone get ``failed`` lines.
        """
        recognizer = self.recognizer
        started = time.perf_counter()
        try:
            inputs = [recognizer.clip_inputs(features.left, features.right, features.x_dyn) for _, features, _ in pending]
            rows = max(self.rows, len(pending))
            batch = {name: pad_rows(np.concatenate([clip[name] for clip in inputs]), rows) for name in inputs[0]}
            outputs = recognizer.model.predict_on_batch(batch)
            self.model_calls += 1
            per_video = [recognizer.clip_outputs(outputs, row, features.left, features.right, detector=self.detector)
                         for row, (_, features, _) in enumerate(pending)]
        except Exception as error:  # noqa: BLE001 - find the video(s) that break the batch
            if len(pending) == 1:
                return [failed_line(pending[0][0], error)]
            return [line for one in pending for line in self.predict_features([one])]
        model_ms = 1000.0 * (time.perf_counter() - started) / len(pending)
        lines = []
        for (item, features, features_ms), outputs in zip(pending, per_video):
            timing_ms = {"features": features_ms, "model": model_ms, "total": features_ms + model_ms}
            result = recognizer.video_result(item.video, features, outputs, self.top_k, timing_ms, item.label)
            if not self.static:
                result.pop("static")
            lines.append({"video": item.video, "status": "ok", **result})
        return lines
