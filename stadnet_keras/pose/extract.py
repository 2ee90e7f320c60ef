"""Videos -> OpenPose-format JSON per frame (MediaPipe Holistic): the work of ``stadnet extract-pose``.

Usage::

    stadnet extract-pose VIDEO_OR_DIR --out DIR [--backend mediapipe] [--workers N]

For each video, ``DIR/<relative sub-folders>/<video stem>/`` receives one
``<stem>_<12-digit frame>_keypoints.json`` per decoded frame (OpenPose 1.3 layout, one
person, BODY_25 + both hands, pixel coordinates), exactly what real OpenPose writes, so
either can be read by :func:`stadnet_keras.pose.openpose.read_openpose_dir`. A
directory input is searched recursively for ``.avi .mp4 .mov .mkv .webm`` files and its
sub-folders are kept in the output.

Resumable: when a video's JSON files are all written, ``extract_pose.done.json`` (fps,
frame size, frame count, backend settings) is written last, atomically, in its folder; a
rerun skips videos that have it and redoes any other (a killed run leaves no marker).
Videos that cannot be read are listed in ``DIR/failures.csv`` (the one schema of
:mod:`stadnet_keras.failures`: ``video,label,split,reason,message``, reasons
``video_unreadable``, ``duplicate_output`` and ``error``; rewritten by every run: it lists
the failures of the latest run) instead of stopping the batch. The run ends with a summary
line and exits non-zero when anything failed.

``--workers N`` runs N processes, each with its own MediaPipe graph, on the worker runtime
of :mod:`stadnet_keras.workers`: the longest videos first, thread pools limited, workers
that end when the command dies (even by ``kill -9``), and a pool rebuilt for the videos
left when a worker crashes.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from stadnet_keras.failures import FAILURES_FILE, write_failures
from stadnet_keras.io import atomic_write_text
from stadnet_keras.progress import progress_bar
from stadnet_keras.pose.openpose import list_openpose_frames, write_openpose_dir
from stadnet_keras.workers import longest_first, resolve_workers, run_in_workers

VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv", ".webm")
DONE_MARKER = "extract_pose.done.json"


# --------------------------------------------------------------------------- planning
def find_videos(input_path) -> list[tuple[Path, Path]]:
    """``(video, output sub-folder relative to --out)`` for a video file or a folder of videos.

    A file gives ``(file, Path(stem))``; a folder gives every video file under it
    (recursively, sorted), each with ``relative parent / stem``.
    """
    input_path = Path(input_path)
    if input_path.is_file():
        return [(input_path, Path(input_path.stem))]
    if not input_path.is_dir():
        raise ValueError(f"{input_path}: expected a video file or a folder of videos. Received: a path that does not exist")
    videos = sorted(
        path
        for path in input_path.rglob("*")
        if path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES and not path.name.startswith(".")
    )
    if not videos:
        raise ValueError(
            f"{input_path}: no video files ({' '.join(VIDEO_SUFFIXES)}) in this folder or below. Received: none"
        )
    return [(video, video.relative_to(input_path).parent / video.stem) for video in videos]


def is_done(folder) -> bool:
    """Whether a video's output folder holds the done-marker."""
    return (Path(folder) / DONE_MARKER).is_file()


def extract_one(video, folder, backend, max_frames: int | None = None, backend_name: str = "mediapipe") -> dict:
    """Extract one video into ``folder`` (stale frame files first removed), marker written last.

    Returns:
        The marker's content: ``video``, ``frames``, ``fps``, ``width``, ``height``,
        ``backend``, ``config``, ``seconds``, ``version``.
    """
    from stadnet_keras import __version__

    video, folder = Path(video), Path(folder)
    start = time.perf_counter()
    sequence = backend.extract_video(video, max_frames=max_frames)
    folder.mkdir(parents=True, exist_ok=True)
    marker = folder / DONE_MARKER
    if marker.exists():
        marker.unlink()
    for _, stale in list_openpose_frames(folder):
        stale.unlink()
    write_openpose_dir(sequence, folder, video.stem)
    info = {
        "video": str(video),
        "frames": len(sequence),
        "fps": sequence.fps,
        "width": sequence.width,
        "height": sequence.height,
        "backend": backend_name,
        "config": backend.get_config() if hasattr(backend, "get_config") else {},
        "max_frames": max_frames,
        "seconds": round(time.perf_counter() - start, 3),
        "version": __version__,
    }
    atomic_write_text(marker, json.dumps(info, indent=1))
    return info


def _failure(error: BaseException, video_error: bool = True) -> dict:
    """The failure of one video: a ``ValueError`` of the backend is an unreadable video
    (``video_error``), anything else an ``error`` with its type (:mod:`stadnet_keras.failures`)."""
    text = " ".join(str(error).split())
    if video_error and isinstance(error, ValueError):
        return {"reason": "video_unreadable", "message": text}
    return {"reason": "error", "message": f"{type(error).__name__}: {text}"}


def extract_or_fail(video, folder, backend, max_frames: int | None = None, backend_name: str = "mediapipe") -> dict | None:
    """:func:`extract_one`, a bad video returned as its failure ``{"reason", "message"}`` (``None``: done)."""
    try:
        extract_one(video, folder, backend, max_frames, backend_name)
        return None
    except KeyboardInterrupt:
        raise
    except Exception as error:  # noqa: BLE001 - every failure is reported, the batch goes on
        return _failure(error)


