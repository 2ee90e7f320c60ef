"""The benchmark runner (`stadnet bench`, benchmarks/run_all.py): isolation, failures, results.md."""

import json
import re
import textwrap
from pathlib import Path

import pytest

from stadnet_keras import cli
from stadnet_keras.commands import bench

PROJECT_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def runner():
    return bench.load_runner()


def _write_module(folder: Path, name: str, body: str) -> Path:
    path = folder / f"{name}.py"
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


def _table_rows(markdown: str, first_cell: str) -> list[list[str]]:
    """Cells of the Markdown table rows whose first cell is ``first_cell``."""
    rows = []
    for line in markdown.splitlines():
        if line.startswith("|"):
            cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
            if cells[0] == first_cell:
                rows.append(cells)
    return rows


def test_command_finds_the_repository_benchmarks_folder():
    assert bench.benchmarks_dir() == PROJECT_ROOT / "benchmarks"
    runner = bench.load_runner()
    assert Path(runner.__file__).resolve() == PROJECT_ROOT / "benchmarks" / "run_all.py"
    assert {b.name for b in runner.BENCHMARKS} >= {"pose", "crops", "mediapipe", "depth", "models", "readers",
                                                   "streaming"}


def test_unknown_benchmark_name_is_a_one_line_error(capsys):
    assert cli.main(["bench", "--only", "pose,no_such_bench"]) == 2
    error = capsys.readouterr().err
    assert "no_such_bench" in error and "Received:" in error


def test_labels_units_and_ratios(runner):
    assert runner.label("vectorised_ms") == "vectorised (ms)"
    assert runner.label("frame_ms_240p") == "frame 240p (ms)"
    assert runner.label("speedup") == "speedup (×)"
    assert runner.is_ratio("per_frame_over_batched_ratio") and not runner.is_ratio("repeats")
    assert runner.is_figure("batched_ms", 3) and runner.is_figure("anything", 0.5)
    assert not runner.is_figure("repeats", 20) and not runner.is_figure("quick", True)
    assert runner.format_value("speedup", 4.0) == "4.00×"
    assert runner.format_value("speedup", 37.14) == "37.1×"


def test_suite_runs_pose_and_survives_failing_benchmarks(runner, tmp_path):
    modules = tmp_path / "modules"
    modules.mkdir()
    raising = _write_module(modules, "bench_raises", """
        def run(repeats=5):
            raise RuntimeError("deliberate failure for the test")
    """)
    crashing = _write_module(modules, "bench_crashes", """
        import os
        def run(repeats=5):
            os._exit(3)  # the process dies without a result (like a segfault or an OOM kill)
    """)
    sleeping = _write_module(modules, "bench_sleeps", """
        import time
        def run(repeats=5):
            time.sleep(60)
            return {}
    """)
    fine = _write_module(modules, "bench_fine", """
        import os
        def run(repeats=5):
            # fast = 1.5 ms, slow = 6 ms: the ratio must come out as 4
            return {"repeats": repeats, "pid": os.getpid(),
                    "cases": {"one": {"fast_ms": 1.5, "slow_ms": 6.0, "speedup": 6.0 / 1.5},
                              "two": {"fast_ms": 2.0, "slow_ms": 5.0, "speedup": 5.0 / 2.0}}}
    """)
    Benchmark = runner.Benchmark
    pose = next(b for b in runner.BENCHMARKS if b.name == "pose")
    suite_definition = (
        Benchmark("raises", str(raising), "Raises", "", full={"repeats": 9}, quick={"repeats": 1}),
        Benchmark("crashes", str(crashing), "Crashes", "", quick={"repeats": 1}),
        dataclass_replace(pose, filename=str(runner.BENCHMARKS_DIR / pose.filename)),
        Benchmark("fine", str(fine), "Fine", "", quick={"repeats": 2, "quick": True}),
    )
    out = tmp_path / "out" / "results.md"
    suite = runner.run_suite(quick=True, out=out, benchmarks=suite_definition, timeout_s=45,
                             progress=False, command="test")
    # a sleeping benchmark gets killed: run it alone with a short limit
    slept = runner.run_benchmark(Benchmark("sleeps", str(sleeping), "Sleeps", ""), quick=True, timeout_s=2)

    records = suite["benchmarks"]
    assert list(records) == ["raises", "crashes", "pose", "fine"]
    assert records["raises"]["status"] == "failed"
    assert "RuntimeError: deliberate failure for the test" in records["raises"]["error"]
    assert records["crashes"]["status"] == "failed" and "exit code 3" in records["crashes"]["error"]
    assert slept["status"] == "failed" and slept["error"].startswith("TimeoutError")
    assert records["pose"]["status"] == "ok" and records["fine"]["status"] == "ok"
    # each benchmark ran in its own process, with the quick arguments its run() takes
    import os

    assert records["fine"]["result"]["pid"] != os.getpid()
    assert records["fine"]["kwargs"] == {"repeats": 2} and records["fine"]["ignored_kwargs"] == ["quick"]
    assert records["pose"]["result"]["repeats"] == pose.quick["repeats"]

    markdown = out.read_text(encoding="utf-8")
    saved = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert saved["benchmarks"]["pose"]["result"] == records["pose"]["result"]
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]  # atomic writes leave nothing

    # machine section
    machine = markdown.split("## Machine", 1)[1].split("## ", 1)[0]
    for field in ("CPU", "cores", "RAM", "OS", "Python", "TensorFlow", "Keras", "NumPy", "OpenCV", "MediaPipe",
                  "GPU devices", "date", "git commit"):
        assert _table_rows(machine, field), f"machine section lacks {field}"
    assert _table_rows(machine, "cores")[0][1].startswith(str(os.cpu_count()))

    # the failures are listed with their errors, and the runs after them have their tables
    assert "deliberate failure for the test" in markdown.split("## raises", 1)[1].split("## ", 1)[0]
    fine_rows = _table_rows(markdown, "one")
    assert fine_rows and fine_rows[0][1:] == ["1.50", "6.00", "4.00×"]
    assert _table_rows(markdown, "two")[0][3] == "2.50×"

    # the pose table: each stage's ratio is the reference median over the vectorised one
    results = records["pose"]["result"]["results"]
    for stage, figures in results.items():
        assert figures["speedup"] == pytest.approx(figures["reference_ms"] / figures["vectorised_ms"])
        cells = _table_rows(markdown, stage)
        assert cells, f"no row for {stage}"
        ratio = cells[0][-1]
        assert re.fullmatch(r"[0-9.]+×", ratio)
        assert float(ratio[:-1]) == pytest.approx(figures["speedup"], rel=0.01, abs=0.006)
    # the headline table carries the pose total with its ratio
    headline = markdown.split("## Headline figures", 1)[1].split("## ", 1)[0]
    pose_rows = _table_rows(headline, "pose")
    assert len(pose_rows) == len(pose.headline)
    assert float(pose_rows[0][2]) == pytest.approx(results["total"]["vectorised_ms"], rel=0.01, abs=0.006)
    assert float(pose_rows[0][4][:-1]) == pytest.approx(results["total"]["speedup"], rel=0.01, abs=0.006)
    summary = markdown.split("## Summary", 1)[1].split("## ", 1)[0]
    statuses = {}
    for line in summary.splitlines():
        match = re.match(r"\| \[(\w+)\]\(#[^)]*\) \| [^|]* \| (\w+) \|", line)
        if match:
            statuses[match.group(1)] = match.group(2)
    assert statuses == {
        "raises": "failed", "crashes": "failed", "pose": "ok", "fine": "ok"}


