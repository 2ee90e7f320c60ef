"""Temporary files left by a kill: the next run on the same output removes its own, only those."""

from stadnet_keras.cli import main
from tests.faults.data_helpers import prepare_config, tiny_set


def _touch(folder, *names):
    paths = [folder / name for name in names]
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"left by a killed run")
    return paths


def test_prepare_removes_its_own_leftovers_only(tmp_path):
    from stadnet_keras.data.isogd import load_isogd
    from stadnet_keras.data.prepare import prepare_dataset
    from tests.data.helpers import BodyScaledDepth

    synth = tiny_set(tmp_path / "set")
    out = tmp_path / "features.h5"
    own = _touch(tmp_path, ".features.k2j4_x9a.tmp.h5", ".features.failures.abcdefgh.tmp.csv",
                 "features.h5.parts/.M_00001.zz09ab_c.tmp.h5")
    others = _touch(tmp_path, ".features.shard-1-of-2.k2j4_x9a.tmp.h5", ".other.k2j4_x9a.tmp.h5", "features.txt",
                    ".features.h5.notes")
    result = prepare_dataset(load_isogd(synth.root)[:2], out, synth.class_names, prepare_config(synth),
                             depth_estimators=BodyScaledDepth(), progress=False)
    assert (result.done, result.failed) == (2, 0)
    assert out.is_file() and not (tmp_path / "features.h5.lock").exists()
    assert [path.exists() for path in own] == [False] * len(own)
    assert [path.exists() for path in others] == [True] * len(others)


def test_merge_removes_its_own_leftovers_only(tmp_path):
    from tests.data.helpers import random_features

    random_features(tmp_path / "a.h5", num_samples=2, video_prefix="a")
    random_features(tmp_path / "b.h5", num_samples=2, video_prefix="b")
    own = _touch(tmp_path, ".merged.abcdefgh.tmp.h5")
    others = _touch(tmp_path, ".a.abcdefgh.tmp.h5", ".merged-old.abcdefgh.tmp.h5")
    assert main(["merge", "--out", str(tmp_path / "merged.h5"), str(tmp_path / "a.h5"), str(tmp_path / "b.h5")]) == 0
    assert not own[0].exists() and all(path.exists() for path in others)


def test_embed_removes_stale_temporaries_but_resumes_its_journal(tmp_path):
    import h5py

    from stadnet_keras.data.embed import embed_features
    from tests.data.helpers import random_features
    from tests.faults.data_helpers import toy_detector

    random_features(tmp_path / "features.h5", num_samples=4)
    detector = toy_detector()
    out = tmp_path / "embeddings.h5"
    first = embed_features(tmp_path / "features.h5", detector, out, stop_after=2, samples_per_chunk=2, progress=False)
    assert not first["complete"] and first["done"] == 2
    own = _touch(tmp_path, ".embeddings.abcdefgh.tmp.h5")
    others = _touch(tmp_path, ".features.abcdefgh.tmp.h5")
    second = embed_features(tmp_path / "features.h5", detector, out, samples_per_chunk=2, progress=False)
    assert second["complete"] and second["done"] == 4
    with h5py.File(out, "r") as handle:  # resumed: two samples came from the journal
        assert handle["left_embedding"].shape[0] == 4
    assert second["frames_embedded"] + second["frames_absent"] == 2 * 2 * 6  # 2 samples x 2 hands x 6 frames
    assert not own[0].exists() and others[0].exists()
    # an unreadable journal (killed in the middle of a flush) is stale: removed and started again
    broken = tmp_path / "again.h5.partial"
    broken.write_bytes(b"not HDF5")
    third = embed_features(tmp_path / "features.h5", detector, tmp_path / "again.h5", progress=False)
    assert third["complete"] and third["done"] == 4 and not broken.exists()
