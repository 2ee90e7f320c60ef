"""`stadnet train` records the static detector the embeddings came from (so `predict --run` finds it)."""

import h5py

from stadnet_keras.commands.train import embeddings_provenance


def test_detector_and_features_come_from_the_embeddings_attributes(tmp_path, capsys):
    detector = tmp_path / "static" / "static_detector.keras"
    detector.parent.mkdir()
    detector.write_bytes(b"")
    embeddings = tmp_path / "embeddings.h5"
    with h5py.File(embeddings, "w") as handle:
        handle.attrs["detector"] = str(detector)
        handle.attrs["source_features"] = str(tmp_path / "features.h5")
    assert embeddings_provenance([embeddings]) == (str(detector), str(tmp_path / "features.h5"))
    assert embeddings_provenance(str(embeddings)) == (str(detector), str(tmp_path / "features.h5"))
    detector.unlink()
    assert embeddings_provenance([embeddings]) == (None, str(tmp_path / "features.h5"))
    assert "--set data.static_detector=PATH" in capsys.readouterr().out  # says what predict will need
    assert embeddings_provenance([tmp_path / "missing.h5"]) == (None, None)
    assert embeddings_provenance(None) == (None, None)
