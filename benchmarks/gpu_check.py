"""GPU check: the figures the all-of-IsoGD projection assumes, measured on the machine it runs on.

    benchmarks/gpu_check.sh [--out DIR] [--config chalearn] [--set key=value ...] [--embed-batches 40]
        [--train-steps 30] [--prepare-videos 40] [--workers auto] [--precisions float32,mixed_float16]

Written for one GPU (``benchmarks/gpu_check.sh``: under 5 minutes there); it runs on a CPU
too, slower, with small counts and sizes (``--set prepare.crop_size=75 --embed-batches 1``,
as the test does). Three measurements, one after the other (the order of the projection's
stages on one machine: prepare on the CPU, then the CNN and training on the GPU):

1. **embed**: the static detector (Inception V3 at ``prepare.crop_size``, 224 px for
   ``chalearn``; random weights: the cost does not depend on them) on
   ``--embed-batches`` batches of ``static_detector.embed_batch_size`` (64) crops through
   :func:`stadnet_keras.data.embed.embed_frames`, the path of ``stadnet embed`` (uint8 ->
   float on the host, one ``predict_on_batch`` a batch): crops per second, once in float32
   and once under ``keras.mixed_precision`` ``mixed_float16`` (a fresh model each; the
   first batch, which traces the graph, is timed apart);
2. **head training**: the head of the config's ``model`` section (``chalearn``: 3 x LSTM
   1024, fusion 1024, pose 256, dynamic 512, 249 classes, T = 40; these widths are the
   authors' released code's, the paper states no widths) at ``training.batch_size`` (32,
   not given in the paper), compiled as the trainer compiles it (Adam with the old Keras
   decay, sparse cross-entropy), ``train_on_batch`` on random embeddings: median step
   time and videos per second, float32 and ``mixed_float16``;
3. **prepare**: ``stadnet prepare`` (the command, MediaPipe backend unless ``--pose-root``)
   of the first ``--prepare-videos`` clips of an IsoGD-layout folder (default the real
   sample ``../shared/data/isogd_sample``) with ``--workers``: the start-up-free rate
   (frames finished after the first video per second, as videos/s at the clips' mean
   length: :func:`_finished_videos`), and videos/s and CPU-seconds per video of the whole
   command, start-up of the command and its workers included.

Writes ``gpu_check.json`` (every figure, the device, the load average before and after each
stage) and ``gpu_check.md`` (a Markdown section for ``benchmarks/results.md``) into ``--out``;
``benchmarks/project_isogd.py --gpu-check OUT/gpu_check.json`` then projects from these
figures instead of the assumed GPU speed-up.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]
if str(PROJECT) not in sys.path:
    sys.path.insert(0, str(PROJECT))
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

PRECISIONS = ("float32", "mixed_float16")
SAMPLE = PROJECT.parent / "shared" / "data" / "isogd_sample"
NUM_CLASSES = 249


def device() -> dict:
    """The accelerator TensorFlow sees (or the CPU), the cores and the host."""
    import keras
    import tensorflow as tf

    gpus = tf.config.list_physical_devices("GPU")
    cpu = platform.processor() or platform.machine()
    if Path("/proc/cpuinfo").is_file():
        cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                    if line.startswith("model name")), cpu)
    name = (tf.config.experimental.get_device_details(gpus[0]).get("device_name", gpus[0].name) if gpus
            else f"CPU only: {cpu}")
    return {"device": name, "gpus": len(gpus), "cores": len(os.sched_getaffinity(0)), "host": platform.node(),
            "tensorflow": tf.__version__, "keras": keras.__version__}


class _Policy:
    """``with _Policy("mixed_float16"):`` the global Keras dtype policy for the block, float32 after."""

    def __init__(self, name: str):
        if name not in PRECISIONS:
            raise ValueError(f"--precisions takes {', '.join(PRECISIONS)}. Received: {name!r}")
        self.name = name

    def __enter__(self):
        import keras

        keras.mixed_precision.set_global_policy(self.name)

    def __exit__(self, *exc):
        import keras

        keras.mixed_precision.set_global_policy("float32")


def embed_throughput(size: int, batch_size: int, batches: int, precision: str, seed: int = 0) -> dict:
    """Crops per second of the static detector through ``embed_frames`` (stage 1 of the module docstring)."""
    import keras

    from stadnet_keras.data.embed import embed_frames
    from stadnet_keras.models.static_detector import build_static_detector

    crops = np.random.default_rng(seed).integers(1, 256, (batches * batch_size, size, size, 3), dtype=np.uint8)
    with _Policy(precision):
        keras.utils.set_random_seed(seed)
        detector = build_static_detector(size, weights=None)  # the crop size: first argument
        started = time.perf_counter()
        embed_frames(detector, crops[:batch_size], batch_size=batch_size)  # traces the graph
        first = time.perf_counter() - started
        started = time.perf_counter()
        embeddings, _ = embed_frames(detector, crops, batch_size=batch_size)
        seconds = time.perf_counter() - started
    if not np.isfinite(embeddings).all():
        raise RuntimeError(f"embed ({precision}): non-finite embeddings. Received: {np.isnan(embeddings).sum()} NaN")
    return {"crops_per_s": len(crops) / seconds, "crops": len(crops), "seconds": seconds, "first_batch_s": first,
            "batch_size": batch_size, "size": size}


def head_arguments(config) -> dict:
    """The head's constructor arguments from a config's ``model`` section (``null`` widths as ``chalearn`` data)."""
    arguments = dataclasses.asdict(config.model)
    arguments["rnn_units"] = tuple(arguments["rnn_units"])
    arguments["sequence_length"] = arguments["sequence_length"] or config.prepare.sequence_length
    arguments["embedding_dim"] = arguments["embedding_dim"] or 1024
    arguments["pose_dim"] = arguments["pose_dim"] or 129
    return arguments


def head_training(config, steps: int, precision: str, seed: int = 0) -> dict:
    """Median ``train_on_batch`` step of the config's head at ``training.batch_size`` (stage 2)."""
    import keras

    from stadnet_keras.meters import timing_stats
    from stadnet_keras.models.stadnet import StaDNetHead
    from stadnet_keras.training.compiling import compile_for_fit
    from stadnet_keras.training.phases import make_optimizer

    arguments = head_arguments(config)
    batch = int(config.training.batch_size)
    rng = np.random.default_rng(seed)
    steps_shape = (batch, arguments["sequence_length"])
    inputs = {"left_embedding": np.abs(rng.normal(size=(*steps_shape, arguments["embedding_dim"]))).astype("float32"),
              "right_embedding": np.abs(rng.normal(size=(*steps_shape, arguments["embedding_dim"]))).astype("float32"),
              "pose": rng.normal(size=(*steps_shape, arguments["pose_dim"])).astype("float32")}
    labels = rng.integers(0, NUM_CLASSES, batch).astype("int32")
    with _Policy(precision):
        keras.utils.set_random_seed(seed)
        head = StaDNetHead(NUM_CLASSES, **arguments)
        compile_for_fit(head, make_optimizer(config.training.learning_rate, config.training.decay),
                        "sparse_categorical_crossentropy", ["accuracy"])
        targets = {"dynamic_gesture": labels} if isinstance(head.output, dict) else labels
        started = time.perf_counter()
        head.train_on_batch(inputs, targets)  # traces the train step
        first = time.perf_counter() - started
        times = []
        for _ in range(steps):
            started = time.perf_counter()
            loss = head.train_on_batch(inputs, targets)
            times.append(time.perf_counter() - started)
    loss = float(np.ravel(loss)[0])
    if not np.isfinite(loss):
        raise RuntimeError(f"head training ({precision}): the loss is not finite. Received: {loss}")
    stats = timing_stats([1000.0 * value for value in times])
    return {"step_ms": stats["median"], "step_ms_p95": stats["p95"], "videos_per_s": batch * 1000.0 / stats["median"],
            "steps": steps, "first_step_s": first, "batch_size": batch, "parameters": int(head.count_params()),
            "widths": {key: arguments[key] for key in ("rnn_units", "cell", "fusion_units", "pose_units",
                                                       "dynamic_units", "sequence_length", "embedding_dim")}}


