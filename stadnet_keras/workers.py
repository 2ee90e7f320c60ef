"""The worker runtime of the batch commands: a process pool that cannot orphan, oversubscribe or stall.

``stadnet prepare`` and ``stadnet extract-pose`` hand their videos to worker processes
through :func:`run_in_workers`; whatever runs videos in processes uses it:

- **How many** (:func:`resolve_workers`): a count, or ``"auto"``: the cores this process
  may run on over the measured CPU of one worker (:data:`WORKER_CORES`), at most the
  free memory over the memory of one worker (:data:`WORKER_MEMORY`), never more
  workers than videos.
- **Threads** (:func:`limit_threads`): each worker limits its TensorFlow, OpenMP and
  OpenCV thread pools to ``cores // workers`` threads (:func:`threads_per_worker`), so N
  workers never start N pools of ``cores`` threads.
- **Spawned, never orphaned** (:func:`die_with_parent`): workers are fresh ``spawn``
  processes (no fork of a process holding threads or graphs) and end when the main
  process dies, even by ``kill -9``; ``kill -USR1 <worker pid>`` prints a worker's stacks.
- **Restarts**: a pool whose worker died (``BrokenProcessPool``: a crash, the OOM
  killer) is rebuilt for the videos left, at most :data:`MAX_POOL_RESTARTS` times;
  after that the videos left fail with the reason ``error`` (:mod:`stadnet_keras.failures`).
- **Longest first** (:func:`longest_first`): the long videos are handed out first, so the
  last to finish are short and the workers run out of work together.
- **Stopping** (:func:`stop_pool`): idle workers are stopped at once when the work is
  done; after an interruption busy ones get a grace period, then are terminated.

Workers write their own outputs (a part file, a folder of JSON files), each published
atomically, so a worker terminated or killed midway leaves nothing a rerun would trust.

Standard library only (a leaf: the pose stage uses it too); TensorFlow and OpenCV are
touched only inside :func:`limit_threads`, in the worker.

Example:
>>> def on_done(video, failure):                                       # doctest: +SKIP
...     print(video, failure)
>>> run_in_workers(longest_first(videos, path=str), work, workers=resolve_workers("auto", len(videos)),
...                on_done=on_done)                                    # doctest: +SKIP
"""

from __future__ import annotations

import os
import sys
import time
from typing import Callable, Sequence

#: Cores one worker keeps busy (MediaPipe's graph threads beside TensorFlow and OpenCV),
#: used by ``--workers auto``: 1.15, the CPU / wall time of a 1-worker ``prepare`` run on
#: the IsoGD sample on an idle machine (``benchmarks/prepare_scaling.py`` reports it as
#: "cores used", which on a loaded machine is the share it got instead).
WORKER_CORES = 1.15
#: Memory one worker needs (TensorFlow, MediaPipe, the depth estimators, one decoded
#: 320 x 240 video and its 224-px crops): 1.26-1.34 GiB peak resident measured on the
#: IsoGD sample (``benchmarks/prepare_scaling.py``, "max RSS"); longer or larger videos need more.
WORKER_MEMORY = 1.6e9
#: The environment variables :func:`limit_threads` sets (read when TensorFlow / OpenMP start).
THREAD_VARIABLES = ("TF_NUM_INTRAOP_THREADS", "OMP_NUM_THREADS")
#: a pool whose worker died is rebuilt for the remaining videos at most this many times
MAX_POOL_RESTARTS = 3
#: Up to this many videos, :func:`longest_first` reads each container's frame count (~0.5 ms a
#: video); beyond, the work left at the end is a negligible part of the run and file sizes do.
PROBE_LIMIT = 10_000


# --------------------------------------------------------------------------- how many, how many threads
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
        videos: videos to process (never more workers than videos).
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


# --------------------------------------------------------------------------- one worker process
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


def start_worker(threads: int, setup: Callable | None = None, setup_args: tuple = ()) -> None:
    """The first thing a pool worker runs: tied to its parent, threads limited, then the job's ``setup``.

    Args:
        threads: thread limit of the worker's pools (:func:`limit_threads`).
        setup: picklable function that builds the worker's state (its models), or ``None``.
        setup_args: its arguments.
    """
    import faulthandler
    import multiprocessing
    import signal

    if multiprocessing.parent_process() is not None:  # a worker: it must not outlive the command
        die_with_parent(multiprocessing.parent_process().pid)
    limit_threads(threads)
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    if hasattr(signal, "SIGUSR1"):  # `kill -USR1 <worker pid>` prints the worker's stacks
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    if setup is not None:
        setup(*setup_args)


