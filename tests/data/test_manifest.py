"""Manifest CSV and folder-per-class layouts."""

import pytest

from stadnet_keras.data.manifest import load_folder_dataset, load_manifest, parse_class_names, write_manifest


def test_manifest_names_sorted_and_paths(tmp_path):
    (tmp_path / "m.csv").write_text(
        "video,label,split,subject,pose_dir\n"
        "clips/a.mp4,wave,train,s1,pose/a\n"
        "clips/b.mp4,stop,valid,s2,\n"
        "/abs/c.mp4,wave,,,\n"
        "clips/d.mp4,,test,,\n"
    )
    records, names = load_manifest(tmp_path / "m.csv")
    assert names == ["stop", "wave"]
    assert [r.label for r in records] == [1, 0, 1, -1]
    assert [r.split for r in records] == ["train", "valid", "train", "test"]
    assert records[0].subject == "s1" and records[2].subject is None
    assert records[0].path == (tmp_path / "clips/a.mp4").absolute()
    assert str(records[2].path) == "/abs/c.mp4"
    assert records[0].pose_path() == (tmp_path / "pose/a").absolute()
    assert records[1].pose_path() is None
    assert records[1].pose_path(tmp_path / "openpose") == (tmp_path / "openpose/clips/b").absolute()


def test_manifest_explicit_order_and_numeric_sort(tmp_path):
    (tmp_path / "m.csv").write_text("label,video\n10,x.mp4\n2,y.mp4\n1,z.mp4\n")
    _, names = load_manifest(tmp_path / "m.csv")
    assert names == ["1", "2", "10"]
    records, names = load_manifest(tmp_path / "m.csv", class_names="10,1,2,99")
    assert names == ["10", "1", "2", "99"] and [r.label for r in records] == [0, 2, 1]
    (tmp_path / "classes.txt").write_text("2\n10\n1\n")
    records, names = load_manifest(tmp_path / "m.csv", class_names="@" + str(tmp_path / "classes.txt"))
    assert names == ["2", "10", "1"] and [r.label for r in records] == [1, 0, 2]


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("video,label\na.mp4,wave\nb.mp4,jump\n", 3, "not one of"),
        ("video,label\na.mp4,wave\n,wave\n", 3, "empty"),
        ("video,label\na.mp4,wave\nb.mp4,wave,extra\n", 3, "fields"),
        ("video,label\na.mp4,wave\na.mp4,stop\n", 3, "already appears on line 2"),
        ("video,lable\na.mp4,wave\n", 1, "header"),
        ("video,label,notes\na.mp4,wave,x\n", 1, "header"),
    ],
)
def test_manifest_errors_name_file_and_line(tmp_path, text, line, fragment):
    path = tmp_path / "m.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        load_manifest(path, class_names=["stop", "wave"])
    assert f"{path}:{line}:" in str(info.value) and fragment in str(info.value) and "Received:" in str(info.value)


def test_manifest_keep_unknown_labels(tmp_path):
    (tmp_path / "m.csv").write_text("video,label\na.mp4,wave\nb.mp4,jump\n")
    records, names = load_manifest(tmp_path / "m.csv", class_names=["wave"], unknown_labels="keep")
    assert [(r.label, r.label_name) for r in records] == [(0, "wave"), (-1, "jump")]


def test_class_list_parsing():
    assert parse_class_names(None) is None
    assert parse_class_names(" a, b ,c") == ["a", "b", "c"]
    with pytest.raises(ValueError, match="twice"):
        parse_class_names("a,b,a")


def _touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"")


def test_folder_layout_to_manifest_round_trip(tmp_path):
    root = tmp_path / "gestures"
    for name in ("wave/w1.mp4", "wave/w2.avi", "stop/s1.mp4", "stop/readme.txt", "point/p1.MOV"):
        _touch(root / name)
    (root / "empty").mkdir()
    manifest = tmp_path / "out" / "gestures.csv"
    records, names = load_folder_dataset(root, manifest=manifest)
    assert names == ["empty", "point", "stop", "wave"]
    assert [(r.video, r.label, r.split) for r in records] == [
        ("point/p1.MOV", 1, "train"), ("stop/s1.mp4", 2, "train"), ("wave/w1.mp4", 3, "train"), ("wave/w2.avi", 3, "train"),
    ]
    reloaded, reloaded_names = load_manifest(manifest, class_names=names)
    assert reloaded_names == names
    assert [(r.path, r.label, r.split) for r in reloaded] == [(r.path, r.label, r.split) for r in records]
    assert manifest.read_text().splitlines()[1] == "../gestures/point/p1.MOV,point,train,,"


