"""Where ``stadnet prepare`` puts finished videos while it runs: parts, then the store, then ``OUT``.

**Parts** (the resume journal). The process that computed a video writes it as
``OUT.parts/<video id>.h5``: a one-sample features file with the datasets, chunks and
``lzf`` compression of the output (attributes ``kind = "part"`` and ``video``), written
to a temporary name and renamed (:func:`write_part`). The compression is done there,
in the worker, in parallel.

**The store** ``OUT.partial`` (:class:`FeatureStore`). The run's single writer, the
main process, moves each part into the store as soon as it is finished: the stored
chunks are copied as they are (:func:`stadnet_keras.data.chunks.copy_rows`, a few
milliseconds per video, nothing decoded; crops stored as JPEG / PNG, ``prepare.crop_encoding``, are
copied as their encoded bytes, :mod:`stadnet_keras.data.crops_codec`), the file is flushed, and the part is deleted
(unless ``keep_parts``). A part is thus only the journal of a video that is finished but
not yet in the store: the data is on disk once, plus the parts in flight. The store is
a features file with one row per video of the run, in record order; a row is written
once its ``length`` is positive (``length`` goes in last, then the file is flushed). Its
attribute ``prepare_rows`` (a digest of the videos, labels and splits) and its ``config``
identify the run: a rerun of the same run continues it; a store of another run is kept
aside (``OUT.previous.partial``) as a source of rows and deleted at the end.

**The end** (:meth:`FeatureStore.finish`). With every row written, the attributes
``fps`` (median), ``pose_mean``, ``pose_std`` and ``pose_stats_split`` are set, the
store-only attributes removed, and the store is renamed to ``OUT``: seconds, whatever
the number of videos. The pose statistics are the float64 sums of each train row's
valid frames, kept as rows arrive and added in record order at the end: the same bits as
:class:`~stadnet_keras.data.hdf5.PoseStatistics` over the finished file. When videos
failed, the written rows are copied chunk by chunk into a new ``OUT`` without them (for
that copy the disk holds the store and the new file).

**Earlier outputs.** A published ``OUT`` (or a store kept aside) made with the same
settings gives its rows for the same videos (:meth:`FeatureStore.seed`; labels, splits
and attributes come from the new run), so retrying the failed videos of a finished run
recomputes nothing else.

**Fingerprints.** Every row carries ``video_fingerprint`` (the video file's size and
modification time when it was prepared, from the prepare schema): a part, a store row
or an earlier output's row is reused only while its fingerprint equals the video's now
(``fingerprints`` of :func:`part_is_complete`, :func:`earlier_rows`,
:meth:`FeatureStore.forget_changed`); a replaced video is prepared again.

Crash safety is that of HDF5 with a flush after every video: a run killed between two
videos (``kill -9`` included) resumes from the rows and parts on disk; a kill in the
middle of a flush can leave the store unreadable: it is then started again, from the
parts still there, and the videos it held are prepared again.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from stadnet_keras.data.chunks import copy_rows
from stadnet_keras.data.crops_codec import dataset_shape
from stadnet_keras.data.hdf5 import (
    FORMAT_VERSION, PoseStatistics, SampleFileWriter, decode_attributes, encode_attribute, open_hdf5, partial_path,
)
from stadnet_keras.data.sequences import valid_mask
from stadnet_keras.io import publish

#: Compression of the large arrays of parts, store and output (as :func:`~stadnet_keras.data.hdf5.features_writer`).
COMPRESSION = "lzf"
#: Kinds of file ``prepare`` writes: features, or embeddings with ``prepare --embed``.
PREPARED_KINDS = ("features", "embeddings")
#: The per-row dataset of what the row was made from (``[size, mtime_ns]`` of the video).
FINGERPRINT = "video_fingerprint"
#: Attributes only the store has (removed before it becomes ``OUT``).
STORE_ONLY = ("done", "complete", "prepare_rows")
#: Per-video columns that come from the run's records, never from a part or an earlier file.
RECORD_FIELDS = ("label", "video", "split")
#: Attributes a store must share with the run to be continued.
STORE_IDENTITY = ("format_version", "config", "class_names", "static_class_names", "T", "S", "layout", "shard",
                  "prepare_rows", "dataset", "synthetic", "split_scheme")
#: Attributes an existing ``OUT`` must share with the run to be kept as it is.
OUTPUT_IDENTITY = tuple(name for name in STORE_IDENTITY if name != "prepare_rows") + ("crop_size",)


def previous_path(out) -> Path:
    """``OUT.previous.partial``: a store of another run, kept as a source of rows until the run ends."""
    out = Path(out)
    return out.with_name(out.name + ".previous.partial")


def rows_digest(records: Sequence) -> str:
    """A digest of the run's rows: videos, labels and splits, in order."""
    rows = [[str(record.video), int(record.label), str(record.split)] for record in records]
    return hashlib.sha256(json.dumps(rows).encode("utf-8")).hexdigest()


