"""``stadnet prepare``: videos (+ pose) -> features HDF5, parallel, shardable, resumable (§6).

Per video (paper §6, DESIGN §3-§4):

1. decode the video (``video_missing``, ``video_unreadable``, ``too_short`` below
   ``--min-frames`` = 5 frames);
2. pose: OpenPose JSON from ``--pose-root`` (``<pose root>/<video path without
   suffix>/*_keypoints.json``) or the record's ``pose_dir`` (manifest column), else the
   MediaPipe Holistic backend on the frames (``pose_missing``, ``pose_invalid``,
   ``pose_too_short`` when the JSON folder has fewer frames than the video; extra JSON
   frames are cut);
3. ``clip.video_features``: skeleton filter, reference frame, depth estimators,
   ``x_dyn`` (129-d) and both oriented ``S × S`` hand crops;
4. optional per-frame static labels (``--static-labels``: ``<root>/<video without
   suffix>.csv`` with ``frame,left,right``, as ``stadnet synth`` writes);
5. symmetric pad / trim to ``T = 40`` frames (:mod:`stadnet_keras.data.sequences`),
   the original length kept;
6. the features HDF5 (:mod:`stadnet_keras.data.hdf5`), filled as videos finish, in
   record order, with ``pose_mean`` / ``pose_std`` of the ``train`` split's valid frames.

Where finished videos go (:mod:`stadnet_keras.data.store`): the process that computed
a video writes it as a part ``OUT.parts/<video id>.h5`` (a one-sample features file,
compressed by that process); the main process, the run's single writer, copies it chunk
by chunk into the store ``OUT.partial`` (one row per video, in record order) as soon as
it is finished, flushes, and deletes the part (``keep_parts`` keeps them). When the last
video is done the store is renamed to ``OUT`` (seconds: the pose statistics are summed as
rows arrive); when videos failed, the written rows are copied into ``OUT`` without them.
``OUT.parts/`` (``config.json``: the settings that change features) is removed at the
end, so the data is on disk once; the summary states the peak disk use.

Resumable: a rerun with the same settings skips the videos already in the store, in a
part, or in an ``OUT`` made with the same settings (its rows are copied, not
recomputed), retries failed ones, and gives the same file as an uninterrupted run, also
after ``kill -9``. Settings that change features are refused while the work folder, the
store or ``OUT`` hold videos prepared otherwise (``--restart`` discards them). Each row
records what it was made from, the video's size and modification time
(``video_fingerprint``, :func:`video_fingerprint`): a video replaced since it was
prepared is prepared again (and the run says so), never reused.

One run per output: the run holds ``OUT.lock`` (:class:`stadnet_keras.locks.OutputLock`)
from before it touches the work folder to the end; a second run on the same ``OUT``
stops with one line naming the holder (``wait=True`` / ``--wait`` waits instead). The
holder then removes what interrupted runs of ``OUT`` left: temporaries of atomic writes
beside ``OUT`` and its failures CSV, and in the work folder. Worker processes end when
the main process dies, even by ``kill -9`` (:func:`die_with_parent`).

Failures never stop the batch: each is a row ``video,label,split,reason,message`` in
``failures.csv`` (default ``<OUT without .h5>.failures.csv``), reasons
``video_missing``, ``video_unreadable``, ``too_short``, ``pose_missing``,
``pose_invalid``, ``pose_too_short``, ``unknown_label`` (a label outside the known
classes), ``static_labels``, ``no_person`` (no person in any frame: an all-zero sample;
``keep_empty`` / ``--keep-empty`` keeps it), ``error``. The run ends with a summary line
``done / skipped / failed`` and exits 1 when anything failed, unless
``--allow-failures``.

Parallel: ``--workers N`` runs videos in N spawned processes (``auto``: from the cores,
the measured CPU of one worker and the free memory, :func:`resolve_workers`). Each
worker loads its pose backend and depth estimators once, processes many videos (the longest
first, so no long video is left for the end), and limits its TensorFlow, OpenMP
and OpenCV thread pools to ``cores // N`` threads (:func:`limit_threads`): N workers
never start N pools of ``cores`` threads. Sharded: ``--shard i/n`` (1-based) takes the
i-th of n contiguous slices of the record list and writes ``OUT`` with
``.shard-i-of-n`` before the suffix; ``stadnet merge`` joins the shards (chunk copies)
into a file equal to an unsharded run.

Example:
    ``stadnet prepare --isogd /data/IsoGD --pose-root /data/IsoGD_openpose --split paper
    --out features.h5 --workers 8``
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import shutil
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from stadnet_keras.data.records import VideoRecord, check_unique, top_classes
from stadnet_keras.io import atomic_write_text

FAILURE_REASONS = (
    "video_missing", "video_unreadable", "too_short", "pose_missing", "pose_invalid", "pose_too_short",
    "unknown_label", "static_labels", "no_person", "error",
)


class VideoFailure(Exception):
    """A video that cannot be prepared, with a reason code from :data:`FAILURE_REASONS`."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason
        self.message = message


