"""``stadnet prepare`` scaling: per-video time with 1, 2, ... workers, alternated in rounds, in one spell.

Every run prepares the same real IsoGD clips (``../shared/data/isogd_sample``, MediaPipe
backend, 224-px crops, shipped depth estimators) from scratch (``restart``) in a fresh
Python process, so each pays its own start-up (TensorFlow, MediaPipe, depth networks)
as a user's run does. Rounds alternate the order of the worker counts (1, 2 / 2, 1 /
...), so a change of the machine's load during the spell falls on both; the ratio
``wall(1 worker) / wall(N workers)`` is reported per round, beside the 1-minute load
average at the start and end of each run. Each run also reports its CPU time (all
processes), the time from the last video finished to the file published (``tail``),
whether a parts folder remained, the peak disk use and the largest resident memory of
a process.

``--project DIR[,DIR...]`` runs other checkouts of the package (e.g. a copy of the tree
before a change) the same way, in the same rounds, so an old and a new version are
measured in the same spell.

``--assembly FEATURES_H5`` times, per video, what happens to a finished video instead:
the worker writing its part, the main process copying it into the store, the publish,
the copy without failed rows, and (``--old-prepare``) the previous serial assembly.

Usage:
    ``.venv/bin/python benchmarks/prepare_scaling.py [--videos 18] [--workers 1,2] [--rounds 3]``
    ``[--project .,/tmp/old_tree] [--json /tmp/scaling.json]``
    ``.venv/bin/python benchmarks/prepare_scaling.py --assembly features.h5 --old-prepare old_prepare.py``

Example:
    >>> run = measure(1, videos=6)  # doctest: +SKIP
    >>> run["seconds_per_video"]      # doctest: +SKIP
    3.1
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
DATA = PROJECT.parent / "shared" / "data" / "isogd_sample"


def _child(args) -> dict:
    """One preparation in this process (the ``--child`` mode); returns its figures."""
    sys.path.insert(0, str(Path(args.project).resolve()))
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    load_before = os.getloadavg()[0]
    import stadnet_keras.data.prepare as prepare
    from stadnet_keras.data import isogd

    tail = {}
    if hasattr(prepare, "assemble"):  # an older tree: the serial assembly after the last video is its tail
        assemble = prepare.assemble

        def timed_assemble(*positional, **keywords):
            started = time.perf_counter()
            try:
                return assemble(*positional, **keywords)
            finally:
                tail["seconds"] = time.perf_counter() - started

        prepare.assemble = timed_assemble
    records = isogd.load_isogd(args.data)[: args.videos]
    out = Path(args.out) / "features.h5"
    started = time.perf_counter()
    if hasattr(prepare, "PrepareConfig"):  # an older tree: its own config class
        config = prepare.PrepareConfig(size=args.size)
    else:
        from stadnet_keras.config import PreparationConfig

        config = PreparationConfig(crop_size=args.size)
    result = prepare.prepare_dataset(records, out, isogd.CLASS_NAMES, config,
                                     workers=args.workers, restart=True, progress=False,
                                     description={"kind": "isogd", "root": str(args.data)})
    wall = time.perf_counter() - started
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    parts = out.with_name(out.name + ".parts")
    return {
        "project": str(Path(args.project).resolve()),
        "workers": args.workers,
        "videos": len(records),
        "done": result.done,
        "failed": result.failed,
        "wall_seconds": wall,
        "seconds_per_video": wall / max(1, len(records)),
        "cpu_seconds": own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime,
        "cores_used": (own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime) / wall,
        "tail_seconds": getattr(result, "tail_seconds", tail.get("seconds")),
        "threads_per_worker": getattr(result, "threads", None),
        "parts_folder_left": parts.exists(),
        "parts_bytes_left": sum(path.stat().st_size for path in parts.rglob("*") if path.is_file()) if parts.exists() else 0,
        "peak_disk_bytes": getattr(result, "peak_disk_bytes", None),
        "file_bytes": out.stat().st_size,
        "max_rss_mib": max(own.ru_maxrss, children.ru_maxrss) / 1024.0,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
    }


def measure(workers: int, videos: int = 18, project=PROJECT, data=DATA, size: int = 224, out=None,
            timeout: float = 3600.0) -> dict:
    """Run one preparation with ``workers`` workers in a fresh process; returns its figures.

    Args:
        workers: worker processes (1: the preparing process itself).
        videos: the first ``videos`` clips of the sample's list.
        project: the checkout whose ``stadnet_keras`` is imported.
        data: the IsoGD sample (``train_list.txt`` and ``train/``).
        size: crop side.
        out: folder of the features file (default: a fresh temporary folder, deleted after).
        timeout: seconds before the run is killed.

    Returns:
        ``{"wall_seconds", "seconds_per_video", "cpu_seconds", "tail_seconds", ...}``.
    """
    with tempfile.TemporaryDirectory(prefix="prepare_scaling_") as scratch:
        command = [sys.executable, str(Path(__file__).resolve()), "--child", "--workers", str(workers),
                   "--videos", str(videos), "--project", str(project), "--data", str(data), "--size", str(size),
                   "--out", str(out or scratch)]
        completed = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
        lines = [line for line in completed.stdout.splitlines() if line.startswith("{")]
        if completed.returncode != 0 or not lines:
            raise RuntimeError(f"workers={workers}: the run failed (exit {completed.returncode}). "
                               f"Received: {completed.stderr[-2000:]}")
        return json.loads(lines[-1])


def spell(worker_counts=(1, 2), rounds: int = 3, projects=(PROJECT,), **kwargs) -> dict:
    """``rounds`` rounds, each running every (project, worker count) once, the order reversed every other round.

    Returns:
        ``{"runs": [...], "ratios": [{project: {"1/N": wall(1) / wall(N)}} per round]}``.
    """
    plan = [(str(project), workers) for project in projects for workers in worker_counts]
    runs = []
    for round_index in range(rounds):
        for project, workers in plan if round_index % 2 == 0 else list(reversed(plan)):
            figures = measure(workers, project=project, **kwargs)
            figures["round"] = round_index + 1
            runs.append(figures)
            print(json.dumps({key: figures[key] for key in ("round", "project", "workers", "wall_seconds", "cpu_seconds",
                                                            "tail_seconds", "load_before", "load_after")}), flush=True)
    base = min(worker_counts)
    ratios = []
    for round_index in range(rounds):
        per_project = {}
        for project in {run["project"] for run in runs}:
            walls = {run["workers"]: run["wall_seconds"] for run in runs
                     if run["round"] == round_index + 1 and run["project"] == project}
            per_project[project] = {f"{base}/{workers}": walls[base] / walls[workers]
                                    for workers in worker_counts if workers != base}
        ratios.append(per_project)
    return {"runs": runs, "ratios": ratios}


def markdown(result: dict) -> str:
    """The runs as a Markdown table (one row per run, the round's ratio on the N-worker rows)."""
    rows = ["| round | tree | workers | load before / after | wall (s) | s / video | CPU (s) | cores used | tail (s) | "
            "parts left (MB) | peak disk (MB) | max RSS (MiB) | ratio 1 worker / N |",
            "|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for run in result["runs"]:
        ratio = result["ratios"][run["round"] - 1][run["project"]].get(f"1/{run['workers']}")
        peak, tail = run.get("peak_disk_bytes"), run.get("tail_seconds")
        rows.append(
            f"| {run['round']} | {Path(run['project']).name} | {run['workers']} | "
            f"{run['load_before']:.1f} / {run['load_after']:.1f} | {run['wall_seconds']:.1f} | "
            f"{run['seconds_per_video']:.2f} | {run['cpu_seconds']:.1f} | {run['cores_used']:.2f} | "
            f"{'-' if tail is None else f'{tail:.2f}'} | "
            f"{run['parts_bytes_left'] / 1e6:.1f}{'' if run['parts_folder_left'] else ' (no folder)'} | "
            f"{'-' if peak is None else f'{peak / 1e6:.1f}'} | {run['max_rss_mib']:.0f} | "
            f"{'' if ratio is None else f'{ratio:.2f}x'} |"
        )
    return "\n".join(rows)


def assembly(features, old_prepare=None, scratch=None) -> dict:
    """Per-video cost of storing and assembling finished videos, from an existing features file.

    Every sample of ``features`` is written as a part the way a worker writes it (lzf
    HDF5; and, for comparison, the old ``np.savez_compressed`` part), copied into a store
    the way the main process does as videos finish, then published (a rename); the same
    with the first video failed (the written rows copied into a new file). With
    ``old_prepare`` (a file holding the previous ``stadnet_keras/data/prepare.py``, e.g.
    ``git show HEAD~1:stadnet_keras/data/prepare.py > old.py``), its ``assemble`` (read
    every ``.npz`` part after the last video) is timed on the same samples.

    Returns:
        Seconds per video (``worker_part_h5``, ``worker_part_npz``, ``main_add_part``,
        ``compaction``, ``old_assemble``), ``publish_rename`` (seconds), part sizes, and
        whether the old and the new file hold the same data.
    """
    import importlib.util
    import shutil

    import numpy as np

    from stadnet_keras.data import isogd
    from stadnet_keras.data.hdf5 import read_all
    from stadnet_keras.config import PreparationConfig
    from stadnet_keras.data.parts import part_schema
    from stadnet_keras.data.provenance import output_attributes, preparation_settings
    from stadnet_keras.data.records import VideoRecord
    from stadnet_keras.data.store import FeatureStore, write_part

    data = read_all(features)
    count = len(data["video"])
    config = PreparationConfig(crop_size=int(data["attrs"]["S"]), sequence_length=int(data["attrs"]["T"]))
    records = [VideoRecord(str(video), int(label), str(split)) for video, label, split in
               zip(data["video"], data["label"], data["split"])]
    samples = [{name: data[name][index] for name in ("pose", "left", "right", "hand_present", "length", "fps")}
               for index in range(count)]
    schema, description = part_schema(config), {"prepare": preparation_settings(config), "source": {}}
    attrs = output_attributes(config, isogd.CLASS_NAMES, description)
    work = Path(scratch or tempfile.mkdtemp(prefix="prepare_assembly_"))
    result = {"videos": count, "load": os.getloadavg()[0]}
    try:
        (work / "parts").mkdir(parents=True)
        (work / "npz").mkdir()
        started = time.perf_counter()
        for record, sample in zip(records, samples):
            write_part(work / "parts" / f"{record.video_id}.h5", sample, record, schema)
        result["worker_part_h5_s"] = (time.perf_counter() - started) / count
        started = time.perf_counter()
        for record, sample in zip(records, samples):
            np.savez_compressed(work / "npz" / f"{record.video_id}.npz", **sample, video=np.array(record.video))
        result["worker_part_npz_s"] = (time.perf_counter() - started) / count
        result["part_h5_bytes"] = sum(path.stat().st_size for path in (work / "parts").iterdir()) / count
        result["part_npz_bytes"] = sum(path.stat().st_size for path in (work / "npz").iterdir()) / count
        store = FeatureStore(work / "new.h5", records, attrs, schema).open()
        started = time.perf_counter()
        for row, record in enumerate(records):
            store.add_part(row, work / "parts" / f"{record.video_id}.h5")
        result["main_add_part_s"] = (time.perf_counter() - started) / count
        started = time.perf_counter()
        store.finish()
        result["publish_rename_s"] = time.perf_counter() - started
        store = FeatureStore(work / "compacted.h5", records, attrs, schema).open()
        for row, record in list(enumerate(records))[1:]:
            store.add_part(row, work / "parts" / f"{record.video_id}.h5")
        started = time.perf_counter()
        store.finish()
        result["compaction_s"] = (time.perf_counter() - started) / max(1, count - 1)
        if old_prepare:
            spec = importlib.util.spec_from_file_location("old_prepare", old_prepare)
            module = importlib.util.module_from_spec(spec)
            sys.modules["old_prepare"] = module
            spec.loader.exec_module(module)
            started = time.perf_counter()
            module.assemble(work / "npz", records, work / "old.h5", isogd.CLASS_NAMES, config, description)
            result["old_assemble_s"] = (time.perf_counter() - started) / count
            old, new = read_all(work / "old.h5"), read_all(work / "new.h5")
            result["same_data"] = bool(all(np.array_equal(old[name], new[name]) for name in old if name != "attrs")
                                       and old["attrs"]["pose_mean"].tobytes() == new["attrs"]["pose_mean"].tobytes())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=18)
    parser.add_argument("--workers", default="1,2", help="worker counts, comma-separated (in --child: one count)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--project", default=str(PROJECT),
                        help="checkout(s) whose stadnet_keras is measured, comma-separated (in --child: one)")
    parser.add_argument("--data", default=str(DATA))
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--out", default=None, help="(--child) folder of the features file")
    parser.add_argument("--json", default=None, help="write every figure here")
    parser.add_argument("--assembly", metavar="FEATURES_H5", help="time storing / assembling the samples of this "
                        "file instead (see assembly()); with --old-prepare FILE also the previous assemble")
    parser.add_argument("--old-prepare", help="a file holding the previous stadnet_keras/data/prepare.py")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.assembly:
        sys.path.insert(0, str(Path(args.project).resolve()))
        print(json.dumps(assembly(args.assembly, args.old_prepare), indent=2))
        return 0
    if not (Path(args.data) / "train_list.txt").is_file():
        print(f"no IsoGD sample at {args.data} (../shared/data is not part of a fresh clone)")
        return 2
    if args.child:
        args.workers = int(args.workers)
        print(json.dumps(_child(args)))
        return 0
    counts = tuple(int(value) for value in args.workers.split(","))
    result = spell(counts, rounds=args.rounds, projects=args.project.split(","), videos=args.videos, data=args.data,
                   size=args.size)
    result["command"] = " ".join([Path(sys.executable).name, *sys.argv])
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