def _normalised(attrs: dict) -> dict:
    """Attributes as a file returns them (JSON lists and dicts, plain scalars)."""
    return decode_attributes({key: encode_attribute(key, value) for key, value in attrs.items() if value is not None})


def _feature_fields(schema) -> list[str]:
    return [name for name in schema if name not in RECORD_FIELDS]


# --------------------------------------------------------------------------- parts
def write_part(path, arrays: dict, record, schema: dict) -> Path:
    """Write one finished video as a part file (atomically); returns its path.

    Args:
        path: ``OUT.parts/<video id>.h5``.
        arrays: the padded arrays of :class:`~stadnet_keras.data.prepare_video.VideoProcessor`
            (``pose``, ``left``, ``right``, ``hand_present``, ``length``, ``fps`` and the
            optional static labels).
        record: the video's :class:`~stadnet_keras.data.records.VideoRecord`.
        schema: the features schema of the output (:func:`~stadnet_keras.data.hdf5.features_schema`).

    Example:
    >>> write_part(parts / "M_00001.h5", processor(record), record, features_schema(40, 224))  # doctest: +SKIP
    """
    sample = {name: arrays[name] for name in _feature_fields(schema) if name in arrays}
    if FINGERPRINT in schema and FINGERPRINT not in arrays:  # unknown origin: never reused by a later run
        sample[FINGERPRINT] = np.zeros(2, np.int64)
    sample.update(label=record.label, video=record.video, split=record.split)
    writer = SampleFileWriter(path, schema, 1, attrs={"kind": "part", "video": record.video}, compression=COMPRESSION)
    try:
        writer.write(0, **sample)
    except BaseException:
        writer.abort()
        raise
    return writer.close(pose_statistics=False)


def _same_fingerprint(stored, video: str, fingerprints, changed) -> bool:
    """Whether a stored ``[size, mtime_ns]`` is the video's now; a known one that differs goes into ``changed``."""
    if fingerprints is None:
        return True
    stored = np.asarray(stored, np.int64).reshape(-1)
    same = stored.shape == (2,) and np.array_equal(stored, np.asarray(fingerprints[video], np.int64))
    if not same and changed is not None and stored.any():
        changed.append(video)
    return same


def part_is_complete(path, video: str, fingerprint=None, changed: list | None = None) -> bool:
    """Whether ``path`` is a readable part of ``video`` (anything else is redone).

    Args:
        path: the part file.
        video: the video it must hold.
        fingerprint: the video's ``[size, mtime_ns]`` now; a part made from another file
            (or without a fingerprint) is not complete.
        changed: a list that gets ``video`` when the part was made from another version of it.
    """
    try:
        with open_hdf5(path) as handle:
            attrs = decode_attributes(handle.attrs)
            if not (attrs.get("kind") == "part" and attrs.get("video") == video and int(handle["length"][0]) > 0):
                return False
            if fingerprint is None:
                return True
            stored = handle[FINGERPRINT][0] if FINGERPRINT in handle else np.zeros(2, np.int64)
    except Exception:
        return False
    return _same_fingerprint(stored, video, {video: fingerprint}, changed)