@dataclasses.dataclass
class PrepareConfig:
    """Settings that change the features of a video (recorded in the parts folder and the file).

    Args:
        size: crop side ``S`` (>= 75; 224 in the paper).
        layout: 97-d layout of ``x_dyn``: ``"paper"`` or ``"released"``.
        sequence_length: ``T`` (40).
        min_frames: shorter videos fail with ``too_short``.
        pose_root: root of OpenPose JSON folders (``None``: the record's ``pose_dir`` or MediaPipe).
        static_labels: root of per-frame static label CSVs, or ``None``.
        depth_weights: depth estimator folder (``None``: the shipped ``weights/depth``).
        filter: keyword arguments of the skeleton filter.
        mediapipe: keyword arguments of ``get_backend("mediapipe", ...)``.
        person: whom to follow when several people are in view: ``"center"``,
            ``"largest"``, ``"left"``, ``"right"`` or the rank from the image's left (the
            MediaPipe backend's ``person``, ``None`` = full frame without a choice; with
            OpenPose JSON the tracking's choice).
        crop_encoding: how the hand crops are stored: ``"lzf"`` (arrays), ``"jpeg"`` or
            ``"png"`` (one image per crop, :mod:`stadnet_keras.data.crops_codec`).
        jpeg_quality: JPEG quality 1..100 of ``crop_encoding="jpeg"``.
        embed: ``prepare --embed``: the static detector that embeds the crops as they are
            made (``detector`` path, ``sha256``, ``batch_size``, ``embedding_dim``,
            ``num_static``, ``static_class_names``; :func:`~stadnet_keras.data.prepare_embed.embed_settings`);
            the output is then an embeddings file and no crop is stored. ``None``: a features file.
    """

    size: int = 224
    layout: str = "paper"
    sequence_length: int = 40
    min_frames: int = 5
    pose_root: str | None = None
    static_labels: str | None = None
    depth_weights: str | None = None
    filter: dict = dataclasses.field(default_factory=dict)
    mediapipe: dict = dataclasses.field(default_factory=dict)
    person: str | int | None = "center"
    crop_encoding: str = "lzf"
    jpeg_quality: int = 90
    embed: dict | None = None

    def __post_init__(self):
        from stadnet_keras.data.crops_codec import check_encoding

        check_encoding(self.crop_encoding, self.jpeg_quality)  # a one-line ValueError for a bad encoding / quality
        if int(self.size) < 75:
            raise ValueError(f"--size must be at least 75 (Inception V3). Received: {self.size}")
        if self.layout not in ("paper", "released"):
            raise ValueError(f"--layout must be 'paper' or 'released'. Received: {self.layout!r}")
        if int(self.sequence_length) < 1 or int(self.min_frames) < 1:
            raise ValueError(f"sequence_length and min_frames must be >= 1. Received: {self.sequence_length}, {self.min_frames}")
        for name in ("pose_root", "static_labels", "depth_weights"):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, str(Path(value).absolute()))
        if self.person is not None:
            from stadnet_keras.pose.person import check_person

            self.person = check_person(self.person)

    def to_dict(self) -> dict:
        """The settings as JSON values; the crop encoding and ``embed`` only where they are not the default
        (``lzf``, no embedding), so files prepared before these settings existed keep their settings."""
        settings = json.loads(json.dumps(dataclasses.asdict(self)))
        if settings["crop_encoding"] != "jpeg":
            del settings["jpeg_quality"]
        if settings["crop_encoding"] == "lzf":
            del settings["crop_encoding"]
        if settings["embed"] is None:
            del settings["embed"]
        return settings


