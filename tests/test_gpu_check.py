"""benchmarks/gpu_check.sh on the CPU at tiny sizes, and the all-of-IsoGD projection from its figures."""

import json
import os
import subprocess
import sys

import pytest

from benchmarks.project_isogd import BIG_CORES, GPU_SPEEDUP, ISOGD_VIDEOS, gpu_check_rates, project
from tests.conftest import PROJECT_ROOT

#: The 224-px detector, the paper-size head and batch 32, shrunk by config overrides (the script's own --set).
TINY = ["--set", "prepare.crop_size=75", "--set", "static_detector.embed_batch_size=2", "--set", "model.rnn_units=[8]",
        "--set", "model.fusion_units=8", "--set", "model.pose_units=4", "--set", "model.dynamic_units=4",
        "--set", "model.embedding_dim=16", "--set", "training.batch_size=2"]


@pytest.mark.slow
def test_gpu_check_runs_on_the_cpu_and_writes_its_figures(tmp_path):
    from stadnet_keras.data.synthetic import write_synthetic_dataset

    clips = write_synthetic_dataset(tmp_path / "clips", classes="2x2", videos_per_class=1, valid_per_class=0,
                                    test_per_class=0, min_frames=20, max_frames=24, seed=3).root
    out = tmp_path / "out"
    result = subprocess.run(
        ["bash", str(PROJECT_ROOT / "benchmarks" / "gpu_check.sh"), "--out", str(out), *TINY, "--embed-batches", "2",
         "--train-steps", "2", "--prepare-videos", "3", "--workers", "1", "--clips", str(clips),
         "--pose-root", str(clips / "pose")],
        capture_output=True, text=True, timeout=600, env={**os.environ, "PYTHON": sys.executable})
    assert result.returncode == 0, result.stderr[-2000:]
    figures = json.loads((out / "gpu_check.json").read_text())
    assert figures["device"]["gpus"] == 0 and figures["device"]["device"].startswith("CPU only")
    for precision in ("float32", "mixed_float16"):
        embed, head = figures["embed"][precision], figures["head_training"][precision]
        assert (embed["crops"], embed["batch_size"], embed["size"]) == (4, 2, 75) and embed["crops_per_s"] > 0
        assert embed["crops_per_s"] == pytest.approx(embed["crops"] / embed["seconds"])
        assert head["steps"] == 2 and head["batch_size"] == 2 and head["widths"]["rnn_units"] == [8]
        assert head["videos_per_s"] == pytest.approx(2 * 1000.0 / head["step_ms"])
    prepare = figures["prepare"]
    assert (prepare["videos"], prepare["finished"], prepare["backend"]) == (3, 3, "openpose json")
    assert prepare["summary"].startswith("prepare: 3 done, 0 skipped, 0 failed")
    assert prepare["steady_videos_per_s"] > prepare["videos_per_s"] > 0  # start-up left out
    assert 20 <= prepare["mean_frames"] <= 24  # the synthetic clips' lengths, from the part files
    assert prepare["steady_videos_per_s"] == pytest.approx(prepare["steady_frames_per_s"] / prepare["mean_frames"])
    assert set(figures["load_average"]) == {"prepare", "embed float32", "embed mixed_float16", "head training float32",
                                            "head training mixed_float16"}
    section = (out / "gpu_check.md").read_text()
    assert section.startswith("### GPU check: CPU only") and section.count("| embed (75-px Inception V3") == 2
    assert section.count("| head training step (1 x LSTM 8") == 2 and "| `stadnet prepare` (openpose json" in section
    rates = gpu_check_rates(figures)
    assert rates["prepare_videos_per_s"] == prepare["steady_videos_per_s"]
    assert rates["embed_crops_per_s"] == max(figures["embed"][p]["crops_per_s"] for p in figures["embed"])


SIMULATED = {"prepare_lzf": {"cpu_per_video": 0.15, "bytes_per_video": 5.0e6}, "prepare_jpeg": {"bytes_per_video": 4.0e5},
             "prepare_embed": {"cnn_cpu_per_video": 6.0, "bytes_per_video": 1.5e5}, "train": {"cpu_per_video": 0.2},
             "merge": {"seconds_per_video": 0.005}}
REAL = {"cpu_per_video": 2.8, "bytes_per_video": {"lzf": 4.5e6, "jpeg": 3.8e5}}
CHECKED = {"device": {"device": "NVIDIA H100", "cores": 16},
           "embed": {"float32": {"crops_per_s": 2000.0, "size": 224}, "mixed_float16": {"crops_per_s": 8000.0, "size": 224}},
           "head_training": {"float32": {"videos_per_s": 400.0, "batch_size": 32},
                             "mixed_float16": {"videos_per_s": 300.0, "batch_size": 32}},
           "prepare": {"steady_videos_per_s": 5.0, "workers": "auto"}}


def test_projection_names_measured_and_assumed_figures():
    hour = 3600.0
    _table, assumed = project(SIMULATED, REAL, machines=4)
    big = assumed["rows"][1]
    assert big["prepare_h"] == pytest.approx(ISOGD_VIDEOS * 2.8 / BIG_CORES / hour)
    assert big["embed_h"] == pytest.approx(ISOGD_VIDEOS * 6.0 / GPU_SPEEDUP / hour)
    assert "assumed: 20x" in assumed["sources"]["GPU speed-up (CNN, head training)"]
    assert assumed["sources"]["scaling to 14 workers"].startswith("assumed: linear")

    table, measured = project(SIMULATED, REAL, machines=4, gpu_check=CHECKED)
    big, many = measured["rows"][1], measured["rows"][2]
    assert big["machine"] == "NVIDIA H100, 16 cores (gpu_check)"
    assert big["embed_h"] == pytest.approx(ISOGD_VIDEOS * 80 / 8000.0 / hour)  # mixed precision, the faster
    assert big["epoch_h"] == pytest.approx(ISOGD_VIDEOS / 400.0 / hour)        # float32, the faster
    assert big["prepare_h"] == pytest.approx(ISOGD_VIDEOS / 5.0 / hour) and big["merge_h"] == 0
    assert many["prepare_h"] == pytest.approx(big["prepare_h"] / 4) and many["embed_h"] == pytest.approx(big["embed_h"] / 4)
    assert many["merge_h"] == pytest.approx(ISOGD_VIDEOS * 0.005 / hour) and many["epoch_h"] == big["epoch_h"]
    assert not {"GPU speed-up (CNN, head training)", "scaling to 14 workers"} & set(measured["sources"])
    assert measured["sources"]["embed crops/s"].startswith("measured, NVIDIA H100, 16 cores: 8000 (mixed_float16")
    assert measured["sources"]["shards"].startswith("assumed: independent")
    assert "| embed crops/s | measured, NVIDIA H100" in table
    # prepare not measured: that part stays assumed, and says so
    _table, partly = project(SIMULATED, REAL, gpu_check={**CHECKED, "prepare": None})
    assert partly["rows"][1]["prepare_h"] == pytest.approx(ISOGD_VIDEOS * 2.8 / BIG_CORES / hour)
    assert partly["sources"]["scaling to 14 workers"] == "assumed: linear (no prepare rate from gpu_check)"