# --------------------------------------------------------------------------- earlier outputs
def earlier_rows(path, prepare_settings: dict, schema: dict, fingerprints: dict | None = None,
                 changed: list | None = None) -> dict[str, int]:
    """``{video: row}`` of the written rows of a features file made with the same settings.

    Args:
        path: a published output or a store.
        prepare_settings: the run's settings (:func:`~stadnet_keras.data.provenance.preparation_settings`).
        schema: the run's features schema.
        fingerprints: ``{video: [size, mtime_ns]}`` of the videos now; rows made from
            another version of their video are left out (default: not checked).
        changed: a list that gets the videos left out for that reason.

    Returns:
        The rows that can be copied, ``{}`` when the file is missing, unreadable, of an
        older format or made with other settings.
    """
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        with open_hdf5(path) as handle:
            attrs = decode_attributes(handle.attrs)
            if attrs.get("kind") not in PREPARED_KINDS or attrs.get("format_version") != FORMAT_VERSION:
                return {}
            if (attrs.get("config") or {}).get("prepare") != prepare_settings:
                return {}
            for name, (shape, _dtype) in schema.items():
                if name not in handle or tuple(dataset_shape(handle[name])[1:]) != tuple(shape):
                    return {}
            videos = handle["video"].asstr()[...]
            lengths = handle["length"][...]
            stored = handle[FINGERPRINT][...] if FINGERPRINT in handle else np.zeros((len(videos), 2), np.int64)
    except Exception:
        return {}
    return {str(video): row for row, (video, length) in enumerate(zip(videos, lengths))
            if length > 0 and (fingerprints is None or (str(video) in fingerprints
                                                        and _same_fingerprint(stored[row], str(video), fingerprints, changed)))}


def earlier_settings(path) -> dict | None:
    """The ``prepare`` settings recorded in a features file (``None``: none readable)."""
    try:
        with open_hdf5(path) as handle:
            attrs = decode_attributes(handle.attrs)
    except Exception:
        return None
    if attrs.get("kind") not in PREPARED_KINDS:
        return None
    settings = (attrs.get("config") or {}).get("prepare")
    return settings if isinstance(settings, dict) else None


def up_to_date(out, records: Sequence, attrs: dict) -> bool:
    """Whether ``out`` already holds exactly ``records`` (videos, labels, splits, in order)
    with the attributes this run would write (:data:`OUTPUT_IDENTITY`)."""
    out = Path(out)
    if not out.is_file():
        return False
    wanted = _normalised(attrs)
    try:
        with open_hdf5(out) as handle:
            stored = decode_attributes(handle.attrs)
            if any(stored.get(key) != wanted.get(key) for key in OUTPUT_IDENTITY):
                return False
            if handle["label"].shape[0] != len(records):
                return False
            videos = handle["video"].asstr()[...].tolist()
            splits = handle["split"].asstr()[...].tolist()
            labels = handle["label"][...].tolist()
    except Exception:
        return False
    return (videos == [record.video for record in records] and splits == [record.split for record in records]
            and labels == [int(record.label) for record in records])


