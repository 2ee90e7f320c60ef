"""One-line errors: bad input files given to the commands end in one line naming the file,
what was expected and what was received (``stadnet CMD: error: FILE: ... Received: ...``) and exit
status 2, never a Python traceback nor a message without the file.

Each row of :data:`CASES` is (command line, the fault injected, message fragments, exit status):

- truncated / non-HDF5 / incomplete features and embeddings files to ``embed``, ``train-static``,
  ``merge``, ``evaluate`` and ``train`` (the opener :func:`stadnet_keras.data.hdf5.open_hdf5`);
- out-of-range labels in an embeddings (or features) file (:func:`stadnet_keras.data.hdf5.check_labels`);
- ``--out`` and the other file outputs pointing at an existing folder;
- non-UTF-8 manifest, class list and IsoGD list files;
- pose input whose person entry is not an object, or whose keypoints are a bare number.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from stadnet_keras.cli import main

T, SIZE, DIM, NUM_STATIC = 4, 8, 8, 3
CLASS_NAMES = ["wave", "point", "clap"]
LABELS = [0, 1, 2, 0, 1, -1]
SPLITS = ["train", "train", "train", "test", "test", "test"]
GOOD_PERSON = {"pose_keypoints_2d": [10.0, 10.0, 0.9] * 25, "hand_left_keypoints_2d": [], "hand_right_keypoints_2d": []}


def _write_embeddings(path, labels=LABELS):
    """A tiny embeddings file through the schema's one writer."""
    from stadnet_keras.data.hdf5 import base_attributes, embeddings_writer

    count = len(labels)
    rng = np.random.default_rng(0)
    features_attrs = {**base_attributes("features", T, 75, "paper", CLASS_NAMES, fps=10.0),
                      "pose_mean": np.zeros(129, np.float32), "pose_std": np.ones(129, np.float32)}
    writer = embeddings_writer(path, count, features_attrs, embedding_dim=DIM, num_static=NUM_STATIC,
                               detector="static.keras", source_features="features.h5")
    writer.write_block(
        0, left_embedding=rng.normal(size=(count, T, DIM)).astype("f2"),
        right_embedding=rng.normal(size=(count, T, DIM)).astype("f2"),
        static_left=np.zeros((count, T, NUM_STATIC), "f2"), static_right=np.zeros((count, T, NUM_STATIC), "f2"),
        pose=rng.normal(size=(count, T, 129)).astype("f4"), hand_present=np.ones((count, T, 2), "u1"),
        label=np.asarray(labels, "i4"), length=np.full(count, T, "i2"), video=[f"v/{i}.avi" for i in range(count)],
        split=SPLITS[:count], fps=np.full(count, 10.0, "f4"),
    )
    return writer.close(pose_statistics=False)


