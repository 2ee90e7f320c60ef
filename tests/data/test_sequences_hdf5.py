"""Symmetric pad / trim, and the HDF5 schema round trip."""

import h5py
import numpy as np
import pytest

from stadnet_keras.data.hdf5 import (
    PoseStatistics, SampleFile, check_file, embeddings_writer, features_schema, partial_path, provenance,
    provenance_attributes, read_all, read_attributes,
)
from stadnet_keras.data.sequences import pad_or_trim, sequence_window, valid_mask
from tests.data.helpers import random_features


@pytest.mark.parametrize("length", [1, 2, 5, 32, 39, 40, 41, 45, 94])
def test_pad_or_trim_exact_indices(length):
    values = np.arange(1, length + 1)  # no zero among the data
    result = pad_or_trim(values, 40)
    assert result.shape == (40,)
    if length <= 40:
        before = (40 - length) // 2  # floor((40 - n) / 2) zeros first, the rest after
        expected = np.concatenate([np.zeros(before, int), values, np.zeros(40 - length - before, int)])
    else:
        drop = (length - 40) // 2
        expected = values[drop : drop + 40]
    np.testing.assert_array_equal(result, expected)
    np.testing.assert_array_equal(valid_mask(length, 40), result != 0)


def test_pad_hand_worked_examples():
    assert pad_or_trim(np.arange(1, 4), 8).tolist() == [0, 0, 1, 2, 3, 0, 0, 0]
    assert pad_or_trim(np.arange(1, 12), 8).tolist() == [2, 3, 4, 5, 6, 7, 8, 9]
    assert sequence_window(35) == (0, 2, 35) and sequence_window(43) == (1, 0, 40)
    frames = pad_or_trim(np.ones((3, 2, 2), np.uint8), 6, fill=0)
    assert frames.dtype == np.uint8 and frames[:, 0, 0].tolist() == [0, 1, 1, 1, 0, 0]
    assert pad_or_trim(np.array([5, 6], np.int16), 5, fill=-1).tolist() == [-1, 5, 6, -1, -1]
    np.testing.assert_array_equal(valid_mask([3, 50], 6), [[0, 1, 1, 1, 0, 0], [1] * 6])


