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
6. after every video: the features HDF5 (:mod:`stadnet_keras.data.hdf5`) in record
   order, with ``pose_mean`` / ``pose_std`` of the ``train`` split's valid frames.

Work directory ``OUT.parts/``: ``config.json`` (the settings that change features) and
one ``<video id>.npz`` per finished video, each written to a temporary name and renamed.
A rerun with the same settings skips finished videos (``skipped``), retries failed
ones, and assembles the final file again (through a temporary file and a rename), so an
interrupted run followed by a rerun gives the same file as an uninterrupted run. A work
directory made with other settings is refused (``--restart`` discards it).

Failures never stop the batch: each is a row ``video,label,split,reason,message`` in
``failures.csv`` (default ``<OUT without .h5>.failures.csv``), reasons
``video_missing``, ``video_unreadable``, ``too_short``, ``pose_missing``,
``pose_invalid``, ``pose_too_short``, ``unknown_label`` (a label outside the known
classes), ``static_labels``, ``error``. The run ends with a summary line
``done / skipped / failed`` and exits 1 when anything failed, unless
``--allow-failures``.

Parallel: ``--workers N`` runs videos in N spawned processes, each with its own pose
backend and depth estimators. Sharded: ``--shard i/n`` (1-based) takes the i-th of n
contiguous slices of the record list and writes ``OUT`` with ``.shard-i-of-n`` before
the suffix; ``stadnet merge`` joins the shards into a file equal to an unsharded run.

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
import time
from collections import Counter
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from stadnet_keras.data.records import VideoRecord, check_unique, top_classes
from stadnet_keras.io import atomic_path, atomic_write_text

FAILURE_REASONS = (
    "video_missing", "video_unreadable", "too_short", "pose_missing", "pose_invalid", "pose_too_short",
    "unknown_label", "static_labels", "error",
)
PART_FIELDS = ("pose", "left", "right", "hand_present", "static_left", "static_right")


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
        mediapipe: keyword arguments of ``MediaPipeHolisticBackend``.
        person: whom to follow when several people are in view: ``"center"``,
            ``"largest"``, ``"left"``, ``"right"`` or the rank from the image's left (the
            MediaPipe backend's ``person``, ``None`` = full frame without a choice; with
            OpenPose JSON the tracking's choice).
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

    def __post_init__(self):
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
            from stadnet_keras.pose.tracking import check_person

            self.person = check_person(self.person)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))