def _clip_root(root: Path, source: Path, videos: int) -> list[str]:
    """``root`` as an IsoGD folder holding the first ``videos`` lines of ``source``'s train list (links)."""
    lines = [line for line in (source / "train_list.txt").read_text().splitlines() if line.strip()][:videos]
    for line in lines:
        target = root / line.split()[0]
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to((source / line.split()[0]).resolve())
    (root / "train_list.txt").write_text("".join(f"{line}\n" for line in lines))
    return lines


def _finished_videos(parts: Path) -> list[tuple[float, int]]:
    """``(time finished, frames)`` of each video of a ``--keep-parts`` run, in finishing order.

    A part file is written when its video is finished (its modification time), and holds the
    video's frame count (``length``). The frames finished after the first video over the
    time since then give a start-up-free rate that the longest-first order of the workers
    does not flatter (a rate in videos would: the short clips come last).
    """
    from stadnet_keras.data.hdf5 import open_hdf5

    finished = []
    for path in parts.glob("*.h5"):
        with open_hdf5(path, required=("length",), what="part file") as handle:
            finished.append((path.stat().st_mtime, int(handle["length"][0])))
    return sorted(finished)


def prepare_throughput(work: Path, clips: Path, videos: int, workers: str, config: str, overrides, pose_root=None) -> dict:
    """``stadnet prepare`` of the first ``videos`` clips of ``clips`` with ``workers`` (stage 3)."""
    root = work / "clips"
    lines = _clip_root(root, clips, videos)
    out = work / "prepared.h5"
    argv = [sys.executable, "-m", "stadnet_keras.cli", "prepare", "--isogd", str(root), "--split", "official",
            "--config", config, "--out", str(out), "--workers", str(workers), "--no-progress", "--allow-failures",
            "--restart", "--keep-parts"]
    argv += [item for override in overrides for item in ("--set", override)]
    argv += ["--pose-root", str(pose_root)] if pose_root else []
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started, clock = time.perf_counter(), time.time()
    result = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(PROJECT), *filter(None, [os.environ.get("PYTHONPATH")])])})
    seconds = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        raise RuntimeError(f"stadnet prepare exited {result.returncode}: {result.stderr.strip()[-400:]}")
    summary = [line for line in result.stdout.splitlines() if line.startswith("prepare: ") and " done, " in line][-1]
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    finished = _finished_videos(Path(f"{out}.parts"))
    frames_per_s = None
    if len(finished) > 1 and finished[-1][0] > finished[0][0]:
        frames_per_s = sum(frames for _, frames in finished[1:]) / (finished[-1][0] - finished[0][0])
    mean_frames = float(np.mean([frames for _, frames in finished])) if finished else None
    return {"videos": len(lines), "finished": len(finished), "workers": workers, "seconds": seconds,
            "videos_per_s": len(lines) / seconds, "steady_frames_per_s": frames_per_s, "mean_frames": mean_frames,
            "steady_videos_per_s": frames_per_s / mean_frames if frames_per_s else None,
            "first_video_s": finished[0][0] - clock if finished else None,
            "cpu_seconds_per_video": cpu / len(lines), "cores_used": cpu / seconds,
            "backend": "openpose json" if pose_root else "mediapipe", "summary": summary}