def test_features_round_trip_and_schema(tmp_path):
    path = tmp_path / "f.h5"
    splits = ["train"] * 6 + ["valid"] * 2 + ["test"] * 2
    arrays = random_features(path, num_samples=10, size=8, sequence_length=6, splits=splits, static=True)
    data = read_all(path)
    for name, value in arrays.items():
        np.testing.assert_array_equal(data[name], value, err_msg=name)
        assert data[name].dtype == (value.dtype if value.dtype != object else object)
    with h5py.File(path, "r") as handle:
        assert handle["left"].chunks == (1, 6, 8, 8, 3)
        assert handle["pose"].dtype == np.float32 and handle["left"].dtype == np.uint8
        assert handle["label"].dtype == np.int32 and handle["length"].dtype == np.int16
        assert handle["static_left"].dtype == np.int16
    attrs = check_file(path, kind="features")
    assert attrs["T"] == 6 and attrs["S"] == 8 and attrs["class_names"] == ["a", "b", "c"]
    assert attrs["layout"] == "paper" and attrs["format_version"] == 2 and attrs["version"]
    assert (attrs["dataset"], attrs["synthetic"], attrs["split_scheme"], attrs["crop_size"]) == ("custom", False, "official", 8)
    assert attrs["static_class_names"][-1] == "none" and attrs["pose_stats_split"] == "train"
    # pose statistics: train split, frames inside the original length only
    mask = valid_mask(arrays["length"][:6], 6)
    frames = arrays["pose"][:6][mask].astype(np.float64)
    np.testing.assert_allclose(attrs["pose_mean"], frames.mean(axis=0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(attrs["pose_std"], frames.std(axis=0), rtol=1e-4, atol=1e-6)
    assert attrs["pose_mean"].dtype == np.float32 and attrs["pose_mean"].shape == (129,)
    with SampleFile(path) as sample_file:
        assert len(sample_file) == 10 and sample_file.splits.tolist() == splits
        one = sample_file.read(3, ("pose", "video"))
        np.testing.assert_array_equal(one["pose"], arrays["pose"][3])
        assert one["video"] == "v/003.avi"


def test_constant_feature_gets_unit_std():
    statistics = PoseStatistics(3)
    statistics.add(np.array([[1.0, 2.0, 5.0], [3.0, 2.0, 5.0], [9.0, 9.0, 9.0]]), [True, True, False])
    mean, std = statistics.result()
    np.testing.assert_allclose(mean, [2.0, 2.0, 5.0])
    np.testing.assert_allclose(std, [1.0, 1.0, 1.0])
    empty_mean, empty_std = PoseStatistics(2).result()
    assert empty_mean.tolist() == [0, 0] and empty_std.tolist() == [1, 1]


def _zero_sample(schema, **overrides):
    sample = {name: "x" if dtype == "str" else np.zeros(shape, dtype) for name, (shape, dtype) in schema.items()}
    sample.update(overrides)
    return sample


def test_writer_is_atomic(tmp_path):
    from stadnet_keras.data.hdf5 import features_writer

    path = tmp_path / "f.h5"
    schema = features_schema(4, 8)
    with pytest.raises(RuntimeError):
        with features_writer(path, 2, 8, ["a"], sequence_length=4) as writer:
            writer.write(0, **_zero_sample(schema))
            raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []
    writer = features_writer(path, 2, 8, ["a"], sequence_length=4)
    writer.write(0, **_zero_sample(schema))
    with pytest.raises(ValueError, match="never written"):
        writer.close()
    assert list(tmp_path.iterdir()) == []
    writer = features_writer(path, 1, 8, ["a"], sequence_length=4)
    with pytest.raises(ValueError, match="shape"):
        writer.write(0, **_zero_sample(schema, pose=np.zeros((3, 129), np.float32)))
    with pytest.raises(ValueError, match="exactly"):
        writer.write(0, **_zero_sample(schema, extra=1))
    writer.abort()
    assert list(tmp_path.iterdir()) == []


def test_embeddings_writer_copies_features_attributes(tmp_path):
    random_features(tmp_path / "f.h5", num_samples=3, size=8, sequence_length=4)
    attrs = read_attributes(tmp_path / "f.h5")
    rng = np.random.default_rng(1)
    writer = embeddings_writer(tmp_path / "e.h5", 3, attrs, embedding_dim=16, config={"detector": "x.keras"})
    written = []
    for index in range(3):
        sample = {
            "left_embedding": rng.normal(size=(4, 16)).astype(np.float16),
            "right_embedding": rng.normal(size=(4, 16)).astype(np.float16),
            "static_left": rng.uniform(size=(4, 10)).astype(np.float16),
            "static_right": rng.uniform(size=(4, 10)).astype(np.float16),
            "pose": rng.normal(size=(4, 129)).astype(np.float32),
            "hand_present": np.ones((4, 2), np.uint8), "label": 1, "length": 4, "video": f"v{index}", "split": "train",
            "fps": 10.0,
        }
        writer.write(index, **sample)
        written.append(sample)
    writer.close(pose_statistics=False)
    embedded = check_file(tmp_path / "e.h5", kind="embeddings")
    np.testing.assert_array_equal(embedded["pose_mean"], attrs["pose_mean"])
    np.testing.assert_array_equal(embedded["pose_std"], attrs["pose_std"])
    assert embedded["config"]["embed"] == {"detector": "x.keras"} and embedded["kind"] == "embeddings"
    data = read_all(tmp_path / "e.h5")
    assert data["left_embedding"].dtype == np.float16
    np.testing.assert_array_equal(data["left_embedding"][2], written[2]["left_embedding"])
    with pytest.raises(ValueError, match="expected a features file"):
        check_file(tmp_path / "e.h5", kind="features")


def test_check_file_reports_problems(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        check_file(tmp_path / "missing.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(ValueError, match="not a readable HDF5"):
        check_file(tmp_path / "junk.h5")
    with h5py.File(tmp_path / "partial.h5", "w") as handle:
        handle.attrs["kind"] = "features"
        handle.create_dataset("pose", data=np.zeros((2, 4, 129), np.float32))
    with pytest.raises(ValueError, match="missing datasets"):
        check_file(tmp_path / "partial.h5")


def _embeddings_block(rng, count, steps=4, dim=16, num_static=3, first=0):
    """``count`` samples of an embeddings file (values the tests compare with)."""
    return {
        "left_embedding": rng.normal(size=(count, steps, dim)).astype(np.float16),
        "right_embedding": rng.normal(size=(count, steps, dim)).astype(np.float16),
        "static_left": rng.uniform(size=(count, steps, num_static)).astype(np.float16),
        "static_right": rng.uniform(size=(count, steps, num_static)).astype(np.float16),
        "pose": rng.normal(size=(count, steps, 129)).astype(np.float32),
        "hand_present": rng.integers(0, 2, (count, steps, 2)).astype(np.uint8),
        "label": np.arange(first, first + count, dtype=np.int32) % 3,
        "length": np.full(count, steps, np.int16),
        "video": [f"v{first + index}" for index in range(count)],
        "split": ["train", "test"] * (count // 2) + ["train"] * (count % 2),
        "fps": np.full(count, 10.0, np.float32),
    }


@pytest.fixture()
def features_attrs(tmp_path):
    random_features(tmp_path / "f.h5", num_samples=3, size=8, sequence_length=4, class_names=("a", "b", "c"))
    return read_attributes(tmp_path / "f.h5")


def test_embeddings_writer_and_reader_round_trip(tmp_path, features_attrs):
    """What the writer writes, the one reader (SampleFile) gives back: rows, selection, provenance."""
    rng = np.random.default_rng(5)
    written = _embeddings_block(rng, 6)
    path = tmp_path / "e.h5"
    writer = embeddings_writer(path, 6, features_attrs, embedding_dim=16, static_class_names=["p", "q", "r"],
                               detector="/models/static.keras", source_features="/data/f.h5")
    writer.write_block(0, **{name: value[:4] for name, value in written.items()})
    writer.write(4, **{name: value[4] for name, value in written.items()})
    writer.write_block(5, **{name: value[5:] for name, value in written.items()})
    writer.close(pose_statistics=False)
    with SampleFile(path, kind="embeddings") as data:
        assert len(data) == 6 and data.splits.tolist() == written["split"]
        assert data.indices(split="test").tolist() == [1, 3, 5]
        assert data.indices(split=["train"], classes=[0]).tolist() == [0]  # labels 0 1 2 0 1 2, train at 0 2 4
        rows = data.read_rows([1, 3, 5], ("left_embedding", "pose", "video", "label"))
        np.testing.assert_array_equal(rows["left_embedding"], written["left_embedding"][[1, 3, 5]])
        np.testing.assert_array_equal(rows["pose"], written["pose"][[1, 3, 5]])
        assert rows["video"].tolist() == ["v1", "v3", "v5"] and rows["label"].tolist() == [1, 0, 2]
        far = data.read_rows([0, 5], ("static_right",))  # gap > 4 x rows: read by index list
        np.testing.assert_array_equal(far["static_right"], written["static_right"][[0, 5]])
        assert data.sample_shape("left_embedding") == (4, 16)
        origin = data.provenance()
    assert origin == {"dataset": "custom", "synthetic": False, "split_scheme": "official", "crop_size": 8,
                      "layout": "paper", "version": features_attrs["version"], "detector": "/models/static.keras",
                      "source_features": "/data/f.h5"}
    attrs = read_attributes(path)
    assert attrs["static_class_names"] == ["p", "q", "r"] and attrs["num_static"] == 3 and attrs["embedding_dim"] == 16
    np.testing.assert_array_equal(attrs["pose_mean"], features_attrs["pose_mean"])
    assert "done" not in attrs  # only a resumable writer records progress


def test_files_without_provenance_are_refused_with_the_command_that_rewrites_them(tmp_path, features_attrs):
    random_features(tmp_path / "old.h5", num_samples=2, size=8, sequence_length=4)
    with h5py.File(tmp_path / "old.h5", "a") as handle:
        handle.attrs["format_version"] = 1
        del handle.attrs["dataset"]
    with pytest.raises(ValueError, match=r"^\S+old.h5: written by an older stadnet-keras .*dataset.*re-run `stadnet prepare`"
                       r".*Received: format_version=1$") as error:
        check_file(tmp_path / "old.h5")
    assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="re-run `stadnet embed`"):
        provenance({"kind": "embeddings", "format_version": 1}, "e.h5")
    with pytest.raises(ValueError, match="re-run `stadnet prepare`"):
        embeddings_writer(tmp_path / "e.h5", 1, read_attributes(tmp_path / "old.h5"))
    with pytest.raises(ValueError, match="`dataset` must be one of chalearn, praxis, custom. Received: dataset='isogd'"):
        provenance_attributes(dataset="isogd")


def test_resumable_writer_keeps_and_continues_its_partial_file(tmp_path, features_attrs):
    rng = np.random.default_rng(2)
    written = _embeddings_block(rng, 5)
    path = tmp_path / "e.h5"
    options = dict(embedding_dim=16, static_class_names=["p", "q", "r"], detector="d.keras", source_features="f.h5",
                   resumable=True)
    writer = embeddings_writer(path, 5, features_attrs, **options)
    writer.write_block(0, **{name: value[:2] for name, value in written.items()})
    assert writer.suspend() == partial_path(path) and not path.exists()
    with h5py.File(partial_path(path), "r") as handle:
        assert int(handle.attrs["done"]) == 2 and not bool(handle.attrs["complete"])
    with pytest.raises(ValueError, match=r"started with other inputs.*Received: detector='d.keras', not 'other.keras'"):
        embeddings_writer(path, 5, features_attrs, **{**options, "detector": "other.keras"})
    with pytest.raises(ValueError, match=r"dataset 'left_embedding' of shape \(5, 4, 16\), expected \(6, 4, 16\)"):
        embeddings_writer(path, 6, features_attrs, **options)
    resumed = embeddings_writer(path, 5, features_attrs, **options)
    assert resumed.done == 2
    with pytest.raises(RuntimeError):  # an error keeps the partial file (kill and rerun resumes)
        with resumed:
            resumed.write_block(2, **{name: value[2:4] for name, value in written.items()})
            raise RuntimeError("killed")
    final = embeddings_writer(path, 5, features_attrs, **options)
    assert final.done == 4
    final.write_block(4, **{name: value[4:] for name, value in written.items()})
    final.close(pose_statistics=False)
    assert not partial_path(path).exists()
    data = read_all(path)
    for name in ("left_embedding", "static_left", "pose", "label"):
        np.testing.assert_array_equal(data[name], np.asarray(written[name]), err_msg=name)
    assert data["attrs"]["done"] == 5 and data["attrs"]["complete"]
    with pytest.raises(ValueError, match="never written"):
        embeddings_writer(tmp_path / "x.h5", 2, features_attrs, **options).close()
    assert partial_path(tmp_path / "x.h5").exists()  # kept for a rerun; discard() deletes it
