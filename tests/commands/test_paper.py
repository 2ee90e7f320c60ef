"""`stadnet paper` (make train-chalearn / make train-praxis): stops at once without data, plans the paper's steps."""

import pytest

from stadnet_keras.cli import command_parser, main
from stadnet_keras.commands import paper


def parse(argv):
    return command_parser("paper")[0].parse_args(argv)


@pytest.mark.parametrize("dataset, words", [("chalearn", "IsoGD"), ("praxis", "manifest")])
def test_without_data_it_stops_at_once_and_says_what_to_download(dataset, words, capsys):
    assert main(["paper", dataset]) == 2
    message = capsys.readouterr().err
    assert words in message and "Received: DATA is empty" in message


def test_missing_data_path_is_named(tmp_path, capsys):
    assert main(["paper", "chalearn", "--data", str(tmp_path / "nope")]) == 2
    assert "nope" in capsys.readouterr().err


def test_plan_follows_the_paper_pipeline_and_passes_pose_split_and_settings(tmp_path):
    args = parse(["chalearn", "--data", str(tmp_path), "--pose", "/p", "--split", "official", "--out", str(tmp_path / "run"),
                  "--set", "training.batch_size=16", "--size", "128"])
    steps = paper.paper_plan(args)
    assert [step.name for step in steps] == ["prepare", "train-static", "embed", "train", "evaluate"]
    prepare, static, embed, train, evaluate = (list(step.argv) for step in steps)
    assert prepare[prepare.index("--pose-root") + 1] == "/p" and prepare[prepare.index("--split") + 1] == "official"
    # the crop size is stated once and reaches every command that cuts or reads crops ...
    for argv in (prepare, static, embed, train):
        assert argv[argv.index("--config") + 1] == "chalearn" and "prepare.crop_size=128" in argv
    # ... while a training setting goes to train only
    assert "training.batch_size=16" in train and "training.batch_size=16" not in prepare
    # no --static-data: the ImageNet detector is saved untrained (train-static --epochs 0, no data)
    assert static[:2] == ["train-static", "--out"] and static[static.index("--epochs") + 1] == "0"
    assert f"data.static_detector={tmp_path / 'run' / 'static' / 'static_detector.keras'}" in train
    assert evaluate[evaluate.index("--dataset") + 1] == "chalearn"


def test_static_data_trains_a_detector_and_a_given_detector_is_used_as_is():
    with_data = paper.paper_plan(parse(["praxis", "--data", "m.csv", "--static-data", "hands/"]))
    assert list(with_data[1].argv[:2]) == ["train-static", "hands/"] and "--epochs" not in with_data[1].argv
    given = paper.paper_plan(parse(["praxis", "--data", "m.csv", "--static-detector", "d.keras"]))
    assert [step.name for step in given] == ["prepare", "embed", "train", "evaluate"]
    assert given[1].argv[given[1].argv.index("--detector") + 1] == "d.keras"
    assert "--split" not in given[0].argv and given[0].argv[:3] == ("prepare", "--manifest", "m.csv")


def test_dry_run_prints_every_step_and_runs_nothing(tmp_path, capsys):
    assert main(["paper", "praxis", "--data", str(tmp_path), "--out", str(tmp_path / "run"), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "stadnet prepare --manifest" in printed and "stadnet evaluate" in printed
    assert printed.count("\n$ stadnet ") == 5
    assert not (tmp_path / "run").exists()