@dataclasses.dataclass
class PrepareResult:
    """Outcome of :func:`prepare_dataset`."""

    out: Path
    done: int
    skipped: int
    failures: list[dict]
    samples: int
    seconds: float
    failures_path: Path | None

    @property
    def failed(self) -> int:
        return len(self.failures)

    def summary(self) -> str:
        reasons = Counter(failure["reason"] for failure in self.failures)
        detail = f" ({', '.join(f'{k} {v}' for k, v in sorted(reasons.items()))}; see {self.failures_path})" if reasons else ""
        return (
            f"prepare: {self.done} done, {self.skipped} skipped, {self.failed} failed{detail} -> "
            f"{self.out} ({self.samples} samples, {self.seconds:.1f} s)"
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


class VideoProcessor:
    """Turns one :class:`VideoRecord` into padded per-video arrays (one per process).

    Args:
        config: the :class:`PrepareConfig`.
        depth_estimators: object with ``.predict(body_ref)``; ``None`` loads
            ``load_depth_estimators(config.depth_weights)`` on first use.
    """

    def __init__(self, config: PrepareConfig, depth_estimators=None):
        self.config = config
        self._depth = depth_estimators
        self._backend = None

    @property
    def depth(self):
        if self._depth is None:
            from stadnet_keras.depth.estimators import load_depth_estimators

            self._depth = load_depth_estimators(self.config.depth_weights)
        return self._depth

    @property
    def backend(self):
        if self._backend is None:
            from stadnet_keras.pose.backends import MediaPipeHolisticBackend

            self._backend = MediaPipeHolisticBackend(**{"person": self.config.person, **self.config.mediapipe})
        return self._backend

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def pose(self, record: VideoRecord, frames: np.ndarray, fps: float):
        from stadnet_keras.pose.openpose import list_openpose_frames, read_openpose_dir

        folder = record.pose_path(self.config.pose_root)
        height, width = frames.shape[1:3]
        if folder is None:
            return self.backend.extract_frames(frames, fps, source=str(record.path))
        if not folder.is_dir() or not list_openpose_frames(folder):
            raise VideoFailure("pose_missing", f"{folder}: no OpenPose *_keypoints.json folder for this video")
        try:
            sequence = read_openpose_dir(folder, fps=fps, width=width, height=height,
                                         choose="center" if self.config.person is None else self.config.person)
        except ValueError as error:
            raise VideoFailure("pose_invalid", str(error))
        if len(sequence) < frames.shape[0]:
            raise VideoFailure(
                "pose_too_short", f"{folder}: the JSON folder has {len(sequence)} frames, the video {frames.shape[0]}"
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
        try:
            frames, info = read_video(path, min_frames=1)
        except ValueError as error:
            raise VideoFailure("video_unreadable", str(error))
        count = frames.shape[0]
        if count < config.min_frames:
            raise VideoFailure("too_short", f"{path}: {count} decodable frames, fewer than {config.min_frames}")
        sequence = self.pose(record, frames, info.fps)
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
def _atomic_savez(path: Path, arrays: dict) -> None:
    with atomic_path(path) as temporary:  # the temporary name ends in .npz too: savez keeps it
        np.savez_compressed(temporary, **arrays)


def parts_directory(out) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".parts")


def default_failures_path(out) -> Path:
    out = Path(out)
    return out.with_name((out.stem if out.suffix in (".h5", ".hdf5") else out.name) + ".failures.csv")


def open_parts(out, config: PrepareConfig, restart: bool = False) -> Path:
    """Create (or check and reuse) the work folder of ``out``."""
    parts = parts_directory(out)
    wanted = config.to_dict()
    if restart and parts.exists():
        shutil.rmtree(parts)
    parts.mkdir(parents=True, exist_ok=True)
    for stale in parts.glob(".*.tmp*"):
        stale.unlink()
    stored = parts / "config.json"
    if stored.is_file():
        previous = json.loads(stored.read_text())
        if previous != wanted:
            changed = sorted(key for key in set(previous) | set(wanted) if previous.get(key) != wanted.get(key))
            raise ValueError(
                f"{parts}: the finished videos there were prepared with other settings ({', '.join(changed)}); "
                f"rerun with --restart to discard them. Received: {json.dumps({k: wanted.get(k) for k in changed})}"
            )
    else:
        atomic_write_text(stored, json.dumps(wanted, indent=2, sort_keys=True))
    return parts


def _load_part(path: Path, record: VideoRecord) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except Exception:
        return None
    if str(arrays.get("video")) != record.video:
        return None
    return arrays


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


# --------------------------------------------------------------------------- parallel workers
_WORKER: VideoProcessor | None = None  # one per worker process, built by the pool initializer


def _initialise_worker(config_dict: dict, depth_estimators) -> None:
    global _WORKER
    import faulthandler
    import signal

    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    if hasattr(signal, "SIGUSR1"):  # `kill -USR1 <worker pid>` prints the worker's stacks
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    _WORKER = VideoProcessor(PrepareConfig(**config_dict), depth_estimators)


def run_one(processor: VideoProcessor, record: VideoRecord, parts: Path) -> dict | None:
    """Process one video and store its part file; returns the failure (or ``None``)."""
    video_id, arrays, failure = process_record(processor, record)
    if failure is None:
        _atomic_savez(Path(parts) / f"{video_id}.npz", arrays)
    return failure


def _work(record: VideoRecord, parts: str):
    return run_one(_WORKER, record, Path(parts))


#: a pool whose worker died is rebuilt for the remaining videos at most this many times
MAX_POOL_RESTARTS = 3


def _stop_pool(pool, grace: float = 20.0) -> None:
    """Shut a process pool down without waiting forever for workers that do not exit.

    Workers write their results as part files themselves, so once every future is done
    (or the run is interrupted) a worker still alive after ``grace`` seconds is terminated;
    a half-written part is only ever a temporary file, removed on the next run.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + grace
    for process in processes:
        process.join(timeout=max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.terminate()
            process.join(timeout=5.0)


def _run_pool(todo, parts: Path, config: PrepareConfig, depth_estimators, workers: int, handle) -> None:
    """Run ``todo`` in ``workers`` spawned processes, calling ``handle(record, failure)`` as each ends."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")
    pending = {record.video_id: record for record in todo}
    restarts = 0
    while pending:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_initialise_worker,
                                   initargs=(config.to_dict(), depth_estimators))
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
        finally:
            _stop_pool(pool, grace=0.0 if broken else 20.0)
        if broken:
            restarts += 1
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
def prepare_dataset(
    records: Sequence[VideoRecord],
    out,
    class_names: Sequence[str],
    config: PrepareConfig | None = None,
    workers: int = 1,
    shard=None,
    depth_estimators=None,
    restart: bool = False,
    failures_path=None,
    description: dict | None = None,
    progress: bool = True,
    on_video_done: Callable[[int], None] | None = None,
    clean_parts: bool = False,
) -> PrepareResult:
    """Prepare ``records`` into a features HDF5 file (see the module docstring).

    Args:
        records: the videos, in the order of the output file; a record with ``label = -1``
            and a ``label_name`` (a name outside ``class_names``) fails with ``unknown_label``.
        out: the features file (with a shard, the shard's name is derived from it).
        class_names: names of the classes (index = label), stored in the file.
        config: :class:`PrepareConfig`.
        workers: processes (``<= 1`` runs in this process).
        shard: ``"i/n"`` or ``(i, n)``.
        depth_estimators: injected depth estimators (must be picklable when ``workers > 1``);
            ``None`` loads ``config.depth_weights``.
        restart: discard finished videos of an earlier run.
        failures_path: CSV of the failures (default :func:`default_failures_path`).
        description: data-source description stored in the file's ``config`` attribute.
        progress: show a tqdm bar (videos/s, ETA).
        on_video_done: called in this process with the count of videos finished so far
            (done or failed) after each one (tests use it to interrupt a run).
        clean_parts: delete the work folder after a run without failures.

    Returns:
        :class:`PrepareResult`.
    """
    started = time.perf_counter()
    config = config or PrepareConfig()
    records, shard = shard_records(list(records), shard)
    check_unique(records, source="prepare")
    out = shard_path(out, shard)
    failures_path = Path(failures_path) if failures_path is not None else default_failures_path(out)
    parts = open_parts(out, config, restart=restart)

    failures: list[dict] = []
    todo: list[VideoRecord] = []
    skipped = 0
    for record in records:
        if record.label < 0 and record.label_name is not None:
            failures.append({"video": record.video, "label": record.label_name, "split": record.split,
                             "reason": "unknown_label",
                             "message": f"label {record.label_name!r} is not one of the {len(class_names)} known classes"})
        elif (parts / f"{record.video_id}.npz").is_file() and _load_part(parts / f"{record.video_id}.npz", record) is not None:
            skipped += 1
        else:
            todo.append(record)

    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="video", desc="prepare", dynamic_ncols=True)
    finished = 0
    done = 0

    def handle(record: VideoRecord, failure) -> None:
        nonlocal finished, done
        if failure is None:
            done += 1
        else:
            failures.append({"video": record.video, "label": record.label_name or record.label, "split": record.split,
                             **failure})
        finished += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=len(failures), refresh=False)
        if on_video_done is not None:
            on_video_done(finished)

    try:
        if workers <= 1 or len(todo) <= 1:
            processor = VideoProcessor(config, depth_estimators)
            try:
                for record in todo:
                    handle(record, run_one(processor, record, parts))
            finally:
                processor.close()
        elif todo:
            _run_pool(todo, parts, config, depth_estimators, int(workers), handle)
    finally:
        if bar is not None:
            bar.close()

    failed_videos = {failure["video"] for failure in failures}
    kept = [record for record in records if record.video not in failed_videos]
    order = {record.video: index for index, record in enumerate(records)}
    failures.sort(key=lambda failure: order.get(failure["video"], 0))
    full_description = {"prepare": config.to_dict(), "source": description or {}}
    samples = assemble(parts, kept, out, class_names, config, full_description, shard)
    written_failures = None
    if failures:
        written_failures = write_failures(failures_path, failures)
    elif failures_path.exists():
        failures_path.unlink()
    if clean_parts and not failures:
        shutil.rmtree(parts, ignore_errors=True)
    return PrepareResult(out=out, done=done, skipped=skipped, failures=failures, samples=samples,
                         seconds=time.perf_counter() - started, failures_path=written_failures)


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