def test_resume_reuses_measured_benchmarks(runner, tmp_path):
    counter = tmp_path / "calls.txt"
    module = _write_module(tmp_path, "bench_counts", f"""
        from pathlib import Path
        def run(repeats=1):
            path = Path({str(counter)!r})
            path.write_text(path.read_text() + "x" if path.exists() else "x")
            return {{"repeats": repeats, "time_ms": 1.0}}
    """)
    definition = (runner.Benchmark("counts", str(module), "Counts", "", quick={"repeats": 1}),)
    out = tmp_path / "results.md"
    first = runner.run_suite(quick=True, out=out, benchmarks=definition, progress=False, probe_gpu=False)
    second = runner.run_suite(quick=True, out=out, benchmarks=definition, progress=False, probe_gpu=False,
                              resume=True)
    assert counter.read_text() == "x"  # ran once
    assert second["benchmarks"]["counts"]["reused"] is True
    assert second["benchmarks"]["counts"]["result"] == first["benchmarks"]["counts"]["result"]
    assert "reused from an earlier run" in out.read_text(encoding="utf-8")


def test_a_suite_run_keeps_the_sections_of_benchmarks_run_on_their_own(runner, tmp_path):
    module = _write_module(tmp_path, "bench_once", """
        def run(repeats=1):
            return {"repeats": repeats, "time_ms": 1.0}
    """)
    definition = (runner.Benchmark("once", str(module), "Once", "", quick={"repeats": 1}),)
    out = tmp_path / "results.md"
    hand = "## prepare: workers (measured by hand)\n\n| a | b |\n|---|---|\n| 1 | 2 |\n"
    out.write_text("# old generated part, replaced\n\n" + runner.KEPT_MARKER + "\n\n" + hand, encoding="utf-8")
    runner.run_suite(quick=True, out=out, benchmarks=definition, progress=False, probe_gpu=False)
    text = out.read_text(encoding="utf-8")
    assert "old generated part" not in text and "## once" in text.lower()
    assert text.count(runner.KEPT_MARKER) == 1 and text.endswith(hand)
    runner.run_suite(quick=True, out=out, benchmarks=definition, progress=False, probe_gpu=False)
    assert out.read_text(encoding="utf-8").endswith(hand)  # kept again, not doubled
    assert out.read_text(encoding="utf-8").count(runner.KEPT_MARKER) == 1


def test_benchmarks_needing_a_trained_run_get_it_or_are_skipped(runner, tmp_path, monkeypatch):
    module = _write_module(tmp_path, "bench_needs_run", """
        def run(run_dir, clips=3):
            return {"run_dir": run_dir, "clips": clips}
    """)
    definition = (runner.Benchmark("needs", str(module), "Needs a run", "", quick={"clips": 2}, needs_run=True),)
    monkeypatch.setattr(runner, "DEFAULT_RUN", tmp_path / "no_demo" / "train")
    out = tmp_path / "skipped.md"
    suite = runner.run_suite(quick=True, out=out, benchmarks=definition, progress=False, probe_gpu=False)
    assert suite["benchmarks"]["needs"]["status"] == "skipped"
    assert "**Skipped:**" in out.read_text(encoding="utf-8")

    trained = tmp_path / "trained"
    trained.mkdir()
    with pytest.raises(ValueError, match="head.keras"):
        runner.run_suite(quick=True, out=out, benchmarks=definition, progress=False, probe_gpu=False,
                         stream_run=trained)
    (trained / "head.keras").write_bytes(b"")
    suite = runner.run_suite(quick=True, out=out, benchmarks=definition, progress=False, probe_gpu=False,
                             stream_run=trained)
    record = suite["benchmarks"]["needs"]
    assert record["status"] == "ok"
    assert record["result"] == {"run_dir": str(trained.resolve()), "clips": 2}


def dataclass_replace(instance, **changes):
    import dataclasses

    return dataclasses.replace(instance, **changes)
