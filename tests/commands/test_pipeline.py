"""`stadnet_keras.pipeline`: one plan for demo, paper and the smoke run, parsed by the real sub-parsers; one executor."""

import sys
from pathlib import Path

import pytest

from stadnet_keras import pipeline
from stadnet_keras.cli import COMMANDS, command_parser, main
from stadnet_keras.commands import demo, paper
from stadnet_keras.commands.options import load_command_config
from stadnet_keras.pipeline import PipelineLayout, Step, StepFailed, plan, run_steps

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "notebooks"))  # notebook_utils lives next to the notebooks
import notebook_utils  # noqa: E402

#: the marker of each step (module docstring of stadnet_keras.pipeline), relative to OUT
MARKERS = {"synth": "synth/synth.json", "prepare": "features.h5", "train-static": "static/static_detector.keras",
           "embed": "embeddings.h5", "train": "train/head.keras", "evaluate": "evaluation/metrics.json",
           "predict": "prediction.json"}
CONFIGURED = ("prepare", "train-static", "embed", "train", "predict")


def _parse(name, argv):
    return command_parser(name)[0].parse_args(argv)


def _plans(tmp_path):
    demo_parser = command_parser("demo")[0]
    paper_parser = command_parser("paper")[0]
    out = str(tmp_path / "out")
    return {
        "demo": demo.demo_plan(demo_parser.parse_args(["--out", out])),
        "demo quick, other size": demo.demo_plan(demo_parser.parse_args(["--out", out, "--quick", "--size", "96"])),
        "paper chalearn": paper.paper_plan(paper_parser.parse_args(
            ["chalearn", "--data", "/d", "--pose", "/p", "--out", out, "--set", "training.batch_size=8", "--workers", "2"])),
        "paper praxis, own hands": paper.paper_plan(paper_parser.parse_args(
            ["praxis", "--data", "m.csv", "--out", out, "--static-data", "hands/"])),
        "smoke": notebook_utils.smoke_plan(out),
    }


def test_every_planned_argv_parses_with_the_real_sub_parsers_and_its_config_loads(tmp_path):
    for label, steps in _plans(tmp_path).items():
        for step in steps:
            assert step.name in COMMANDS, (label, step.command)
            args = _parse(step.name, list(step.argv[1:]))  # argparse exits (SystemExit) on a bad argv
            if step.name in CONFIGURED:
                config = load_command_config(args)  # every --set is a real config key with a valid value
                assert args.config == {"paper chalearn": "chalearn", "paper praxis, own hands": "praxis"}.get(label, "demo")
                if label.startswith("demo quick"):
                    assert config.prepare.crop_size == 96
            else:
                assert not hasattr(args, "overrides"), step.command


def test_markers_follow_the_one_convention_and_the_order_is_the_pipeline(tmp_path):
    order = list(MARKERS)
    for label, steps in _plans(tmp_path).items():
        names = [step.name for step in steps]
        assert names == sorted(names, key=order.index), label
        for number, step in enumerate(steps, start=1):
            assert step.done == tmp_path / "out" / MARKERS[step.name], (label, step.name)
            assert step.title.startswith(f"{number}/{len(steps)} ")
    assert [step.name for step in _plans(tmp_path)["demo"]] == order
    assert [step.name for step in _plans(tmp_path)["smoke"]] == order[:-1]


def test_demo_and_smoke_settings_reach_the_commands_that_read_them(tmp_path):
    plans = _plans(tmp_path)
    quick = {step.name: list(step.argv) for step in plans["demo quick, other size"]}
    assert "prepare.crop_size=96" in quick["prepare"] and "prepare.crop_size=96" in quick["train-static"]
    assert "static_detector.epochs=1" in quick["train-static"] and "static_detector.epochs=1" not in quick["prepare"]
    assert "training.phases.all=1" in quick["train"] and "training.phases.all=1" not in quick["embed"]
    smoke = {step.name: _parse(step.name, list(step.argv[1:])) for step in plans["smoke"]}
    config = load_command_config(smoke["train-static"])
    assert (config.prepare.crop_size, config.prepare.sequence_length) == (75, 16)
    assert config.static_detector.epochs == 1 and config.static_detector.run_eagerly is True
    assert smoke["prepare"].classes == "1,2,3,4" and smoke["prepare"].isogd.endswith("synth")
    assert load_command_config(smoke["train"]).training.run_eagerly is True
    assert smoke["evaluate"].dataset == "chalearn" and smoke["evaluate"].timing_repeats == 5


