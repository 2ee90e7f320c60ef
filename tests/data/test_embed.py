"""``stadnet embed``: features HDF5 -> embeddings HDF5 (docs/architecture.md#embeddings-file), resumable."""

import json

import h5py
import keras
import numpy as np
import pytest

from stadnet_keras import cli
from stadnet_keras.data import embed as embed_module
from stadnet_keras.data.embed import embed_features, embed_frames
from stadnet_keras.data.hdf5 import check_file, provenance, read_attributes
from tests.keras_helpers import TINY_EMBEDDING_DIM, TINY_IMAGE_SIZE, TINY_NUM_STATIC, predict, tiny_static_detector

COUNT, STEPS, SIZE = 4, 3, TINY_IMAGE_SIZE
EMBEDDING_DATASETS = ("left_embedding", "right_embedding", "static_left", "static_right")


def write_features(path, seed=0):
    """A small features file through the schema's writer (absent hands = zero crops)."""
    from stadnet_keras.data.hdf5 import features_writer

    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (COUNT, STEPS, SIZE, SIZE, 3), dtype=np.uint8)
    right = rng.integers(0, 256, (COUNT, STEPS, SIZE, SIZE, 3), dtype=np.uint8)
    present = np.ones((COUNT, STEPS, 2), np.uint8)
    present[0, 1, 0] = 0  # left hand not found
    present[2, 0, 1] = 0  # right hand not found
    present[3, 2] = 0  # padding frame
    left[present[..., 0] == 0] = 0
    right[present[..., 1] == 0] = 0
    pose = rng.normal(size=(COUNT, STEPS, 129)).astype("float32")
    pose[3, 2] = 0
    arrays = {
        "pose": pose, "left": left, "right": right, "hand_present": present,
        "label": np.arange(COUNT, dtype=np.int32), "length": np.array([3, 3, 3, 2], np.int16),
        "video": [f"train/v{index}.avi" for index in range(COUNT)], "split": ["train", "train", "valid", "test"],
        "fps": np.full(COUNT, 10.0, np.float32),
        "static_left": rng.integers(-1, 3, (COUNT, STEPS)).astype(np.int16),
        "static_right": rng.integers(-1, 3, (COUNT, STEPS)).astype(np.int16),
    }
    with features_writer(path, COUNT, SIZE, ["a", "b", "c", "d"], sequence_length=STEPS, fps=10.0, static_labels=True,
                         dataset="praxis", synthetic=True, split_scheme="paper",
                         static_class_names=["x", "y", "z"]) as writer:
        writer.write_block(0, **arrays)
    return {"left": left, "right": right, "present": present, "pose": pose}


def read_all(path):
    with h5py.File(path, "r") as handle:
        data = {name: handle[name][...] for name in handle}
        attrs = dict(handle.attrs)
    return data, attrs


@pytest.fixture(scope="module")
def detector():
    keras.utils.set_random_seed(3)
    return tiny_static_detector(class_names=("p", "q", "r", "s"))


@pytest.fixture(scope="module")
def features(tmp_path_factory):
    path = tmp_path_factory.mktemp("features") / "features.h5"
    arrays = write_features(path)
    return path, arrays


@pytest.fixture(scope="module")
def reference(detector, features, tmp_path_factory):
    """An uninterrupted run with the in-memory detector."""
    path = tmp_path_factory.mktemp("reference") / "embeddings.h5"
    result = embed_features(features[0], detector, path, batch_size=4, progress=False)
    assert result["complete"] and result["path"] == path
    return path