def _truncated(source, path):
    data = Path(source).read_bytes()
    Path(path).write_bytes(data[: len(data) // 2])
    return path


def _without(source, path, dataset):
    shutil.copy(source, path)
    with h5py.File(path, "r+") as handle:
        del handle[dataset]
    return path


def _with_label(source, path, sample, label):
    shutil.copy(source, path)
    with h5py.File(path, "r+") as handle:
        labels = handle["label"][...]
        labels[sample] = label
        handle["label"][...] = labels
    return path


def _openpose_folder(folder, bad_document):
    """Three OpenPose frames; the middle one is ``bad_document``."""
    folder.mkdir(parents=True)
    for frame in range(3):
        document = bad_document if frame == 1 else {"version": 1.3, "people": [GOOD_PERSON]}
        (folder / f"clip_{frame:012d}_keypoints.json").write_text(json.dumps(document))
    return folder


def _tiny_video(path, frames=3):
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 32))
    for index in range(frames):
        writer.write(np.full((32, 32, 3), 40 * index, np.uint8))
    writer.release()
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Every input file of :data:`CASES`, made once: ``{name: path}`` (plus ``root``)."""
    import keras

    from stadnet_keras.models.stadnet import build_stadnet_head
    from stadnet_keras.training.run_directory import RunDirectory
    from tests.data.helpers import random_features

    root = tmp_path_factory.mktemp("faults")
    made = {"root": root}
    features = root / "features.h5"
    random_features(features, num_samples=4, size=SIZE, sequence_length=T, static=True, class_names=CLASS_NAMES,
                    labels=[0, 1, 2, 0])
    embeddings = _write_embeddings(root / "embeddings.h5")
    made["features"], made["embeddings"] = features, embeddings
    made["features_truncated"] = _truncated(features, root / "features_truncated.h5")
    made["embeddings_truncated"] = _truncated(embeddings, root / "embeddings_truncated.h5")
    made["not_hdf5"] = root / "not_hdf5.h5"
    made["not_hdf5"].write_text("video,label\nclip.mp4,wave\n")
    made["features_no_left"] = _without(features, root / "features_no_left.h5", "left")
    made["features_no_label"] = _without(features, root / "features_no_label.h5", "label")
    made["embeddings_no_left"] = _without(embeddings, root / "embeddings_no_left.h5", "left_embedding")
    made["labels_too_high"] = _with_label(embeddings, root / "labels_too_high.h5", 2, 7)
    made["labels_negative"] = _with_label(embeddings, root / "labels_negative.h5", 4, -3)
    made["features_label_too_high"] = _with_label(features, root / "features_label_too_high.h5", 1, 3)
    made["detector"] = root / "static_detector.keras"
    made["detector"].write_bytes(b"")  # keras.saving.load_model is replaced by a stub (see `commands`)
    run = RunDirectory(root / "run").create()
    keras.utils.set_random_seed(0)
    run.export_head(build_stadnet_head(len(CLASS_NAMES), sequence_length=T, embedding_dim=DIM, pose_units=4,
                                       fusion_units=4, rnn_units=(4,), dynamic_units=4))
    run.write_class_names(CLASS_NAMES)
    run.write_data({"embeddings": [str(embeddings)], "static_detector": None, "layout": "paper"})
    made["run"] = run.path
    made["folder"] = root / "existing_folder"
    made["folder"].mkdir()
    latin1 = "café".encode("latin-1")
    made["manifest_latin1"] = root / "manifest_latin1.csv"
    made["manifest_latin1"].write_bytes(b"video,label\nclips/" + latin1 + b".mp4,wave\n")
    made["manifest"] = root / "manifest.csv"
    made["manifest"].write_text("video,label\nclips/cafe.mp4,wave\n")
    made["classes_latin1"] = root / "classes_latin1.txt"
    made["classes_latin1"].write_bytes(b"wave\n" + latin1 + b"\n")
    made["isogd"] = root / "isogd"
    made["isogd"].mkdir()
    (made["isogd"] / "train_list.txt").write_bytes(b"train/001/M_00001.avi train/001/K_00001.avi 1\n"
                                                   b"train/001/M_" + latin1 + b".avi train/001/K_00002.avi 2\n")
    made["video"] = _tiny_video(root / "clip.avi")
    made["pose_person_int"] = _openpose_folder(root / "pose_person_int", {"version": 1.3, "people": [GOOD_PERSON, 5]})
    made["pose_person_list"] = _openpose_folder(root / "pose_person_list", {"version": 1.3, "people": [[1, 2, 3]]})
    made["pose_keypoints_number"] = _openpose_folder(root / "pose_keypoints_number",
                                                     {"version": 1.3, "people": [{"pose_keypoints_2d": 5}]})
    made["pose_hand_number"] = _openpose_folder(
        root / "pose_hand_number", {"version": 1.3, "people": [{**GOOD_PERSON, "hand_right_keypoints_2d": 7.5}]})
    return made


class _Output:
    def __init__(self, width):
        self.shape = (None, width)


class _Detector:
    """What ``stadnet embed`` reads of a loaded detector before the features file is checked."""

    name = "stub_detector"
    input_shape = (None, SIZE, SIZE, 3)
    output = {"embedding": _Output(DIM), "static_gesture": _Output(3)}
    class_names = ("a", "b", "c")


@pytest.fixture
def commands(files, monkeypatch, tmp_path):
    """Run ``stadnet ARGV`` (``{name}`` in an argument: a file of :func:`files`; ``{tmp}``: this test's folder).

    ``embed`` gets a stub detector (loading a real one is not what these tests are about)."""
    keras = pytest.importorskip("keras")

    def run(argv):
        if argv[0] == "embed":
            monkeypatch.setattr(keras.saving, "load_model", lambda *args, **kwargs: _Detector())
        names = {key: str(value) for key, value in files.items()} | {"tmp": str(tmp_path)}
        return main([argument.format(**names) for argument in argv])

    return run


def _frame(name):
    return "{root}/" + name + "/clip_000000000001_keypoints.json"


UNREADABLE = "is not a readable HDF5 file (truncated or corrupt?"
EMBED = ["embed", "--detector", "{detector}", "--out", "{tmp}/e.h5", "--no-progress"]
TRAIN_STATIC = ["train-static", "--out", "{tmp}/static", "--epochs", "1"]
MERGE = ["merge", "--out", "{tmp}/m.h5"]
EVALUATE = ["evaluate", "--run", "{run}", "--out", "{tmp}/ev", "--embeddings"]
TRAIN = ["train", "--config", "demo", "--run", "{tmp}/run", "--embeddings"]


def _unreadable(name):
    return ["{" + name + "}: ", UNREADABLE, "Received: "]


#: (id, command line, expected fragments of the one-line error, exit status)
CASES = [
    # --- a truncated / foreign / incomplete HDF5 file
    ("embed-truncated", EMBED + ["{features_truncated}"], _unreadable("features_truncated") + ["truncated file"], 2),
    ("embed-not-hdf5", EMBED + ["{not_hdf5}"], _unreadable("not_hdf5") + ["signature"], 2),
    ("embed-no-left", EMBED + ["{features_no_left}"],
     ["{features_no_left}: ", "missing datasets ['left']", "Received: "], 2),
    ("train-static-truncated", TRAIN_STATIC + ["{features_truncated}"], _unreadable("features_truncated"), 2),
    ("train-static-not-hdf5", TRAIN_STATIC + ["{not_hdf5}"], _unreadable("not_hdf5"), 2),
    ("train-static-no-left", TRAIN_STATIC + ["{features_no_left}"],
     ["{features_no_left}: ", "'left' is missing", "Received: "], 2),
    ("merge-truncated", MERGE + ["{features}", "{features_truncated}"], _unreadable("features_truncated"), 2),
    ("merge-not-hdf5", MERGE + ["{not_hdf5}"], _unreadable("not_hdf5"), 2),
    ("merge-no-left", MERGE + ["{features_no_left}"],
     ["{features_no_left}: ", "lacks the datasets ['left']", "Received: "], 2),
    ("merge-no-label", MERGE + ["{features_no_label}"],
     ["{features_no_label}: ", "lacks the datasets ['label']", "Received: "], 2),
    ("evaluate-truncated", EVALUATE + ["{embeddings_truncated}"], _unreadable("embeddings_truncated"), 2),
    ("evaluate-not-hdf5", EVALUATE + ["{not_hdf5}"], _unreadable("not_hdf5"), 2),
    ("evaluate-no-left", EVALUATE + ["{embeddings_no_left}"],
     ["{embeddings_no_left}: ", "missing datasets ['left_embedding']", "Received: "], 2),
    ("train-truncated", TRAIN + ["{embeddings_truncated}"], _unreadable("embeddings_truncated"), 2),
    # --- labels outside the class list
    ("train-label-too-high", TRAIN + ["{labels_too_high}"],
     ["{labels_too_high}: sample 2 has label 7", "-1 (unknown) or 0..2 (the 3 class_names)", "Received: label 7"], 2),
    ("train-label-negative", TRAIN + ["{labels_negative}"],
     ["{labels_negative}: sample 4 has label -3", "(the 3 class_names)", "Received: label -3"], 2),
    ("evaluate-label-too-high", EVALUATE + ["{labels_too_high}"],
     ["{labels_too_high}: sample 2 has label 7", "1 of 6 samples are out of range", "Received: label 7"], 2),
    ("embed-label-too-high", EMBED + ["{features_label_too_high}"],
     ["{features_label_too_high}: sample 1 has label 3", "(the 3 class_names)", "Received: label 3"], 2),
    # --- a file output that names an existing folder
    ("prepare-out-folder", ["prepare", "--manifest", "{manifest}", "--out", "{folder}"],
     ["{folder}: --out must name a file to write", "{folder}/features.h5", "Received: a directory"], 2),
    ("prepare-failures-folder", ["prepare", "--manifest", "{manifest}", "--out", "{tmp}/f.h5", "--failures", "{folder}"],
     ["{folder}: --failures must name a file", "Received: a directory"], 2),
    ("embed-out-folder", ["embed", "{features}", "--detector", "{detector}", "--out", "{folder}"],
     ["{folder}: --out must name a file to write", "{folder}/embeddings.h5", "Received: a directory"], 2),
    ("merge-out-folder", ["merge", "{features}", "--out", "{folder}"],
     ["{folder}: --out must name a file to write", "Received: a directory"], 2),
    ("predict-output-folder", ["predict", "{video}", "--run", "{run}", "--output", "{folder}"],
     ["{folder}: --output must name a file to write", "Received: a directory"], 2),
    ("predict-render-folder", ["predict", "{video}", "--run", "{run}", "--render", "{folder}"],
     ["{folder}: --render must name a file to write", "{folder}/overlay.webm", "Received: a directory"], 2),
    ("stream-jsonl-folder", ["stream", "--source", "{video}", "--run", "{run}", "--jsonl", "{folder}"],
     ["{folder}: --jsonl must name a file to write", "Received: a directory"], 2),
    ("stream-render-folder", ["stream", "--source", "{video}", "--run", "{run}", "--render", "{folder}"],
     ["{folder}: --render must name a file to write", "Received: a directory"], 2),
    # --- text files that are not UTF-8
    ("prepare-manifest-latin1", ["prepare", "--manifest", "{manifest_latin1}", "--out", "{tmp}/f.h5"],
     ["{manifest_latin1}:2: this manifest is not UTF-8 text (byte 0xe9 at column 10)", "Received: "], 2),
    ("prepare-classes-latin1", ["prepare", "--manifest", "{manifest}", "--classes", "@{classes_latin1}", "--out", "{tmp}/f.h5"],
     ["{classes_latin1}:2: this class list file is not UTF-8 text (byte 0xe9 at column 4)", "Received: "], 2),
    ("prepare-isogd-list-latin1", ["prepare", "--isogd", "{isogd}", "--lists", "train_list.txt", "--out", "{tmp}/f.h5"],
     ["{isogd}/train_list.txt:2: this IsoGD list file is not UTF-8 text (byte 0xe9 at column 16)", "Received: "], 2),
    # --- pose input: a person that is not an object, keypoints that are a bare number
    ("stream-person-not-object", ["stream", "--source", "{video}", "--run", "{run}", "--pose-dir", "{pose_person_int}"],
     [_frame("pose_person_int") + ": person 1: expected an object with `pose_keypoints_2d`", "Received: int 5"], 2),
    ("stream-person-list", ["stream", "--source", "{video}", "--run", "{run}", "--pose-dir", "{pose_person_list}"],
     [_frame("pose_person_list") + ": person 0: expected an object", "Received: list [1, 2, 3]"], 2),
    ("stream-keypoints-number", ["stream", "--source", "{video}", "--run", "{run}", "--pose-dir", "{pose_keypoints_number}"],
     [_frame("pose_keypoints_number") + ": person 0 `pose_keypoints_2d`: expected a flat list of 75 numbers",
      "Received: int 5"], 2),
    ("predict-hand-number", ["predict", "{video}", "--run", "{run}", "--pose-dir", "{pose_hand_number}"],
     [_frame("pose_hand_number") + ": person 0 `hand_right_keypoints_2d`: expected a flat list of 63 numbers",
      "Received: float 7.5"], 2),
]


@pytest.fixture
def light_recognizer(monkeypatch):
    """``predict`` with a recognizer whose models are not loaded: its real pose reading runs, then it stops."""
    from stadnet_keras.inference import offline

    class Light:
        class_names, crop_size, person = CLASS_NAMES, SIZE, "center"

        def predict_video(self, video, pose_dir=None, pose_format="auto", **options):
            offline.Recognizer.pose(self, video, pose_dir, pose_format)
            raise AssertionError("the pose input should have been refused")

    monkeypatch.setattr(offline.Recognizer, "from_run", classmethod(lambda cls, *args, **kwargs: Light()))


@pytest.mark.parametrize("argv, fragments, status", [case[1:] for case in CASES], ids=[case[0] for case in CASES])
def test_a_bad_input_file_is_one_line_naming_the_file(argv, fragments, status, commands, files, light_recognizer, capsys):
    assert commands(argv) == status
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines, captured.out
    error = lines[-1]
    assert error.startswith(f"stadnet {argv[0]}: error: "), captured.err
    assert "Traceback" not in captured.err
    names = {key: str(value) for key, value in files.items()}
    for fragment in fragments:
        assert fragment.format(**names) in error, error
    assert "\n" not in error


def test_no_output_is_left_and_nothing_was_written_into_the_folder(commands, files, tmp_path, capsys):
    """The folder check comes first: the existing folder stays empty, no temporary file is left beside it."""
    assert commands(["merge", "{features}", "--out", "{folder}"]) == 2
    assert commands(["embed", "{features}", "--detector", "{detector}", "--out", "{folder}"]) == 2
    assert list(files["folder"].iterdir()) == []
    assert not [path.name for path in files["root"].iterdir() if path.name.startswith(".existing_folder")]
    capsys.readouterr()


def test_check_labels_accepts_minus_one_and_every_class_index():
    from stadnet_keras.data.hdf5 import check_labels

    check_labels(np.array([-1, 0, 1, 2]), 3)
    check_labels(np.array([5, -1]), 0)  # no class names: only >= -1 is checked
    with pytest.raises(ValueError, match=r"^f\.h5: sample 1 has label -2, .* 2 of 3 samples are out of range\. Received: label -2$"):
        check_labels(np.array([0, -2, 3]), 3, "f.h5")


def test_a_corrupt_chunk_is_reported_with_the_dataset_and_the_sample(tmp_path):
    """A file whose compressed chunk bytes were overwritten opens, but reading that sample fails in one line."""
    from stadnet_keras.data.hdf5 import SampleFile

    path = tmp_path / "crops.h5"
    with h5py.File(path, "w") as handle:
        handle.create_dataset("left", data=np.zeros((2, 4096), np.uint8), chunks=(1, 4096), compression="lzf")
    with h5py.File(path, "r") as handle:
        info = handle["left"].id.get_chunk_info(1)
    with open(path, "r+b") as stream:
        stream.seek(info.byte_offset)
        stream.write(b"\xff" * info.size)
    with SampleFile(path) as data:
        assert not data.read(0, ["left"])["left"].any()  # the other sample's chunk is intact
        with pytest.raises(ValueError, match=r"crops\.h5: dataset 'left' \(sample 1\) is not readable \(truncated or "
                                             r"corrupt file\?\); .* Received: "):
            data.read(1, ["left"])
        with pytest.raises(ValueError, match=r"dataset 'left' \(samples 0\.\.1\) is not readable"):
            data.read_rows([0, 1], ["left"])
