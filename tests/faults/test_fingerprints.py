"""Silently wrong: replaced videos, another detector, duplicate samples, person-less videos."""

import json
import os

import numpy as np
import pytest

from stadnet_keras.data.isogd import load_isogd
from stadnet_keras.data.prepare import prepare_dataset
from stadnet_keras.failures import read_failures
from tests.data.helpers import BodyScaledDepth
from tests.faults.data_helpers import prepare_config, tiny_set


def _prepare(synth, records, out, **options):
    return prepare_dataset(records, out, synth.class_names, prepare_config(synth), depth_estimators=BodyScaledDepth(),
                           progress=False, **options)


def test_a_replaced_video_is_prepared_again(tmp_path, caplog):
    import h5py

    synth = tiny_set(tmp_path / "set")
    records = load_isogd(synth.root)[:2]
    out = tmp_path / "features.h5"
    assert _prepare(synth, records, out).done == 2
    replaced = records[1].path
    status = replaced.stat()
    os.utime(replaced, ns=(status.st_atime_ns, status.st_mtime_ns + 10**9))  # same size, a newer file
    caplog.clear()
    with caplog.at_level("WARNING", logger="stadnet_keras"):
        again = _prepare(synth, records, out)
    assert (again.done, again.skipped, again.failed) == (1, 1, 0)
    assert (f"video {records[1].video} changed since it was prepared (size/mtime); preparing it again"
            in [record.getMessage() for record in caplog.records if record.name == "stadnet_keras.data.prepare"])
    with h5py.File(out, "r") as handle:
        assert handle["video_fingerprint"][1].tolist() == [status.st_size, status.st_mtime_ns + 10**9]
    assert _prepare(synth, records, out).done == 0  # and then it is up to date


def test_a_replaced_video_is_not_taken_from_the_work_folder(tmp_path):
    synth = tiny_set(tmp_path / "set")
    records = load_isogd(synth.root)[:2]
    out = tmp_path / "features.h5"
    _prepare(synth, records, out, keep_parts=True)
    (tmp_path / "features.h5").unlink()  # the parts are the only earlier work left
    status = records[0].path.stat()
    os.utime(records[0].path, ns=(status.st_atime_ns, status.st_mtime_ns + 10**9))
    again = _prepare(synth, records, out)
    assert (again.done, again.skipped) == (1, 1)


def test_embed_resumed_with_another_detector_is_refused(tmp_path):
    from stadnet_keras.data.embed import embed_features
    from tests.data.helpers import random_features
    from tests.faults.data_helpers import toy_detector

    random_features(tmp_path / "features.h5", num_samples=4)
    out = tmp_path / "embeddings.h5"
    embed_features(tmp_path / "features.h5", toy_detector(seed=0), out, stop_after=2, samples_per_chunk=2,
                   progress=False)
    other = toy_detector(seed=1)
    with pytest.raises(ValueError, match=r"started with another detector; rerun with --restart") as caught:
        embed_features(tmp_path / "features.h5", other, out, samples_per_chunk=2, progress=False)
    assert "\n" not in str(caught.value) and str(caught.value).startswith(f"{out}.partial: ")
    os.utime(tmp_path / "features.h5", ns=(0, 10**9))  # the features file changed too
    with pytest.raises(ValueError, match=r"another version of the features file|another detector"):
        embed_features(tmp_path / "features.h5", toy_detector(seed=0), out, progress=False)
    result = embed_features(tmp_path / "features.h5", other, out, restart=True, progress=False)
    assert result["complete"] and result["frames_embedded"] + result["frames_absent"] == 4 * 2 * 6  # all again


def test_merge_rejects_a_sample_in_two_inputs(tmp_path):
    from stadnet_keras.data.merge import merge_files
    from tests.data.helpers import random_features

    random_features(tmp_path / "a.h5", num_samples=3, video_prefix="v")
    random_features(tmp_path / "b.h5", num_samples=2, video_prefix="v")  # v/000.avi and v/001.avi again
    with pytest.raises(ValueError) as caught:
        merge_files([tmp_path / "a.h5", tmp_path / "b.h5"], tmp_path / "merged.h5")
    message = str(caught.value)
    assert message.startswith(f"merge: video v/000.avi is in both {tmp_path / 'a.h5'} and {tmp_path / 'b.h5'}")
    assert message.endswith("Received: a duplicate sample") and not (tmp_path / "merged.h5").exists()
    with pytest.raises(ValueError, match=r"video v/000.avi is in .*a\.h5, given twice"):
        merge_files([tmp_path / "a.h5", tmp_path / "a.h5"], tmp_path / "merged.h5")


def test_a_video_without_a_person_is_a_failure_unless_kept(tmp_path):
    from stadnet_keras.data.hdf5 import read_all

    synth = tiny_set(tmp_path / "set")
    records = load_isogd(synth.root)[:2]
    empty = records[0]
    folder = synth.root / "pose" / empty.stem
    frames = sorted(folder.glob("*_keypoints.json"))
    for path in frames:  # OpenPose found nobody in any frame
        document = json.loads(path.read_text())
        document["people"] = []
        path.write_text(json.dumps(document))
    result = _prepare(synth, records, tmp_path / "features.h5")
    assert (result.done, result.failed, result.samples) == (1, 1, 1)
    [row] = read_failures(result.failures_path)
    assert (row["video"], row["reason"]) == (empty.video, "no_person")
    assert row["message"].startswith(f"{empty.path}: no person found in any of {len(frames)} frames")
    kept = _prepare(synth, records, tmp_path / "kept.h5", keep_empty=True)
    assert (kept.done, kept.failed, kept.samples) == (2, 0, 2)
    data = read_all(kept.out)
    assert not np.abs(data["pose"][0]).any() and not data["hand_present"][0].any()  # the all-zero sample, on request
