"""`--config` / `--set` on the pipeline commands: config values fill the options, explicit options win,
and a crop-size mismatch between a features file and a detector stops the command at its start."""

import argparse

import h5py
import pytest

from stadnet_keras.cli import command_parser, main
from stadnet_keras.commands import train_static
from stadnet_keras.commands.options import check_run_crop_size, features_crop_size
from stadnet_keras.config import load_config


def _features(path, size=75):
    """A stand-in features file: only the crop-size attribute the commands read first."""
    with h5py.File(path, "w") as handle:
        handle.attrs["S"] = size
    return path


def _parse(name, argv):
    return command_parser(name)[0].parse_args(argv)


def test_features_crop_size_reads_the_attribute_or_the_crops(tmp_path):
    assert features_crop_size(_features(tmp_path / "a.h5", 96)) == 96
    with h5py.File(tmp_path / "b.h5", "w") as handle:
        handle.create_dataset("left", shape=(1, 2, 80, 80, 3), dtype="u1")
    assert features_crop_size(tmp_path / "b.h5") == 80
    with pytest.raises(ValueError, match="features file not found"):
        features_crop_size(tmp_path / "missing.h5")


def test_train_static_input_size_comes_from_option_config_file_or_crop_size(tmp_path):
    features = _features(tmp_path / "f.h5", 75)

    def size(argv):
        args = _parse("train-static", argv + ["--out", str(tmp_path / "out")])
        return train_static.detector_crop_size(args, load_config(args.config, args.overrides))

    assert size(["--epochs", "0"]) == 224                                   # defaults: prepare.crop_size
    assert size(["--epochs", "0", "--config", "demo"]) == 75                # the demo preset
    assert size(["--epochs", "0", "--config", "demo", "--set", "prepare.crop_size=99"]) == 99
    assert size(["--epochs", "0", "--set", "static_detector.input_size=120"]) == 120
    assert size(["--epochs", "0", "--config", "demo", "--input-size", "80"]) == 80   # the option wins
    assert size([str(features), "--config", "chalearn"]) == 75             # the file's crops, not the preset's 224
    assert size([str(features), "--input-size", "75"]) == 75


@pytest.mark.parametrize("extra, named", [(["--input-size", "224"], "--input-size"),
                                          (["--set", "static_detector.input_size=224"], "static_detector.input_size")])
