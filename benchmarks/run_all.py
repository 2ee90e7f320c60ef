"""Run the whole benchmark suite and write ``benchmarks/results.md`` (and ``results.json``).

Each benchmark is a module in this folder with a ``run(**kwargs) -> dict`` function.
Every one runs in its own Python process (TensorFlow memory, MediaPipe graphs and
thread pools never leak from one into the next); a benchmark that raises, crashes or
runs past its time limit is recorded with its error and the others still run. The
figures the modules return (medians over repeats and, where two ways are compared, the
ratio measured in the same run) are written as one Markdown table per benchmark, after
a section describing the machine (CPU, cores, memory, OS, library versions, GPUs, date,
git commit). ``results.json`` holds the same figures, unrounded, and is rewritten after
every benchmark, so ``--resume`` can skip those already measured.

Run:
    .venv/bin/python -m stadnet_keras.cli bench [--quick] [--only pose,depth]
    .venv/bin/python benchmarks/run_all.py [--quick] [--only pose,depth]

Example:
    >>> suite = run_suite(only=["pose"], quick=True, out="/tmp/results.md")  # doctest: +SKIP
    >>> suite["benchmarks"]["pose"]["status"]                                  # doctest: +SKIP
    'ok'
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib.metadata
import importlib.util
import inspect
import json
import math
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

BENCHMARKS_DIR = Path(__file__).resolve().parent
PROJECT_ROOT = BENCHMARKS_DIR.parent
DEFAULT_OUT = BENCHMARKS_DIR / "results.md"
RESULTS_VERSION = 1

DEFAULT_RUN = PROJECT_ROOT / "demo_output" / "train"

#: The paper's prediction time (Section 5): the head on precomputed embeddings, one video.
PAPER_HEAD_MS = 57.17
PAPER_DEVICE = "2x NVIDIA GeForce GTX 1080, Intel Core i7-6800K"


@dataclasses.dataclass(frozen=True)
class Benchmark:
    """One benchmark of the suite.

    Attributes:
        name: short name used by ``--only`` (the module stem is accepted too).
        filename: module file in ``benchmarks/``, with a ``run(**kwargs) -> dict``.
        title: section title in ``results.md``.
        description: one or two sentences saying what is timed.
        full: keyword arguments of ``run`` for the normal suite.
        quick: keyword arguments for ``--quick`` (small repeat counts).
        timeout_s: wall-clock limit of the normal run (``--quick`` uses a fifth, at least 300 s).
        needs_run: the module's ``run`` takes ``run_dir``, a trained run (``make demo`` writes
            ``demo_output/train``; ``--stream-run`` names another); skipped when there is none.
        adapter: name of a function of this file, ``adapter(module, **kwargs) -> dict``, that
            runs a module with no ``run()`` of its own (it then stands in for ``module.run``).
        headline: rows of the "Headline figures" table, ``(what, value path, ratio)``: the
            ratio is None, a path to a ratio in the result, or ``(numerator path,
            denominator path)`` of two figures of the same run.
        ratios: extra ratios of two figures of the same run, ``label -> (numerator path,
            denominator path)`` (dotted paths into the result), for comparisons the module
            reports as two medians without their ratio.
    """

    name: str
    filename: str
    title: str
    description: str
    full: dict = dataclasses.field(default_factory=dict)
    quick: dict = dataclasses.field(default_factory=dict)
    timeout_s: float = 1800.0
    needs_run: bool = False
    adapter: str | None = None
    headline: tuple = ()
    ratios: tuple = ()

    @property
    def stem(self) -> str:
        return Path(self.filename).stem

    def kwargs(self, quick: bool) -> dict:
        return dict(self.quick if quick else self.full)

    def timeout(self, quick: bool) -> float:
        return max(300.0, self.timeout_s / 5) if quick else self.timeout_s


#: The suite, in the order of results.md. Keyword arguments a module's ``run`` does not
#: take are dropped (and listed in results.json), so a renamed argument never fails a run.
BENCHMARKS = (
    Benchmark(
        "pose", "bench_pose.py", "Skeleton filter + pose descriptors: vectorised vs per-frame reference",
        "One 40-frame sequence (BODY_25 body + both hands, 67 keypoints, random misses). The vectorised "
        "NumPy code against a plain per-frame, per-joint Python reference computing the same numbers "
        "(checked equal before timing). `speedup` = reference / vectorised.",
        full={"repeats": 20}, quick={"repeats": 3}, timeout_s=900,
        headline=(
            ("skeleton filter + descriptors, 40 frames: vectorised (ratio: per-frame reference / vectorised)",
             "results.total.vectorised_ms", "results.total.speedup"),
            ("streaming skeleton filter, one frame, 67 keypoints (ratio: per-joint loop / vectorised)",
             "results.filter_stream_frame.vectorised_ms", "results.filter_stream_frame.speedup"),
        ),
    ),
    Benchmark(
        "crops", "bench_crops.py", "Oriented hand crops per frame and per 40-frame video",
        "Both hands' geometry, affine matrices and `cv2.warpAffine` to S x S, for one frame and for a "
        "40-frame video in memory; `video_features` adds the filter and descriptors (constant-depth "
        "stand-in, no depth networks).",
        full={"repeats": 15}, quick={"repeats": 2}, timeout_s=900,
        headline=(
            ("hand crops per frame, both hands, 240p", "frame_ms_240p", None),
            ("hand crops per frame, both hands, 1080p", "frame_ms_1080p", None),
            ("hand crops per 40-frame video, 240p (ratio: per video / per frame; 40 = linear)", "video_ms_240p",
             ("video_ms_240p", "frame_ms_240p")),
        ),
    ),
    Benchmark(
        "mediapipe", "bench_mediapipe.py", "MediaPipe Holistic pose extraction per frame",
        "`PersonLock.process_frame` on the MediaPipe Holistic backend (body + hands, video mode) on real "
        "IsoGD sample clips (320 x 240, `../shared/data/isogd_sample`), decoding not timed; the median is over all frames but "
        "each clip's first (detector warm-up and person choice), which is reported apart. Unprefixed figures: "
        "the default person-locked backend; `full frame`: `person=None`, in the same run; `scene`: two clips "
        "side by side (640 x 240), locked on the left person.",
        full={"clips": 5}, quick={"clips": 1, "max_frames": 20}, timeout_s=1800,
        headline=(("MediaPipe Holistic per frame, IsoGD 320 x 240", "median_ms_per_frame", None),),
    ),
    Benchmark(
        "depth", "bench_depth.py", "Depth inference: batched vs per frame",
        "`DepthEstimators.predict` (the three MLPs f_n, f_l, f_r with the shipped weights) on one "
        "40-frame sequence: one batched call per model vs one call per frame. `speedup` = per frame / batched.",
        full={"repeats": 20}, quick={"repeats": 3}, timeout_s=900,
        headline=(("depth inference, 40 frames, batched (ratio: per frame / batched)", "batched_ms", "speedup"),),
    ),
    Benchmark(
        "models", "bench_models.py", "Static CNN per crop, head per video, full model per video, head training",
        "Static hand-gesture CNN (Inception V3) per crop at 75/128/224 px; the StaDNet head per video on "
        "precomputed embeddings, batch 1 (the paper's way); the full model per video (crops in, "
        "CNN + head); training throughput of the head.",
        full={"repeats": 10}, quick={"quick": True}, timeout_s=3000,
        headline=(
            ("static CNN per crop, 75 px, batch 1", "static_cnn_per_crop.75px.median_ms", None),
            ("static CNN per crop, 128 px, batch 1", "static_cnn_per_crop.128px.median_ms", None),
            ("static CNN per crop, 224 px, batch 1", "static_cnn_per_crop.224px.median_ms", None),
            (f"head per video, batch 1, model.predict (the paper's way; ratio: this / the paper's "
             f"{PAPER_HEAD_MS} ms on a GTX 1080, see the caveat)", "head_per_video.predict.median_ms", "@paper"),
            ("head per video, batch 1, predict_on_batch (ratio: predict / predict_on_batch)",
             "head_per_video.predict_on_batch.median_ms",
             ("head_per_video.predict.median_ms", "head_per_video.predict_on_batch.median_ms")),
            ("full model per video, 2 x 40 crops of 224 px + head (ratio: full / head predict_on_batch)",
             "full_model_per_video.median_ms",
             ("full_model_per_video.median_ms", "head_per_video.predict_on_batch.median_ms")),
            ("head training throughput, batch 32 (samples/s)", "head_training.samples_per_s", None),
        ),
        ratios=(
            ("head: model.predict / predict_on_batch (Keras predict overhead)",
             "head_per_video.predict.median_ms", "head_per_video.predict_on_batch.median_ms"),
            ("head: with padding mask / without (predict_on_batch)",
             "head_per_video.masked_predict_on_batch.median_ms", "head_per_video.predict_on_batch.median_ms"),
            ("full model per video / head per video (predict_on_batch)",
             "full_model_per_video.median_ms", "head_per_video.predict_on_batch.median_ms"),
            ("static CNN per crop: 128 px / 75 px", "static_cnn_per_crop.128px.median_ms",
             "static_cnn_per_crop.75px.median_ms"),
            ("static CNN per crop: 224 px / 75 px", "static_cnn_per_crop.224px.median_ms",
             "static_cnn_per_crop.75px.median_ms"),
        ),
    ),
    Benchmark(
        "readers", "bench_readers.py", "Feature readers: memory flat in N",
        "Peak resident memory of a fresh process streaming one shuffled epoch of a features file through "
        "`features_dataset`, for N and 10 N videos (T = 40, S x S crops). `peak_rss_ratio` = peak(10 N) / peak(N) "
        "should stay near 1 while the file is 10 times larger (the module's own pass mark: < 1.25).",
        full={"videos": 40, "size": 64, "batch_size": 8}, quick={"videos": 6, "size": 32, "batch_size": 4},
        timeout_s=1800, adapter="run_readers",
        headline=(("reader peak RSS streaming 10 N videos (ratio: peak 10 N / peak N; flat = near 1)",
                   "files.10 N.peak_rss_mib", "peak_rss_ratio"),),
    ),
    Benchmark(
        "streaming", "stream_spotting.py", "Streaming per frame vs re-running the window; spotting",
        "The streaming recogniser's cost per new frame against re-running the whole 40-frame window "
        "at every frame (ratio in the same run), and precision/recall of the motion-energy gesture spotting.",
        full={"clips": 16, "repeats": 5}, quick={"clips": 4, "repeats": 2}, timeout_s=1800, needs_run=True,
        headline=(
            ("streaming recogniser per frame (ratio: re-running the full window / streaming per frame)",
             "window.stream_frame_ms", "window.cost_ratio"),
            ("full model on one window (the re-run cost per frame)", "window.full_model_ms", None),
            ("gesture spotting precision (IoU >= 0.5)", "spotting.precision", None),
            ("gesture spotting recall (IoU >= 0.5)", "spotting.recall", None),
        ),
    ),
)


# --------------------------------------------------------------------------- small helpers
def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).astimezone().isoformat(timespec="seconds")


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (the package's writer); returns the path."""
    from stadnet_keras.io import atomic_write_text as write

    write(path, text)
    return Path(path)