def run(args) -> dict:
    """Every stage of the module docstring; the figures."""
    from stadnet_keras.config import load_config

    config = load_config(args.config, args.set)
    precisions = [item for item in args.precisions.split(",") if item]
    figures = {"device": device(), "config": args.config, "overrides": list(args.set), "load_average": {},
               "started": time.strftime("%Y-%m-%d %H:%M:%S")}

    def stage(name, function, *arguments):
        before = os.getloadavg()[0]
        print(f"gpu_check: {name} ...", flush=True)
        value = function(*arguments)
        figures["load_average"][name] = [before, os.getloadavg()[0]]
        return value

    if args.prepare_videos > 0:
        clips = Path(args.clips)
        if not (clips / "train_list.txt").is_file():
            print(f"gpu_check: no clips at {clips} (train_list.txt): prepare not measured", flush=True)
            figures["prepare"] = None
        else:
            with tempfile.TemporaryDirectory(prefix="gpu_check_") as work:
                figures["prepare"] = stage("prepare", prepare_throughput, Path(work), clips, args.prepare_videos,
                                           args.workers, args.config, args.set, args.pose_root)
    figures["embed"] = {precision: stage(f"embed {precision}", embed_throughput, config.prepare.crop_size,
                                         config.static_detector.embed_batch_size, args.embed_batches, precision)
                        for precision in precisions}
    figures["head_training"] = {precision: stage(f"head training {precision}", head_training, config,
                                                 args.train_steps, precision) for precision in precisions}
    figures["finished"] = time.strftime("%Y-%m-%d %H:%M:%S")
    return figures


