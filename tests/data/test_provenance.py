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
