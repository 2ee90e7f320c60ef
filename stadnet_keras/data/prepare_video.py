"""One video of ``stadnet prepare``: decode, pose, features, pad, and its part file.

Per video (paper §6):

1. decode the video under the input rules that ``predict`` and ``stream`` apply too
   (:mod:`stadnet_keras.input_rules`: ``video_missing``, ``video_unreadable``,
   ``fps_implausible``, ``video_truncated``, ``too_short`` below ``min_frames`` = 5 frames);
2. pose: OpenPose JSON from ``pose_root`` (``<pose root>/<video path without
   suffix>/*_keypoints.json``) or the record's ``pose_dir`` (manifest column), else the
   MediaPipe Holistic backend on the frames (``pose_missing``, ``pose_invalid``,
   ``pose_too_short`` when the JSON folder has fewer frames than the video; extra JSON
   frames are cut), checked by the same rules (``pose_confidence``, ``pose_coordinates``,
   ``no_person`` when nobody is found in any frame, unless ``keep_empty``);
3. ``clip.video_features``: skeleton filter, reference frame, depth estimators,
   ``x_dyn`` (129-d) and both oriented ``S × S`` hand crops;
4. optional per-frame static labels (``static_labels``: ``<root>/<video without
   suffix>.csv`` with ``frame,left,right``, as ``stadnet synth`` writes);
5. symmetric pad / trim to ``T = 40`` frames (:mod:`stadnet_keras.data.sequences`),
   the original length kept.

A bad video raises :class:`~stadnet_keras.failures.VideoFailure` with its reason code;
:func:`process_record` turns every exception into a failure, so a batch never stops.
:func:`run_one` writes the video's part (:mod:`stadnet_keras.data.parts`);
:func:`setup_worker` / :func:`work_in_worker` are the same work in a pool worker
(:func:`stadnet_keras.workers.run_in_workers`): one processor per process, its pose
backend and depth estimators loaded once.

Example:
>>> processor = make_processor(PreparationConfig(pose_root="pose/"))   # doctest: +SKIP
>>> failure = run_one(processor, record, parts_directory("features.h5"))  # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from stadnet_keras.data.records import VideoRecord
from stadnet_keras.failures import VideoFailure, failure_of


def _static_label_arrays(config, record: VideoRecord, frames: int):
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


class VideoProcessor:
    """Turns one :class:`VideoRecord` into padded per-video arrays (one per process).

    Args:
        config: the :class:`~stadnet_keras.config.PreparationConfig`.
        depth_estimators: object with ``.predict(body_ref)``; ``None`` loads
            ``load_depth_estimators(config.depth_weights)`` on first use.
        keep_empty: keep a video in which no person is found in any frame (an all-zero
            sample) instead of failing it with ``no_person``.
    """

    def __init__(self, config, depth_estimators=None, keep_empty: bool = False):
        from stadnet_keras.input_rules import InputRules

        self.config = config
        self._depth = depth_estimators
        self._backend = None
        self.keep_empty = bool(keep_empty)
        self.rules = InputRules(min_frames=config.min_frames, keep_empty=self.keep_empty)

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
            sequence = read_pose(source, fps=fps, width=width, height=height,
                                 person=self.config.person)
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

        config = self.config
        path = record.path
        if not path.is_file():
            raise VideoFailure("video_missing", f"{path}: video file not found")
        fingerprint = video_fingerprint(path)  # before reading: a file replaced meanwhile is redone next run
        frames, info = self.rules.read_video(path)
        count = frames.shape[0]
        sequence = self.rules.check_pose(self.pose(record, frames, info.fps), path, frames.shape[2], frames.shape[1])
        static = _static_label_arrays(config, record, count) if config.static_labels else None
        features = video_features(frames, sequence, self.depth, size=config.crop_size, layout=config.layout,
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


def make_processor(config, depth_estimators=None, keep_empty: bool = False, embedder=None):
    """The processor of a run: a :class:`VideoProcessor`, embedding its crops with ``embedder`` (``prepare --embed``)."""
    processor = VideoProcessor(config, depth_estimators, keep_empty=keep_empty)
    if embedder is not None:  # prepare --embed: the detector runs here, on the crops as they are made
        from stadnet_keras.data.prepare_embed import EmbeddingProcessor

        processor = EmbeddingProcessor(processor, embedder)
    return processor


def process_record(processor: VideoProcessor, record: VideoRecord) -> tuple[str, dict | None, dict | None]:
    """``(video id, arrays or None, failure or None)``; never raises for a bad video."""
    try:
        return record.video_id, processor(record), None
    except Exception as error:  # a bad video, or a bug / an unexpected input: recorded, the batch goes on
        return record.video_id, None, failure_of(error)


def run_one(processor: VideoProcessor, record: VideoRecord, parts: Path) -> dict | None:
    """Process one video and store its part file; returns the failure (or ``None``)."""
    from stadnet_keras.data.parts import part_path, part_schema
    from stadnet_keras.data.store import write_part

    _video_id, arrays, failure = process_record(processor, record)
    if failure is None:
        write_part(part_path(parts, record), arrays, record, part_schema(processor.config))
    return failure


_WORKER: VideoProcessor | None = None  # one per worker process, built by setup_worker


def setup_worker(config, depth_estimators=None, keep_empty: bool = False, embedder=None) -> None:
    """A pool worker's processor (:func:`stadnet_keras.workers.start_worker` runs it once per process)."""
    global _WORKER
    _WORKER = make_processor(config, depth_estimators, keep_empty, embedder)


def work_in_worker(record: VideoRecord, parts: str) -> dict | None:
    """:func:`run_one` with the worker's processor."""
    return run_one(_WORKER, record, Path(parts))


__all__ = ["VideoProcessor", "make_processor", "process_record", "run_one", "setup_worker",
           "video_fingerprint", "work_in_worker"]