def _size(count: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(count) < 1000 or unit == "TB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1000.0
    return f"{count:.1f} TB"


@dataclasses.dataclass
class PrepareResult:
    """Outcome of :func:`prepare_dataset`.

    Attributes:
        out: the features file.
        done: videos prepared by this run.
        skipped: videos already finished (store, part or an earlier ``OUT``).
        failures: one dict per failed video (``video``, ``label``, ``split``, ``reason``, ``message``).
        samples: samples in ``out``.
        seconds: wall time of the run.
        failures_path: the failures CSV, ``None`` without failures.
        workers: worker processes used (1: this process).
        threads: TensorFlow / OpenCV threads per worker process (``None``: not limited, one process).
        tail_seconds: from the last video finished to ``out`` published.
        peak_disk_bytes: most bytes the run's files (store, parts, ``out``, a compacted
            copy) held at once, sampled after every video and while publishing.
        file_bytes: size of ``out``.
    """

    out: Path
    done: int
    skipped: int
    failures: list[dict]
    samples: int
    seconds: float
    failures_path: Path | None
    workers: int = 1
    threads: int | None = None
    tail_seconds: float = 0.0
    peak_disk_bytes: int = 0
    file_bytes: int = 0

    @property
    def failed(self) -> int:
        return len(self.failures)

    def summary(self) -> str:
        reasons = Counter(failure["reason"] for failure in self.failures)
        detail = f" ({', '.join(f'{k} {v}' for k, v in sorted(reasons.items()))}; see {self.failures_path})" if reasons else ""
        threads = f" x {self.threads} thread{'s' if self.threads != 1 else ''}" if self.threads else ""
        return (
            f"prepare: {self.done} done, {self.skipped} skipped, {self.failed} failed{detail} -> "
            f"{self.out} ({self.samples} samples, {self.seconds:.1f} s, {self.workers} worker"
            f"{'s' if self.workers != 1 else ''}{threads}; published {self.tail_seconds:.1f} s after the last video; "
            f"peak disk {_size(self.peak_disk_bytes)}, file {_size(self.file_bytes)})"
        )


# --------------------------------------------------------------------------- one video
def _static_label_arrays(config: PrepareConfig, record: VideoRecord, frames: int):
    from stadnet_keras.data.synthetic import read_static_labels

    path = Path(config.static_labels) / f"{record.stem}.csv"
    if not path.is_file():
        raise VideoFailure("static_labels", f"{path}: static label file not found")
    try:
        labels = read_static_labels(path)
    except ValueError as error:
        raise VideoFailure("static_labels", str(error))
    if labels.shape[0] < frames:
        raise VideoFailure("static_labels", f"{path}: {labels.shape[0]} frames of static labels for a {frames}-frame video")
    return labels[:frames, 0], labels[:frames, 1]


def video_fingerprint(path) -> np.ndarray:
    """``(2,) int64``: the video file's size in bytes and modification time in ns (``[0, 0]``: no file).

    What a prepared row was made from: a row, a part or an earlier output whose
    fingerprint differs from the video's now is prepared again.

    Example:
    >>> video_fingerprint("missing.avi").tolist()
    [0, 0]
    """
    try:
        status = os.stat(path)
    except OSError:
        return np.zeros(2, np.int64)
    return np.array([status.st_size, status.st_mtime_ns], np.int64)


def has_person(sequence) -> bool:
    """Whether any keypoint of ``sequence`` (body or hands) is found in any frame."""
    fields = ("body", "hand_left", "hand_right", "pose_hand_left", "pose_hand_right")
    return any(getattr(sequence, name, None) is not None and bool((np.asarray(getattr(sequence, name))[..., 2] > 0).any())
               for name in fields)


class VideoProcessor:
    """Turns one :class:`VideoRecord` into padded per-video arrays (one per process).

    Args:
        config: the :class:`PrepareConfig`.
        depth_estimators: object with ``.predict(body_ref)``; ``None`` loads
            ``load_depth_estimators(config.depth_weights)`` on first use.
        keep_empty: keep a video in which no person is found in any frame (an all-zero
            sample) instead of failing it with ``no_person``.
    """

    def __init__(self, config: PrepareConfig, depth_estimators=None, keep_empty: bool = False):
        self.config = config
        self._depth = depth_estimators
        self._backend = None
        self.keep_empty = bool(keep_empty)

    @property
    def depth(self):
        if self._depth is None:
            from stadnet_keras.depth.estimators import load_depth_estimators

            self._depth = load_depth_estimators(self.config.depth_weights)
        return self._depth

    @property
    def backend(self):
        if self._backend is None:
            from stadnet_keras.pose.backends import get_backend

            self._backend = get_backend("mediapipe", **{"person": self.config.person, **self.config.mediapipe})
        return self._backend

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def pose(self, record: VideoRecord, frames: np.ndarray, fps: float):
        from stadnet_keras.pose.formats import pose_input, read_pose

        folder = record.pose_path(self.config.pose_root)
        height, width = frames.shape[1:3]
        if folder is None:
            return self.backend.extract_frames(frames, fps, source=str(record.path))
        source = pose_input(folder)  # an OpenPose folder, or <folder>.json / .pose of another tool
        if source is None or (source.is_dir() and not any(source.glob("*.json"))):
            raise VideoFailure("pose_missing", f"{folder}: no OpenPose *_keypoints.json folder (nor {folder.name}.json / .pose) for this video")
        try:
            sequence = read_pose(source, fps=fps, width=width, height=height, person=self.config.person)
        except ValueError as error:
            raise VideoFailure("pose_invalid", str(error))
        if len(sequence) < frames.shape[0]:
            raise VideoFailure(
                "pose_too_short", f"{source}: the pose has {len(sequence)} frames, the video {frames.shape[0]}"
            )
        return sequence[: frames.shape[0]]

    def __call__(self, record: VideoRecord) -> dict[str, np.ndarray]:
        """Padded arrays of one video, or :class:`VideoFailure`."""
        from stadnet_keras.data.sequences import pad_or_trim
        from stadnet_keras.clip import video_features
        from stadnet_keras.video import read_video

        config = self.config
        path = record.path
        if not path.is_file():
            raise VideoFailure("video_missing", f"{path}: video file not found")
        fingerprint = video_fingerprint(path)  # before reading: a file replaced meanwhile is redone next run
        try:
            frames, info = read_video(path, min_frames=1)
        except ValueError as error:
            raise VideoFailure("video_unreadable", str(error))
        count = frames.shape[0]
        if count < config.min_frames:
            raise VideoFailure("too_short", f"{path}: {count} decodable frames, fewer than {config.min_frames}")
        sequence = self.pose(record, frames, info.fps)
        if not self.keep_empty and not has_person(sequence):
            raise VideoFailure("no_person", f"{path}: no person found in any of {count} frames "
                                            "(an all-zero sample; --keep-empty keeps such videos)")
        static = _static_label_arrays(config, record, count) if config.static_labels else None
        features = video_features(frames, sequence, self.depth, size=config.size, layout=config.layout,
                                  filter_kwargs=config.filter or None)
        if features.num_frames != count:
            raise VideoFailure("error", f"{path}: features for {features.num_frames} of {count} frames")
        T = config.sequence_length
        result = {
            "pose": pad_or_trim(features.x_dyn.astype(np.float32), T),
            "left": pad_or_trim(features.left, T),
            "right": pad_or_trim(features.right, T),
            "hand_present": pad_or_trim(features.hand_present.astype(np.uint8), T),
            "length": np.int64(count),
            "fps": np.float32(info.fps),
            "video": np.array(record.video),
            "video_fingerprint": fingerprint,
        }
        if static is not None:
            result["static_left"] = pad_or_trim(static[0].astype(np.int16), T, fill=-1)
            result["static_right"] = pad_or_trim(static[1].astype(np.int16), T, fill=-1)
        return result


def process_record(processor: VideoProcessor, record: VideoRecord) -> tuple[str, dict | None, dict | None]:
    """``(video id, arrays or None, failure or None)``; never raises for a bad video."""
    try:
        return record.video_id, processor(record), None
    except VideoFailure as failure:
        return record.video_id, None, {"reason": failure.reason, "message": failure.message}
    except Exception as error:  # a bug or an unexpected input: recorded, the batch goes on
        return record.video_id, None, {"reason": "error", "message": f"{type(error).__name__}: {error}"}


# --------------------------------------------------------------------------- work folder
def parts_directory(out) -> Path:
    """``OUT.parts``: the work folder (``config.json`` and the parts in flight)."""
    out = Path(out)
    return out.with_name(out.name + ".parts")


def part_path(parts, record: VideoRecord) -> Path:
    """``OUT.parts/<video id>.h5``: the part of a finished video (:func:`stadnet_keras.data.store.write_part`)."""
    return Path(parts) / f"{record.video_id}.h5"


def default_failures_path(out) -> Path:
    out = Path(out)
    return out.with_name((out.stem if out.suffix in (".h5", ".hdf5") else out.name) + ".failures.csv")


def _changed(previous: dict, wanted: dict) -> list[str]:
    return sorted(key for key in set(previous) | set(wanted) if previous.get(key) != wanted.get(key))


def check_earlier_work(out, config: PrepareConfig, output: bool = True) -> None:
    """Refuse to mix: ``OUT.parts``, the store or (with ``output``) ``OUT`` prepared with other settings.

    Raises:
        ValueError: one line naming the file, the settings that differ and ``--restart``.
    """
    from stadnet_keras.data.hdf5 import partial_path
    from stadnet_keras.data.store import earlier_settings, previous_path

    wanted = config.to_dict()
    stored = parts_directory(out) / "config.json"
    candidates = [(parts_directory(out), json.loads(stored.read_text()) if stored.is_file() else None)]
    for path in (partial_path(out), previous_path(out)) + ((Path(out),) if output else ()):
        candidates.append((path, earlier_settings(path) if path.is_file() else None))
    for path, previous in candidates:
        if previous is not None and previous != wanted:
            changed = _changed(previous, wanted)
            raise ValueError(
                f"{path}: the finished videos there were prepared with other settings ({', '.join(changed)}); "
                f"rerun with --restart to discard them. Received: {json.dumps({k: wanted.get(k) for k in changed})}"
            )


def open_parts(out, config: PrepareConfig, restart: bool = False) -> Path:
    """Create (or check and reuse) the work folder of ``out``; ``restart`` also discards the store."""
    from stadnet_keras.data.hdf5 import partial_path
    from stadnet_keras.data.store import previous_path

    parts = parts_directory(out)
    if restart:
        if parts.exists():
            shutil.rmtree(parts)
        for path in (partial_path(out), previous_path(out)):
            if path.exists():
                path.unlink()
    check_earlier_work(out, config, output=not restart)
    parts.mkdir(parents=True, exist_ok=True)
    for stale in parts.glob(".*.tmp*"):  # a part being written when its run was killed
        stale.unlink()
    stored = parts / "config.json"
    if not stored.is_file():
        atomic_write_text(stored, json.dumps(config.to_dict(), indent=2, sort_keys=True))
    return parts


def write_failures(path, failures: Sequence[dict]) -> Path:
    """``failures.csv``: ``video,label,split,reason,message`` (written atomically)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["video", "label", "split", "reason", "message"])
    for failure in failures:
        writer.writerow([failure["video"], failure.get("label", ""), failure.get("split", ""), failure["reason"],
                         failure["message"].replace("\n", " ")])
    atomic_write_text(Path(path), buffer.getvalue())
    return Path(path)


def read_failures(path) -> list[dict]:
    """Rows of a ``failures.csv`` as dicts."""
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


class _DiskMeter:
    """The bytes the run's files hold, sampled: the store, a store kept aside, the parts, ``OUT``."""

    def __init__(self, out, parts: Path):
        from stadnet_keras.data.hdf5 import partial_path
        from stadnet_keras.data.store import previous_path

        self.files = [partial_path(out), previous_path(out), Path(out)]
        self.parts = parts
        self.peak = 0

    def sample(self, extra: Sequence[Path] = ()) -> int:
        total = 0
        for path in [*self.files, *extra]:
            try:
                total += os.stat(path).st_size
            except OSError:
                pass
        try:
            with os.scandir(self.parts) as entries:
                total += sum(entry.stat().st_size for entry in entries if entry.is_file())
        except OSError:
            pass
        self.peak = max(self.peak, total)
        return total


# --------------------------------------------------------------------------- threads and workers
#: Cores one worker keeps busy (MediaPipe's graph threads beside TensorFlow and OpenCV),
#: used by ``--workers auto``: 1.15, the CPU / wall time of a 1-worker run on the IsoGD
#: sample on an idle machine (issue 17; ``benchmarks/prepare_scaling.py`` reports it as
#: "cores used", which on a loaded machine is the share it got instead).
WORKER_CORES = 1.15
#: Memory one worker needs (TensorFlow, MediaPipe, the depth estimators, one decoded
#: 320 x 240 video and its 224-px crops): 1.26-1.34 GiB peak resident measured on the
#: IsoGD sample (``benchmarks/prepare_scaling.py``, "max RSS"); longer or larger videos need more.
WORKER_MEMORY = 1.6e9
#: The environment variables :func:`limit_threads` sets (read when TensorFlow / OpenMP start).
THREAD_VARIABLES = ("TF_NUM_INTRAOP_THREADS", "OMP_NUM_THREADS")


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def available_memory() -> float | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes (``None`` where there is none)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        return None
    return None


def resolve_workers(workers, videos: int, cores: int | None = None, memory: float | None = None) -> int:
    """The number of worker processes for ``videos`` videos.

    Args:
        workers: a count (``>= 1``) or ``"auto"``: ``round(cores / WORKER_CORES)``, at most
            ``memory / WORKER_MEMORY``, at least 1.
        videos: videos to prepare (never more workers than videos).
        cores: cores to use (default :func:`available_cores`).
        memory: free memory in bytes (default :func:`available_memory`).

    Returns:
        An int ``>= 1``.

    Example:
    >>> resolve_workers("auto", 100, cores=2, memory=8e9), resolve_workers("auto", 100, cores=16, memory=8e9)
    (2, 5)
    """
    if isinstance(workers, str):
        if workers.strip().lower() != "auto":
            try:
                workers = int(workers)
            except ValueError:
                raise ValueError(f"--workers must be a number >= 1 or 'auto'. Received: {workers!r}") from None
    if isinstance(workers, str):
        cores = available_cores() if cores is None else int(cores)
        memory = available_memory() if memory is None else memory
        count = max(1, int(round(cores / WORKER_CORES)))
        if memory is not None:
            count = min(count, max(1, int(memory // WORKER_MEMORY)))
    else:
        count = int(workers)
        if count < 1:
            raise ValueError(f"--workers must be a number >= 1 or 'auto'. Received: {workers!r}")
    return max(1, min(count, int(videos))) if videos > 0 else 1


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """Threads each of ``workers`` processes may use so that ``workers x threads <= cores`` (at least 1).

    Example:
    >>> threads_per_worker(2, cores=2), threads_per_worker(3, cores=16), threads_per_worker(4, cores=2)
    (1, 5, 1)
    """
    cores = available_cores() if cores is None else int(cores)
    return max(1, cores // max(1, int(workers)))


def limit_threads(threads: int) -> dict:
    """Limit this process's TensorFlow, OpenMP and OpenCV thread pools to ``threads`` threads.

    TensorFlow reads ``TF_NUM_INTRAOP_THREADS`` / ``TF_NUM_INTEROP_THREADS`` when its
    runtime starts, so this must run before the process's first TensorFlow operation (a
    worker calls it first thing); TensorFlow's inter-op pool gets one thread (the depth
    estimators are three small MLPs, one call each). When TensorFlow is already imported
    its ``tf.config.threading`` settings are set too, where it still allows.

    Args:
        threads: threads per pool (>= 1).

    Returns:
        ``{"intra_op": threads, "inter_op": 1, "opencv": threads}``.
    """
    threads = max(1, int(threads))
    for name in THREAD_VARIABLES:
        os.environ[name] = str(threads)
    os.environ["TF_NUM_INTEROP_THREADS"] = "1"
    import cv2

    cv2.setNumThreads(threads)
    if "tensorflow" in sys.modules:
        tensorflow = sys.modules["tensorflow"]
        try:
            tensorflow.config.threading.set_intra_op_parallelism_threads(threads)
            tensorflow.config.threading.set_inter_op_parallelism_threads(1)
        except (RuntimeError, AttributeError):  # the runtime is already running: the variables apply to new processes
            pass
    return {"intra_op": threads, "inter_op": 1, "opencv": threads}


_WORKER: VideoProcessor | None = None  # one per worker process, built by the pool initializer


def die_with_parent(parent_pid: int | None = None, interval: float = 0.5) -> None:
    """End this process when its parent process dies (Linux: also when it is killed with ``kill -9``).

    The kernel sends ``SIGTERM`` on the parent's death (``prctl(PR_SET_PDEATHSIG)``, where
    available); a daemon thread also checks every ``interval`` seconds that the parent
    is still ``parent_pid`` and ends the process at once otherwise (other systems, or a
    parent that died before the ``prctl``).

    Args:
        parent_pid: the parent to outlive not (default: ``os.getppid()`` now).
        interval: seconds between two checks of the thread.
    """
    import ctypes
    import signal
    import threading

    parent = os.getppid() if parent_pid is None else int(parent_pid)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _initialise_worker(config_dict: dict, depth_estimators, threads: int, keep_empty: bool = False,
                       embedder=None) -> None:
    global _WORKER
    import faulthandler
    import multiprocessing
    import signal

    if multiprocessing.parent_process() is not None:  # a worker: it must not outlive `prepare`
        die_with_parent(multiprocessing.parent_process().pid)
    limit_threads(threads)
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    if hasattr(signal, "SIGUSR1"):  # `kill -USR1 <worker pid>` prints the worker's stacks
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    _WORKER = VideoProcessor(PrepareConfig(**config_dict), depth_estimators, keep_empty=keep_empty)
    if embedder is not None:  # prepare --embed: the detector runs here, on the crops as they are made
        from stadnet_keras.data.prepare_embed import EmbeddingProcessor

        _WORKER = EmbeddingProcessor(_WORKER, embedder)


def part_schema(config: PrepareConfig) -> dict:
    """The features schema of parts, store and output for ``config``."""
    from stadnet_keras.data.hdf5 import features_schema

    if config.embed:  # prepare --embed: an embeddings file (prepare_embed)
        from stadnet_keras.data.prepare_embed import embedded_schema

        schema = embedded_schema(config)
    else:
        schema = features_schema(config.sequence_length, config.size, static_labels=bool(config.static_labels),
                                 crop_encoding=config.crop_encoding, jpeg_quality=config.jpeg_quality)
    schema["video_fingerprint"] = ((2,), "i8")  # what each row was made from (video_fingerprint)
    return schema


def run_one(processor: VideoProcessor, record: VideoRecord, parts: Path) -> dict | None:
    """Process one video and store its part file; returns the failure (or ``None``)."""
    from stadnet_keras.data.store import write_part

    _video_id, arrays, failure = process_record(processor, record)
    if failure is None:
        write_part(part_path(parts, record), arrays, record, part_schema(processor.config))
    return failure


def _work(record: VideoRecord, parts: str):
    return run_one(_WORKER, record, Path(parts))


#: a pool whose worker died is rebuilt for the remaining videos at most this many times
MAX_POOL_RESTARTS = 3


def _stop_pool(pool, grace: float = 20.0) -> None:
    """Shut a process pool down without waiting forever for workers that do not exit.

    Workers write their results as part files themselves, so once every future is done
    nothing is lost by terminating them at once (``grace=0``: their TensorFlow and
    MediaPipe teardown took seconds, after the last video); after an interruption a
    worker still alive after ``grace`` seconds is terminated. A half-written part is only
    ever a temporary file, removed on the next run.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + grace
    for process in processes:
        process.join(timeout=max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.terminate()
            process.join(timeout=5.0)


#: Up to this many videos, :func:`longest_first` reads each container's frame count (~0.5 ms a
#: video); beyond, the work left at the end is a negligible part of the run and file sizes do.
PROBE_LIMIT = 10_000


def longest_first(records: Sequence[VideoRecord], probe_limit: int = PROBE_LIMIT) -> list[VideoRecord]:
    """``records`` by decreasing length, so the pool hands the long videos out first; ties in record order.

    The length is the container's frame count (file size breaks ties, and stands alone
    for unreadable files and beyond ``probe_limit`` videos). With the longest videos
    first, the last ones to finish are short, and workers run out of work together.

    Example:
    >>> [record.video for record in longest_first(records)]  # doctest: +SKIP
    ['train/001/M_00010.avi', 'train/001/M_00017.avi', ...]
    """
    from stadnet_keras.video import video_info

    probe = len(records) <= probe_limit

    def length(record: VideoRecord) -> tuple[int, int]:
        try:
            size = os.stat(record.path).st_size
        except OSError:
            return 0, 0
        frames = 0
        if probe:
            try:
                frames = video_info(record.path).frame_count
            except Exception:  # unreadable: its worker reports it
                frames = 0
        return frames, size

    lengths = {record.video: length(record) for record in records}
    return sorted(records, key=lambda record: tuple(-value for value in lengths[record.video]))


def _run_pool(todo, parts: Path, config: PrepareConfig, depth_estimators, workers: int, threads: int, handle,
              keep_empty: bool = False, embedder=None) -> None:
    """Run ``todo`` in ``workers`` spawned processes, calling ``handle(record, failure)`` as each ends."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from stadnet_keras.data.store import part_is_complete

    context = multiprocessing.get_context("spawn")
    pending = {record.video_id: record for record in longest_first(todo)}
    restarts = 0
    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=context,
                                   initializer=_initialise_worker,
                                   initargs=(config.to_dict(), depth_estimators, threads, keep_empty, embedder))
        broken = False
        try:
            futures = {pool.submit(_work, record, str(parts)): record for record in pending.values()}
            for future in as_completed(futures):
                record = futures[future]
                try:
                    failure = future.result()
                except BrokenProcessPool:
                    broken = True
                    break
                del pending[record.video_id]
                handle(record, failure)
        finally:  # idle workers (every part written) are stopped at once; busy ones get 20 s
            _stop_pool(pool, grace=0.0 if broken or not pending else 20.0)
        if broken:
            restarts += 1
            for record in list(pending.values()):  # finished before the pool broke: its part is there
                if part_is_complete(part_path(parts, record), record.video):
                    del pending[record.video_id]
                    handle(record, None)
            if restarts > MAX_POOL_RESTARTS:
                for record in list(pending.values()):
                    del pending[record.video_id]
                    handle(record, {"reason": "error", "message": "a worker process died (BrokenProcessPool) "
                                    f"{restarts} times; rerun to retry this video"})


def shard_records(records: Sequence[VideoRecord], shard: str | tuple | None) -> tuple[list[VideoRecord], tuple | None]:
    """The ``i``-th (1-based) of ``n`` contiguous slices of ``records`` for ``shard="i/n"``."""
    if shard is None:
        return list(records), None
    if isinstance(shard, str):
        try:
            index, count = (int(part) for part in shard.split("/"))
        except ValueError:
            raise ValueError(f"--shard must be 'i/n' with 1 <= i <= n. Received: {shard!r}")
    else:
        index, count = shard
    if not 1 <= index <= count:
        raise ValueError(f"--shard must be 'i/n' with 1 <= i <= n (1-based). Received: {index}/{count}")
    bounds = np.linspace(0, len(records), count + 1).round().astype(int)
    return list(records[bounds[index - 1] : bounds[index]]), (index, count)


def shard_path(out, shard: tuple | None) -> Path:
    """``features.h5`` -> ``features.shard-2-of-4.h5``."""
    out = Path(out)
    if shard is None:
        return out
    return out.with_name(f"{out.stem}.shard-{shard[0]}-of-{shard[1]}{out.suffix}")


# --------------------------------------------------------------------------- the whole set
def output_attributes(config: PrepareConfig, class_names, description: dict, shard=None) -> dict:
    """The attributes of the features file of a run (before ``fps`` and the pose statistics)."""
    from stadnet_keras.data.hdf5 import base_attributes

    attrs = base_attributes("features", config.sequence_length, config.size, config.layout, class_names, description,
                            0.0, **source_provenance(description.get("source") or {}))
    if config.embed:  # prepare --embed: the attributes `stadnet embed` would write (prepare_embed)
        from stadnet_keras.data.prepare_embed import embedded_attributes

        attrs = embedded_attributes(config, attrs)
    if shard is not None:
        attrs["shard"] = f"{shard[0]}/{shard[1]}"
    return attrs


def prepare_dataset(
    records: Sequence[VideoRecord],
    out,
    class_names: Sequence[str],
    config: PrepareConfig | None = None,
    workers: int | str = 1,
    shard=None,
    depth_estimators=None,
    restart: bool = False,
    failures_path=None,
    description: dict | None = None,
    progress: bool = True,
    on_video_done: Callable[[int], None] | None = None,
    keep_parts: bool = False,
    keep_empty: bool = False,
    wait: bool = False,
    embedder=None,
) -> PrepareResult:
    """Prepare ``records`` into a features HDF5 file (see the module docstring).

    Args:
        records: the videos, in the order of the output file; a record with ``label = -1``
            and a ``label_name`` (a name outside ``class_names``) fails with ``unknown_label``.
        out: the features file (with a shard, the shard's name is derived from it).
        class_names: names of the classes (index = label), stored in the file.
        config: :class:`PrepareConfig`.
        workers: processes (``<= 1`` runs in this process) or ``"auto"`` (:func:`resolve_workers`).
        shard: ``"i/n"`` or ``(i, n)``.
        depth_estimators: injected depth estimators (must be picklable when ``workers > 1``);
            ``None`` loads ``config.depth_weights``.
        restart: discard finished videos of an earlier run (work folder, store; an
            existing ``OUT`` is replaced, not reused).
        failures_path: CSV of the failures (default :func:`default_failures_path`).
        description: data-source description stored in the file's ``config`` attribute.
        progress: show a tqdm bar (videos/s, ETA).
        on_video_done: called in this process with the count of videos finished so far
            (done or failed) after each one is in the store (tests use it to interrupt a run).
        keep_parts: keep the part files (and ``OUT.parts``) after they are in the output.
        keep_empty: keep videos in which no person is found in any frame (all-zero
            samples); by default they fail with ``no_person``.
        wait: when another run holds ``OUT``'s lock, wait for it instead of raising
            :class:`~stadnet_keras.locks.LockedError`.
        embedder: with ``config.embed`` (``prepare --embed``), the picklable static
            detector source of :class:`~stadnet_keras.data.prepare_embed.EmbeddingProcessor`:
            each worker embeds its crops and the output is an embeddings file.

    Returns:
        :class:`PrepareResult`.

    Raises:
        LockedError: another run is writing the same output (and ``wait`` is False).

    Example:
    >>> result = prepare_dataset(load_isogd("IsoGD"), "features.h5", CLASS_NAMES, workers="auto")  # doctest: +SKIP
    >>> print(result.summary())                                                                   # doctest: +SKIP
    """
    from stadnet_keras.locks import OutputLock

    started = time.perf_counter()
    config = config or PrepareConfig()
    records, shard = shard_records(list(records), shard)
    check_unique(records, source="prepare")
    out = shard_path(out, shard)
    failures_path = Path(failures_path) if failures_path is not None else default_failures_path(out)
    with OutputLock(out, command="prepare", wait=wait):  # before the work folder is touched
        return _prepare_locked(records, out, class_names, config, workers, shard, depth_estimators, restart,
                               failures_path, description, progress, on_video_done, keep_parts, keep_empty, started,
                               embedder=embedder)


def _report_changed(changed: Sequence[str]) -> None:
    """Say which videos are prepared again because their file changed (at most five named)."""
    for video in list(changed)[:5]:
        print(f"prepare: video {video} changed since it was prepared (size/mtime); preparing it again", file=sys.stderr)
    if len(changed) > 5:
        print(f"prepare: ... and {len(changed) - 5} more changed videos, prepared again", file=sys.stderr)


def _prepare_locked(records, out: Path, class_names, config: PrepareConfig, workers, shard, depth_estimators,
                    restart: bool, failures_path: Path, description, progress: bool, on_video_done, keep_parts: bool,
                    keep_empty: bool, started: float, embedder=None) -> PrepareResult:
    """:func:`prepare_dataset` once ``out``'s lock is held."""
    from stadnet_keras.data.store import FeatureStore, earlier_rows, part_is_complete, previous_path, up_to_date
    from stadnet_keras.io import remove_leftover_temporaries

    for leftover in (out, failures_path):  # what killed runs of this output left (this run holds the lock)
        remove_leftover_temporaries(leftover)
    parts = open_parts(out, config, restart=restart)
    settings = config.to_dict()
    full_description = {"prepare": settings, "source": description or {}}
    attrs = output_attributes(config, class_names, full_description, shard)
    schema = part_schema(config)

    failures: list[dict] = []
    candidates: list[VideoRecord] = []
    for record in records:
        if record.label < 0 and record.label_name is not None:
            failures.append({"video": record.video, "label": record.label_name, "split": record.split,
                             "reason": "unknown_label",
                             "message": f"label {record.label_name!r} is not one of the {len(class_names)} known classes"})
        else:
            candidates.append(record)
    store = FeatureStore(out, candidates, attrs, schema)
    fingerprints = {record.video: video_fingerprint(record.path) for record in candidates}
    changed: list[str] = []
    meter = _DiskMeter(out, parts)
    sources = [previous_path(out)] + ([] if restart else [out])  # earlier outputs whose rows this run reuses

    def take_part(row: int, record: VideoRecord) -> None:
        store.open().add_part(row, part_path(parts, record))
        if not keep_parts:
            part_path(parts, record).unlink()

    todo: list[VideoRecord] = []
    skipped = 0
    try:
        if store.path.exists():
            store.open()  # this run's store continues; another run's is set aside as a source
            changed += store.forget_changed(fingerprints)
        reusable = set()
        for source in sources:
            reusable |= set(earlier_rows(source, settings, schema, fingerprints, changed))
        in_parts = {path.name for path in parts.iterdir()}
        written = store.written
        for row, record in enumerate(candidates):
            part = part_path(parts, record)
            if written[row]:
                skipped += 1
            elif part.name in in_parts and part_is_complete(part, record.video, fingerprints[record.video], changed):
                take_part(row, record)
                skipped += 1
            elif record.video in reusable:
                skipped += 1  # its row is copied from the earlier output at the end
            else:
                todo.append(record)
        _report_changed(sorted(set(changed)))
        meter.sample()

        workers = resolve_workers(workers, len(todo))
        threads = threads_per_worker(workers) if workers > 1 else None
        bar = None
        if progress and todo:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), unit="video", desc=f"prepare ({workers} worker{'s' if workers > 1 else ''})",
                       dynamic_ncols=True)
        finished = 0
        done = 0
        last_video = time.perf_counter()

        def handle(record: VideoRecord, failure) -> None:
            nonlocal finished, done, last_video
            if failure is None:
                take_part(store.rows[record.video], record)
                done += 1
            else:
                failures.append({"video": record.video, "label": record.label_name or record.label,
                                 "split": record.split, **failure})
            finished += 1
            last_video = time.perf_counter()
            meter.sample()
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=len(failures), refresh=False)
            if on_video_done is not None:
                on_video_done(finished)

        try:
            if workers <= 1 or len(todo) <= 1:
                processor = VideoProcessor(config, depth_estimators, keep_empty=keep_empty)
                if embedder is not None:
                    from stadnet_keras.data.prepare_embed import EmbeddingProcessor

                    processor = EmbeddingProcessor(processor, embedder)
                try:
                    for record in todo:
                        handle(record, run_one(processor, record, parts))
                finally:
                    processor.close()
            elif todo:
                _run_pool(todo, parts, config, depth_estimators, workers, threads, handle, keep_empty, embedder)
        finally:
            if bar is not None:
                bar.close()
        last_video = time.perf_counter() if not todo else last_video

        failed_videos = {failure["video"] for failure in failures}
        kept = [record for record in candidates if record.video not in failed_videos]
        order = {record.video: index for index, record in enumerate(records)}
        failures.sort(key=lambda failure: order.get(failure["video"], 0))
        if not store.is_open and not done and not changed and up_to_date(out, kept, attrs):
            samples = len(kept)  # nothing new: the published file is already this run's
        else:
            store.open()
            missing = [row for row in np.flatnonzero(~store.written) if candidates[row].video not in failed_videos]
            for source in sources:
                store.seed(source, settings, missing, fingerprints)
                missing = [row for row in missing if not store.written[row]]
            if missing:  # a video counted as finished whose row is nowhere (an earlier file changed meanwhile)
                raise RuntimeError(f"{out}: {len(missing)} videos finished earlier are no longer in {store.path} or "
                                   f"{out}; rerun to prepare them. Received: {candidates[missing[0]].video}")
            meter.sample()
            samples = store.finish(on_disk=meter.sample)
    except BaseException:
        store.suspend()
        raise
    if previous_path(out).exists():
        previous_path(out).unlink()
    published = time.perf_counter()
    meter.sample()
    written_failures = None
    if failures:
        written_failures = write_failures(failures_path, failures)
    elif failures_path.exists():
        failures_path.unlink()
    if not keep_parts:
        shutil.rmtree(parts, ignore_errors=True)
    return PrepareResult(out=out, done=done, skipped=skipped, failures=failures, samples=samples,
                         seconds=time.perf_counter() - started, failures_path=written_failures, workers=workers,
                         threads=threads, tail_seconds=published - last_video, peak_disk_bytes=meter.peak,
                         file_bytes=os.stat(out).st_size if out.exists() else 0)


