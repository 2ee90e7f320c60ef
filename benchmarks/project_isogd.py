"""All of IsoGD on paper and in simulation: measured per-video costs -> wall time and disk for 47,933 videos.

    .venv/bin/python benchmarks/project_isogd.py [--videos 100] [--embed-videos 12] [--real-videos 6] [--json out.json]
        [--gpu-check benchmarks/out/gpu_check/gpu_check.json]

Simulation, on a synthetic set of the real IsoGD geometry (320 x 240, 10 fps, 32-48
frames; ``stadnet_keras.data.synthetic`` with its OpenPose JSON, so no MediaPipe), every
stage in this process, one worker, CPU-seconds by ``time.process_time`` (all threads):

1. ``prepare`` at 224-px crops with ``crop_encoding`` lzf, png and jpeg (quality 90):
   CPU-s and bytes per video;
2. ``prepare --embed`` with a 224-px Inception V3 detector (random weights: the cost
   does not depend on them) on the first ``--embed-videos`` videos, and ``stadnet embed``
   of the lzf file on the same videos: CPU-s per video, bytes per video;
3. one training epoch of the paper-size head (3 x LSTM 1024, T = 40, batch 16; the widths are the
   authors' released code's, the paper states none) on the
   embeddings of all videos (embeddings copied to the size of the set): CPU-s per video;
4. ``--shard 1/2`` + ``--shard 2/2`` + ``stadnet merge`` of the jpeg store: merge seconds per video;
5. reading: decode cost per crop (JPEG / PNG) against reading the LZF arrays.

Real clips (``../shared/data/isogd_sample``, skipped when absent): ``prepare`` with the
MediaPipe backend at 224 px on ``--real-videos`` clips (the cost that dominates), and the
bytes per video and PSNR of their crops re-encoded as JPEG / PNG.

Projection (printed as Markdown tables, each figure's source under them: measured here,
measured by ``benchmarks/gpu_check.sh`` on the machine it ran on, or assumed): see
:func:`project`. Without ``--gpu-check`` the GPU machine's figures are assumed (a GPU 20x
this CPU on the CNN and the head, prepare scaling linearly to 14 workers); with
``--gpu-check gpu_check.json`` they are that run's measured embed crops/s, head-training
videos/s and prepare videos/s. Nothing is written into the project (``--out``, default a
temporary folder).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

#: Videos of ChaLearn IsoGD (train 35,878 + valid 5,784 + test 6,271).
ISOGD_VIDEOS = 47_933
#: Measured on an idle 2-core machine (results.md "prepare: workers, assembly and disk"): two
#: workers kept 1.95-1.97 cores busy, 1.56x (median) one worker; one worker used 1.15-1.30 cores.
CORES_TWO_WORKERS = 1.96
CORES_PER_WORKER = 1.15
#: The stated GPU machine: 16 cores, 14 prepare workers (``--workers auto`` gives round(16 / 1.15) = 14),
#: CPU-seconds per video assumed to scale linearly to 14 workers (14 x 1.15 = 16.1 cores).
BIG_CORES, BIG_WORKERS = 16, 14
#: Speed-up of the CNN (Inception V3 on the crops) and of head training on one data-centre
#: GPU over this CPU, *assumed*, not measured (no GPU was lent so far; ``benchmarks/gpu_check.sh``
#: measures both, and ``--gpu-check`` replaces this factor by its figures): the paper
#: gives 57.17 ms per video for the head on a GTX 1080 against 446 ms for the same head
#: here (README, export table: 7.8x for a 2016 consumer GPU); we assume 20x for a current
#: one on both the detector and the head. The projection shows how little it matters:
#: with the CNN off the CPU, MediaPipe is the cost.
GPU_SPEEDUP = 20.0


def _cpu() -> float:
    return time.process_time()


def _timed(function, *args, **kwargs):
    """``(result, wall seconds, CPU seconds)`` of one call."""
    wall, cpu = time.perf_counter(), _cpu()
    result = function(*args, **kwargs)
    return result, time.perf_counter() - wall, _cpu() - cpu


def _synthetic_set(root: Path, videos: int, seed: int = 11):
    from stadnet_keras.data.synthetic import write_synthetic_dataset

    per_class = max(1, videos // 4)
    train = max(1, round(per_class * 0.7))
    valid = max(0, round(per_class * 0.15))
    return write_synthetic_dataset(root, classes="2x2", videos_per_class=train, valid_per_class=valid,
                                   test_per_class=max(0, per_class - train - valid), min_frames=32, max_frames=48,
                                   width=320, height=240, fps=10.0, seed=seed, subjects=20)


def _prepare(synth, records, out: Path, encoding: str, size: int, **options):
    from stadnet_keras.config import PreparationConfig
    from stadnet_keras.data.prepare import prepare_dataset

    config = PreparationConfig(crop_size=size, pose_root=synth.root / "pose", crop_encoding=encoding, jpeg_quality=90,
                               embed=options.pop("embed", None))
    return _timed(prepare_dataset, records, out, synth.class_names, config, progress=False, restart=True, **options)


def _decode_cost(path: Path, name: str = "left", crops: int = 400) -> float:
    """Milliseconds to read one crop (decode included), over the first ``crops`` present crops."""
    from stadnet_keras.data.crops_codec import crop_dataset
    from stadnet_keras.data.hdf5 import open_hdf5

    with open_hdf5(path) as handle:
        view = crop_dataset(handle, name)
        count, steps = view.shape[:2]
        rows = min(count, max(1, crops // steps))
        started = time.perf_counter()
        for row in range(rows):
            view[row]
        return 1000.0 * (time.perf_counter() - started) / (rows * steps)


def simulate(out: Path, videos: int, embed_videos: int, size: int = 224) -> dict:
    """Stages 1-5 of the module docstring on the synthetic set; per-video figures."""
    import keras

    from stadnet_keras.commands.prepare import static_detector_file
    from stadnet_keras.data.embed import embed_features
    from stadnet_keras.data.merge import merge_files
    from stadnet_keras.models.static_detector import build_static_detector

    synth, synth_wall, _ = _timed(_synthetic_set, out / "synth", videos)
    records = list(synth.records)
    count = len(records)
    print(f"synthetic set: {count} videos, 320x240, 10 fps ({synth_wall:.0f} s)", flush=True)
    result = {"videos": count, "size": size, "frames": int(sum(record_frames(r) for r in records))}
    for encoding in ("lzf", "png", "jpeg"):
        prepared, wall, cpu = _prepare(synth, records, out / f"{encoding}.h5", encoding, size)
        result[f"prepare_{encoding}"] = {"cpu_per_video": cpu / count, "wall_per_video": wall / count,
                                         "bytes_per_video": prepared.file_bytes / count, "done": prepared.done}
        print(f"prepare {encoding}: {cpu / count:.3f} CPU-s/video, {prepared.file_bytes / count / 1e6:.3f} MB/video",
              flush=True)
    for encoding in ("lzf", "png", "jpeg"):
        result[f"prepare_{encoding}"]["read_ms_per_crop"] = _decode_cost(out / f"{encoding}.h5")

    # --embed against prepare + embed, on the first embed_videos videos
    keras.utils.set_random_seed(0)
    detector_path = out / "detector.keras"
    build_static_detector(crop_size=size, weights=None).save(detector_path)
    embedder = static_detector_file(detector_path)
    settings = embedder.settings(64, size)
    subset = records[:embed_videos]
    embedded, wall, cpu = _prepare(synth, subset, out / "embedded.h5", "lzf", size, embed=settings, embedder=embedder)
    lzf_subset, _, cpu_prepare = _prepare(synth, subset, out / "subset.h5", "lzf", size)
    (_, embed_wall, embed_cpu) = _timed(embed_features, lzf_subset.out, embedder.load(), out / "embeddings.h5",
                                        batch_size=64, progress=False, overwrite=True)
    result["prepare_embed"] = {"videos": len(subset), "cpu_per_video": cpu / len(subset),
                               "bytes_per_video": embedded.file_bytes / len(subset),
                               "cnn_cpu_per_video": (cpu - cpu_prepare) / len(subset)}
    result["embed"] = {"cpu_per_video": embed_cpu / len(subset), "wall_per_video": embed_wall / len(subset),
                       "bytes_per_video": (out / "embeddings.h5").stat().st_size / len(subset)}
    print(f"prepare --embed: {cpu / len(subset):.2f} CPU-s/video ({embedded.file_bytes / len(subset) / 1e3:.0f} kB); "
          f"embed: {embed_cpu / len(subset):.2f} CPU-s/video", flush=True)

    # one epoch of the paper-size head on `count` videos of embeddings
    result["train"] = _train_epoch(out / "embeddings.h5", count)
    print(f"train: {result['train']['cpu_per_video']:.3f} CPU-s/video/epoch", flush=True)

    # shards + merge of the jpeg store
    shards = []
    for index in (1, 2):
        prepared, _, _ = _prepare(synth, records, out / "sharded.h5", "jpeg", size, shard=f"{index}/2")
        shards.append(prepared.out)
    (_, merge_wall, merge_cpu) = _timed(merge_files, shards, out / "merged.h5")
    result["merge"] = {"seconds_per_video": merge_wall / count, "cpu_per_video": merge_cpu / count,
                       "bytes_per_video": (out / "merged.h5").stat().st_size / count}
    print(f"merge: {1000 * merge_wall / count:.2f} ms/video", flush=True)
    return result


def record_frames(record) -> int:
    from stadnet_keras.video import video_info

    return int(video_info(record.path).frame_count)


def _train_epoch(embeddings: Path, videos: int, batch_size: int = 16) -> dict:
    """CPU-s per video of one epoch of the paper-size head (``model.fit``, the trainer's path)."""
    import keras

    from stadnet_keras.data.hdf5 import read_all
    from stadnet_keras.models.stadnet import StaDNetHead

    data = read_all(embeddings)
    repeat = int(np.ceil(videos / len(data["label"])))
    inputs = {name: np.concatenate([data[name].astype(np.float32)] * repeat)[:videos]
              for name in ("left_embedding", "right_embedding", "pose")}
    labels = np.concatenate([np.maximum(data["label"], 0)] * repeat)[:videos].astype(np.int32)
    head = StaDNetHead(num_classes=249, embedding_dim=inputs["left_embedding"].shape[-1])
    head.compile(optimizer=keras.optimizers.Adam(1e-3), loss="sparse_categorical_crossentropy")
    targets = (lambda values: {"dynamic_gesture": values}) if isinstance(head.output, dict) else (lambda values: values)
    warm = {name: value[:batch_size] for name, value in inputs.items()}
    head.fit(warm, targets(labels[:batch_size]), batch_size=batch_size, epochs=1, verbose=0)  # tracing
    (_, wall, cpu) = _timed(head.fit, inputs, targets(labels), batch_size=batch_size, epochs=1, verbose=0)
    return {"videos": videos, "cpu_per_video": cpu / videos, "wall_per_video": wall / videos, "batch_size": batch_size,
            "parameters": int(head.count_params())}


def real_clips(out: Path, data: Path, videos: int, size: int = 224) -> dict | None:
    """MediaPipe ``prepare`` on real IsoGD clips; the crops' bytes as lzf / png / jpeg and the JPEG PSNR."""
    from stadnet_keras.data import isogd
    from stadnet_keras.data.hdf5 import SampleFileWriter, base_attributes, features_schema, read_all
    from stadnet_keras.config import PreparationConfig
    from stadnet_keras.data.prepare import prepare_dataset

    if not (data / "train_list.txt").is_file():
        print(f"no IsoGD sample at {data}: real clips skipped", flush=True)
        return None
    records = isogd.load_isogd(data)[:videos]
    prepared, wall, cpu = _timed(prepare_dataset, records, out / "real.h5", isogd.CLASS_NAMES, PreparationConfig(crop_size=size),
                                 progress=False, restart=True, description={"kind": "isogd", "root": str(data)})
    count = max(prepared.done, 1)
    result = {"videos": prepared.done, "cpu_per_video": cpu / count, "wall_per_video": wall / count,
              "bytes_per_video": {"lzf": prepared.file_bytes / count}}
    arrays = read_all(prepared.out)
    names = features_schema(40, size)
    attrs = base_attributes("features", 40, size, "paper", isogd.CLASS_NAMES)
    for encoding in ("png", "jpeg"):
        path = out / f"real_{encoding}.h5"
        started = time.perf_counter()
        with SampleFileWriter(path, features_schema(40, size, crop_encoding=encoding, jpeg_quality=90),
                              len(arrays["label"]), attrs=attrs) as writer:
            writer.write_block(0, **{name: arrays[name] for name in names})
        crops = int(arrays["hand_present"].sum())
        result[f"encode_ms_per_crop_{encoding}"] = 1000.0 * (time.perf_counter() - started) / max(crops, 1)
        result["bytes_per_video"][encoding] = path.stat().st_size / count
        result[f"read_ms_per_crop_{encoding}"] = _decode_cost(path)
        if encoding == "jpeg":
            decoded = read_all(path)
            errors = []
            for column, side in enumerate(("left", "right")):
                present = arrays["hand_present"][..., column].astype(bool)
                errors.append(((arrays[side][present].astype(np.float64) - decoded[side][present]) ** 2).ravel())
            result["jpeg_psnr_db"] = float(10 * np.log10(255.0**2 / np.concatenate(errors).mean()))
    result["read_ms_per_crop_lzf"] = _decode_cost(prepared.out)
    print(f"real clips: {result['cpu_per_video']:.2f} CPU-s/video (MediaPipe prepare), bytes/video "
          + ", ".join(f"{key} {value / 1e6:.2f} MB" for key, value in result["bytes_per_video"].items()), flush=True)
    return result


def gpu_check_rates(figures: dict) -> dict:
    """The rates the projection takes from ``benchmarks/gpu_check.py``'s JSON (the fastest precision of each stage).

    Returns:
        ``{"machine", "embed_crops_per_s", "embed_precision", "train_videos_per_s", "train_precision",
        "train_batch", "prepare_videos_per_s", "prepare_workers"}``; ``prepare_videos_per_s`` is the
        start-up-free rate after the first video, ``None`` when prepare was not measured.
    """
    embed_precision, embed = max(figures["embed"].items(), key=lambda item: item[1]["crops_per_s"])
    train_precision, train = max(figures["head_training"].items(), key=lambda item: item[1]["videos_per_s"])
    prepare = figures.get("prepare") or {}
    machine = figures["device"]
    return {"machine": f"{machine['device']}, {machine['cores']} cores", "embed_crops_per_s": embed["crops_per_s"],
            "embed_precision": embed_precision, "embed_size": embed["size"], "train_videos_per_s": train["videos_per_s"],
            "train_precision": train_precision, "train_batch": train["batch_size"],
            "prepare_videos_per_s": prepare.get("steady_videos_per_s"), "prepare_workers": prepare.get("workers")}


def project(simulated: dict, real: dict | None, machines: int = 4, gpu_check: dict | None = None) -> tuple[str, dict]:
    """Wall time and disk of all of IsoGD from the per-video figures (Markdown table, figures).

    Args:
        simulated: :func:`simulate`'s figures (this machine, CPU).
        real: :func:`real_clips`'s figures, or ``None`` (then the synthetic prepare cost).
        machines: n of the many-machine row.
        gpu_check: ``benchmarks/gpu_check.py``'s JSON: the GPU-machine rows then use its measured
            embed crops/s, head-training videos/s and prepare videos/s instead of the assumed
            GPU speed-up and linear scaling to 14 workers (what stays assumed is listed).

    Returns:
        ``(Markdown tables with the measured / assumed list, figures)``.
    """
    from stadnet_keras.config import load_config

    prepare_cpu = real["cpu_per_video"] if real else simulated["prepare_lzf"]["cpu_per_video"]
    source = "MediaPipe prepare of real IsoGD clips" if real else "synthetic prepare (OpenPose JSON: no MediaPipe!)"
    cnn_cpu = simulated["prepare_embed"]["cnn_cpu_per_video"]
    train_cpu = simulated["train"]["cpu_per_video"]
    merge = simulated["merge"]["seconds_per_video"]
    lzf_bytes = (real or {}).get("bytes_per_video", {}).get("lzf", simulated["prepare_lzf"]["bytes_per_video"])
    jpeg_bytes = (real or {}).get("bytes_per_video", {}).get("jpeg", simulated["prepare_jpeg"]["bytes_per_video"])
    embed_bytes = simulated["prepare_embed"]["bytes_per_video"]
    N = ISOGD_VIDEOS
    hours = 1 / 3600.0
    crops_per_video = 2 * load_config("chalearn").prepare.sequence_length  # both hands, every frame: an upper bound
    here = "this machine (2 cores, CPU)"
    sources = {"prepare CPU-s per video": f"measured, {here}: {prepare_cpu:.2f} ({source})",
               "CNN CPU-s per video": f"measured, {here}: {cnn_cpu:.2f}",
               "training CPU-s per video": f"measured, {here}: {train_cpu:.3f}",
               "merge s per video": f"measured, {here}: {merge * 1000:.1f} ms",
               "2 workers": f"measured, {here} idle: {CORES_TWO_WORKERS} cores busy"}
    rates = gpu_check_rates(gpu_check) if gpu_check else None
    if rates is None:
        big = f"{BIG_CORES} cores + 1 GPU, {BIG_WORKERS} workers (assumed)"
        big_prepare, big_embed, big_epoch = N * prepare_cpu / BIG_CORES, N * cnn_cpu / GPU_SPEEDUP, N * train_cpu / GPU_SPEEDUP
        sources["GPU speed-up (CNN, head training)"] = f"assumed: {GPU_SPEEDUP:.0f}x this CPU (no GPU measured)"
        sources[f"scaling to {BIG_WORKERS} workers"] = f"assumed: linear ({BIG_CORES} cores busy)"
    else:
        big = f"{rates['machine']} (gpu_check)"
        big_embed = N * crops_per_video / rates["embed_crops_per_s"]
        big_epoch = N / rates["train_videos_per_s"]
        sources["embed crops/s"] = (f"measured, {rates['machine']}: {rates['embed_crops_per_s']:.0f} "
                                    f"({rates['embed_precision']}, {rates['embed_size']} px), x {crops_per_video} crops "
                                    f"a video (both hands, every frame: an upper bound)")
        sources["head training videos/s"] = (f"measured, {rates['machine']}: {rates['train_videos_per_s']:.0f} "
                                             f"({rates['train_precision']}, batch {rates['train_batch']})")
        if rates["prepare_videos_per_s"]:
            big_prepare = N / rates["prepare_videos_per_s"]
            sources["prepare videos/s"] = (f"measured, {rates['machine']}: {rates['prepare_videos_per_s']:.2f} with "
                                           f"--workers {rates['prepare_workers']} (after the first video)")
        else:
            big_prepare = N * prepare_cpu / BIG_CORES
            sources[f"scaling to {BIG_WORKERS} workers"] = "assumed: linear (no prepare rate from gpu_check)"

    def row(name, prepare, embed, epoch, count=1):
        """Hours of each stage: prepare and embed split over ``count`` machines, merge after them, one machine trains."""
        merged = N * merge if count > 1 else 0.0
        return (name, prepare / count * hours, embed / count * hours, merged * hours,
                (prepare / count + embed / count + merged) * hours, epoch * hours)

    rows = [row("this machine: 2 cores, 2 workers", N * prepare_cpu / CORES_TWO_WORKERS, N * cnn_cpu / CORES_TWO_WORKERS,
                N * train_cpu / CORES_TWO_WORKERS),
            row(big, big_prepare, big_embed, big_epoch),
            row(f"{machines} x the row above, --shard i/{machines} + merge", big_prepare, big_embed, big_epoch, machines)]
    sources["shards"] = "assumed: independent, each machine as the row above (no communication); merge on one machine"
    lines = ["| machine | prepare (h) | embed on crops (h) | merge (h) | features + embeddings (h) | one training epoch (h) |",
             "|---|---:|---:|---:|---:|---:|"]
    for name, *values in rows:
        lines.append(f"| {name} | " + " | ".join(f"{value:.1f}" if value >= 0.1 else f"{value:.2f}" for value in values) + " |")
    disk = {"lzf features": N * lzf_bytes, "jpeg features (q90)": N * jpeg_bytes,
            "embeddings (float16, 1024-d)": N * embed_bytes}
    lines += ["", "| store for all 47,933 videos | bytes per video | total |", "|---|---:|---:|"]
    per_video = {"lzf features": lzf_bytes, "jpeg features (q90)": jpeg_bytes, "embeddings (float16, 1024-d)": embed_bytes}
    for name, total in disk.items():
        lines.append(f"| {name} | {per_video[name] / 1e6:.2f} MB | {total / 1e9:.0f} GB |")
    lines += ["", "| figure | source |", "|---|---|"] + [f"| {name} | {text} |" for name, text in sources.items()]
    figures = {"prepare_cpu_per_video": prepare_cpu, "prepare_source": source, "cnn_cpu_per_video": cnn_cpu,
               "train_cpu_per_video": train_cpu, "merge_seconds_per_video": merge, "disk_bytes": disk,
               "gpu_check": rates, "sources": sources,
               "rows": [dict(zip(("machine", "prepare_h", "embed_h", "merge_h", "total_h", "epoch_h"), item)) for item in rows]}
    return "\n".join(lines), figures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=200, help="synthetic videos (a few hundred; 100 keeps it short)")
    parser.add_argument("--embed-videos", type=int, default=12, help="videos run through the 224-px CNN (CPU-heavy)")
    parser.add_argument("--real-videos", type=int, default=6, help="real IsoGD clips prepared with MediaPipe")
    parser.add_argument("--data", default=str(PROJECT.parent / "shared" / "data" / "isogd_sample"))
    parser.add_argument("--machines", type=int, default=4, help="n of the many-machine row")
    parser.add_argument("--out", default=None, help="work folder (default: a temporary one, deleted)")
    parser.add_argument("--json", default=None, help="write every figure here")
    parser.add_argument("--gpu-check", default=None, metavar="JSON",
                        help="benchmarks/gpu_check.sh's gpu_check.json: project the GPU machine from its measured figures")
    args = parser.parse_args(argv)
    gpu_check = json.loads(Path(args.gpu_check).read_text()) if args.gpu_check else None

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="project_isogd_"))
    out.mkdir(parents=True, exist_ok=True)
    try:
        real = real_clips(out, Path(args.data), args.real_videos) if args.real_videos > 0 else None
        simulated = simulate(out, args.videos, args.embed_videos)
        table, figures = project(simulated, real, args.machines, gpu_check)
    finally:
        if not args.out:
            shutil.rmtree(out, ignore_errors=True)
    print(table)
    if args.json:
        from stadnet_keras.io import atomic_write_json

        atomic_write_json(Path(args.json), {"simulated": simulated, "real": real, "projection": figures,
                                            "load_average": os.getloadavg()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