def test_train_static_refuses_to_resize_75_px_crops_to_224(tmp_path, capsys, extra, named):
    features = _features(tmp_path / "f.h5", 75)
    assert main(["train-static", str(features), "--out", str(tmp_path / "out"), *extra]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("stadnet train-static: error: ") and "\n" not in message
    assert "75-px hand crops" in message and f"{named}: 224 px" in message and f"leave {named} unset" in message
    assert not (tmp_path / "out").exists()


def test_train_static_needs_data_unless_it_only_saves_the_initial_detector(tmp_path, capsys):
    assert main(["train-static", "--out", str(tmp_path / "out"), "--epochs", "2"]) == 2
    assert "only --epochs 0 goes without" in capsys.readouterr().err


def test_train_static_passes_config_values_and_explicit_options_win(tmp_path, monkeypatch):
    from stadnet_keras.training import static as static_module

    calls = []
    monkeypatch.setattr(static_module, "train_static_detector", lambda data, out, **kwargs: calls.append(kwargs) or {
        "evaluated_on": "validation", "accuracy": 1.0, "num_evaluated": 1, "num_train": 1})
    features = _features(tmp_path / "f.h5", 75)
    base = ["train-static", str(features), "--out", str(tmp_path / "out"), "--config", "demo"]
    assert main(base) == 0
    assert main(base + ["--epochs", "7", "--weights", "imagenet", "--set", "static_detector.batch_size=4",
                        "--set", "static_detector.run_eagerly=true", "--batch-norm-momentum", "0.8",
                        "--set", "static_detector.graph_optimizer=true"]) == 0
    preset, explicit = calls
    assert (preset["crop_size"], preset["weights"], preset["epochs"], preset["batch_size"]) == (75, None, 1, 32)
    assert preset["run_eagerly"] is False and preset["learning_rate"] == pytest.approx(1e-3)
    assert (preset["frame_stride"], preset["bn_recalibration_batches"], preset["augment"]) == (2, 0, True)
    assert (preset["batch_norm_momentum"], preset["graph_optimizer"]) == (0.9, False)
    assert (explicit["weights"], explicit["epochs"], explicit["batch_size"], explicit["run_eagerly"]) == ("imagenet", 7, 4, True)
    assert (explicit["batch_norm_momentum"], explicit["graph_optimizer"]) == (0.8, True)


def test_train_static_builds_the_photo_cropper_for_an_image_folder_only(tmp_path, monkeypatch, capsys):
    from stadnet_keras.data import hand_photos
    from stadnet_keras.training import static as static_module

    calls = []
    monkeypatch.setattr(static_module, "train_static_detector", lambda data, out, **kwargs: calls.append(kwargs) or {
        "evaluated_on": "validation", "accuracy": 1.0, "num_evaluated": 1, "num_train": 1})
    built = []
    monkeypatch.setattr(hand_photos, "HandPhotoCropper", lambda *args, **kwargs: built.append((args, kwargs)) or None)
    photos = tmp_path / "photos"
    photos.mkdir()
    base = ["train-static", str(photos), "--out", str(tmp_path / "out"), "--config", "demo"]
    assert main(base + ["--person", "left", "--depth-weights", str(tmp_path / "depth")]) == 0
    assert main(base + ["--photos", "crops"]) == 0
    (args, kwargs), = built  # none for ready crops
    assert args == (75, "auto") and (kwargs["backend"], kwargs["person"]) == ("mediapipe", "left")
    assert kwargs["depth_weights"] == str(tmp_path / "depth")
    assert [call["photos"] for call in calls] == ["auto", "crops"]
    features = _features(tmp_path / "f.h5", 75)
    assert main(["train-static", str(features), "--out", str(tmp_path / "out"), "--photos", "people"]) == 2
    assert "--photos only apply to an image folder" in capsys.readouterr().err


def test_prepare_reads_the_prepare_and_depth_sections(tmp_path, monkeypatch):
    from stadnet_keras.commands import prepare as prepare_command
    from stadnet_keras.data import prepare as prepare_module
    from stadnet_keras.data.records import VideoRecord

    seen = {}

    class Result:
        failed = 0

        def summary(self):
            return "prepare: done"

    def fake_prepare(records, out, class_names, config, workers=1, **kwargs):
        seen.update(config=config, workers=workers)
        return Result()

    monkeypatch.setattr(prepare_command, "load_records", lambda args: (
        [VideoRecord(video="a.avi", label=0, split="train")], ["a"], {"kind": "manifest"}))
    monkeypatch.setattr(prepare_module, "prepare_dataset", fake_prepare)
    base = ["prepare", "--manifest", "m.csv", "--out", str(tmp_path / "f.h5")]
    assert main(base + ["--config", "chalearn", "--set", "depth.weights=" + str(tmp_path / "depth")]) == 0
    config, workers = seen["config"], seen["workers"]
    assert (config.crop_size, config.sequence_length, config.layout, config.min_frames, workers) == (224, 40, "paper", 5, 4)
    assert config.depth_weights == str(tmp_path / "depth")
    assert main(base + ["--config", "demo", "--set", "prepare.sequence_length=16", "--size", "80", "--workers", "2",
                        "--layout", "released"]) == 0
    config, workers = seen["config"], seen["workers"]
    assert (config.crop_size, config.sequence_length, config.layout, workers) == (80, 16, "released", 2)
    assert main(base) == 0 and seen["config"].crop_size == 224 and seen["workers"] == 1  # no config: the old defaults
    assert main(base + ["--set", "prepare.backend=openpose"]) == 2


def test_embed_stops_before_work_when_the_detector_takes_other_crops(tmp_path, capsys, monkeypatch):
    keras = pytest.importorskip("keras")

    class Detector:
        input_shape = (None, 96, 96, 3)

    monkeypatch.setattr(keras.saving, "load_model", lambda path, **kwargs: Detector())
    detector = tmp_path / "static_detector.keras"
    detector.write_bytes(b"")
    features = _features(tmp_path / "f.h5", 75)
    assert main(["embed", str(features), "--detector", str(detector), "--out", str(tmp_path / "e.h5")]) == 2
    message = capsys.readouterr().err
    assert "75-px hand crops" in message and f"the detector {detector}: 96 px" in message and "--size 96" in message
    assert not (tmp_path / "e.h5").exists() and not (tmp_path / "e.h5.partial").exists()


def test_predict_and_stream_check_a_given_config_against_the_run_detector():
    def args(*argv):
        namespace = argparse.Namespace(config=None, overrides=[])
        if argv:
            namespace.config = argv[0]
            namespace.overrides = list(argv[1:])
        return namespace

    check_run_crop_size(args(), load_config(None), 75, "RUN")  # no config: the run's detector decides
    check_run_crop_size(args("demo"), load_config("demo"), 75, "RUN")
    with pytest.raises(ValueError) as error:
        check_run_crop_size(args("chalearn"), load_config("chalearn"), 75, "runs/demo/train")
    message = str(error.value)
    assert "prepare.crop_size: 224-px" in message and "runs/demo/train: 75 px" in message
    assert "--set prepare.crop_size=75" in message
    with pytest.raises(ValueError, match="--set static_detector.input_size=75"):
        config = load_config(None, ["static_detector.input_size=128"])
        check_run_crop_size(args(None, "static_detector.input_size=128"), config, 75, "RUN")
    for name in ("predict", "stream"):
        parsed = _parse(name, (["clip.mp4"] if name == "predict" else ["--source", "0"]) + ["--run", "R", "--config", "demo"])
        assert parsed.backend is None and parsed.depth_weights is None and parsed.config == "demo"