def jsonable(value):
    """``value`` with NumPy scalars/arrays, tuples, paths and non-finite floats made JSON-safe."""
    if isinstance(value, dict):
        return {str(key): jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [jsonable(item) for item in value]
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if hasattr(value, "tolist"):  # numpy scalar or array
        return jsonable(value.tolist())
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return str(value)


def load_module(path, name: str | None = None):
    """Import a Python file by path (a fresh module object each call)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"{path}: benchmark module not found. Received: a path that does not exist")
    name = name or f"stadnet_benchmark_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def fit_kwargs(function, kwargs: dict) -> tuple[dict, list[str]]:
    """The keyword arguments ``function`` names as parameters, and those it does not.

    Only named parameters are passed: a catch-all ``**kwargs`` usually forwards to something
    else (a backend constructor), where a suite-wide argument such as ``repeats`` would fail.
    """
    try:
        parameters = inspect.signature(function).parameters.values()
    except (TypeError, ValueError):
        return dict(kwargs), []
    names = {p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    accepted = {key: value for key, value in kwargs.items() if key in names}
    return accepted, sorted(set(kwargs) - names)


# --------------------------------------------------------------------------- machine description
def _distribution_version(*names) -> str | None:
    for name in names:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _memory_total() -> str:
    try:
        for line in Path("/proc/meminfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("MemTotal:"):
                kibibytes = int(line.split()[1])
                return f"{kibibytes / 1024 ** 2:.1f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    try:
        return f"{os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 1024 ** 3:.1f} GiB"
    except (ValueError, OSError, AttributeError):
        return "unknown"


def _os_name() -> str:
    pretty = None
    try:
        for line in Path("/etc/os-release").read_text(encoding="utf-8").splitlines():
            if line.startswith("PRETTY_NAME="):
                pretty = line.partition("=")[2].strip().strip('"')
    except OSError:
        pass
    kernel = f"{platform.system()} {platform.release()} {platform.machine()}"
    return f"{pretty} ({kernel})" if pretty else kernel


def _git(*arguments) -> str | None:
    try:
        result = subprocess.run(["git", *arguments], cwd=PROJECT_ROOT, capture_output=True, text=True,
                                timeout=20, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip() if result.returncode == 0 else None


def _git_commit() -> str:
    commit = _git("rev-parse", "HEAD")
    if not commit:
        return "unknown (not a git checkout)"
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return f"{commit[:12]} (with uncommitted changes)" if dirty else commit[:12]


_GPU_PROBE = """
import json, os
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
import tensorflow as tf
names = []
for device in tf.config.list_physical_devices("GPU"):
    try:
        details = tf.config.experimental.get_device_details(device) or {}
    except Exception:
        details = {}
    names.append(str(details.get("device_name") or device.name))
print("GPUS=" + json.dumps(names))
"""


def _gpu_devices(timeout_s: float = 180.0) -> str:
    """The GPUs TensorFlow sees (asked in a child process), else ``nvidia-smi -L``, else "none"."""
    try:
        result = subprocess.run([sys.executable, "-c", _GPU_PROBE], capture_output=True, text=True,
                                timeout=timeout_s, check=False, env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"})
        for line in result.stdout.splitlines():
            if line.startswith("GPUS="):
                names = json.loads(line[5:])
                return ", ".join(names) if names else "none (TensorFlow sees no GPU)"
    except (OSError, subprocess.SubprocessError, ValueError):
        pass
    try:
        result = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=30, check=False)
        if result.returncode == 0 and result.stdout.strip():
            return "; ".join(result.stdout.strip().splitlines()) + " (nvidia-smi; TensorFlow not asked)"
    except (OSError, subprocess.SubprocessError):
        pass
    return "none"


def describe_machine(probe_gpu: bool = True) -> dict:
    """CPU model, cores, RAM, OS, Python and library versions, GPUs, date and git commit."""
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    cores = f"{os.cpu_count()} logical" + (f", {usable} usable by this process" if usable != os.cpu_count() else "")
    try:
        load = ", ".join(f"{value:.2f}" for value in os.getloadavg())
    except (AttributeError, OSError):
        load = "unknown"
    versions = {
        "TensorFlow": _distribution_version("tensorflow", "tensorflow-cpu", "tensorflow-macos"),
        "Keras": _distribution_version("keras"),
        "NumPy": _distribution_version("numpy"),
        "OpenCV": _distribution_version("opencv-python", "opencv-python-headless", "opencv-contrib-python",
                                        "opencv-contrib-python-headless"),
        "MediaPipe": _distribution_version("mediapipe"),
        "h5py": _distribution_version("h5py"),
    }
    machine = {
        "CPU": _cpu_model(),
        "cores": cores,
        "load average (1, 5, 15 min) at start": load,
        "RAM": _memory_total(),
        "OS": _os_name(),
        "Python": f"{platform.python_version()} ({platform.python_implementation()})",
    }
    machine.update({name: version or "not installed" for name, version in versions.items()})
    machine["Keras backend"] = os.environ.get("KERAS_BACKEND", "tensorflow")
    machine["GPU devices"] = _gpu_devices() if probe_gpu else "not probed"
    if os.environ.get("CUDA_VISIBLE_DEVICES") is not None:
        machine["CUDA_VISIBLE_DEVICES"] = repr(os.environ["CUDA_VISIBLE_DEVICES"])
    machine["date"] = _now()
    machine["git commit"] = _git_commit()
    return machine


# --------------------------------------------------------------------------- running one benchmark
def _worker(module_path: str, kwargs_json: str, result_path: str, adapter: str | None = None) -> int:
    """Child-process side: import the module, call ``run(**kwargs)``, write the dict as JSON."""
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    for folder in (str(PROJECT_ROOT), str(Path(module_path).resolve().parent)):
        if folder not in sys.path:
            sys.path.insert(0, folder)
    start = time.perf_counter()
    payload = {"status": "failed", "kwargs": json.loads(kwargs_json), "ignored_kwargs": []}
    try:
        module = load_module(module_path)
        run = getattr(module, "run", None)
        if adapter:
            wrapper = globals()[adapter]
            run = lambda **kwargs: wrapper(module, **kwargs)  # noqa: E731
            run.__signature__ = inspect.signature(wrapper).replace(
                parameters=list(inspect.signature(wrapper).parameters.values())[1:])
        if not callable(run):
            raise TypeError(f"{module_path}: no run() function. Received: module attributes "
                            f"{sorted(name for name in vars(module) if not name.startswith('_'))[:12]}")
        accepted, ignored = fit_kwargs(run, payload["kwargs"])
        payload.update(kwargs=accepted, ignored_kwargs=ignored)
        result = run(**accepted)
        if not isinstance(result, dict):
            raise TypeError(f"{module_path}: run() must return a dict. Received: {type(result).__name__}")
        payload.update(status="ok", result=jsonable(result))
    except BaseException as error:  # recorded, never re-raised: the parent reads the file
        payload.update(error=f"{type(error).__name__}: {error}".strip(), traceback=traceback.format_exc())
    payload["seconds"] = time.perf_counter() - start
    atomic_write_text(result_path, json.dumps(jsonable(payload), indent=1))
    return 0 if payload["status"] == "ok" else 1


def _tail(text: str, lines: int = 30) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


def _last_error_line(text: str) -> str:
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line and not line.startswith(("File ", "^", "~")) and ("Error" in line or "Exception" in line):
            return line
    return _tail(text, 1)


def run_benchmark(benchmark: Benchmark, quick: bool = False, timeout_s: float | None = None,
                  verbose: bool = False, directory: Path = BENCHMARKS_DIR, extra_kwargs: dict | None = None) -> dict:
    """Run one benchmark in a child process; returns its record (status, result or error, seconds).

    ``extra_kwargs`` (such as ``run_dir``) are added to the benchmark's own arguments.
    """
    module_path = Path(directory) / benchmark.filename
    kwargs = {**benchmark.kwargs(quick), **(extra_kwargs or {})}
    record = {"title": benchmark.title, "module": benchmark.filename, "quick": bool(quick),
              "requested_kwargs": jsonable(kwargs), "kwargs": jsonable(kwargs), "started": _now()}
    if benchmark.adapter:
        record["adapter"] = benchmark.adapter
    if not module_path.is_file():
        record.update(status="failed", seconds=0.0,
                      error=f"FileNotFoundError: {module_path} does not exist (benchmark not written yet)")
        return record
    timeout_s = benchmark.timeout(quick) if timeout_s is None else timeout_s
    env = {**os.environ, "TF_CPP_MIN_LOG_LEVEL": os.environ.get("TF_CPP_MIN_LOG_LEVEL", "2"),
           "PYTHONUNBUFFERED": "1"}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PROJECT_ROOT), env.get("PYTHONPATH")]))
    with tempfile.TemporaryDirectory(prefix=f"stadnet_bench_{benchmark.name}_") as scratch:
        result_path = Path(scratch) / "result.json"
        log_path = Path(scratch) / "log.txt"
        command = [sys.executable, str(Path(__file__).resolve()), "--worker", str(module_path),
                   "--kwargs", json.dumps(record["kwargs"]), "--result", str(result_path)]
        if benchmark.adapter:
            command += ["--adapter", benchmark.adapter]
        start = time.perf_counter()
        with open(log_path, "w", encoding="utf-8") as log:
            process = subprocess.Popen(command, cwd=PROJECT_ROOT, env=env, start_new_session=True,
                                       stdout=None if verbose else log, stderr=None if verbose else subprocess.STDOUT)
            timed_out = False
            try:
                process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                timed_out = True
                try:
                    os.killpg(process.pid, signal.SIGKILL)  # the child and anything it started
                except OSError:
                    process.kill()
                process.wait()
            except BaseException:  # Ctrl-C: take the child down with us
                try:
                    os.killpg(process.pid, signal.SIGKILL)
                except OSError:
                    pass
                raise
        record["seconds"] = time.perf_counter() - start
        log_text = log_path.read_text(encoding="utf-8", errors="replace") if log_path.exists() else ""
        payload = None
        if result_path.exists():
            try:
                payload = json.loads(result_path.read_text(encoding="utf-8"))
            except ValueError:
                payload = None
    if timed_out:
        record.update(status="failed", error=f"TimeoutError: still running after {timeout_s:.0f} s (killed)",
                      log_tail=_tail(log_text))
    elif payload is None:
        record.update(status="failed",
                      error=f"the benchmark process ended with exit code {process.returncode} and no result"
                            + (f" ({_last_error_line(log_text)})" if log_text.strip() else ""),
                      log_tail=_tail(log_text))
    else:
        record.update(status=payload["status"], kwargs=payload.get("kwargs", record["kwargs"]),
                      ignored_kwargs=payload.get("ignored_kwargs", []), run_seconds=payload.get("seconds"))
        if payload["status"] == "ok":
            record["result"] = payload["result"]
        else:
            record.update(error=payload.get("error", "unknown error"),
                          traceback=payload.get("traceback", ""), log_tail=_tail(log_text))
    return record


# --------------------------------------------------------------------------- adapters
def run_readers(module, videos: int = 40, size: int = 64, batch_size: int = 8, repeats: int = 1) -> dict:
    """``bench_readers.py`` has only a ``main()``: the same measurement, returned as a dict.

    Uses the module's ``write_file`` and ``measure`` (a fresh interpreter per file) on a
    temporary folder; ``repeats`` measurements per file (medians).
    """
    import statistics

    figures = {"videos_small": videos, "videos_large": 10 * videos, "size": size, "batch_size": batch_size,
               "sequence_length": 40, "repeats": repeats}
    files = {}
    with tempfile.TemporaryDirectory(prefix="stadnet_bench_readers_") as folder:
        for name, count in (("N", videos), ("10 N", 10 * videos)):
            path = Path(folder) / f"features_{count}.h5"
            started = time.perf_counter()
            file_bytes = module.write_file(path, count, size)
            written = time.perf_counter() - started
            runs = [module.measure(path, batch_size) for _ in range(repeats)]
            path.unlink()
            peak = statistics.median(run["peak_kb"] for run in runs) / 1024
            baseline = statistics.median(run["baseline_kb"] for run in runs) / 1024
            files[name] = {
                "videos": count, "file_mib": file_bytes / 2 ** 20, "baseline_rss_mib": baseline, "peak_rss_mib": peak,
                "growth_while_streaming_mib": peak - baseline,
                "videos_per_s": statistics.median(run["samples"] / run["seconds"] for run in runs),
                "write_s": written,
            }
    figures["files"] = files
    figures["file_size_ratio"] = files["10 N"]["file_mib"] / files["N"]["file_mib"]
    figures["peak_rss_ratio"] = files["10 N"]["peak_rss_mib"] / files["N"]["peak_rss_mib"]
    figures["flat_in_n"] = figures["peak_rss_ratio"] < 1.25
    return figures


# --------------------------------------------------------------------------- Markdown
_UNITS = (("_per_second", "/s"), ("_per_s", "/s"), ("_fps", "frames/s"), ("_ms", "ms"), ("_us", "µs"),
          ("_seconds", "s"), ("_s", "s"), ("_mib", "MiB"), ("_mb", "MB"), ("_gib", "GiB"), ("_gb", "GB"),
          ("_kib", "KiB"), ("_bytes", "bytes"), ("_percent", "%"), ("_pct", "%"), ("_m", "m"))
_RATIO_WORDS = ("speedup", "ratio", "slowdown")


def is_ratio(key: str) -> bool:
    """A key naming a ratio of two timings (``speedup``, ``ratio``, ``*_speedup``, ``ratio_*``...)."""
    key = str(key).lower()
    return any(key == word or key.startswith(word + "_") or key.endswith("_" + word) or key.endswith(word)
               for word in _RATIO_WORDS) or key.endswith("_x")


def _unit(key: str) -> str | None:
    key = str(key).lower()
    if is_ratio(key):
        return "×"
    for suffix, unit in _UNITS:
        if key.endswith(suffix) or f"{suffix}_" in key:
            return unit
    return None


def is_figure(key: str, value) -> bool:
    """Measured numbers (floats, or numbers with a unit/ratio key) as opposed to run parameters."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return isinstance(value, float) or _unit(key) is not None


def label(key: str) -> str:
    """Column label: ``vectorised_ms`` -> ``vectorised (ms)``."""
    text = str(key)
    unit = _unit(text)
    lowered = text.lower()
    if unit and unit != "×":
        for suffix, candidate in _UNITS:
            if lowered.endswith(suffix) and candidate == unit:
                text = text[: -len(suffix)]
                break
            if f"{suffix}_" in lowered and candidate == unit:
                index = lowered.index(f"{suffix}_")
                text = text[:index] + text[index + len(suffix):]
                break
    text = text.replace("_", " ").strip() or str(key)
    return f"{text} ({unit})" if unit else text


def format_number(value: float) -> str:
    if not math.isfinite(value):
        return str(value)
    size = abs(value)
    if size == 0:
        return "0"
    if size >= 1000:
        return f"{value:,.0f}"
    if size >= 100:
        return f"{value:.1f}"
    if size >= 1:
        return f"{value:.2f}"
    if size >= 0.001:
        return f"{value:.3f}"
    return f"{value:.2g}"


def format_value(key: str, value) -> str:
    """One table cell."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float) and is_ratio(key):
        return f"{value:.1f}×" if abs(value) >= 10 else f"{value:.2f}×"
    if isinstance(value, float):
        return format_number(value)
    if isinstance(value, int):
        return f"{value:,}" if abs(value) >= 10000 else str(value)
    if isinstance(value, (list, tuple)):
        items = [format_value(key, item) for item in value[:12]]
        return ", ".join(items) + (f", … ({len(value)} in all)" if len(value) > 12 else "")
    if isinstance(value, dict):
        return ", ".join(f"{k}={format_value(k, v)}" for k, v in value.items())
    text = str(value).replace("|", "\\|").replace("\n", " ")
    return text if len(text) <= 400 else text[:397] + "…"


def _table(header: list[str], rows: list[list[str]], numeric: list[bool] | None = None) -> list[str]:
    numeric = numeric or [False] * len(header)
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---:" if right else "---" for right in numeric) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


def _is_scalar(value) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def _is_leaf(mapping) -> bool:
    """A dict whose values are all scalars (or short lists of scalars): one table row."""
    return isinstance(mapping, dict) and bool(mapping) and all(
        _is_scalar(value) or (isinstance(value, list) and all(_is_scalar(item) for item in value))
        for value in mapping.values())


def _records_table(caption: str, records: list[dict]) -> list[str]:
    columns = []
    for record in records:
        columns += [key for key in record if key not in columns]
    header = [caption] + [label(column) for column in columns]
    rows = [[str(index)] + [format_value(column, record.get(column)) for column in columns]
            for index, record in enumerate(records)]
    numeric = [False] + [all(_is_number(r.get(c)) or r.get(c) is None for r in records) for c in columns]
    return _table(header, rows, numeric)


def _leaf_group_table(caption: str, rows: dict) -> list[str]:
    """Rows (name -> leaf dict with the same keys) as one table, a column per key."""
    columns = []
    for row in rows.values():
        columns += [key for key in row if key not in columns]
    header = [caption] + [label(column) for column in columns]
    body = [[str(name)] + [format_value(column, row.get(column)) for column in columns] for name, row in rows.items()]
    numeric = [False] + [all(_is_number(r.get(c)) or r.get(c) is None for r in rows.values()) for c in columns]
    return _table(header, body, numeric)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _two_column(caption: str, items) -> list[str]:
    items = list(items)
    numeric = all(_is_number(value) or value is None for _, value in items)
    return _table([caption, "value"], [[label(key), format_value(key, value)] for key, value in items],
                  [False, numeric])


def render_mapping(mapping: dict, caption: str = "", level: int = 0) -> list[str]:
    """Markdown for a benchmark's dict, in the dict's order.

    Scalars that are measurements (floats, or keys with a unit such as ``_ms``) go into a
    ``figure | value`` table, other scalars into a parameters line; sibling dicts of
    scalars with the same keys become one table (a row per dict, a column per key), a
    lone one a two-column table; lists of dicts become tables; deeper dicts recurse
    under a bold caption.
    """
    parameters, figures, blocks, groups = [], [], [], {}
    for key, value in mapping.items():
        if isinstance(value, list) and value and all(isinstance(item, dict) for item in value):
            blocks.append(("records", key, value))
        elif _is_scalar(value) or (isinstance(value, list) and all(_is_scalar(item) for item in value)):
            (figures if is_figure(key, value) else parameters).append((key, value))
        elif _is_leaf(value):
            keys = tuple(value)
            if keys not in groups:
                groups[keys] = {}
                blocks.append(("group", keys, groups[keys]))
            groups[keys][key] = value
        elif isinstance(value, dict) and value:
            blocks.append(("nested", key, value))
        else:
            parameters.append((key, value))
    lines = [f"**{caption}**", ""] if caption and level else []
    if parameters:
        lines += ["Parameters: " + "; ".join(f"{key} = {format_value(key, value)}" for key, value in parameters), ""]
    if figures:
        lines += _two_column("figure", figures)
    for kind, key, value in blocks:
        if kind == "records":
            lines += _records_table(str(key), value)
        elif kind == "group" and len(value) == 1:
            (name, row), = value.items()
            lines += _two_column(str(name), row.items())
        elif kind == "group":
            lines += _leaf_group_table(caption.split(".")[-1] if caption else "case", value)
        else:
            lines += render_mapping(value, f"{caption}.{key}" if caption else str(key), level + 1)
    return lines


def _flatten(mapping: dict, prefix: str = "") -> list[tuple[str, object]]:
    items = []
    for key, value in mapping.items():
        path = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            items += _flatten(value, path)
        else:
            items.append((path, value))
    return items


def lookup(result: dict, path: str):
    """``result["a"]["b"]`` for ``path == "a.b"``, or None."""
    value = result
    for part in path.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def derived_ratios(benchmark: Benchmark, result: dict) -> list[tuple[str, float, float, float]]:
    """``(label, numerator, denominator, ratio)`` for the benchmark's ``ratios`` found in ``result``."""
    rows = []
    for name, numerator_path, denominator_path in benchmark.ratios:
        numerator, denominator = lookup(result, numerator_path), lookup(result, denominator_path)
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (numerator, denominator)) \
                and denominator:
            rows.append((name, float(numerator), float(denominator), float(numerator) / float(denominator)))
    return rows