def source_provenance(source: dict) -> dict:
    """The provenance attributes of a features file, from its data-source description.

    Stated once, when the file is written, from what ``prepare`` reads (never guessed
    later from names):

    - ``dataset``: ``source["dataset"]`` when given, else ``chalearn`` for an IsoGD
      source (``kind = "isogd"``) and ``custom`` for a manifest or a folder;
    - ``synthetic``: ``source["synthetic"]`` when given, else whether the source folder
      (``root``, or the manifest's folder) holds the ``synth.json`` that ``stadnet
      synth`` writes beside the set it generates;
    - ``split_scheme``: ``source["split"]`` (``official``: the splits as the source lists
      them, ``paper``: the paper's random re-split), ``official`` when absent.

    Args:
        source: the ``description`` given to :func:`prepare_dataset` (``kind``, ``root``
            or ``path``, ``split``, ...).

    Returns:
        ``{"dataset", "synthetic", "split_scheme"}`` for
        :func:`stadnet_keras.data.hdf5.features_writer`.
    """
    kind = source.get("kind")
    dataset = source.get("dataset") or ("chalearn" if kind == "isogd" else "custom")
    synthetic = source.get("synthetic")
    if synthetic is None:
        folder = source.get("root") or (Path(str(source["path"])).parent if source.get("path") else None)
        synthetic = folder is not None and (Path(str(folder)) / "synth.json").is_file()
    return {"dataset": str(dataset), "synthetic": bool(synthetic), "split_scheme": str(source.get("split") or "official")}


