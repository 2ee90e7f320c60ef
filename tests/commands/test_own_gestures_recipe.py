"""The README's own-gestures recipe, run line by line as written, on a tiny folder-per-class set.

The commands are read from the README block that follows the marker
``<!-- own-gestures recipe`` and run in that order through ``stadnet_keras.cli.main`` in
a folder holding ``root/<label>/<clip>.mp4`` (synthetic clips, re-encoded as MP4 and
arranged by label, no pose files: MediaPipe finds the pose, as for a user's clips) and
``hand_photos/<shape>/*.png``. Paths, options and order are the README's; the only
change is :data:`FAST`: options appended to a few lines so the run stays small (75-px
crops, 16 frames, one epoch, tiny widths). Each command must exit 0, and the files the
next command needs must exist: the splits ``prepare --folder`` drew, the detector ``train``
copied into the run (``predict --run`` needs it), the evaluation of the test split and the
overlay with the prediction.
"""

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mediapipe", reason="the recipe runs MediaPipe Holistic (pip install -e '.[mediapipe]')")

README = Path(__file__).resolve().parents[2] / "README.md"
MARKER = "<!-- own-gestures recipe"
#: the class folders of the tiny set (the synthetic classes circle-5, circle-A, swipe-5, swipe-A)
LABELS = ("wave", "stop", "point", "clap")
#: options appended to the README's lines, only to keep the test small and fast
FAST = {
    "prepare": ["--size", "75", "--sequence-length", "16"],
    "train-static": ["--input-size", "75", "--epochs", "1", "--bn-recalibration-batches", "1", "--run-eagerly",
                     "--progress", "none"],
    "train": ["--set", "training.phases.all=2", "--set", "model.pose_units=8", "--set", "model.fusion_units=16",
              "--set", "model.rnn_units=[16]", "--set", "model.dynamic_units=8", "--progress", "none"],
    "evaluate": ["--timing-repeats", "1"],
}


def recipe_commands(readme: Path = README) -> list[list[str]]:
    """The ``stadnet`` lines of the README's own-gestures block, comments removed."""
    text = readme.read_text(encoding="utf-8")
    assert MARKER in text, f"{readme}: the own-gestures recipe block is marked with {MARKER!r}"
    block = re.search(r"```bash\n(.*?)```", text[text.index(MARKER):], re.S)
    assert block, "a ```bash block follows the marker"
    commands = [shlex.split(line, comments=True) for line in block.group(1).splitlines() if line.strip()]
    assert all(words[0] == "stadnet" for words in commands), commands
    return [words[1:] for words in commands]


def _tiny_folder_set(work: Path) -> None:
    """``root/<label>/<clip>.mp4``: 4 classes x 3 synthetic clips of 10-13 frames, and 2 x 6 hand photos."""
    import cv2

    from stadnet_keras.data.manifest import load_manifest
    from stadnet_keras.data.synthetic import write_synthetic_dataset
    from stadnet_keras.video import read_video, write_video

    synthetic = write_synthetic_dataset(work / "synthetic", classes="2x2", videos_per_class=1, valid_per_class=1,
                                        test_per_class=1, min_frames=10, max_frames=13, subjects=8, seed=3)
    records, names = load_manifest(work / "synthetic" / "manifest.csv", class_names=synthetic.class_names)
    counters = {}
    for record in records:
        label = LABELS[record.label]
        counters[label] = counters.get(label, 0) + 1
        frames, info = read_video(record.path)
        write_video(work / "root" / label / f"clip{counters[label]:02d}.mp4", frames, info.fps)
    rng = np.random.default_rng(0)
    for shape, radius in (("fist", 14), ("palm", 30)):
        for index in range(6):
            image = np.zeros((75, 75, 3), np.uint8)
            cv2.circle(image, (37 + int(rng.integers(-6, 7)), 37), radius, (200, 160, 120), -1)
            folder = work / "hand_photos" / shape
            folder.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(folder / f"{index}.png"), image)


def test_the_readme_recipe_names_the_commands_in_pipeline_order():
    names = [words[0] for words in recipe_commands()]
    assert names == ["prepare", "train-static", "embed", "train", "evaluate", "predict"]
    commands = {words[0]: words for words in recipe_commands()}
    assert "--folder" in commands["prepare"] and "--run" in commands["predict"]
    assert "--weights" not in commands["train-static"]  # offline by default: nothing downloaded


@pytest.mark.slow
@pytest.mark.mediapipe
def test_own_gestures_recipe_runs_as_written_on_a_folder_per_class(tmp_path, monkeypatch, capsys):
    from stadnet_keras.cli import main

    _tiny_folder_set(tmp_path)
    monkeypatch.chdir(tmp_path)
    for words in recipe_commands():
        argv = words + FAST.get(words[0], [])
        assert main(argv) == 0, f"stadnet {shlex.join(argv)} failed:\n{capsys.readouterr().err[-3000:]}"
        printed = capsys.readouterr()
        if words[0] == "prepare":  # 3 clips per class: one each for train, valid and test
            manifest = [line.split(",") for line in Path("features.manifest.csv").read_text().splitlines()[1:]]
            assert len(manifest) == 12
            for label in LABELS:
                assert sorted(row[2] for row in manifest if row[1] == label) == ["test", "train", "valid"], label
            assert "prepare: splits per class, a seeded fraction" in printed.out
        if words[0] == "train":
            assert "train: static detector of the embeddings" in printed.out
            assert "stadnet train: == stage 1/1 all: epochs 1-2 of 2" in printed.err  # a notice: stderr
    run = Path("runs/mine")
    assert (run / "static_detector.keras").is_file() and (run / "head.keras").is_file()
    metrics = json.loads((run / "evaluation" / "test" / "metrics.json").read_text())
    assert metrics["num_samples"] == 4  # one held-out clip per class
    prediction = json.loads(printed.out)
    assert prediction["dynamic"][0]["label"] in LABELS and len(prediction["static"]) == prediction["frames"]
    predict = recipe_commands()[-1]
    if "--render" in predict:
        overlay = Path(predict[predict.index("--render") + 1])
        assert overlay.is_file() and overlay.stat().st_size > 0 and prediction["render"] == str(overlay)
