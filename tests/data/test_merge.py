"""Chunk copies between per-sample HDF5 files (data/chunks.py) and `stadnet merge` through them."""

import h5py
import numpy as np
import pytest

from stadnet_keras.data.chunks import chunk_compatible, copy_rows
from stadnet_keras.data.hdf5 import SampleFileWriter, features_schema, read_all
from stadnet_keras.data.merge import merge_files
from tests.data.helpers import random_features

SCHEMA = features_schema(6, 16)  # 6 x 16 x 16 x 3 crops: large enough to be compressed


def _empty(path, rows, compression="lzf"):
    """An open writer of a features-schema file with ``rows`` samples (nothing written yet)."""
    return SampleFileWriter(path, SCHEMA, rows, attrs={"kind": "features"}, compression=compression)


def _stored(dataset, row):
    return dataset.id.read_direct_chunk((row,) + (0,) * (dataset.ndim - 1))


def test_rows_are_copied_as_their_stored_chunks_in_any_order(tmp_path):
    arrays = random_features(tmp_path / "source.h5", num_samples=8, size=16, sequence_length=6, seed=1)
    writer = _empty(tmp_path / "target.h5", 3)
    with h5py.File(tmp_path / "source.h5", "r") as source:
        assert chunk_compatible(source["left"], writer.file["left"]) and chunk_compatible(source["pose"], writer.file["pose"])
        assert not chunk_compatible(source["label"], writer.file["label"])  # many samples per chunk: values
        copy_rows(source, writer.file, [5, 0, 7], [0, 1, 2])
        for name in ("left", "right", "pose"):
            for goal, row in enumerate((5, 0, 7)):
                assert _stored(writer.file[name], goal) == _stored(source[name], row), name  # same bytes, not re-encoded
    writer.written[:] = True
    writer.close(pose_statistics=False)
    copied = read_all(tmp_path / "target.h5")
    for name in SCHEMA:
        assert np.array_equal(copied[name], np.asarray(arrays[name])[[5, 0, 7]]), name


def test_other_layouts_are_copied_as_values_and_missing_chunks_as_the_fill(tmp_path):
    arrays = random_features(tmp_path / "source.h5", num_samples=4, size=16, sequence_length=6, seed=2)
    writer = _empty(tmp_path / "gzip.h5", 4, compression="gzip")
    with h5py.File(tmp_path / "source.h5", "r") as source:
        assert not chunk_compatible(source["left"], writer.file["left"])
        copy_rows(source, writer.file, [3, 2, 1, 0], [0, 1, 2, 3])
        assert _stored(writer.file["left"], 0) != _stored(source["left"], 3)  # re-encoded with gzip
        assert np.array_equal(writer.file["left"][...], arrays["left"][::-1])
        assert writer.file["video"].asstr()[...].tolist() == arrays["video"][::-1].tolist()
        with pytest.raises(ValueError, match="2 source rows for 1 target rows"):
            copy_rows(source, writer.file, [0, 1], [0])
    writer.discard()
    # a row never written in the source (its chunk is not allocated) arrives as the fill value
    sparse = _empty(tmp_path / "sparse.h5", 2)
    sparse.file["left"][1] = np.full((6, 16, 16, 3), 7, np.uint8)
    sparse.file.flush()
    target = _empty(tmp_path / "filled.h5", 2)
    target.file["left"][0] = np.full((6, 16, 16, 3), 9, np.uint8)
    copy_rows(sparse.file, target.file, [0, 1], [0, 1], names=["left"])
    assert (target.file["left"][0] == 0).all() and (target.file["left"][1] == 7).all()
    sparse.discard()
    target.discard()


def test_merge_copies_chunks_and_equals_the_concatenation(tmp_path):
    first = random_features(tmp_path / "a.h5", num_samples=3, size=16, sequence_length=6, seed=3)
    second = random_features(tmp_path / "b.h5", num_samples=2, size=16, sequence_length=6, seed=4, video_prefix="w")
    merged = read_all(merge_files([tmp_path / "a.h5", tmp_path / "b.h5"], tmp_path / "merged.h5"))
    for name in SCHEMA:
        assert np.array_equal(merged[name], np.concatenate([np.asarray(first[name]), np.asarray(second[name])])), name
    with h5py.File(tmp_path / "merged.h5", "r") as handle, h5py.File(tmp_path / "b.h5", "r") as source:
        assert handle["left"].compression == "lzf" and _stored(handle["left"], 3) == _stored(source["left"], 0)
    # another compression asked for: decoded and re-encoded, same content
    read_all(merge_files([tmp_path / "a.h5", tmp_path / "b.h5"], tmp_path / "gzip.h5", compression="gzip"))
    with h5py.File(tmp_path / "gzip.h5", "r") as handle:
        assert handle["left"].compression == "gzip"
        assert np.array_equal(handle["left"][...], merged["left"])