def test_folder_layout_with_split_folders(tmp_path):
    for name in ("train/a/1.mp4", "train/b/2.mp4", "val/a/3.mp4", "test/b/4.mp4"):
        _touch(tmp_path / name)
    records, names = load_folder_dataset(tmp_path)
    assert names == ["a", "b"]
    assert [(r.video, r.label, r.split) for r in records] == [
        ("train/a/1.mp4", 0, "train"), ("train/b/2.mp4", 1, "train"), ("val/a/3.mp4", 0, "valid"), ("test/b/4.mp4", 1, "test"),
    ]
    with pytest.raises(ValueError, match="not in the given class list"):
        load_folder_dataset(tmp_path, class_names=["a"])


def test_write_manifest_keeps_unknown_label_names(tmp_path):
    (tmp_path / "m.csv").write_text("video,label,subject\na.mp4,wave,s1\nb.mp4,jump,s2\n")
    records, _ = load_manifest(tmp_path / "m.csv", class_names=["wave"], unknown_labels="keep")
    write_manifest(records, ["wave"], tmp_path / "copy.csv")
    again, _ = load_manifest(tmp_path / "copy.csv", class_names=["wave"], unknown_labels="keep")
    assert [(r.video, r.label, r.label_name, r.subject) for r in again] == [
        ("a.mp4", 0, "wave", "s1"), ("b.mp4", -1, "jump", "s2"),
    ]


def test_folder_without_splits_gets_them_and_writes_them_to_its_manifest(tmp_path):
    from stadnet_keras.data.manifest import load_custom_records

    root = tmp_path / "gestures"
    for label in ("stop", "wave"):
        for index in range(5):
            _touch(root / label / f"{index}.mp4")
    manifest = tmp_path / "features.manifest.csv"
    records, names, text = load_custom_records(folder=root, manifest_out=manifest, holdout=(0.2, 0.2), seed=7)
    assert names == ["stop", "wave"] and "seeded fraction" in text
    for label in (0, 1):  # 5 clips per class: 1 test, 1 valid, 3 train
        splits = sorted(r.split for r in records if r.label == label)
        assert splits == ["test", "train", "train", "train", "valid"]
    reloaded, _ = load_manifest(manifest, class_names=names)
    assert [(r.path, r.label, r.split) for r in reloaded] == [(r.path, r.label, r.split) for r in records]
    again, _, _ = load_custom_records(folder=root, holdout=(0.2, 0.2), seed=7)
    assert [r.split for r in again] == [r.split for r in records]


def test_subject_folders_and_file_name_patterns_give_subject_splits(tmp_path):
    from stadnet_keras.data.manifest import load_custom_records

    root = tmp_path / "by_subject"
    for label in ("stop", "wave"):
        for subject in ("anna", "ben", "cleo", "dan", "eve"):
            _touch(root / label / subject / "take1.mp4")
    records, _, text = load_custom_records(folder=root, holdout=(0.2, 0.2), seed=1)
    assert {r.subject for r in records} == {"anna", "ben", "cleo", "dan", "eve"} and text.startswith("by subject")
    by_subject = {}
    for record in records:
        assert by_subject.setdefault(record.subject, record.split) == record.split
    assert sorted(by_subject.values()) == ["test", "train", "train", "train", "valid"]

    flat = tmp_path / "flat"
    for label in ("stop", "wave"):
        for subject in ("s1", "s2", "s3"):
            _touch(flat / label / f"{subject}_{label}.mp4")
    records, _ = load_folder_dataset(flat, subject_pattern=r"^(s\d+)_")
    assert [r.subject for r in records] == ["s1", "s2", "s3"] * 2
    records, _, text = load_custom_records(folder=flat, subject_pattern=r"^(?P<subject>s\d+)_", split_by="clip")
    assert "seeded fraction" in text  # clip split asked for although subjects are known
    with pytest.raises(ValueError, match="regular expression"):
        load_folder_dataset(flat, subject_pattern="(")


def test_manifest_splits_are_kept_or_drawn(tmp_path):
    from stadnet_keras.data.manifest import load_custom_records

    rows = "".join(f"{label}{index}.mp4,{label},s{index}\n" for label in ("a", "b") for index in range(3))
    (tmp_path / "plain.csv").write_text("video,label,subject\n" + rows)
    records, _, text = load_custom_records(manifest=tmp_path / "plain.csv", seed=7)
    assert text.startswith("by subject") and {r.split for r in records} == {"train", "valid", "test"}
    (tmp_path / "partial.csv").write_text("video,label,split\nx.mp4,a,test\ny.mp4,a,\nz.mp4,b,valid\n")
    records, _, text = load_custom_records(manifest=tmp_path / "partial.csv")
    assert [r.split for r in records] == ["test", "train", "valid"] and "1 clip(s) without a split: train" in text
    split_folders = tmp_path / "split_folders"
    for name in ("train/a/1.mp4", "test/a/2.mp4"):
        _touch(split_folders / name)
    records, _, text = load_custom_records(folder=split_folders)
    assert [r.split for r in records] == ["train", "test"] and text == "as given by the split folders"