def headline_rows(benchmark: Benchmark, result: dict) -> list[dict]:
    """The benchmark's headline figures found in ``result``: ``what, value, unit, ratio``."""
    rows = []
    for what, path, ratio_spec in benchmark.headline:
        value = lookup(result, path)
        if not _is_number(value):
            continue
        ratio = None
        if ratio_spec == "@paper":
            ratio = float(value) / PAPER_HEAD_MS
        elif isinstance(ratio_spec, str):
            ratio = lookup(result, ratio_spec)
        elif ratio_spec:
            numerator, denominator = (lookup(result, part) for part in ratio_spec)
            if _is_number(numerator) and _is_number(denominator) and denominator:
                ratio = float(numerator) / float(denominator)
        rows.append({"what": what, "path": path, "value": value, "unit": _unit(path.split(".")[-1]) or "",
                     "ratio": ratio if _is_number(ratio) else None})
    return rows


def head_timings(result: dict) -> list[tuple[str, float]]:
    """Median head-per-video timings of a models result (path mentions ``head``, in ms, not training)."""
    found = []
    for path, value in _flatten(result):
        lowered = path.lower()
        last = path.split(".")[-1].lower()
        if ("head" in lowered and _unit(last) == "ms" and "median" in last and isinstance(value, (int, float))
                and not isinstance(value, bool) and not any(word in lowered for word in ("train", "fit", "epoch"))):
            found.append((path, float(value)))
    return found