def test_embeddings_are_the_detector_outputs_and_zero_for_absent_hands(detector, features, reference):
    """Also: the file is the embeddings schema, with the features file's provenance."""
    arrays = features[1]
    data, attrs = read_all(reference)
    assert data["left_embedding"].shape == (COUNT, STEPS, TINY_EMBEDDING_DIM)
    assert data["left_embedding"].dtype == np.float16
    assert data["static_right"].shape == (COUNT, STEPS, TINY_NUM_STATIC)
    for index, side in enumerate(("left", "right")):
        frames = arrays[side].reshape(-1, SIZE, SIZE, 3)
        expected = predict(detector, frames.astype("float32") / 255.0)
        present = arrays["present"][..., index].reshape(-1).astype(bool)
        embedding = data[f"{side}_embedding"].reshape(-1, TINY_EMBEDDING_DIM).astype("float32")
        probabilities = data[f"static_{side}"].reshape(-1, TINY_NUM_STATIC).astype("float32")
        np.testing.assert_allclose(embedding[present], expected["embedding"][present], rtol=2e-3, atol=2e-3)
        np.testing.assert_allclose(probabilities[present], expected["static_gesture"][present], atol=2e-3)
        assert not embedding[~present].any() and not probabilities[~present].any()
        assert (~present).sum() >= 2
    # Copies and attributes.
    np.testing.assert_array_equal(data["pose"], arrays["pose"])
    np.testing.assert_array_equal(data["hand_present"], arrays["present"])
    assert [value.decode() for value in data["split"]] == ["train", "train", "valid", "test"]
    with h5py.File(features[0], "r") as source:
        np.testing.assert_array_equal(data["static_left_label"], source["static_left"][...])
    assert attrs["kind"] == "embeddings" and attrs["T"] == STEPS and attrs["S"] == SIZE
    assert json.loads(attrs["static_class_names"]) == ["p", "q", "r", "s"]
    assert json.loads(attrs["static_label_class_names"]) == ["x", "y", "z"]
    assert attrs["done"] == COUNT and bool(attrs["complete"])
    assert not reference.with_name(reference.name + ".partial").exists()
    # provenance: the features file's, plus the detector and the source file
    origin = provenance(read_attributes(reference), reference)
    assert (origin["dataset"], origin["synthetic"], origin["split_scheme"]) == ("praxis", True, "paper")
    assert origin["crop_size"] == SIZE and origin["layout"] == "paper"
    assert origin["detector"] == f"<model {detector.name}>" and origin["source_features"] == str(features[0].resolve())
    check_file(reference, kind="embeddings")


def test_embed_frames_batches_do_not_change_results(detector, features):
    frames = features[1]["left"].reshape(-1, SIZE, SIZE, 3)
    small, _ = embed_frames(detector, frames, batch_size=4)
    large, _ = embed_frames(detector, frames, batch_size=16)
    np.testing.assert_allclose(small, large, atol=1e-5)
    present = np.zeros(len(frames), bool)
    present[3] = True
    only_one, _ = embed_frames(detector, frames, present=present, batch_size=4)
    assert not np.delete(only_one, 3, axis=0).any()
    np.testing.assert_allclose(only_one[3], large[3], atol=1e-5)


def test_stop_and_resume_equals_uninterrupted_run(detector, features, reference, tmp_path):
    out = tmp_path / "embeddings.h5"
    partial = tmp_path / "embeddings.h5.partial"
    first = embed_features(features[0], detector, out, batch_size=4, stop_after=1, progress=False)
    assert not first["complete"] and first["path"] == partial
    assert partial.exists() and not out.exists()
    with h5py.File(partial, "r") as handle:
        done = int(handle.attrs["done"])
        assert 1 <= done < COUNT
        assert not handle["left_embedding"][done:].any()  # not written yet
    second = embed_features(features[0], detector, out, batch_size=4, progress=False)
    assert second["complete"] and out.exists() and not partial.exists()
    assert second["frames_embedded"] + second["frames_absent"] == 2 * (COUNT - done) * STEPS
    expected, expected_attrs = read_all(reference)
    actual, actual_attrs = read_all(out)
    assert sorted(actual) == sorted(expected)
    for name in expected:
        np.testing.assert_array_equal(actual[name], expected[name], err_msg=name)
    assert actual_attrs["done"] == expected_attrs["done"] == COUNT


def test_crash_mid_run_then_rerun_equals_uninterrupted_run(detector, features, reference, tmp_path, monkeypatch):
    out = tmp_path / "embeddings.h5"
    calls = {"count": 0}
    original = embed_module._predict_batch

    def failing(model, batch):
        calls["count"] += 1
        if calls["count"] == 4:
            raise RuntimeError("simulated crash")
        return original(model, batch)

    monkeypatch.setattr(embed_module, "_predict_batch", failing)
    with pytest.raises(RuntimeError, match="simulated crash"):
        embed_features(features[0], detector, out, batch_size=4, samples_per_chunk=1, progress=False)
    monkeypatch.setattr(embed_module, "_predict_batch", original)
    partial = tmp_path / "embeddings.h5.partial"
    with h5py.File(partial, "r") as handle:
        assert 1 <= int(handle.attrs["done"]) < COUNT
    embed_features(features[0], detector, out, batch_size=4, samples_per_chunk=1, progress=False)
    expected, _ = read_all(reference)
    actual, _ = read_all(out)
    for name in EMBEDDING_DATASETS:
        np.testing.assert_array_equal(actual[name], expected[name], err_msg=name)