def markdown(figures: dict) -> str:
    """A ``benchmarks/results.md`` section of the figures."""
    machine = figures["device"]
    loads = figures["load_average"]
    lines = [f"### GPU check: {machine['device']} ({machine['cores']} cores, TensorFlow {machine['tensorflow']}, "
             f"Keras {machine['keras']}), {figures['started']}", "",
             f"`benchmarks/gpu_check.sh --config {figures['config']}"
             + "".join(f" --set {item}" for item in figures["overrides"]) + "`; 1-minute load average before / after "
             "each stage in the last column.", "",
             "| stage | precision | figure | setting | load |", "|---|---|---:|---|---|"]
    for precision, embed in figures["embed"].items():
        lines.append(f"| embed ({embed['size']}-px Inception V3, `embed_frames`) | {precision} | "
                     f"**{embed['crops_per_s']:.0f} crops/s** | {embed['crops']} crops, batch {embed['batch_size']}; "
                     f"first batch {embed['first_batch_s']:.1f} s | {_load(loads, f'embed {precision}')} |")
    for precision, head in figures["head_training"].items():
        widths = head["widths"]
        lines.append(f"| head training step ({len(widths['rnn_units'])} x {widths['cell'].upper()} "
                     f"{widths['rnn_units'][0]}, {head['parameters'] / 1e6:.1f} M) | {precision} | "
                     f"**{head['step_ms']:.1f} ms** = {head['videos_per_s']:.0f} videos/s | batch {head['batch_size']}, "
                     f"median of {head['steps']} steps (p95 {head['step_ms_p95']:.1f} ms) | "
                     f"{_load(loads, f'head training {precision}')} |")
    prepare = figures.get("prepare")
    if prepare:
        steady = prepare["steady_videos_per_s"]
        lines.append(f"| `stadnet prepare` ({prepare['backend']}, CPU) | - | **{_rate(steady)} videos/s** after the first "
                     f"video ({prepare['first_video_s']:.0f} s in; {_rate(prepare['steady_frames_per_s'])} frames/s at "
                     f"{prepare['mean_frames']:.0f} frames a clip); {prepare['videos_per_s']:.2f} videos/s and "
                     f"{prepare['cpu_seconds_per_video']:.2f} CPU-s/video start-up included | {prepare['videos']} "
                     f"clip{'s' * (prepare['videos'] != 1)}, --workers {prepare['workers']}, {prepare['cores_used']:.1f} "
                     f"cores busy | {_load(loads, 'prepare')} |")
    else:
        lines.append("| `stadnet prepare` | - | not measured (no clips) | | |")
    return "\n".join(lines) + "\n"


def _rate(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def _load(loads: dict, name: str) -> str:
    before, after = loads.get(name, (float("nan"), float("nan")))
    return f"{before:.1f} / {after:.1f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(PROJECT / "benchmarks" / "out" / "gpu_check"),
                        help="folder of gpu_check.json and gpu_check.md (default benchmarks/out/gpu_check)")
    parser.add_argument("--config", default="chalearn", help="preset or YAML: crop size, embed batch, head, batch")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (repeatable)")
    parser.add_argument("--embed-batches", type=int, default=40, help="timed detector batches per precision")
    parser.add_argument("--train-steps", type=int, default=30, help="timed head training steps per precision")
    parser.add_argument("--precisions", default=",".join(PRECISIONS), help="float32, mixed_float16 or both")
    parser.add_argument("--prepare-videos", type=int, default=40, help="clips prepared (0: skip prepare)")
    parser.add_argument("--workers", default="auto", help="prepare --workers (a count or auto)")
    parser.add_argument("--clips", default=str(SAMPLE), help="IsoGD-layout folder with train_list.txt (default: the sample)")
    parser.add_argument("--pose-root", default=None, help="OpenPose JSON of the clips (default: MediaPipe)")
    args = parser.parse_args(argv)
    for name in ("embed_batches", "train_steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1. Received: {getattr(args, name)}")

    figures = run(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from stadnet_keras.io import atomic_write_json, atomic_write_text

    atomic_write_json(out / "gpu_check.json", figures)
    section = markdown(figures)
    atomic_write_text(out / "gpu_check.md", section)
    print(section)
    print(f"gpu_check: wrote {out / 'gpu_check.json'} and {out / 'gpu_check.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
