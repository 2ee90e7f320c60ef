"""`stadnet prepare` on a tiny synthetic set: content, resume, shard + merge, failures."""

import shutil

import numpy as np
import pytest

from stadnet_keras.data.hdf5 import PoseStatistics, check_file, partial_path, read_all
from stadnet_keras.data.isogd import load_isogd
from stadnet_keras.data.merge import merge_files
from stadnet_keras.config import PreparationConfig
from stadnet_keras.data.parts import parts_directory
from stadnet_keras.data.prepare import prepare_dataset
from stadnet_keras.data.provenance import source_provenance
from stadnet_keras.data.sequences import valid_mask
from stadnet_keras.data.synthetic import STATIC_CLASS_NAMES
from stadnet_keras.failures import read_failures
from stadnet_keras.video import video_info
from tests.data.helpers import BodyScaledDepth, CrashOnceDepth

SIZE = 75


def _config(synth_set, **overrides):
    settings = dict(crop_size=SIZE, pose_root=synth_set.root / "pose", static_labels=synth_set.root / "static_labels")
    settings.update(overrides)
    return PreparationConfig(**settings)


def assert_same_file(first, second):
    a, b = read_all(first), read_all(second)
    assert sorted(a) == sorted(b)
    for name in a:
        if name == "attrs":
            continue
        assert a[name].dtype == b[name].dtype, name
        assert np.array_equal(a[name], b[name]), name
    assert sorted(a["attrs"]) == sorted(b["attrs"])
    for key, value in a["attrs"].items():
        other = b["attrs"][key]
        if isinstance(value, np.ndarray):
            assert value.dtype == other.dtype and np.array_equal(value, other), key
        else:
            assert value == other, key


@pytest.fixture(scope="module")
def reference(synth_set, tmp_path_factory):
    """One uninterrupted, unsharded run."""
    out = tmp_path_factory.mktemp("reference") / "features.h5"
    records = load_isogd(synth_set.root)
    result = prepare_dataset(records, out, synth_set.class_names, _config(synth_set), depth_estimators=BodyScaledDepth(),
                             progress=False)
    return records, result


def test_prepare_content(synth_set, reference):
    records, result = reference
    assert (result.done, result.skipped, result.failed, result.samples) == (8, 0, 0, 8)
    attrs = check_file(result.out, kind="features")
    data = read_all(result.out)
    assert data["pose"].shape == (8, 40, 129) and data["left"].shape == (8, 40, SIZE, SIZE, 3)
    assert attrs["S"] == SIZE and attrs["T"] == 40 and attrs["class_names"] == synth_set.class_names
    # provenance, stated by the writer (no data-source description given here: a custom set)
    assert (attrs["dataset"], attrs["synthetic"], attrs["split_scheme"], attrs["crop_size"]) == ("custom", False, "official", SIZE)
    assert data["video"].tolist() == [r.video for r in records]
    assert data["label"].tolist() == [r.label for r in records]
    assert data["split"].tolist() == ["train"] * 4 + ["valid"] * 4
    lengths = [video_info(r.path).frame_count for r in records]
    assert data["length"].tolist() == lengths
    mask = valid_mask(data["length"], 40)
    # padding frames are zero everywhere; real frames carry pose and (mostly) both hands
    assert not data["pose"][~mask].any() and not data["left"][~mask].any() and not data["hand_present"][~mask].any()
    assert (np.abs(data["pose"][mask]).sum(axis=-1) > 0).mean() > 0.95
    assert data["hand_present"][mask].mean(axis=0).min() > 0.8
    present = data["hand_present"].astype(bool)
    assert data["right"][present[..., 1]].reshape(-1, SIZE * SIZE * 3).max(axis=1).min() > 0
    # static labels: shape of the class for the right hand, "none" left, -1 on padding
    for index, label in enumerate(data["label"]):
        shape = synth_set.class_names[label].split("-")[1]
        assert (data["static_right"][index][mask[index]] == STATIC_CLASS_NAMES.index(shape)).all()
        assert (data["static_left"][index][mask[index]] == STATIC_CLASS_NAMES.index("none")).all()
        assert (data["static_right"][index][~mask[index]] == -1).all()
    # statistics of the train split's valid frames
    train = data["split"] == "train"
    frames = data["pose"][train][mask[train]].astype(np.float64)
    np.testing.assert_allclose(attrs["pose_mean"], frames.mean(axis=0), rtol=1e-4, atol=1e-5)
    # summed row by row as videos arrived, yet the very bits of PoseStatistics over the finished file
    statistics = PoseStatistics()
    for index in np.flatnonzero(train):
        statistics.add(data["pose"][index], mask[index])
    mean, std = statistics.result()
    assert attrs["pose_mean"].tobytes() == mean.tobytes() and attrs["pose_std"].tobytes() == std.tobytes()
    assert attrs["pose_stats_split"] == "train" and attrs["fps"] == float(np.median(data["fps"].astype(np.float64)))
    assert not {"done", "complete", "prepare_rows"} & set(attrs)  # the store's own attributes are gone
    assert not result.failures_path and not (result.out.parent / "features.failures.csv").exists()
    # one copy on disk: no parts folder, no store; the peak counts the file itself at least
    assert not parts_directory(result.out).exists() and not partial_path(result.out).exists()
    assert result.file_bytes == result.out.stat().st_size and result.peak_disk_bytes >= result.file_bytes
    assert result.tail_seconds < 5.0 and "peak disk" in result.summary()