@pytest.mark.slow
def test_command_line_with_saved_detector(detector, features, reference, tmp_path, capsys):
    detector_path = tmp_path / "static_detector.keras"
    detector.save(detector_path)
    out = tmp_path / "embeddings.h5"
    argv = ["embed", str(features[0]), "--detector", str(detector_path), "--out", str(out), "--batch-size", "4", "--no-progress"]
    assert cli.main(argv) == 0
    expected, _ = read_all(reference)
    actual, attrs = read_all(out)
    for name in EMBEDDING_DATASETS:
        np.testing.assert_array_equal(actual[name], expected[name], err_msg=name)
    assert attrs["detector"] == str(detector_path.resolve())
    modified = out.stat().st_mtime_ns
    assert cli.main(argv) == 0  # already complete: nothing rewritten
    assert out.stat().st_mtime_ns == modified
    assert "already complete" in capsys.readouterr().out


def test_a_partial_file_of_other_inputs_is_refused(detector, features, tmp_path):
    out = tmp_path / "embeddings.h5"
    embed_features(features[0], detector, out, batch_size=4, stop_after=1, progress=False, detector_label="a.keras")
    with pytest.raises(ValueError, match=r"started with other inputs.*Received: detector='a.keras', not 'b.keras'"):
        embed_features(features[0], detector, out, batch_size=4, progress=False, detector_label="b.keras")
    assert out.with_name(out.name + ".partial").exists() and not out.exists()
    result = embed_features(features[0], detector, out, batch_size=4, progress=False, detector_label="b.keras",
                            overwrite=True)
    assert result["complete"] and result["frames_embedded"] + result["frames_absent"] == 2 * COUNT * STEPS


def test_bad_inputs(detector, tmp_path):
    from stadnet_keras.data.hdf5 import features_writer, features_schema

    path = tmp_path / "features.h5"
    schema = features_schema(2, 80)
    with features_writer(path, 1, 80, ["a"], sequence_length=2) as writer:
        writer.write(0, **{name: "x" if dtype == "str" else np.zeros(shape, dtype) for name, (shape, dtype) in schema.items()})
    with pytest.raises(ValueError, match="80×80.*Received"):
        embed_features(path, detector, tmp_path / "out.h5", progress=False)
    with h5py.File(path, "a") as handle:
        handle.attrs["format_version"] = 1  # written before the provenance attributes
    with pytest.raises(ValueError, match=r"older stadnet-keras.*re-run `stadnet prepare`.*Received: format_version=1"):
        embed_features(path, detector, tmp_path / "out.h5", progress=False)
    with h5py.File(path, "a") as handle:
        del handle["pose"]
    with pytest.raises(ValueError, match=r"missing datasets \['pose'\]"):
        embed_features(path, detector, tmp_path / "out.h5", progress=False)
    with pytest.raises(FileNotFoundError):
        embed_features(tmp_path / "missing.h5", detector, tmp_path / "out.h5", progress=False)
    assert not (tmp_path / "out.h5").exists() and not (tmp_path / "out.h5.partial").exists()


def test_the_detector_fingerprint_keeps_its_stored_format(detector, features, tmp_path):
    import hashlib

    from stadnet_keras.io import file_sha256

    detector_path = tmp_path / "static_detector.keras"
    detector_path.write_bytes(b"the bytes of a detector file")
    digest = hashlib.sha256(b"the bytes of a detector file").hexdigest()
    assert file_sha256(detector_path) == digest  # the one file hash: plain hex
    assert embed_module.detector_sha256(detector, detector_path) == f"sha256:{digest}"  # as partial files store it
    assert embed_module.detector_sha256(detector) == embed_module.weights_sha256(detector)
    assert embed_module.weights_sha256(detector).startswith("weights-sha256:") and embed_module.file_sha256 is file_sha256
    out = tmp_path / "embeddings.h5"
    embed_features(features[0], detector, out, batch_size=4, stop_after=1, progress=False, detector_file=detector_path)
    with h5py.File(out.with_name(out.name + ".partial"), "r") as handle:
        assert handle.attrs["detector_sha256"] == f"sha256:{digest}"
    with pytest.raises(ValueError, match=r"started with another detector.*Received: detector_sha256 weights-sha256:"):
        embed_features(features[0], detector, out, batch_size=4, progress=False)  # without the file: another identity
    result = embed_features(features[0], detector, out, batch_size=4, progress=False, detector_file=detector_path)
    assert result["complete"] and result["done"] == COUNT