# --------------------------------------------------------------------------- the pool
def stop_pool(pool, grace: float = 20.0) -> None:
    """Shut a process pool down without waiting forever for workers that do not exit.

    Workers write their results themselves, so once every future is done nothing is lost
    by terminating them at once (``grace=0``: their TensorFlow and MediaPipe teardown
    took seconds, after the last video); after an interruption a worker still alive
    after ``grace`` seconds is terminated. A half-written output is only ever a
    temporary file (or a folder without its done-marker), redone on the next run.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + grace
    for process in processes:
        process.join(timeout=max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.terminate()
            process.join(timeout=5.0)


def longest_first(items: Sequence, path: Callable = lambda item: item.path, probe_limit: int = PROBE_LIMIT) -> list:
    """``items`` by decreasing video length, so the pool hands the long videos out first; ties in the given order.

    The length is the container's frame count (file size breaks ties, and stands alone
    for unreadable files and beyond ``probe_limit`` videos). With the longest videos
    first, the last ones to finish are short, and workers run out of work together.

    Args:
        items: the work items (video records, ``(video, folder)`` pairs, paths).
        path: the video file of an item (default: its ``path`` attribute).
        probe_limit: up to this many items, each container's frame count is read.

    Example:
    >>> [record.video for record in longest_first(records)]  # doctest: +SKIP
    ['train/001/M_00010.avi', 'train/001/M_00017.avi', ...]
    """
    from stadnet_keras.video import video_info

    probe = len(items) <= probe_limit

    def length(item) -> tuple[int, int]:
        video = path(item)
        try:
            size = os.stat(video).st_size
        except OSError:
            return 0, 0
        frames = 0
        if probe:
            try:
                frames = video_info(video).frame_count
            except Exception:  # unreadable: its worker reports it
                frames = 0
        return frames, size

    lengths = [length(item) for item in items]
    order = sorted(range(len(items)), key=lambda index: (-lengths[index][0], -lengths[index][1]))
    return [items[index] for index in order]


def run_in_workers(items: Sequence, work: Callable, workers: int, on_done: Callable, *, threads: int | None = None,
                   setup: Callable | None = None, setup_args: tuple = (),
                   finished: Callable | None = None) -> None:
    """Run ``work(item)`` for every item in ``workers`` spawned processes, in the given order.

    ``on_done(item, failure)`` is called in this process as each item ends, with what
    ``work`` returned: ``None`` for success, or a failure ``{"reason", "message"}``
    (:mod:`stadnet_keras.failures`). ``work`` reports bad items itself; an exception it
    raises is a bug and ends the run. When a worker dies, the pool is rebuilt for the
    items left (:data:`MAX_POOL_RESTARTS` times at most, then they fail with ``error``).

    Args:
        items: the work, in hand-out order (e.g. :func:`longest_first`).
        work: picklable function (module level, or a :func:`functools.partial` of one).
        workers: processes (at most one per item).
        on_done: ``on_done(item, failure or None)``, in this process.
        threads: thread limit per worker (default :func:`threads_per_worker` of ``workers``).
        setup: picklable function that builds each worker's state once (:func:`start_worker`).
        setup_args: its arguments (picklable).
        finished: after a worker died, ``finished(item)`` says whether an item's output is
            complete nonetheless (it is then done, not redone); ``None``: every item left is redone.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")  # no fork of a process holding threads / graphs
    threads = threads_per_worker(workers) if threads is None else int(threads)
    pending = dict(enumerate(items))
    restarts = 0
    while pending:
        pool = ProcessPoolExecutor(max_workers=max(1, min(int(workers), len(pending))), mp_context=context,
                                   initializer=start_worker, initargs=(threads, setup, tuple(setup_args)))
        broken = False
        try:
            futures = {pool.submit(work, item): index for index, item in pending.items()}
            for future in as_completed(futures):
                index = futures[future]
                try:
                    failure = future.result()
                except BrokenProcessPool:
                    broken = True
                    break
                on_done(pending.pop(index), failure)
        finally:  # idle workers (every output written) are stopped at once; busy ones get 20 s
            stop_pool(pool, grace=0.0 if broken or not pending else 20.0)
        if broken:
            restarts += 1
            for index in list(pending):  # finished before the pool broke: its output is there
                if finished is not None and finished(pending[index]):
                    on_done(pending.pop(index), None)
            if restarts > MAX_POOL_RESTARTS:
                for index in list(pending):
                    on_done(pending.pop(index), {"reason": "error", "message": "a worker process died "
                                                 f"(BrokenProcessPool) {restarts} times; rerun to retry this video"})


__all__ = [
    "MAX_POOL_RESTARTS", "WORKER_CORES", "WORKER_MEMORY", "available_cores", "available_memory", "die_with_parent",
    "limit_threads", "longest_first", "resolve_workers", "run_in_workers", "start_worker", "stop_pool",
    "threads_per_worker",
]
