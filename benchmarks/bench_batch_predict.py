"""``stadnet predict FOLDER --out results.jsonl`` (one process, batched) vs one ``stadnet predict`` per video.

On the 40 real IsoGD sample clips (``../shared/data/isogd_sample/train/001``, MediaPipe
backend, shipped depth estimators), every command in a fresh Python process as a user
runs it, start-up included:

- *batch*: ``stadnet predict FOLDER --run RUN --out batch.jsonl --video-batch 8``, once;
- *separate*: ``stadnet predict VIDEO --run RUN --output one.json`` for the first
  ``--separate`` videos (40 by default; fewer extrapolates per video, and the
  report says so); their results are compared with the batch's lines of the same videos
  (top-1 label, largest probability difference);
- *kill and resume*: the batch again into a new file, killed (SIGKILL) once ``--kill-after``
  lines are there, then rerun: the file must hold 40 lines, one per video, all ``ok``, and
  the rerun must process only the videos that had no line (its progress lines are counted).

The run is ``--run``, else ``demo_output/train`` when ``make demo`` wrote one, else a tiny
untrained run made with ``tests/run_helpers.make_tiny_run`` (Inception V3 at 75 px,
8-unit head): the figures are about the pipeline's cost, not accuracy. The 1-minute load
average is recorded before and after each part (the machine is shared).

Usage:
    ``.venv/bin/python benchmarks/bench_batch_predict.py [--separate 10] [--video-batch 8] [--kill-after 10] [--json OUT]``
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
FOLDER = PROJECT.parent / "shared" / "data" / "isogd_sample" / "train" / "001"
DEMO_RUN = PROJECT / "demo_output" / "train"


def stadnet(*argv) -> list[str]:
    """The command line of ``stadnet ARGV`` with this interpreter."""
    return [sys.executable, "-m", "stadnet_keras", *map(str, argv)]


def load() -> float:
    return round(os.getloadavg()[0], 2)


def timed(command, log: Path) -> dict:
    """Run ``command`` to completion (stderr to ``log``); its wall time, exit code and loads."""
    before, started = load(), time.perf_counter()
    with open(log, "w") as handle:
        code = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=handle, cwd=PROJECT).returncode
    return {"seconds": time.perf_counter() - started, "code": code, "load_before": before, "load_after": load()}


def read_lines(path: Path) -> list[dict]:
    return [json.loads(row) for row in path.read_text().splitlines() if row.strip()]


def find_run(given, work: Path) -> tuple[Path, str]:
    """``(run directory, description)``: ``given``, the demo run, or a tiny one made now."""
    if given:
        return Path(given), f"--run {given}"
    if (DEMO_RUN / "class_names.json").exists():
        return DEMO_RUN, "demo_output/train (make demo)"
    sys.path.insert(0, str(PROJECT))
    from tests.run_helpers import make_tiny_run

    return make_tiny_run(work)["run"], "tiny untrained run (tests/run_helpers.make_tiny_run: Inception V3 75 px, 8-unit head)"


def compare(batch_lines: list[dict], separate: dict[str, dict]) -> dict:
    """Top-1 agreement and the largest top-k probability difference between batch lines and separate results."""
    by_video = {line["video"]: line for line in batch_lines}
    same, largest = 0, 0.0
    for video, single in separate.items():
        line = by_video[video]
        same += line["dynamic"][0]["label"] == single["dynamic"][0]["label"]
        probabilities = {item["label"]: item["probability"] for item in line["dynamic"]}
        largest = max([largest] + [abs(probabilities.get(item["label"], 0.0) - item["probability"])
                                   for item in single["dynamic"]])
    return {"videos": len(separate), "same_top1": same, "max_probability_difference": largest}


def kill_and_resume(folder: Path, run: Path, work: Path, video_batch: int, kill_after: int, total: int) -> dict:
    """Start the batch, SIGKILL it once ``kill_after`` lines are written, rerun; check the file."""
    out = work / "resume.jsonl"
    command = stadnet("predict", folder, "--run", run, "--out", out, "--video-batch", video_batch)
    with open(work / "killed.log", "w") as handle:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=handle, cwd=PROJECT)
        while process.poll() is None:
            if out.exists() and out.read_bytes().count(b"\n") >= kill_after:
                os.kill(process.pid, signal.SIGKILL)
                break
            time.sleep(0.2)
        process.wait()
    text = out.read_text() if out.exists() else ""
    complete = text.count("\n")
    rerun = timed(command, work / "resumed.log")
    log = (work / "resumed.log").read_text()
    skipped = re.search(r"(\d+) of (\d+) videos already there, skipped", log)
    progress = re.findall(r"^\[(\d+)/(\d+)\]", log, flags=re.M)
    lines = read_lines(out)
    videos = [line["video"] for line in lines]
    return {
        "killed_with_lines": complete, "partial_line_at_kill": not text.endswith("\n") and bool(text),
        "killed_code": process.returncode, "rerun_code": rerun["code"], "rerun_seconds": rerun["seconds"],
        "rerun_skipped": int(skipped.group(1)) if skipped else 0, "rerun_processed": len(progress),
        "final_lines": len(lines), "distinct_videos": len(set(videos)),
        "all_ok": all(line["status"] == "ok" for line in lines),
        "passed": len(lines) == total and len(set(videos)) == total and len(progress) == total - complete
                  and (int(skipped.group(1)) if skipped else 0) == complete,
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", default=str(FOLDER), help="folder of videos (default: the 40 IsoGD sample clips)")
    parser.add_argument("--run", default=None, help="training run (default: demo_output/train, else a tiny run)")
    parser.add_argument("--separate", type=int, default=40, help="videos predicted one process each (default 40)")
    parser.add_argument("--video-batch", type=int, default=8)
    parser.add_argument("--kill-after", type=int, default=10, help="lines written before the kill (0: no kill check)")
    parser.add_argument("--json", default=None, help="also write the figures as JSON here")
    args = parser.parse_args(argv)
    folder = Path(args.folder)
    videos = sorted(path for path in folder.iterdir() if path.suffix.lower() == ".avi")
    if not videos:
        raise SystemExit(f"{folder}: no videos (the IsoGD sample lives in ../shared/data/isogd_sample)")
    work = Path(tempfile.mkdtemp(prefix="bench_batch_predict."))
    run, run_description = find_run(args.run, work)
    figures = {"folder": str(folder), "videos": len(videos), "run": run_description, "video_batch": args.video_batch,
               "started": time.strftime("%Y-%m-%d %H:%M"), "work": str(work)}

    batch = timed(stadnet("predict", folder, "--run", run, "--out", work / "batch.jsonl",
                          "--video-batch", args.video_batch), work / "batch.log")
    batch_lines = read_lines(work / "batch.jsonl")
    batch.update(lines=len(batch_lines), ok=sum(line["status"] == "ok" for line in batch_lines),
                 seconds_per_video=batch["seconds"] / len(videos))
    figures["batch"] = batch
    print(f"batch: {batch['seconds']:.1f} s for {len(videos)} videos ({batch['seconds_per_video']:.2f} s/video), "
          f"{batch['ok']} ok, load {batch['load_before']} -> {batch['load_after']}", flush=True)

    separate, results, loads = [], {}, [load()]
    for index, video in enumerate(videos[: args.separate]):
        output = work / f"separate_{index:02d}.json"
        one = timed(stadnet("predict", video, "--run", run, "--output", output), work / f"separate_{index:02d}.log")
        separate.append(one["seconds"])
        if one["code"] == 0:
            results[str(video)] = json.loads(output.read_text())
    loads.append(load())
    figures["separate"] = {"videos": len(separate), "seconds": sum(separate), "ok": len(results),
                           "seconds_per_video": sum(separate) / len(separate), "min_seconds": min(separate),
                           "max_seconds": max(separate), "load_before": loads[0], "load_after": loads[1],
                           "extrapolated_to": len(videos) if len(separate) < len(videos) else None}
    figures["speedup_per_video"] = figures["separate"]["seconds_per_video"] / batch["seconds_per_video"]
    figures["agreement"] = compare(batch_lines, results)
    print(f"separate: {figures['separate']['seconds_per_video']:.2f} s/video over {len(separate)} processes; "
          f"ratio {figures['speedup_per_video']:.2f}x; agreement {figures['agreement']}", flush=True)

    if args.kill_after:
        figures["kill_and_resume"] = kill_and_resume(folder, run, work, args.video_batch, args.kill_after, len(videos))
        print(f"kill and resume: {figures['kill_and_resume']}", flush=True)
    figures["finished"] = time.strftime("%Y-%m-%d %H:%M")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    return figures


if __name__ == "__main__":
    main()