def assemble(parts: Path, records: Sequence[VideoRecord], out, class_names, config: PrepareConfig, description: dict,
             shard=None) -> int:
    """Write the features file from the finished parts of ``records`` (in that order), atomically."""
    from stadnet_keras.data.hdf5 import features_writer

    static = bool(config.static_labels)
    loaded_fps = []
    for record in records:
        with np.load(parts / f"{record.video_id}.npz", allow_pickle=False) as data:
            loaded_fps.append(float(data["fps"]))
    fps = float(np.median(loaded_fps)) if loaded_fps else 0.0
    writer = features_writer(out, len(records), config.size, class_names, layout=config.layout,
                             sequence_length=config.sequence_length, config=description, fps=fps, static_labels=static,
                             **source_provenance(description.get("source") or {}))
    try:
        if shard is not None:
            writer.set_attr("shard", f"{shard[0]}/{shard[1]}")
        for index, record in enumerate(records):
            with np.load(parts / f"{record.video_id}.npz", allow_pickle=False) as data:
                sample = {name: data[name] for name in PART_FIELDS if name in data.files}
                sample.update(label=record.label, length=int(data["length"]), video=record.video, split=record.split,
                              fps=float(data["fps"]))
            writer.write(index, **sample)
    except BaseException:
        writer.abort()
        raise
    writer.close()
    return len(records)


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
    from stadnet_keras.data.manifest import load_folder_dataset, load_manifest, parse_class_names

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
    elif args.manifest:
        records, names = load_manifest(args.manifest, class_names=classes, unknown_labels="keep")
        description = {"kind": "manifest", "path": str(Path(args.manifest).absolute())}
    elif args.folder:
        manifest = Path(args.out).with_name(Path(args.out).stem + ".manifest.csv")
        records, names = load_folder_dataset(args.folder, class_names=classes, manifest=manifest)
        description = {"kind": "folder", "root": str(Path(args.folder).absolute()), "manifest": str(manifest.absolute())}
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