class Interrupted(Exception):
    pass


def _rows_written(store) -> int:
    import h5py

    with h5py.File(store, "r") as handle:
        return int((handle["length"][...] > 0).sum())


def test_resume_after_interruption_equals_uninterrupted_run(synth_set, reference, tmp_path):
    records, fresh = reference
    out = tmp_path / "features.h5"

    def stop_after_three(count):
        if count == 3:
            raise Interrupted()

    with pytest.raises(Interrupted):
        prepare_dataset(records, out, synth_set.class_names, _config(synth_set), depth_estimators=BodyScaledDepth(),
                        progress=False, on_video_done=stop_after_three)
    assert not out.exists()
    # the three finished videos are in the store, their parts (the journal) already gone
    assert _rows_written(partial_path(out)) == 3 and not list(parts_directory(out).glob("*.h5"))
    resumed = prepare_dataset(records, out, synth_set.class_names, _config(synth_set), depth_estimators=BodyScaledDepth(),
                              progress=False)
    assert (resumed.done, resumed.skipped, resumed.failed) == (5, 3, 0)
    assert_same_file(out, fresh.out)
    # a rerun of a finished run does nothing new and writes the same file again
    again = prepare_dataset(records, out, synth_set.class_names, _config(synth_set), depth_estimators=BodyScaledDepth(),
                            progress=False)
    assert (again.done, again.skipped) == (0, 8)
    assert_same_file(out, fresh.out)
    # other settings are refused instead of mixing parts
    with pytest.raises(ValueError, match="size"):
        prepare_dataset(records, out, synth_set.class_names, _config(synth_set, crop_size=80),
                        depth_estimators=BodyScaledDepth(), progress=False)


_KILLED_RUN = """
import os, signal, sys
from pathlib import Path
from stadnet_keras.data.isogd import load_isogd
from stadnet_keras.config import PreparationConfig
from stadnet_keras.data.prepare import prepare_dataset
from tests.data.helpers import BodyScaledDepth
root, out, names = Path(sys.argv[1]), sys.argv[2], sys.argv[3].split(",")
config = PreparationConfig(crop_size=75, pose_root=root / "pose", static_labels=root / "static_labels")
kill = lambda count: os.kill(os.getpid(), signal.SIGKILL) if count == 3 else None
prepare_dataset(load_isogd(root), out, names, config, depth_estimators=BodyScaledDepth(), progress=False,
                on_video_done=kill)
"""


def test_kill_9_and_rerun_equals_an_uninterrupted_run(synth_set, reference, tmp_path):
    """A run killed with SIGKILL (no cleanup, the store never closed) resumes to the same file."""
    import subprocess
    import sys
    from pathlib import Path

    records, fresh = reference
    out = tmp_path / "features.h5"
    project = Path(__file__).resolve().parents[2]
    killed = subprocess.run([sys.executable, "-c", _KILLED_RUN, str(synth_set.root), str(out),
                             ",".join(synth_set.class_names)], cwd=project, capture_output=True, text=True, timeout=300)
    assert killed.returncode == -9, killed.stderr[-2000:]
    assert not out.exists() and _rows_written(partial_path(out)) == 3
    resumed = prepare_dataset(records, out, synth_set.class_names, _config(synth_set), depth_estimators=BodyScaledDepth(),
                              progress=False)
    assert (resumed.done, resumed.skipped, resumed.failed) == (5, 3, 0)
    assert_same_file(out, fresh.out)
    assert not partial_path(out).exists() and not parts_directory(out).exists()


