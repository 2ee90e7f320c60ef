"""The settings a prepare run records: the keys files made before this package's later settings carry."""

from stadnet_keras.config import PreparationConfig
from stadnet_keras.data.provenance import preparation_settings


def test_recorded_settings_keep_the_keys_earlier_files_carry(tmp_path):
    # an earlier output is reused only with equal settings: these keys and values are a file format
    assert preparation_settings(PreparationConfig()) == {
        "size": 224, "layout": "paper", "sequence_length": 40, "min_frames": 5, "pose_root": None,
        "static_labels": None, "depth_weights": None, "filter": {}, "mediapipe": {}, "person": "center"}
    jpeg = preparation_settings(PreparationConfig(crop_size=75, crop_encoding="jpeg", jpeg_quality=80, person=1,
                                                  pose_root=tmp_path / "pose"))
    assert (jpeg["size"], jpeg["crop_encoding"], jpeg["jpeg_quality"], jpeg["person"]) == (75, "jpeg", 80, 1)
    assert jpeg["pose_root"] == str(tmp_path / "pose")  # absolute, a string
    png = preparation_settings(PreparationConfig(crop_encoding="png", embed={"detector": "d.keras", "batch_size": 4}))
    assert png["crop_encoding"] == "png" and "jpeg_quality" not in png
    assert png["embed"] == {"detector": "d.keras", "batch_size": 4}


def test_the_split_scheme_names_the_splits_that_were_drawn():
    """Each way assign_splits draws splits has its name (the line it reports is what names it)."""
    from stadnet_keras.data.provenance import split_scheme
    from stadnet_keras.data.records import VideoRecord, assign_splits

    clips = [VideoRecord(f"{label}/{subject}_{index}.mp4", label=label, subject=f"s{subject}")
             for label in (0, 1) for subject in range(5) for index in range(2)]
    expected = {"clip": "per-class seed 3", "subject": "by-subject seed 3", "none": "train-only"}
    for method, name in expected.items():
        _, text = assign_splits(clips, method, (0.2, 0.2), seed=3)
        for kind in ("folder", "manifest"):
            assert split_scheme({"kind": kind, "split": "official", "splits": text}) == name, text
    given = "as given by the split folders (2 clip(s) without a split: train)"
    assert split_scheme({"kind": "folder", "split": "official", "splits": given}) == "official"
    assert split_scheme({"kind": "folder", "split": "paper", "splits": "no hold-out"}) == "paper"
    assert split_scheme({"kind": "isogd", "split": "official"}) == "official" and split_scheme({}) == "official"


def test_a_file_written_before_drawn_splits_were_named_reads_them_from_its_source():
    import json

    from stadnet_keras.data.provenance import file_split_scheme

    source = {"kind": "folder", "split": "official",
              "splits": "per class, a seeded fraction of the clips (seed 7): valid 0.15, test 0.15"}
    assert file_split_scheme({"split_scheme": "official", "config": {"source": source}}) == "per-class seed 7"
    assert file_split_scheme({"split_scheme": "official", "config": json.dumps({"source": source})}) == "per-class seed 7"
    assert file_split_scheme({"split_scheme": "per-class seed 7", "config": {}}) == "per-class seed 7"
    assert file_split_scheme({"split_scheme": "paper", "config": {"source": source}}) == "paper"
    assert file_split_scheme({"split_scheme": "official", "config": {"prepare": {}}}) == "official"