# --------------------------------------------------------------------------- data sources
def load_records(args) -> tuple[list[VideoRecord], list[str], dict]:
    """Records, class names and a description from the data-source options of ``stadnet prepare``.

    Args:
        args: any object with the attributes ``isogd``, ``lists``, ``manifest``,
            ``folder``, ``out``, ``classes``, ``split``, ``top_classes``, ``only_splits``
            (the parsed command line of :mod:`stadnet_keras.commands.prepare`).

    Returns:
        ``(records, class names, description of the source)``.
    """
    from stadnet_keras.data.manifest import load_custom_records, parse_class_names
    from stadnet_keras.data.records import DEFAULT_HOLDOUT

    classes = parse_class_names(args.classes)
    if args.isogd:
        from stadnet_keras.data import isogd

        lists = [item for item in args.lists.split(",") if item] if args.lists else None
        records = isogd.load_isogd(args.isogd, split=args.split if args.split in isogd.SPLITS else "official",
                                   lists=lists)
        names = list(isogd.CLASS_NAMES)
        description = {"kind": "isogd", "root": str(Path(args.isogd).absolute()), "lists": lists, "split": args.split}
        if classes is not None:
            unknown = [name for name in classes if name not in names]
            if unknown:
                raise ValueError(f"--classes for IsoGD must be labels 1..249. Received: {unknown[:5]}")
            lookup = {name: index for index, name in enumerate(classes)}
            records = [r.replace(label=lookup.get(r.label_name, -1)) if r.label >= 0 else r for r in records]
            names = list(classes)
    elif args.manifest or args.folder:  # own gestures: splits drawn when the source gives none (manifest.py)
        manifest = Path(args.out).with_name(Path(args.out).stem + ".manifest.csv") if args.folder else None
        records, names, splits = load_custom_records(
            folder=args.folder, manifest=None if args.folder else args.manifest, class_names=classes,
            manifest_out=manifest, split_by="none" if args.split == "paper" else getattr(args, "split_by", "auto"),
            holdout=getattr(args, "holdout", DEFAULT_HOLDOUT), seed=getattr(args, "split_seed", 7),
            subject_pattern=getattr(args, "subject_pattern", None))
        if args.folder:
            description = {"kind": "folder", "root": str(Path(args.folder).absolute()), "manifest": str(manifest.absolute())}
        else:
            description = {"kind": "manifest", "path": str(Path(args.manifest).absolute())}
        description["splits"] = splits
    else:
        raise ValueError("give a data source: --isogd ROOT, --manifest CSV or --folder ROOT. Received: none")
    if args.split == "paper" and not args.isogd:
        from stadnet_keras.data.isogd import paper_split

        records = paper_split(records)
    elif args.split not in ("official", "paper"):
        raise ValueError(f"--split must be 'official' or 'paper'. Received: {args.split!r}")
    if args.top_classes:
        labelled = [record.label for record in records if record.split == "train" and record.label >= 0]
        chosen = top_classes(labelled, int(args.top_classes))
        lookup = {label: index for index, label in enumerate(chosen)}
        before = len(records)
        records = [record.replace(label=lookup[record.label]) for record in records if record.label in lookup]
        names = [names[label] for label in chosen]
        description["top_classes"] = {"k": int(args.top_classes), "selected_videos": len(records), "of": before}
    if args.only_splits:
        wanted = [split for split in args.only_splits.split(",") if split]
        records = [record for record in records if record.split in wanted]
        description["only_splits"] = wanted
    description["split"] = args.split
    if classes is not None:
        description["classes"] = list(names)
    return records, names, description