def test_the_demo_clip_is_the_first_line_of_the_synthetic_test_list(tmp_path):
    from stadnet_keras.data.synthetic import video_path, write_synthetic_dataset

    write_synthetic_dataset(tmp_path, classes=2, videos_per_class=0, valid_per_class=0, test_per_class=2,
                            min_frames=2, max_frames=3, subjects=3)
    first = (tmp_path / "test_list.txt").read_text().split()[0]
    assert first == video_path("test", 1) == "test/001/M_00001.avi"
    assert (tmp_path / first).is_file() and (tmp_path / "pose" / "test" / "001" / "M_00001").is_dir()
    steps = {step.name: step for step in _plans(tmp_path)["demo"]}
    predict = _parse("predict", list(steps["predict"].argv[1:]))
    assert predict.video == str(tmp_path / "out" / "synth" / first)
    assert predict.pose_dir == str(tmp_path / "out" / "synth" / "pose" / "test" / "001" / "M_00001")


def test_plan_needs_data_or_synth():
    with pytest.raises(ValueError, match="Received: neither"):
        plan("x")
    with pytest.raises(ValueError, match="data_format"):
        plan("x", data="d", data_format="csv")


def test_executor_skips_finished_steps_and_stops_at_a_failure_naming_it(tmp_path, capsys):
    done = tmp_path / "done.json"
    done.write_text("{}")
    bad = tmp_path / "missing.h5"
    steps = [
        Step("1/3 already finished", ("merge", "--out", str(tmp_path / "never.h5"), str(bad)), done),
        Step("2/3 merge nothing", ("merge", "--out", str(tmp_path / "merged.h5"), str(bad)), tmp_path / "merged.h5"),
        Step("3/3 never reached", ("merge", "--out", str(tmp_path / "later.h5"), str(bad)), None),
    ]
    with pytest.raises(StepFailed) as failure:
        run_steps(steps)
    message = str(failure.value)
    assert "\n" not in message and "'2/3 merge nothing'" in message and "stadnet merge" in message
    assert failure.value.code == 2 and failure.value.step is steps[1]
    printed = capsys.readouterr().out
    assert f"(skipped: {done} exists)" in printed and "$ stadnet merge --out" in printed
    assert "never reached" not in printed and not (tmp_path / "never.h5").exists()
    # a dry run prints every command and runs none
    run_steps(steps, dry_run=True)
    assert capsys.readouterr().out.count("$ stadnet merge") == 3
    # nothing printed when every step is done and asked to be quiet
    run_steps(steps[:1], quiet_when_done=True)
    assert capsys.readouterr().out == ""


def test_commands_report_a_failed_step_in_one_line(tmp_path, capsys, monkeypatch):
    failing = [Step("1/1 broken", ("merge", "--out", str(tmp_path / "m.h5"), str(tmp_path / "none.h5")), None)]
    monkeypatch.setattr(paper, "paper_plan", lambda args: failing)
    assert main(["paper", "praxis", "--data", str(tmp_path)]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("stadnet paper: step '1/1 broken' failed")


def test_layout_is_the_smoke_run_and_knows_when_it_is_complete(tmp_path):
    layout = PipelineLayout(tmp_path)
    assert notebook_utils.SmokeRun is PipelineLayout and not layout.complete()
    for path in (layout.run_dir / "head.keras", layout.evaluation_dir / "metrics.json"):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("")
    assert layout.complete()
    assert pipeline.SECTIONS["prepare"] == ("prepare", "depth")


def test_the_demo_shows_progress_and_its_overlay_names_the_true_label(tmp_path):
    steps = {step.name: list(step.argv) for step in _plans(tmp_path)["demo"]}
    assert not any("--no-progress" in argv for argv in steps.values())  # prepare and embed draw their bars
    predict = _parse("predict", steps["predict"][1:])
    assert predict.labels_from == str(tmp_path / "out" / "synth" / "manifest.csv")
    assert predict.output == str(tmp_path / "out" / "prediction.json")  # the JSON goes there, not to the console