# --------------------------------------------------------------------------- the store
class FeatureStore:
    """``OUT.partial``: the run's features in record order, filled as videos finish (see the module docstring).

    Args:
        out: the features file the run publishes.
        records: the videos of the run that can be prepared, in the output's order.
        attrs: the output's attributes (:func:`~stadnet_keras.data.hdf5.base_attributes`, ``shard``).
        schema: the output's features schema.

    Example:
    >>> store = FeatureStore(out, records, attrs, features_schema(40, 224)).open()  # doctest: +SKIP
    >>> store.add_part(0, parts / "M_00001.h5"); store.finish()                   # doctest: +SKIP
    """

    def __init__(self, out, records: Sequence, attrs: dict, schema: dict):
        self.out = Path(out)
        self.path = partial_path(self.out)
        self.records = list(records)
        self.rows = {record.video: row for row, record in enumerate(self.records)}
        self.attrs = dict(attrs, prepare_rows=rows_digest(self.records))
        self.schema = dict(schema)
        self.writer: SampleFileWriter | None = None
        self._sums: dict[int, tuple] = {}  # row -> float64 sums of its valid pose frames (train rows only)

    # ------------------------------------------------------------------ opening
    @property
    def is_open(self) -> bool:
        return self.writer is not None

    def open(self) -> "FeatureStore":
        """Continue the store of this run, or start one (a store of another run is kept aside)."""
        if self.writer is not None:
            return self
        try:
            self.writer = self._writer()
        except (ValueError, OSError) as error:
            if not self.path.exists():
                raise
            if "lock" in str(error).lower():
                raise ValueError(f"{self.path}: the store is open in another process (another `stadnet prepare` "
                                 f"writing {self.out}?). Received: {error}") from None
            # another run's store (other videos, labels or source) or an unreadable one
            aside = previous_path(self.out)
            if aside.exists():
                aside.unlink()
            os.replace(self.path, aside)
            self.writer = self._writer()
        lengths = self.writer.file["length"][...]
        self.writer.written[:] = lengths > 0
        for row in np.flatnonzero(self.writer.written):
            self._add_sums(int(row), self.writer.file["pose"][int(row)], int(lengths[row]))
        return self

    def _summed(self, row: int) -> bool:
        """Whether a row's sums are kept as it arrives (the ``train`` rows; the others are read if ever needed)."""
        return self.records[row].split == "train"

    def _writer(self) -> SampleFileWriter:
        return SampleFileWriter(self.out, self.schema, len(self.records), attrs=self.attrs, compression=COMPRESSION,
                                resumable=True, identity=STORE_IDENTITY)

    @property
    def written(self) -> np.ndarray:
        """``(N,)`` bool: rows in the store (all ``False`` before :meth:`open`)."""
        return self.writer.written if self.writer is not None else np.zeros(len(self.records), bool)

    # ------------------------------------------------------------------ rows
    def _add_sums(self, row: int, pose, length: int, always: bool = False) -> None:
        if not (always or self._summed(row)):
            return
        mask = valid_mask(length, pose.shape[0])
        frames = np.asarray(pose, np.float64)[mask]
        self._sums[row] = (frames.shape[0], frames.sum(axis=0), np.square(frames).sum(axis=0))

    def _write_record(self, row: int) -> None:
        record = self.records[row]
        file = self.writer.file
        file["label"][row] = int(record.label)
        file["video"][row] = str(record.video)
        file["split"][row] = str(record.split)

    def _copy_from(self, source, source_rows: Sequence[int], rows: Sequence[int]) -> None:
        """Copy rows of an open file into the store: features, the record's columns, ``length`` last."""
        fields = [name for name in _feature_fields(self.schema) if name != "length"]
        copy_rows(source, self.writer.file, source_rows, rows, names=fields)
        lengths = source["length"][...] if len(rows) > 1 else None
        for source_row, row in zip(source_rows, rows):
            self._write_record(int(row))
            length = int(lengths[source_row] if lengths is not None else source["length"][int(source_row)])
            self.writer.file["length"][int(row)] = length
            self._add_sums(int(row), self.writer.file["pose"][int(row)], length)
            self.writer.written[int(row)] = True
        self.writer.file.flush()

    def add_part(self, row: int, part) -> None:
        """Copy a part file into row ``row`` and flush (the caller deletes the part)."""
        with open_hdf5(part) as source:
            self._copy_from(source, [0], [int(row)])

    def forget_changed(self, fingerprints: dict) -> list[str]:
        """Unwrite the rows whose video changed since they were written (they are prepared again).

        Args:
            fingerprints: ``{video: [size, mtime_ns]}`` of the run's videos now.

        Returns:
            The videos forgotten whose fingerprint was known (those without one are forgotten silently).
        """
        self.open()
        if FINGERPRINT not in self.schema:
            return []
        changed: list[str] = []
        written = np.flatnonzero(self.writer.written)
        stored = self.writer.file[FINGERPRINT][...] if written.size else np.zeros((0, 2), np.int64)
        stale = [int(row) for row in written
                 if not _same_fingerprint(stored[row], self.records[row].video, fingerprints, changed)]
        for row in stale:
            self.writer.file["length"][row] = 0
            self.writer.written[row] = False
            self._sums.pop(row, None)
        if stale:
            self.writer.file.flush()
        return changed

    def seed(self, source_path, prepare_settings: dict, wanted: Iterable[int] | None = None,
             fingerprints: dict | None = None) -> int:
        """Copy the rows an earlier file (same settings) holds for videos of this run; returns their number.

        Args:
            source_path: a published output or a store kept aside.
            prepare_settings: the run's prepare settings (the source must have the same).
            wanted: rows of this run to fill (default: every row not written yet).
            fingerprints: ``{video: [size, mtime_ns]}`` now; rows of other versions are not copied.
        """
        available = earlier_rows(source_path, prepare_settings, self.schema, fingerprints)
        rows = [int(row) for row in (np.flatnonzero(~self.written) if wanted is None else wanted)]
        pairs = [(available[self.records[row].video], row) for row in rows if self.records[row].video in available]
        if not pairs:
            return 0
        self.open()
        with open_hdf5(source_path) as source:
            for start in range(0, len(pairs), 256):  # flushed every 256 rows
                block = pairs[start : start + 256]
                self._copy_from(source, [pair[0] for pair in block], [pair[1] for pair in block])
        return len(pairs)

    # ------------------------------------------------------------------ the end
    def statistics(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        """``(pose_mean, pose_std, split used)`` over the valid frames of the ``train`` rows among ``rows``."""
        chosen = [int(row) for row in rows if self.records[int(row)].split == "train"]
        used = "train"
        if not chosen:
            chosen, used = [int(row) for row in rows], "all"
        statistics = PoseStatistics(self.schema["pose"][0][-1])
        for row in chosen:  # record order, as PoseStatistics over the finished file
            if row not in self._sums:  # no train row: every row counts
                self._add_sums(row, self.writer.file["pose"][row], int(self.writer.file["length"][row]), always=True)
            count, total, squares = self._sums[row]
            statistics.count += count
            statistics.total += total
            statistics.squares += squares
        mean, std = statistics.result()
        return mean, std, used

    def finish(self, on_disk: Callable[[Sequence[Path]], None] | None = None) -> int:
        """Publish ``OUT`` from the written rows (the others failed); returns the number of samples.

        Args:
            on_disk: called with the temporary output while a compacted copy is written
                (the caller measures the disk in use).
        """
        self.open()
        file = self.writer.file
        kept = np.flatnonzero(self.writer.written)
        fps = float(np.median(file["fps"][...][kept].astype(np.float64))) if kept.size else 0.0
        mean, std, used = self.statistics(kept)
        final = {"fps": fps, "pose_mean": mean, "pose_std": std, "pose_stats_split": used}
        if kept.size == len(self.records):
            try:
                for key, value in final.items():
                    file.attrs[key] = encode_attribute(key, value)
                for key in STORE_ONLY:
                    if key in file.attrs:
                        del file.attrs[key]
                file.close()
            except BaseException:
                self.writer.suspend()
                raise
            publish(self.path, self.out)
            self.writer = None
            return int(kept.size)
        attrs = {key: value for key, value in self.attrs.items() if key not in STORE_ONLY}
        attrs.update(final)
        target = SampleFileWriter(self.out, self.schema, int(kept.size), attrs=attrs, compression=COMPRESSION)
        try:
            copy_rows(file, target.file, kept, np.arange(kept.size), names=list(self.schema))
            target.written[:] = True
            if on_disk is not None:
                target.file.flush()
                on_disk([target.temporary])
        except BaseException:
            target.abort()
            self.writer.suspend()
            raise
        target.close(pose_statistics=False)
        self.writer.discard()
        self.writer = None
        return int(kept.size)

    def suspend(self) -> None:
        """Close the store, keeping it for the next run (after an error or an interruption)."""
        if self.writer is not None:
            self.writer.suspend()
            self.writer = None