class NoDepth:
    def predict(self, body_ref):
        raise AssertionError("this video should not have been computed again")


def test_rows_of_an_earlier_file_are_reused_and_parts_kept_on_request(synth_set, reference, tmp_path):
    """Other splits, same settings: nothing is recomputed, the features are the earlier file's."""
    records, fresh = reference
    out = tmp_path / "features.h5"
    shutil.copy(fresh.out, out)
    moved = [record.replace(split="test") if record.split == "valid" else record for record in records]
    again = prepare_dataset(moved, out, synth_set.class_names, _config(synth_set), depth_estimators=NoDepth(),
                            progress=False)  # a video computed here would fail
    assert (again.done, again.skipped, again.failed) == (0, 8, 0)
    before, after = read_all(fresh.out), read_all(out)
    assert after["split"].tolist() == [record.split for record in moved]
    for name in ("pose", "left", "right", "hand_present", "length", "fps", "static_left", "static_right"):
        assert np.array_equal(before[name], after[name]), name
    assert after["attrs"]["pose_mean"].tobytes() == before["attrs"]["pose_mean"].tobytes()  # train rows unchanged
    # keep_parts: the journal stays, one part per video
    kept = prepare_dataset(records[:2], tmp_path / "kept.h5", synth_set.class_names, _config(synth_set),
                           depth_estimators=BodyScaledDepth(), progress=False, keep_parts=True)
    assert kept.done == 2 and len(list(parts_directory(kept.out).glob("*.h5"))) == 2


def test_shards_merged_equal_unsharded(synth_set, reference, tmp_path):
    records, fresh = reference
    out = tmp_path / "features.h5"
    first = prepare_dataset(records, out, synth_set.class_names, _config(synth_set), shard="1/2", workers=2,
                            depth_estimators=BodyScaledDepth(), progress=False)
    second = prepare_dataset(records, out, synth_set.class_names, _config(synth_set), shard="2/2",
                             depth_estimators=BodyScaledDepth(), progress=False)
    assert first.out.name == "features.shard-1-of-2.h5" and second.out.name == "features.shard-2-of-2.h5"
    assert first.samples + second.samples == 8 and first.samples == 4
    # the second shard holds no train video: its statistics are over every row, the bits of PoseStatistics
    shard = read_all(second.out)
    statistics = PoseStatistics()
    for pose, valid in zip(shard["pose"], valid_mask(shard["length"], 40)):
        statistics.add(pose, valid)
    assert shard["attrs"]["pose_stats_split"] == "all"
    assert shard["attrs"]["pose_mean"].tobytes() == statistics.result()[0].tobytes()
    from stadnet_keras.cli import main

    assert main(["merge", "--out", str(tmp_path / "merged.h5"), str(second.out), str(first.out)]) == 0  # any order
    assert_same_file(tmp_path / "merged.h5", fresh.out)
    with pytest.raises(ValueError, match="shards 1..n"):
        merge_files([first.out], tmp_path / "bad.h5")
    with pytest.raises(ValueError, match="1-based"):
        prepare_dataset(records, out, synth_set.class_names, _config(synth_set), shard="0/2",
                        depth_estimators=BodyScaledDepth(), progress=False)


def test_dead_worker_is_replaced_and_the_run_completes(synth_set, reference, tmp_path):
    records, fresh = reference
    out = tmp_path / "features.h5"
    result = prepare_dataset(records, out, synth_set.class_names, _config(synth_set), workers=2,
                             depth_estimators=CrashOnceDepth(tmp_path / "crashed"), progress=False)
    assert (tmp_path / "crashed").exists()
    assert (result.done, result.failed) == (8, 0)
    assert_same_file(out, fresh.out)


def _tiny_depth_weights(directory):
    """Real (untrained, tiny) depth estimators saved like the shipped ones."""
    from stadnet_keras.depth.estimators import DepthEstimators, build_depth_estimator

    models = [build_depth_estimator(dim, hidden_units=(4,) * 8, output_bias=1.5, name=name)
              for dim, name in ((97, "neck"), (54, "left"), (54, "right"))]
    DepthEstimators(*models).save(directory)
    return directory