def paper_caveat(result: dict) -> list[str]:
    """The paper's 57.17 ms beside each head timing, with the hardware caveat."""
    timings = head_timings(result)
    lines = [f"**Paper, for comparison:** {PAPER_HEAD_MS} ms per video on {PAPER_DEVICE}, "
             "head on precomputed embeddings, excluding pre-processing (Section 5). Different "
             "hardware and framework version (Keras 2 on a GPU there), so the ratio says how this "
             "machine compares, not whether the code is faster.", ""]
    if timings:
        rows = [[path, format_number(value), f"{PAPER_HEAD_MS}", format_value("ratio", value / PAPER_HEAD_MS)]
                for path, value in timings]
        lines += _table(["head timing", "this machine (ms)", "paper (ms)", "this / paper"], rows,
                        [False, True, True, True])
    return lines


def render_markdown(suite: dict) -> str:
    """The whole ``results.md``."""
    quick = suite.get("quick")
    lines = ["# StaDNet-Keras benchmark results", "",
             f"Written by `{suite.get('command', 'stadnet bench')}` on {suite.get('finished') or suite.get('started')}."
             + (" **Quick mode**: small repeat counts, the figures are indicative only." if quick else ""),
             "Every figure is a median over repeats (after warm-up); a ratio compares two ways timed in the "
             "same run, on this machine. `results.json` beside this file holds the unrounded figures.", "",
             "## Machine", ""]
    lines += _table(["", ""], [[key, format_value(key, value)] for key, value in suite["machine"].items()])
    headline = [(name, row) for name, record in suite["benchmarks"].items() for row in record.get("headline", [])]
    if headline:
        lines += ["## Headline figures", "",
                  "Medians from the sections below; a ratio compares two ways measured in the same run "
                  "(the head's ratio to the paper is the exception: different hardware, see the caveat).", ""]
        lines += _table(["benchmark", "what", "value", "unit", "ratio"],
                        [[name, row["what"], format_value(row["path"].split(".")[-1], row["value"]), row["unit"],
                          "–" if row["ratio"] is None else format_value("ratio", float(row["ratio"]))]
                         for name, row in headline], [False, False, True, False, True])
    lines += ["## Summary", ""]
    rows = []
    for name, record in suite["benchmarks"].items():
        status = record.get("status", "?")
        note = ("" if status == "ok" else record.get("error", "")) or ""
        if record.get("reused"):
            note = (note + " " if note else "") + "(reused from an earlier run, --resume)"
        rows.append([f"[{name}](#{_anchor(name, record)})", record.get("title", ""), status,
                     format_number(record.get("seconds") or 0.0), format_value("note", note)])
    lines += _table(["benchmark", "what", "status", "wall time (s)", "note"], rows,
                    [False, False, False, True, False])
    for name, record in suite["benchmarks"].items():
        lines += [f"## {name}: {record.get('title', '')}", ""]
        description = record.get("description")
        if description:
            lines += [description, ""]
        call = ", ".join(f"{key}={value!r}" for key, value in (record.get("kwargs") or {}).items())
        called = (f"called through the runner's adapter as `{record['adapter']}(module, {call})`"
                  if record.get("adapter") else f"called as `run({call})`")
        lines += [f"Module `benchmarks/{record.get('module')}`, {called}, "
                  f"{format_number(record.get('seconds') or 0.0)} s wall time."
                  + (f" Arguments not taken by this `run()`: {', '.join(record['ignored_kwargs'])}."
                     if record.get("ignored_kwargs") else ""), ""]
        if record.get("status") == "skipped":
            lines += [f"**Skipped:** {format_value('error', record.get('error', ''))}", ""]
            continue
        if record.get("status") != "ok":
            lines += [f"**Failed:** `{format_value('error', record.get('error', 'unknown error'))}`", ""]
            tail = record.get("traceback") or record.get("log_tail")
            if tail:
                lines += ["<details><summary>output</summary>", "", "```", _tail(tail, 25), "```", "", "</details>", ""]
            continue
        lines += render_mapping(record["result"])
        if record.get("ratios"):
            lines += ["Ratios of two medians above, from this same run (computed by the runner):", ""]
            lines += _table(["comparison", "numerator (ms)", "denominator (ms)", "ratio (×)"],
                            [[row["comparison"], format_number(row["numerator"]), format_number(row["denominator"]),
                              format_value("ratio", row["ratio"])] for row in record["ratios"]],
                            [False, True, True, True])
        if name == "models":
            lines += paper_caveat(record["result"])
    return "\n".join(lines).rstrip() + "\n"