# --------------------------------------------------------------------------- workers
_WORKER_STATE: dict = {}  # per worker process: its own backend (never shared between processes);
# the backend closes its graph itself at exit (an open graph would hang the worker's exit).


def _init_worker() -> None:
    """Start of a pool worker (a fresh spawned process that only extracts poses).

    ``import mediapipe`` probes for TensorFlow (``mediapipe.tasks`` optional docs
    helper) and, when it is installed, imports all of it: 3-20 s per process on a busy
    machine, for nothing the Holistic graph uses. The worker marks TensorFlow as absent
    so MediaPipe takes its documented fallback; this touches only the worker process.
    """
    if "tensorflow" not in sys.modules:
        sys.modules["tensorflow"] = None


def _worker_extract(item: tuple[str, str], backend_name: str, backend_kwargs: dict, max_frames) -> dict | None:
    video, folder = item
    try:
        if "backend" not in _WORKER_STATE:
            from stadnet_keras.pose.backends import get_backend

            _WORKER_STATE["backend"] = get_backend(backend_name, **backend_kwargs)
    except Exception as error:  # noqa: BLE001 - the backend cannot start in this worker: reported per video
        return _failure(error, video_error=False)
    return extract_or_fail(video, folder, _WORKER_STATE["backend"], max_frames, backend_name)


def _done_since(folder, since_ns: int) -> bool:
    """Whether ``folder``'s done-marker was written at or after ``since_ns`` (this run)."""
    try:
        return (Path(folder) / DONE_MARKER).stat().st_mtime_ns >= since_ns
    except OSError:
        return False


# --------------------------------------------------------------------------- batch
@dataclass
class ExtractResult:
    """Outcome of :func:`extract_videos`: counts and the failures (``video``, ``reason``, ``message``)."""

    done: int
    skipped: int
    failures: list[dict]
    failures_path: Path

    def summary(self) -> str:
        text = f"extract-pose: {self.done} done, {self.skipped} skipped (already done), {len(self.failures)} failed"
        return text + (f"; reasons in {self.failures_path}" if self.failures else "")


def extract_videos(input_path, out, backend: str = "mediapipe", workers: int | str = 1,
                   backend_kwargs: dict | None = None, max_frames: int | None = None, force: bool = False,
                   progress: bool = True) -> ExtractResult:
    """Extract every video of ``input_path`` into ``out`` (the module docstring's layout).

    Args:
        input_path: a video file, or a folder searched recursively (:func:`find_videos`).
        out: output folder, one sub-folder per video.
        backend: pose backend name (:data:`~stadnet_keras.pose.backends.BACKENDS`).
        workers: processes, each with its own backend (1: this process), or ``"auto"``
            (:func:`stadnet_keras.workers.resolve_workers`).
        backend_kwargs: keyword arguments of the backend.
        max_frames: only the first frames of each video.
        force: redo videos that already have their done-marker.
        progress: show a progress bar on stderr (:func:`~stadnet_keras.progress.progress_bar`).

    Returns:
        An :class:`ExtractResult`; ``out/failures.csv`` lists this run's failures.

    Example:
    ```python
    result = extract_videos("clips/", "pose/", workers=2)
    print(result.summary())
    ```
    """
    started = time.time_ns()
    output = Path(out)
    backend_kwargs = dict(backend_kwargs or {})
    listed = find_videos(input_path)
    workers = resolve_workers(workers, len(listed))
    failures: list[dict] = []
    pending: list[tuple[Path, Path]] = []
    owners: dict[Path, Path] = {}
    skipped = 0
    for video, relative in listed:
        folder = output / relative
        if folder in owners:
            failures.append({"video": str(video), "reason": "duplicate_output",
                             "message": f"its output folder {folder} is already used by {owners[folder]}; rename one of them"})
            continue
        owners[folder] = video
        if is_done(folder) and not force:
            skipped += 1
        else:
            pending.append((video, folder))

    done = 0
    bar = progress_bar(total=len(listed), initial=skipped, unit="video", desc="extract-pose", enabled=progress)

    def finish(item, failure) -> None:
        nonlocal done
        if failure is None:
            done += 1
        else:
            failures.append({"video": str(item[0]), **failure})
        bar.update(1)

    try:
        if pending and workers == 1:
            from stadnet_keras.pose.backends import get_backend

            with get_backend(backend, **backend_kwargs) as model:
                for video, folder in pending:
                    finish((video, folder), extract_or_fail(video, folder, model, max_frames, backend))
        elif pending:
            items = [(str(video), str(folder)) for video, folder in longest_first(pending, path=lambda item: item[0])]
            run_in_workers(items, partial(_worker_extract, backend_name=backend, backend_kwargs=backend_kwargs,
                                          max_frames=max_frames),
                           workers, finish, setup=_init_worker, finished=lambda item: _done_since(item[1], started))
    finally:
        bar.close()
        output.mkdir(parents=True, exist_ok=True)
        order = {str(video): number for number, (video, _) in enumerate(listed)}
        failures.sort(key=lambda item: order.get(item["video"], len(order)))
        failures_path = write_failures(output / FAILURES_FILE, failures)
    return ExtractResult(done=done, skipped=skipped, failures=failures, failures_path=failures_path)


__all__ = ["DONE_MARKER", "FAILURES_FILE", "VIDEO_SUFFIXES", "ExtractResult", "extract_one", "extract_or_fail",
           "extract_videos", "find_videos"]