def test_failures_recorded_and_the_rest_finished(synth_set, tmp_path, capsys):
    from stadnet_keras.cli import main
    from stadnet_keras.pose.keypoints import PoseSequence
    from stadnet_keras.pose.openpose import write_openpose_dir
    from stadnet_keras.video import write_video

    good = [r for r in synth_set.records if r.split == "train"][:2]
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "garbage.avi").write_bytes(b"this is not a video" * 50)
    write_video(bad / "short.avi", np.full((3, 240, 320, 3), 90, np.uint8), 10.0)
    write_openpose_dir(PoseSequence(np.ones((3, 25, 3), np.float32), fps=10.0), bad / "short_pose", "short")
    truncated = bad / "truncated_pose"
    shutil.copytree(synth_set.root / good[1].pose_dir, truncated)
    for path in sorted(truncated.iterdir())[-3:]:
        path.unlink()
    names = synth_set.class_names
    rows = [
        f"{good[0].path},{names[good[0].label]},train,{synth_set.root / good[0].pose_dir}",
        f"{bad / 'missing.avi'},{names[0]},train,{synth_set.root / good[0].pose_dir}",
        f"{bad / 'garbage.avi'},{names[0]},train,{synth_set.root / good[0].pose_dir}",
        f"{good[1].path},{names[good[1].label]},valid,{truncated}",
        f"{bad / 'short.avi'},{names[0]},train,{bad / 'short_pose'}",
        f"{good[1].path.with_name('copy.avi')},jump,train,{synth_set.root / good[1].pose_dir}",
        f"{synth_set.records[-1].path},{names[synth_set.records[-1].label]},valid,{bad / 'no_pose_here'}",
    ]
    shutil.copy(good[1].path, good[1].path.with_name("copy.avi"))
    manifest = tmp_path / "manifest.csv"
    manifest.write_text("video,label,split,pose_dir\n" + "\n".join(rows) + "\n")
    weights = _tiny_depth_weights(tmp_path / "depth")
    out = tmp_path / "out" / "features.h5"
    arguments = ["prepare", "--manifest", str(manifest), "--classes", ",".join(names), "--out", str(out),
                 "--size", str(SIZE), "--depth-weights", str(weights), "--no-progress"]
    assert main(arguments) == 1
    failures = {row["video"]: row for row in read_failures(tmp_path / "out" / "features.failures.csv")}
    expected = {
        str(bad / "missing.avi"): "video_missing",
        str(bad / "garbage.avi"): "video_unreadable",
        str(good[1].path): "pose_too_short",
        str(bad / "short.avi"): "too_short",
        str(good[1].path.with_name("copy.avi")): "unknown_label",
        str(synth_set.records[-1].path): "pose_missing",
    }
    assert {video: row["reason"] for video, row in failures.items()} == expected
    assert all(row["message"] for row in failures.values())
    assert "fewer than 5" in failures[str(bad / "short.avi")]["message"]
    data = read_all(out)
    assert data["video"].tolist() == [str(good[0].path)]
    assert data["label"].tolist() == [good[0].label]
    assert np.isfinite(data["pose"]).all()
    # the failed rows were left out by a copy of the written ones: no store, no parts remain
    assert not partial_path(out).exists() and not parts_directory(out).exists()
    # rerun: the finished video is reused from the file, failures are retried, --allow-failures exits 0
    capsys.readouterr()
    assert main(arguments + ["--allow-failures"]) == 0
    assert "0 done, 1 skipped, 6 failed" in capsys.readouterr().out
    assert len(read_failures(tmp_path / "out" / "features.failures.csv")) == 6
    assert np.array_equal(read_all(out)["pose"], data["pose"])


