"""A pipelined live stream: pose extraction and recognition in two workers, bounded queues between them.

:class:`stadnet_keras.inference.live.StreamRecognizer` does everything for a frame in one
call (pose backend, crops, two CNN passes, spotting, the head). On a live camera the
pose backend (MediaPipe Holistic, 48-92 ms per 320x240 frame on this 2-core machine)
and the static detector then add up, and the camera outruns the loop. A
:class:`PipelinedStream` runs three threads:

1. **reader**: takes frames from the source (a file's frames, a camera), stamps each with
   its capture time (``time.perf_counter`` when it was read) and its source index; with
   ``realtime_fps`` a file is paced to that rate: frame ``i`` is released at
   ``t0 + i / fps`` and stamped with that time, as a camera would capture it (a frame
   the reader gets to late has waited in the "camera's" buffer);
2. **pose**: the pose function (``backend.process_frame(rgb, index)``, the same call
   ``StreamRecognizer.push`` makes when it gets no keypoints); a backend built by
   ``pose_factory`` is created, used and closed inside this thread only (MediaPipe
   graphs are kept on one thread). Frames that come with their keypoints (``--pose-dir``)
   pass through;
3. **recognition**: ``recognizer.push(rgb, keypoints)`` (crops, CNN, filter, spotter,
   head) and, at the end of the source, ``recognizer.finish()``.

The caller iterates the stream (``for results, events in stream``) and gets exactly the
``(results, events)`` pairs ``push`` / ``finish`` returned, in order. Between the stages
are queues of ``queue_size`` frames. With ``drop=True`` (a live camera) a stage that
finds its queue full drops the *oldest* queued frame and counts it, so the lag stays
bounded (at most ``queue_size`` frames wait in each queue) instead of growing; with
``drop=False`` (a file, which can wait) the producer waits instead and nothing is lost.
The recognizer numbers the frames it is given (``FrameResult.frame``, event start/end);
:meth:`PipelinedStream.source_frame` maps those to the source's frame index (equal when
nothing was dropped).

**Timing.** Every frame carries its capture time; the summary
(:meth:`PipelinedStream.latency_summary`, added to the recognizer's own) gives

- ``end_to_end_ms``: time a frame's :class:`FrameResult` became available minus its
  capture time. It includes the skeleton filter's look-ahead of ``(K - 1) / 2`` frames
  (a frame's result needs the frames after it), so on a camera at ``fps`` it is at least
  ``(K - 1) / 2 / fps``;
- ``pipeline_delay_ms``: capture time to the end of the frame's own ``push``, the delay
  the pipeline adds (it grows without bound when processing cannot keep up and nothing
  is dropped);
- ``gesture_delay_ms``: capture of a gesture's last frame to its report;
- ``fps_in`` / ``fps_out``: frames read / pushed per second; ``frames_dropped`` (before
  the pose stage and before recognition); per-stage times ``pose_ms`` and ``push_ms``;
  ``cpu_s`` (process CPU time over the run, all threads) and ``wall_s``.

The threads overlap on CPython because MediaPipe's graph and TensorFlow's kernels run in
C++ without the GIL (``benchmarks/bench_stream.py`` measures the gain on 2 cores).

``threaded=False`` runs the same stages one after the other in the caller's thread (the
unpipelined stream, ``stadnet stream --no-pipeline``) with the same bookkeeping; with
``realtime_fps`` and ``drop=True`` it skips a frame whose successor is already due, as a
camera with a one-frame buffer does.

**Shutdown.** At the end of the source the recognizer is finished and the iteration
ends; :meth:`stop` (e.g. after Ctrl-C) ends the source early and lets the frames in
flight drain; :meth:`close` (also ``with stream.start(...)``'s exit) aborts and joins
every thread. An exception in a stage stops all stages and is raised to the caller as a
:class:`StageError` naming the stage and the source frame (a :class:`ValueError` stays
a ``ValueError``, as :class:`StageValueError`); no thread is left running.

Example:
>>> recognizer = StreamRecognizer.from_run("RUN", fps=10, frame_height=240, backend=None)  # doctest: +SKIP
>>> stream = PipelinedStream(recognizer, pose_factory=lambda: get_backend("mediapipe"))    # doctest: +SKIP
>>> with stream.start(frames):                                                              # doctest: +SKIP
...     for results, events in stream:
...         for event in events:
...             print(event.label, event.score)
>>> print(stream.format_latency())                                                          # doctest: +SKIP
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Callable, Iterable, Iterator

import numpy as np

from stadnet_keras.meters import RateMeter, stats_line, timing_stats

#: Seconds a blocked queue operation waits before looking at the stop flags again.
POLL_S = 0.05
#: Seconds :meth:`PipelinedStream.close` waits for each thread.
JOIN_TIMEOUT_S = 10.0

#: ``drop`` choices of :func:`drop_policy`: ``auto`` drops frames from a camera (it cannot wait), never from a file.
DROP_CHOICES = ("auto", "yes", "no")

_END = object()


def drop_policy(choice: str, is_camera: bool) -> bool:
    """Whether a full queue drops frames (``PipelinedStream(drop=...)``): ``auto`` a camera yes, a file no.

    Example:
    >>> drop_policy("auto", is_camera=True), drop_policy("auto", is_camera=False), drop_policy("yes", False)
    (True, False, True)
    """
    if choice not in DROP_CHOICES:
        raise ValueError(f"drop_policy: `choice` must be one of {', '.join(DROP_CHOICES)}. Received: {choice!r}")
    return is_camera if choice == "auto" else choice == "yes"


class StageError(RuntimeError):
    """An exception in a stage of a :class:`PipelinedStream`, raised to the caller.

    Attributes:
        stage: ``"reader"``, ``"pose"`` or ``"recognition"``.
        frame: source index of the frame being processed (``None`` at the end of the stream).
        error: the original exception (also ``__cause__``).
    """

    def __init__(self, stage: str, frame, error: BaseException):
        where = "at the end of the stream" if frame is None else f"frame {frame}"
        kind = "" if isinstance(error, ValueError) else f"{type(error).__name__}: "  # bad input reads as it was raised
        super().__init__(f"{stage} stage, {where}: {kind}{error}")
        self.stage, self.frame, self.error = stage, frame, error


class StageValueError(StageError, ValueError):
    """A :class:`StageError` whose cause is a ``ValueError`` (bad input stays a ``ValueError``)."""


def stage_error(stage: str, frame, error: BaseException) -> StageError:
    """The :class:`StageError` (or :class:`StageValueError`) for ``error`` raised by ``stage`` at ``frame``."""
    kind = StageValueError if isinstance(error, ValueError) else StageError
    wrapped = kind(stage, frame, error)
    wrapped.__cause__ = error
    return wrapped


class _Frame:
    __slots__ = ("index", "captured", "rgb", "keypoints")

    def __init__(self, index: int, captured: float, rgb, keypoints):
        self.index, self.captured, self.rgb, self.keypoints = index, captured, rgb, keypoints


class PipelinedStream:
    """Reader, pose and recognition stages of a live stream in threads, bounded queues between them.

    Args:
        recognizer: a :class:`~stadnet_keras.inference.live.StreamRecognizer` (or an
            object with ``push(rgb, keypoints)``, ``finish()``, ``latency_summary()``,
            ``format_latency()``).
        queue_size: frames each queue holds (reader -> pose, pose -> recognition).
        drop: a full queue drops its oldest frame (counted) instead of making the
            producer wait: ``True`` for a live camera, ``False`` for a file.
        pose: the pose function ``(rgb, source_index) -> keypoints dict``, or an object
            with ``process_frame``; used in the pose thread.
        pose_factory: a callable with no arguments returning such a function or object
            (e.g. ``lambda: get_backend("mediapipe")``); called inside the pose thread, and
            the object's ``close()`` is called there at the end. Default (neither given):
            the recognizer's own ``backend.process_frame``, called from the pose thread.
        realtime_fps: release a file's frames at this rate (``None``: as fast as they are
            read; a camera paces itself).
        threaded: ``False`` runs the stages one after the other in the caller's thread
            (the unpipelined stream), with the same timing summary.
        clock: time source (``time.perf_counter``).

    Example:
    >>> stream = PipelinedStream(recognizer, queue_size=2, drop=False, pose=lambda rgb, index: keypoints[index])  # doctest: +SKIP
    >>> records = list(stream.run(frames))                                                                      # doctest: +SKIP
    """

    def __init__(self, recognizer, queue_size: int = 2, drop: bool = False, pose=None,
                 pose_factory: Callable | None = None, realtime_fps: float | None = None, threaded: bool = True,
                 clock: Callable[[], float] | None = None):
        if isinstance(queue_size, bool) or not isinstance(queue_size, (int, np.integer)) or queue_size < 1:
            raise ValueError(f"PipelinedStream: `queue_size` must be a positive integer. Received: queue_size={queue_size!r}")
        if realtime_fps is not None and not (np.isfinite(realtime_fps) and realtime_fps > 0):
            raise ValueError(f"PipelinedStream: `realtime_fps` must be a positive number or None. Received: {realtime_fps!r}")
        if pose is not None and pose_factory is not None:
            raise ValueError("PipelinedStream: give `pose` or `pose_factory`, not both. Received: both")
        self.recognizer = recognizer
        self.queue_size = int(queue_size)
        self.drop = bool(drop)
        self.pose = pose
        self.pose_factory = pose_factory
        self.realtime_fps = None if realtime_fps is None else float(realtime_fps)
        self.threaded = bool(threaded)
        self.clock = clock or time.perf_counter
        self._threads: list[threading.Thread] = []
        self._started = False

    # ------------------------------------------------------------------ lifecycle
    def start(self, frames: Iterable[np.ndarray], keypoints: Iterable[dict] | None = None) -> "PipelinedStream":
        """Start reading ``frames`` (with their ``keypoints``, optional) and, when threaded, the three threads.

        Args:
            frames: an iterable of ``(H, W, 3)`` uint8 RGB frames (read in the reader thread).
            keypoints: per-frame keypoints aligned with ``frames`` (the pose stage passes
                them through); the stream ends where they end.

        Returns:
            ``self`` (a context manager whose exit calls :meth:`close`).
        """
        if self._started:
            raise ValueError("PipelinedStream: start() was already called; make a new stream. Received: a second start()")
        self._started = True
        self._frames = iter(frames)
        self._keypoints = None if keypoints is None else iter(keypoints)
        self._abort = threading.Event()
        self._stop_reading = threading.Event()
        self._pose_ready = threading.Event()  # the reader waits for the pose backend to be built
        self._error: StageError | None = None
        self._error_lock = threading.Lock()
        self._finished = False
        self._next_index = 0  # source index of the next frame read
        self._pushed = 0
        self._read_meter, self._push_meter = RateMeter(), RateMeter()  # fps in / out over the whole stream
        self._captured, self._source_index = [], []
        self._end_to_end_ms, self._pipeline_ms, self._gesture_ms = [], [], []
        self._pose_ms, self._push_ms = [], []
        self._dropped = {"pose": 0, "recognition": 0}
        self._wall_started = self.clock()
        self._cpu_started = time.process_time()
        self._wall_s = self._cpu_s = None
        self._made_pose = None
        self._serial_state = None
        if self.threaded:
            self._pose_queue = queue.Queue(self.queue_size)
            self._recognition_queue = queue.Queue(self.queue_size)
            self._outputs = queue.Queue(4 * self.queue_size + 16)  # never dropped: the caller's back-pressure
            for name, target in (("reader", self._read), ("pose", self._pose_stage),
                                 ("recognition", self._recognition_stage)):
                thread = threading.Thread(target=target, name=f"stadnet-stream-{name}", daemon=True)
                self._threads.append(thread)
                thread.start()
        return self

    def stop(self) -> None:
        """End the source now (e.g. after Ctrl-C): frames in flight are still processed, then ``finish``."""
        if self._started:
            self._stop_reading.set()

    def close(self) -> None:
        """Abort every stage and join the threads (idempotent); records the wall and CPU time."""
        if not self._started:
            return
        self._abort.set()
        for thread in self._threads:
            thread.join(JOIN_TIMEOUT_S)
        self._close_serial_pose()
        self._mark_end()

    def __enter__(self) -> "PipelinedStream":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def alive_threads(self) -> list[threading.Thread]:
        """The stage threads still running (empty after :meth:`close`)."""
        return [thread for thread in self._threads if thread.is_alive()]

    def run(self, frames: Iterable[np.ndarray], keypoints: Iterable[dict] | None = None) -> Iterator[dict]:
        """Process a whole stream; yields the JSON records :meth:`StreamRecognizer.run` yields, in its order."""
        with self.start(frames, keypoints):
            for results, events in self:
                for result in results:
                    yield result.to_json()
                for event in events:
                    yield event.to_json()

    def __iter__(self) -> Iterator[tuple[list, list]]:
        """``(results, events)`` of every ``push`` and of the final ``finish``, in order; raises a stage's error."""
        if not self._started:
            raise ValueError("PipelinedStream: call start(frames) before iterating. Received: no source")
        if not self.threaded:
            yield from self._serial()
            return
        while not self._finished:
            if self._error is not None:
                self._raise()
            try:
                item = self._outputs.get(timeout=POLL_S)
            except queue.Empty:
                if not self.alive_threads() and self._outputs.empty():
                    self._raise()  # every thread ended without the end marker: an error (or an abort)
                    return
                continue
            if item is _END:
                self._finished = True
                self._mark_end()
                break
            yield item
        if self._error is not None:
            self._raise()

    def _raise(self) -> None:
        error = self._error
        if error is None:
            return
        self.close()
        raise error

    def _fail(self, stage: str, frame, error: BaseException) -> None:
        with self._error_lock:
            if self._error is None:
                self._error = stage_error(stage, frame, error)
        self._abort.set()

    def _mark_end(self) -> None:
        if self._wall_s is None:
            self._wall_s = self.clock() - self._wall_started
            self._cpu_s = time.process_time() - self._cpu_started

    # ------------------------------------------------------------------ queues
    def _put(self, target: queue.Queue, item, name: str | None = None) -> bool:
        """Put ``item``; with the drop policy and a ``name`` a full queue loses its oldest frame. False on abort."""
        if self.drop and name is not None:
            while not self._abort.is_set():
                try:
                    target.put_nowait(item)
                    return True
                except queue.Full:
                    try:
                        target.get_nowait()  # only this stage puts here, so a slot is now free
                        self._dropped[name] += 1
                    except queue.Empty:
                        pass
            return False
        while not self._abort.is_set():
            try:
                target.put(item, timeout=POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def _get(self, source: queue.Queue):
        """The next item, or None on abort."""
        while not self._abort.is_set():
            try:
                return source.get(timeout=POLL_S)
            except queue.Empty:
                continue
        return None

    def _items(self, source: queue.Queue) -> Iterator[_Frame]:
        """The frames of ``source`` up to its end marker; ends early when the stream is aborted."""
        while True:
            item = self._get(source)
            if item is None or item is _END:
                return
            yield item

    # ------------------------------------------------------------------ stages
    def _next_frame(self, started: float | None):
        """``(frame, started)`` of the next source frame (paced with ``realtime_fps``), or ``(None, started)`` at its end."""
        if self._stop_reading.is_set():
            return None, started
        index = self._next_index
        try:
            rgb = next(self._frames)
        except StopIteration:
            return None, started
        person = None
        if self._keypoints is not None:
            person = next(self._keypoints, None)
            if person is None:
                return None, started  # keypoints ran out before the frames (as StreamRecognizer.run)
        now = self.clock()
        if self.realtime_fps is not None:
            if started is None:
                started = now
            due = started + index / self.realtime_fps
            if due > now:
                self._abort.wait(due - now)
            now = due  # a camera captures on time; a frame read late waited in its buffer
        self._next_index += 1
        self._read_meter.tick(at=now)
        return _Frame(index, now, rgb, person), started

    def _read(self) -> None:
        started = None
        while not (self._pose_ready.wait(POLL_S) or self._abort.is_set()):
            pass  # no frame is read (or dropped) while MediaPipe loads
        try:
            while not self._abort.is_set():
                item, started = self._next_frame(started)
                if item is None:
                    break
                if not self._put(self._pose_queue, item, "pose"):
                    return
        except Exception as error:  # the source itself failed (a camera, a broken file)
            self._fail("reader", self._next_index, error)
            return
        self._put(self._pose_queue, _END)

    def _pose_function(self):
        if self.pose_factory is not None:
            made = self.pose_factory()
            self._made_pose = made
            return getattr(made, "process_frame", made)
        if self.pose is not None:
            return getattr(self.pose, "process_frame", self.pose)
        backend = getattr(self.recognizer, "backend", None)
        return None if backend is None else backend.process_frame

    def _close_made_pose(self) -> None:
        made, self._made_pose = self._made_pose, None
        if made is not None and hasattr(made, "close"):
            made.close()

    def _estimate(self, pose, item: _Frame) -> None:
        if item.keypoints is None and pose is not None:
            started = self.clock()
            item.keypoints = pose(item.rgb, item.index)
            self._pose_ms.append(1000.0 * (self.clock() - started))

    def _pose_stage(self) -> None:
        frame = None
        try:
            try:
                pose = self._pose_function()  # built here: MediaPipe stays on this thread
            finally:
                self._pose_ready.set()
            for item in self._items(self._pose_queue):
                frame = item.index
                self._estimate(pose, item)
                if not self._put(self._recognition_queue, item, "recognition"):
                    return
            if self._abort.is_set():
                return
        except Exception as error:
            self._fail("pose", frame, error)
            return
        finally:
            try:
                self._close_made_pose()
            except Exception as error:  # pragma: no cover - a backend whose close fails
                self._fail("pose", frame, error)
        self._put(self._recognition_queue, _END)

    def _push(self, item: _Frame):
        started = self.clock()
        outputs = self.recognizer.push(item.rgb, item.keypoints)
        done = self.clock()
        self._push_ms.append(1000.0 * (done - started))
        self._captured.append(item.captured)
        self._source_index.append(item.index)
        self._pushed += 1
        self._pipeline_ms.append(1000.0 * (done - item.captured))
        self._push_meter.tick(at=done)
        self._record(outputs, done)
        return outputs

    def _finish(self):
        outputs = self.recognizer.finish()
        self._record(outputs, self.clock())
        return outputs

    def _record(self, outputs, done: float) -> None:
        results, events = outputs
        for result in results:
            if 0 <= result.frame < len(self._captured):
                self._end_to_end_ms.append(1000.0 * (done - self._captured[result.frame]))
        for event in events:
            if 0 <= event.end < len(self._captured):
                self._gesture_ms.append(1000.0 * (done - self._captured[event.end]))

    def _recognition_stage(self) -> None:
        frame = None
        try:
            for item in self._items(self._recognition_queue):
                frame = item.index
                if not self._put(self._outputs, self._push(item)):
                    return
            if self._abort.is_set():
                return
            frame = None
            if not self._put(self._outputs, self._finish()):
                return
        except Exception as error:
            self._fail("recognition", frame, error)
            return
        self._put(self._outputs, _END)

    # ------------------------------------------------------------------ one thread
    def _close_serial_pose(self) -> None:
        if not self.threaded and self._serial_state is not None:
            self._close_made_pose()

    def _serial(self) -> Iterator[tuple[list, list]]:
        """The stages one after the other in the caller's thread (state kept across re-iteration after stop())."""
        if self._finished:
            return
        if self._serial_state is None:
            use_backend = self.pose is None and self.pose_factory is None  # push runs the recognizer's backend
            self._serial_state = {"pose": None if use_backend else self._pose_function(), "started": None}
        state = self._serial_state
        stage, frame = "reader", self._next_index
        try:
            while not self._abort.is_set():
                stage, frame = "reader", self._next_index
                item, state["started"] = self._next_frame(state["started"])
                if item is None:
                    break
                if self._late(state["started"], item.index):
                    self._dropped["pose"] += 1
                    continue
                stage = "pose"
                self._estimate(state["pose"], item)
                stage = "recognition"
                yield self._push(item)
            stage, frame = "recognition", None
            outputs = self._finish()
        except (KeyboardInterrupt, GeneratorExit):
            raise
        except Exception as error:
            self._close_made_pose()
            raise stage_error(stage, frame, error) from error
        self._finished = True
        self._close_made_pose()
        self._mark_end()
        yield outputs

    def _late(self, started, index: int) -> bool:
        """With pacing and the drop policy: the frame after ``index`` is already due (a camera would have replaced it)."""
        if not (self.drop and self.realtime_fps is not None and started is not None):
            return False
        return self.clock() >= started + (index + 1) / self.realtime_fps

    # ------------------------------------------------------------------ reports
    def source_frame(self, frame: int) -> int:
        """The source's index of the recognizer's frame ``frame`` (the same when nothing was dropped)."""
        return int(self._source_index[frame]) if 0 <= frame < len(self._source_index) else int(frame)

    @property
    def frames_dropped(self) -> int:
        """Frames dropped so far, all queues together."""
        return int(sum(self._dropped.values())) if self._started else 0

    def pipeline_summary(self) -> dict:
        """The stream's own figures: drops, rates, end-to-end delays (ms), stage times, CPU."""
        wall_s = self._wall_s if self._wall_s is not None else self.clock() - self._wall_started
        cpu_s = self._cpu_s if self._cpu_s is not None else time.process_time() - self._cpu_started
        return {
            "threaded": self.threaded,
            "queue_size": self.queue_size,
            "drop": self.drop,
            "realtime_fps": self.realtime_fps,
            "frames_read": self._read_meter.count,
            "frames_pushed": int(self._pushed),
            "frames_dropped": self.frames_dropped,
            "dropped_before_pose": int(self._dropped["pose"]),
            "dropped_before_recognition": int(self._dropped["recognition"]),
            "fps_in": self._read_meter.rate(),
            "fps_out": self._push_meter.rate(),
            "end_to_end_ms": timing_stats(self._end_to_end_ms),
            "pipeline_delay_ms": timing_stats(self._pipeline_ms),
            "gesture_delay_ms": timing_stats(self._gesture_ms),
            "pose_ms": timing_stats(self._pose_ms),
            "push_ms": timing_stats(self._push_ms),
            "wall_s": float(wall_s),
            "cpu_s": float(cpu_s),
            "cores_used": float(cpu_s / wall_s) if wall_s > 0 else None,
        }

    def latency_summary(self) -> dict:
        """The recognizer's :meth:`latency_summary` with the stream's figures under ``"stream"``."""
        summary = dict(self.recognizer.latency_summary())
        summary["stream"] = self.pipeline_summary()
        return summary

    def format_latency(self) -> str:
        """The recognizer's latency lines and the stream's: rates, drops, end-to-end delay."""
        figures = self.pipeline_summary()

        def line(name, key):
            return stats_line(name, figures[key])

        def rate(value):
            return "-" if value is None else f"{value:.1f}"

        mode = "pipelined (reader, pose, recognition threads)" if self.threaded else "one thread"
        pacing = f", paced at {self.realtime_fps:g} fps" if self.realtime_fps else ""
        return "\n".join([
            self.recognizer.format_latency(),
            f"stream: {mode}, queues of {self.queue_size}, drop {'on' if self.drop else 'off'}{pacing}",
            f"  frames read / processed / dropped {figures['frames_read']} / {figures['frames_pushed']} / "
            f"{figures['frames_dropped']} (before pose {figures['dropped_before_pose']}, before recognition "
            f"{figures['dropped_before_recognition']})",
            f"  fps in / out             {rate(figures['fps_in'])} / {rate(figures['fps_out'])}; "
            f"CPU {figures['cpu_s']:.1f} s in {figures['wall_s']:.1f} s",
            line("end to end per frame", "end_to_end_ms"),
            line("capture->pushed", "pipeline_delay_ms"),
            line("capture->gesture report", "gesture_delay_ms"),
            line("pose stage", "pose_ms"),
            line("recognition (push)", "push_ms"),
        ])


def collect(stream: PipelinedStream) -> tuple[list, list]:
    """All ``(results, events)`` of a started stream, concatenated: ``(frame results, gesture events)``."""
    results, events = [], []
    for frame_results, frame_events in stream:
        results += frame_results
        events += frame_events
    return results, events


__all__ = ["DROP_CHOICES", "PipelinedStream", "StageError", "StageValueError", "collect", "drop_policy", "stage_error"]
