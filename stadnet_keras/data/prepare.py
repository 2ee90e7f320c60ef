"""A whole ``stadnet prepare`` run: videos (+ pose) -> features HDF5, parallel, shardable, resumable (§6).

This module runs the whole set (:func:`prepare_dataset`); each job of a run has its module:

- :mod:`~stadnet_keras.data.prepare_video`: one video (decode, pose, ``clip.video_features``,
  static labels, pad / trim to ``T``) and its part file; the pool workers' entry points;
- :mod:`~stadnet_keras.data.parts`: the work folder ``OUT.parts``, the part schema, the
  settings check against earlier work, the disk meter;
- :mod:`~stadnet_keras.data.store`: the store the parts are copied into, and ``OUT``;
- :mod:`~stadnet_keras.data.shards`: ``--shard i/n``;
- :mod:`~stadnet_keras.data.provenance`: the recorded settings, attributes and provenance;
- :mod:`~stadnet_keras.data.prepare_embed`: ``--embed``;
- :mod:`stadnet_keras.workers`: the process pool; :mod:`stadnet_keras.failures`: ``failures.csv``.

The features HDF5 (:mod:`stadnet_keras.data.hdf5`) is filled as videos finish, in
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
(``video_fingerprint``, :func:`~stadnet_keras.data.prepare_video.video_fingerprint`): a video replaced since it was
prepared is prepared again (and the run says so), never reused.

One run per output: the run holds ``OUT.lock`` (:class:`stadnet_keras.locks.OutputLock`)
from before it touches the work folder to the end; a second run on the same ``OUT``
stops with one line naming the holder (``wait=True`` / ``--wait`` waits instead). The
holder then removes what interrupted runs of ``OUT`` left: temporaries of atomic writes
beside ``OUT`` and its failures CSV, and in the work folder. Worker processes end when
the main process dies, even by ``kill -9`` (:func:`~stadnet_keras.workers.die_with_parent`).

Failures never stop the batch: each is a row ``video,label,split,reason,message`` in
``failures.csv`` (default ``<OUT without .h5>.failures.csv``, :mod:`stadnet_keras.failures`), reasons
``video_missing``, ``video_unreadable``, ``too_short``, ``pose_missing``,
``pose_invalid``, ``pose_too_short``, ``unknown_label`` (a label outside the known
classes), ``static_labels``, ``no_person`` (no person in any frame: an all-zero sample;
``keep_empty`` / ``--keep-empty`` keeps it), ``error``. The run ends with a summary line
``done / skipped / failed`` and exits 1 when anything failed, unless
``--allow-failures``.

Parallel: ``--workers N`` runs videos in N spawned processes (``auto``: from the cores,
the measured CPU of one worker and the free memory, :func:`~stadnet_keras.workers.resolve_workers`). Each
worker loads its pose backend and depth estimators once, processes many videos (the longest
first, so no long video is left for the end), and limits its TensorFlow, OpenMP
and OpenCV thread pools to ``cores // N`` threads (:func:`~stadnet_keras.workers.limit_threads`): N workers
never start N pools of ``cores`` threads. Sharded: ``--shard i/n`` (1-based) takes the
i-th of n contiguous slices of the record list and writes ``OUT`` with
``.shard-i-of-n`` before the suffix; ``stadnet merge`` joins the shards (chunk copies)
into a file equal to an unsharded run.

Example:
    ``stadnet prepare --isogd /data/IsoGD --pose-root /data/IsoGD_openpose --split paper
    --out features.h5 --workers 8``
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
import time
from collections import Counter
from functools import partial
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from stadnet_keras.config import PreparationConfig
from stadnet_keras.data.parts import DiskMeter, open_parts, part_path, part_schema
from stadnet_keras.data.prepare_video import make_processor, run_one, setup_worker, video_fingerprint, work_in_worker
from stadnet_keras.data.provenance import output_attributes, preparation_settings
from stadnet_keras.data.records import VideoRecord, check_unique
from stadnet_keras.data.shards import shard_path, shard_records
from stadnet_keras.failures import default_failures_path, write_failures
from stadnet_keras.progress import progress_bar
from stadnet_keras.workers import longest_first, resolve_workers, run_in_workers, threads_per_worker

logger = logging.getLogger(__name__)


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


def prepare_dataset(
    records: Sequence[VideoRecord],
    out,
    class_names: Sequence[str],
    config: PreparationConfig | None = None,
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
        config: the :class:`~stadnet_keras.config.PreparationConfig` (default: its defaults).
        workers: processes (``<= 1`` runs in this process) or ``"auto"``
            (:func:`~stadnet_keras.workers.resolve_workers`).
        shard: ``"i/n"`` or ``(i, n)``.
        depth_estimators: injected depth estimators (must be picklable when ``workers > 1``);
            ``None`` loads ``config.depth_weights``.
        restart: discard finished videos of an earlier run (work folder, store; an
            existing ``OUT`` is replaced, not reused).
        failures_path: CSV of the failures (default :func:`~stadnet_keras.failures.default_failures_path`).
        description: data-source description stored in the file's ``config`` attribute.
        progress: show a progress bar on stderr (videos/s, ETA; :func:`~stadnet_keras.progress.progress_bar`).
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
    config = config or PreparationConfig()
    if config.person is not None:
        from stadnet_keras.pose.person import check_person

        config = dataclasses.replace(config, person=check_person(config.person))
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
        logger.warning(f"video {video} changed since it was prepared (size/mtime); preparing it again")
    if len(changed) > 5:
        logger.warning(f"... and {len(changed) - 5} more changed videos, prepared again")


def _prepare_locked(records, out: Path, class_names, config: PreparationConfig, workers, shard, depth_estimators,
                    restart: bool, failures_path: Path, description, progress: bool, on_video_done, keep_parts: bool,
                    keep_empty: bool, started: float, embedder=None) -> PrepareResult:
    """:func:`prepare_dataset` once ``out``'s lock is held."""
    from stadnet_keras.data.store import FeatureStore, earlier_rows, part_is_complete, previous_path, up_to_date
    from stadnet_keras.io import remove_leftover_temporaries

    for leftover in (out, failures_path):  # what killed runs of this output left (this run holds the lock)
        remove_leftover_temporaries(leftover)
    parts = open_parts(out, config, restart=restart)
    settings = preparation_settings(config)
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
    meter = DiskMeter(out, parts)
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
            bar = progress_bar(total=len(todo), unit="video", desc=f"prepare ({workers} worker{'s' if workers > 1 else ''})")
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
                processor = make_processor(config, depth_estimators, keep_empty, embedder)
                try:
                    for record in todo:
                        handle(record, run_one(processor, record, parts))
                finally:
                    processor.close()
            elif todo:
                run_in_workers(longest_first(todo), partial(work_in_worker, parts=str(parts)), workers, handle,
                               threads=threads, setup=setup_worker,
                               setup_args=(config, depth_estimators, keep_empty, embedder),
                               finished=lambda record: part_is_complete(part_path(parts, record), record.video))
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