def test_cli_sources_classes_and_selection(synth_set, tmp_path):
    import argparse

    from stadnet_keras.commands.prepare import configure_parser, load_records

    parser = argparse.ArgumentParser()
    configure_parser(parser)
    root = str(synth_set.root)
    records, names, description = load_records(parser.parse_args(["--isogd", root, "--out", str(tmp_path / "f.h5")]))
    assert len(records) == 8 and names[:3] == ["1", "2", "3"] and len(names) == 249
    # explicit IsoGD classes: labels renumbered in the given order, others marked unknown
    records, names, _ = load_records(parser.parse_args(["--isogd", root, "--out", "f.h5", "--classes", "4,2"]))
    assert names == ["4", "2"]
    by_name = {r.video: (r.label, r.label_name) for r in records}
    for record in load_isogd(synth_set.root):
        label, label_name = by_name[record.video]
        expected = {3: 0, 1: 1}.get(record.label, -1)
        assert label == expected and label_name == str(record.label + 1)
    # top classes: selection (not failures), renumbered by ascending original label
    records, names, description = load_records(parser.parse_args(["--isogd", root, "--out", "f.h5", "--top-classes", "2",
                                                                  "--only-splits", "valid"]))
    assert names == ["1", "2"] and {r.label for r in records} == {0, 1} and {r.split for r in records} == {"valid"}
    assert description["top_classes"]["k"] == 2
    # the manifest the synthetic set writes, with class names
    records, names, _ = load_records(parser.parse_args(["--manifest", str(synth_set.root / "manifest.csv"), "--out", "f.h5"]))
    assert names == sorted(synth_set.class_names) and len(records) == 8
    # a folder-per-class layout becomes a manifest written next to the output
    folder = tmp_path / "clips"
    for record in synth_set.records[:3]:
        target = folder / synth_set.class_names[record.label] / f"{record.video_id}.avi"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to(record.path)
    records, names, description = load_records(parser.parse_args(["--folder", str(folder), "--out", str(tmp_path / "f.h5")]))
    assert len(records) == 3 and (tmp_path / "f.manifest.csv").is_file()
    assert description["manifest"] == str(tmp_path / "f.manifest.csv")
    assert source_provenance(description)["split_scheme"] == "per-class seed 7"  # drawn, not the source's own
    with pytest.raises(ValueError, match="data source"):
        load_records(parser.parse_args(["--out", "f.h5"]))
    # --workers: a count or auto; --keep-parts
    given = parser.parse_args(["--out", "f.h5", "--workers", "auto", "--keep-parts"])
    assert (given.workers, given.keep_parts) == ("auto", True) and parser.parse_args(["--out", "f", "--workers", "3"]).workers == 3
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "f.h5", "--workers", "0"])
    with pytest.raises(SystemExit):  # --split names its choices
        parser.parse_args(["--out", "f.h5", "--split", "random"])


def test_source_provenance_is_stated_from_the_data_source(tmp_path):
    """dataset / synthetic / split_scheme of a features file, from what prepare reads."""
    synth = tmp_path / "synth"
    synth.mkdir()
    (synth / "synth.json").write_text("{}")  # what `stadnet synth` writes beside its set
    assert source_provenance({"kind": "isogd", "root": str(synth), "split": "paper"}) == {
        "dataset": "chalearn", "synthetic": True, "split_scheme": "paper"}
    assert source_provenance({"kind": "isogd", "root": str(tmp_path / "IsoGD"), "split": "official"}) == {
        "dataset": "chalearn", "synthetic": False, "split_scheme": "official"}
    assert source_provenance({"kind": "manifest", "path": str(synth / "manifest.csv")}) == {
        "dataset": "custom", "synthetic": True, "split_scheme": "official"}
    assert source_provenance({"kind": "manifest", "path": str(synth / "m.csv"), "dataset": "praxis", "synthetic": False,
                              "split": "paper"}) == {"dataset": "praxis", "synthetic": False, "split_scheme": "paper"}
    assert source_provenance({}) == {"dataset": "custom", "synthetic": False, "split_scheme": "official"}


def test_each_worker_limits_its_thread_pools(synth_set):
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    import cv2

    from stadnet_keras.data.prepare_video import setup_worker
    from stadnet_keras.workers import start_worker

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=context, initializer=start_worker,
                             initargs=(3, setup_worker, (_config(synth_set), BodyScaledDepth()))) as pool:
        settings = [pool.submit(os.getenv, name).result()
                    for name in ("TF_NUM_INTRAOP_THREADS", "TF_NUM_INTEROP_THREADS", "OMP_NUM_THREADS")]
        assert settings == ["3", "1", "3"]
        assert pool.submit(cv2.getNumThreads).result() == 3