def _anchor(name: str, record: dict) -> str:
    """GitHub's heading anchor of ``## name: title``."""
    text = f"{name}: {record.get('title', '')}".lower()
    kept = "".join(character for character in text if character.isalnum() or character in " -_")
    return kept.replace(" ", "-")


# --------------------------------------------------------------------------- the suite
def select(only=None, benchmarks=BENCHMARKS) -> list[Benchmark]:
    """The benchmarks named in ``only`` (names or module stems, list or comma-separated), all when None."""
    if not only:
        return list(benchmarks)
    if isinstance(only, str):
        only = [only]
    wanted = [item.strip() for entry in only for item in str(entry).split(",") if item.strip()]
    by_name = {}
    for benchmark in benchmarks:
        by_name[benchmark.name] = by_name[benchmark.stem] = by_name[benchmark.filename] = benchmark
    unknown = [item for item in wanted if item not in by_name]
    if unknown:
        raise ValueError(f"--only: unknown benchmark(s) {', '.join(unknown)}; expected some of "
                         f"{', '.join(b.name for b in benchmarks)}. Received: {','.join(wanted)}")
    chosen = []
    for item in wanted:
        if by_name[item] not in chosen:
            chosen.append(by_name[item])
    return chosen


def resolve_run(stream_run=None) -> Path | None:
    """The trained run for the benchmarks that need one: ``stream_run``, else ``demo_output/train`` if made."""
    from stadnet_keras.training.run_directory import MODEL_ORDER, RunDirectory

    if stream_run:
        path = Path(stream_run)
        if not RunDirectory(path).has_model():
            raise ValueError(f"--stream-run {path}: not a training run directory (no {', '.join(MODEL_ORDER)}). "
                             f"Received: {path}")
        return path.resolve()
    return DEFAULT_RUN if RunDirectory(DEFAULT_RUN).has_model() else None


