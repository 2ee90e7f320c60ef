"""A corrupt `.keras`, or a valid one of the wrong model, is one line naming the file.

Through the CLI (exit 2, one line on stderr): ``evaluate`` and ``predict`` on a run whose
head is random bytes, a truncated archive or the detector (files swapped), whose detector
is the head; ``train --resume`` from a corrupt checkpoint; ``training.init_from`` naming
the detector. Before: "File not found" for a corrupt file, and Keras tracebacks (or a
phase-schedule error) for the wrong model.
"""

import json
import shutil

import pytest

from stadnet_keras.cli import main as stadnet_main
from stadnet_keras.training.run_directory import RunDirectory
from tests.training.test_run_directory import stand_in_detector
from tests.training.test_trainer import EMBEDDING_DIM, T, TINY, write_embeddings


def one_line(capsys):
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from stadnet_keras.models.stadnet import build_stadnet_head

    root = tmp_path_factory.mktemp("model_files")
    embeddings = write_embeddings(root / "embeddings.h5")
    head = build_stadnet_head(5, sequence_length=T, embedding_dim=EMBEDDING_DIM, pose_units=4, fusion_units=4,
                              rnn_units=(4,), dynamic_units=4)
    head.save(root / "head.keras")
    stand_in_detector().save(root / "detector.keras")
    return root, embeddings


def make_run(root, head, detector):
    run = RunDirectory(root).create()
    shutil.copyfile(head, run.file(RunDirectory.HEAD))
    shutil.copyfile(detector, run.file(RunDirectory.STATIC_DETECTOR))
    run.write_class_names(["wave", "point", "clap", "stop", "come"])
    run.write_data({"embeddings": [], "static_detector": None, "layout": "paper"})
    return run


@pytest.mark.parametrize("damage", ["random bytes", "truncated"])
def test_a_corrupt_head_is_reported_as_corrupt(files, damage, tmp_path, capsys):
    root, embeddings = files
    run = make_run(tmp_path / "run", root / "head.keras", root / "detector.keras")
    valid = (root / "head.keras").read_bytes()
    run.file(RunDirectory.HEAD).write_bytes(b"\x8a\x01not a zip" * 100 if damage == "random bytes" else valid[: len(valid) // 2])
    code = stadnet_main(["evaluate", "--run", str(run.path), "--embeddings", str(embeddings), "--split", "valid"])
    line = one_line(capsys)
    assert code == 2
    assert f"{run.file(RunDirectory.HEAD)}: the head is not a Keras .keras archive (corrupt or truncated file)" in line
    assert "not found" not in line


def test_swapped_head_and_detector_name_the_file_and_both_models(files, tmp_path, capsys):
    root, embeddings = files
    run = make_run(tmp_path / "run", root / "detector.keras", root / "head.keras")  # swapped
    code = stadnet_main(["evaluate", "--run", str(run.path), "--embeddings", str(embeddings), "--split", "valid"])
    line = one_line(capsys)
    assert code == 2 and f"{run.file(RunDirectory.HEAD)}: expected the StaDNetHead" in line
    assert "inputs left_embedding (T, D), right_embedding (T, D), pose (T, P)" in line
    assert "Received: Functional 'detector' with inputs image (75, 75, 3)" in line
    # predict: the head is right, the detector is the head
    run = make_run(tmp_path / "run2", root / "head.keras", root / "head.keras")
    clip = tmp_path / "clip.mp4"
    clip.write_bytes(b"")
    code = stadnet_main(["predict", str(clip), "--run", str(run.path)])
    line = one_line(capsys)
    assert code == 2
    assert f"{run.file(RunDirectory.STATIC_DETECTOR)}: expected a static hand gesture detector (one image input (S, S, 3))" in line
    assert (f"Received: StaDNetHead 'stadnet_head' with inputs left_embedding ({T}, {EMBEDDING_DIM}), "
            f"pose ({T}, 129), right_embedding ({T}, {EMBEDDING_DIM})") in line


def test_train_resume_from_a_corrupt_checkpoint_and_init_from_the_detector(files, tmp_path, capsys):
    root, embeddings = files
    run = RunDirectory(tmp_path / "run").create()
    checkpoint = run.checkpoint_dir(1)
    checkpoint.mkdir()
    (checkpoint / "last.keras").write_bytes((root / "head.keras").read_bytes()[:1000])
    state = {"epoch": 1, "phase": "head", "phase_index": 1, "transferred": True, "best": None, "finished": False}
    (checkpoint / "state.json").write_text(json.dumps(state))
    from stadnet_keras.config import load_config

    config = load_config("demo", TINY + [f"data.embeddings={embeddings}"])
    run.write_config(config)
    assert stadnet_main(["train", "--run", str(run.path), "--resume"]) == 2
    assert f"{checkpoint / 'last.keras'}: the checkpoint is not a Keras .keras archive" in one_line(capsys)
    argv = ["train", "--config", "demo", "--run", str(tmp_path / "new"), "--embeddings", str(embeddings)]
    for item in TINY + ["training.pretrain.enabled=false", f"training.init_from={root / 'detector.keras'}"]:
        argv += ["--set", item]
    assert stadnet_main(argv) == 2
    line = one_line(capsys)
    assert f"{root / 'detector.keras'}: expected the StaDNetHead" in line and "as the init_from head" in line
    assert "Received: Functional 'detector' with inputs image (75, 75, 3)" in line
