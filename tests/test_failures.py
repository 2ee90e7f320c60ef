"""``failures.csv``: one schema and one set of reason codes for ``prepare``, ``merge`` and ``extract-pose``."""

import pytest

from stadnet_keras.failures import (
    FAILURE_COLUMNS, FAILURE_REASONS, FAILURES_FILE, VideoFailure, default_failures_path, failure_of, read_failures,
    write_failures,
)


def test_rows_round_trip_and_unknown_reasons_are_refused(tmp_path):
    path = write_failures(tmp_path / "f.csv", [
        {"video": "a.avi", "label": 3, "split": "train", "reason": "too_short", "message": "a.avi: 2 frames,\nfewer than 5"},
        {"video": "b, c.avi", "reason": "error", "message": 'KeyError: "pose"'},
    ])
    assert path.read_text().splitlines()[0] == "video,label,split,reason,message"
    assert read_failures(path) == [
        {"video": "a.avi", "label": "3", "split": "train", "reason": "too_short", "message": "a.avi: 2 frames, fewer than 5"},
        {"video": "b, c.avi", "label": "", "split": "", "reason": "error", "message": 'KeyError: "pose"'},
    ]
    assert read_failures(write_failures(tmp_path / "none.csv", [])) == []
    with pytest.raises(ValueError, match="Received: 'broken'"):
        write_failures(tmp_path / "g.csv", [{"video": "a.avi", "reason": "broken", "message": "?"}])
    assert not (tmp_path / "g.csv").exists()
    with pytest.raises(ValueError, match="Received: 'broken'"):
        VideoFailure("broken", "?")


def test_failure_of_an_exception_and_the_file_names():
    assert failure_of(VideoFailure("pose_missing", "p: no pose")) == {"reason": "pose_missing", "message": "p: no pose"}
    assert failure_of(ZeroDivisionError("division by zero")) == {"reason": "error",
                                                                "message": "ZeroDivisionError: division by zero"}
    assert default_failures_path("out/features.h5").as_posix() == "out/features.failures.csv"
    assert default_failures_path("out/features.shard-1-of-2.hdf5").as_posix() == "out/features.shard-1-of-2.failures.csv"
    assert default_failures_path("out/features").as_posix() == "out/features.failures.csv"
    assert {"video_missing", "video_unreadable", "duplicate_output", "pose_invalid", "error"} <= set(FAILURE_REASONS)


def test_prepare_and_extract_pose_write_the_same_schema(tmp_path, request):
    """Both writers' files read back with the same columns, reasons from the one set."""
    from stadnet_keras.config import PreparationConfig
    from stadnet_keras.data.prepare import prepare_dataset
    from stadnet_keras.data.records import VideoRecord
    from stadnet_keras.pose.backends import BACKENDS
    from stadnet_keras.pose.extract import extract_videos
    from tests.pose.extract_helpers import ScriptedBackend, write_videos

    prepared = prepare_dataset([VideoRecord("missing.avi", 0, "train", root=str(tmp_path))], tmp_path / "features.h5",
                               ["a"], PreparationConfig(crop_size=75), progress=False)
    prepare_rows = read_failures(prepared.failures_path)

    BACKENDS.register("scripted", ScriptedBackend)
    request.addfinalizer(lambda: BACKENDS.unregister("scripted"))
    # fine.mp4: the same output folder as fine.avi
    videos = write_videos(tmp_path / "videos", "fine.avi", "bad.avi", "fine.mp4")
    extracted = extract_videos(videos, tmp_path / "pose", backend="scripted", progress=False)
    extract_rows = read_failures(tmp_path / "pose" / FAILURES_FILE)

    lines = [path.read_text().splitlines()[0] for path in (prepared.failures_path, extracted.failures_path)]
    assert lines == [",".join(FAILURE_COLUMNS)] * 2
    assert [(row["video"], row["label"], row["split"], row["reason"]) for row in prepare_rows] == [
        ("missing.avi", "0", "train", "video_missing")]
    assert [(row["video"], row["label"], row["split"], row["reason"]) for row in extract_rows] == [
        (str(videos / "bad.avi"), "", "", "video_unreadable"), (str(videos / "fine.mp4"), "", "", "duplicate_output")]
    assert all(row["message"] for row in prepare_rows + extract_rows)
    assert extracted.done == 1 and [row["video"] for row in extracted.failures] == [row["video"] for row in extract_rows]