def run_suite(only=None, quick: bool = False, out=None, json_path=None, resume: bool = False,
              timeout_s: float | None = None, verbose: bool = False, probe_gpu: bool = True, stream_run=None,
              benchmarks=BENCHMARKS, directory=BENCHMARKS_DIR, command: str | None = None,
              progress: bool = True) -> dict:
    """Run the benchmarks, each in its own process, and write ``out`` (Markdown) and ``json_path``.

    Args:
        only: names (``pose``, ``depth``, ...) or module stems to run; all when None.
        quick: small repeat counts (the whole suite in a few minutes).
        out: Markdown file (default ``benchmarks/results.md``).
        json_path: JSON file (default: ``out`` with the suffix ``.json``).
        resume: reuse the figures of benchmarks already measured, with the same
            arguments, in an existing ``json_path``.
        timeout_s: wall-clock limit per benchmark (default: each benchmark's own).
        stream_run: trained run for the streaming benchmark (default ``demo_output/train``
            when ``make demo`` has written it; without one that benchmark is skipped).
        verbose: let the benchmarks' output through instead of capturing it.
        probe_gpu: ask TensorFlow (in a child process) which GPUs it sees.
        benchmarks, directory: the suite and the folder of its modules (tests use their own).
        command: the command line recorded in the files.
        progress: show a progress bar on stderr.

    Returns:
        The suite dict written to ``json_path``: ``machine``, ``benchmarks`` (name ->
        record with ``status``, ``result`` or ``error``, ``seconds``), ``quick``, dates.
    """
    chosen = select(only, benchmarks)
    trained_run = resolve_run(stream_run) if any(b.needs_run for b in chosen) else None
    out = Path(out) if out else DEFAULT_OUT
    json_path = Path(json_path) if json_path else out.with_suffix(".json")
    earlier = {}
    if resume and json_path.exists():
        try:
            earlier = json.loads(json_path.read_text(encoding="utf-8")).get("benchmarks", {})
        except ValueError:
            earlier = {}
    suite = {"version": RESULTS_VERSION, "command": command or "stadnet bench", "quick": bool(quick),
             "started": _now(), "finished": None, "machine": describe_machine(probe_gpu=probe_gpu),
             "benchmarks": {}}
    from stadnet_keras.progress import progress_bar

    bar = progress_bar(total=len(chosen), unit="benchmark", desc="benchmarks") if progress else None
    for benchmark in chosen:
        if bar is not None:
            bar.set_postfix_str(benchmark.name)
        previous = earlier.get(benchmark.name)
        extra = {"run_dir": str(trained_run)} if benchmark.needs_run and trained_run else {}
        requested = jsonable({**benchmark.kwargs(quick), **extra})
        if benchmark.needs_run and trained_run is None:
            record = {"title": benchmark.title, "module": benchmark.filename, "quick": bool(quick),
                      "requested_kwargs": requested, "kwargs": requested, "started": _now(), "seconds": 0.0,
                      "status": "skipped",
                      "error": f"needs a trained run: run `make demo` (writes {DEFAULT_RUN}) or pass --stream-run DIR"}
        elif (previous and previous.get("status") == "ok" and previous.get("quick") == bool(quick)
                and previous.get("module") == benchmark.filename and previous.get("requested_kwargs") == requested):
            record = {**previous, "reused": True}
        else:
            record = run_benchmark(benchmark, quick=quick, timeout_s=timeout_s, verbose=verbose, directory=directory,
                                   extra_kwargs=extra)
        record["description"] = benchmark.description
        if record.get("status") == "ok":
            record["headline"] = headline_rows(benchmark, record["result"])
            record["ratios"] = [{"comparison": label_, "numerator": numerator, "denominator": denominator,
                                 "ratio": ratio}
                                for label_, numerator, denominator, ratio in derived_ratios(benchmark, record["result"])]
        suite["benchmarks"][benchmark.name] = record
        message = f"{benchmark.name}: {record['status']} ({record.get('seconds') or 0:.1f} s)"
        if record["status"] != "ok":
            message += f" - {record.get('error', '')}"
        (bar.write(message, file=sys.stderr) if bar is not None else print(message, file=sys.stderr))
        atomic_write_text(json_path, json.dumps(jsonable(suite), indent=1) + "\n")  # after every benchmark
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    suite["finished"] = _now()
    atomic_write_text(json_path, json.dumps(jsonable(suite), indent=1) + "\n")
    atomic_write_text(out, render_markdown(suite) + kept_sections(out))
    return suite


#: The line in ``results.md`` after which the sections of benchmarks run by hand (each
#: with its own command and load averages) follow; ``run_suite`` keeps them.
KEPT_MARKER = "<!-- sections below come from benchmarks run on their own (each gives its command); make bench keeps them -->"


def kept_sections(path) -> str:
    """The marker line and what follows it in the existing ``path`` ("" when absent).

    Example:
        >>> kept_sections("/nonexistent.md")
        ''
    """
    path = Path(path)
    if not path.is_file():
        return ""
    text = path.read_text(encoding="utf-8")
    start = text.find(KEPT_MARKER)
    return "" if start < 0 else "\n" + text[start:]


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet bench`` (and of ``python benchmarks/run_all.py``)."""
    names = ", ".join(benchmark.name for benchmark in BENCHMARKS)
    parser.add_argument("--quick", action="store_true", help="small repeat counts (the suite in a few minutes)")
    parser.add_argument("--only", default=None, metavar="NAME,...", help=f"run only these benchmarks ({names})")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="Markdown file (default: benchmarks/results.md)")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="JSON file of the figures (default: --out with the suffix .json)")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the benchmarks already measured (same mode) in the JSON file")
    parser.add_argument("--timeout", type=float, default=None, metavar="SECONDS",
                        help="wall-clock limit per benchmark (default: each benchmark's own)")
    parser.add_argument("--stream-run", default=None, metavar="RUN_DIR",
                        help="trained run for the streaming benchmark (default: demo_output/train from `make demo`)")
    parser.add_argument("--verbose", action="store_true", help="show the benchmarks' own output")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")


def run_from_args(args, command: str | None = None) -> int:
    """Run the suite from parsed arguments; 0 when every benchmark succeeded, 1 otherwise."""
    if getattr(args, "list", False):
        for benchmark in BENCHMARKS:
            present = "" if (BENCHMARKS_DIR / benchmark.filename).is_file() else "  (module missing)"
            print(f"{benchmark.name:<10} {benchmark.filename:<20} {benchmark.title}{present}")
        return 0
    if args.timeout is not None and args.timeout <= 0:
        raise ValueError(f"--timeout must be positive. Received: {args.timeout}")
    suite = run_suite(only=args.only, quick=args.quick, out=args.out, json_path=args.json, resume=args.resume,
                      timeout_s=args.timeout, verbose=args.verbose, stream_run=getattr(args, "stream_run", None),
                      command=command)
    out = Path(args.out)
    records = suite["benchmarks"]
    failed = [name for name, record in records.items() if record["status"] == "failed"]
    skipped = [name for name, record in records.items() if record["status"] == "skipped"]
    print(f"wrote {out} and {Path(args.json) if args.json else out.with_suffix('.json')}"
          + (f"; failed: {', '.join(failed)}" if failed else "; no benchmark failed")
          + (f"; skipped: {', '.join(skipped)}" if skipped else ""), file=sys.stderr)
    return 1 if failed else 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--worker"]:
        worker = argparse.ArgumentParser(prog="run_all.py --worker")
        worker.add_argument("--worker", required=True)
        worker.add_argument("--kwargs", default="{}")
        worker.add_argument("--result", required=True)
        worker.add_argument("--adapter", default=None)
        args = worker.parse_args(argv)
        return _worker(args.worker, args.kwargs, args.result, args.adapter)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    configure_parser(parser)
    args = parser.parse_args(argv)
    try:
        return run_from_args(args, command="python benchmarks/run_all.py " + " ".join(argv))
    except ValueError as error:
        print(f"run_all.py: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
