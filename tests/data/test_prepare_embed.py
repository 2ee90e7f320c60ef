"""``stadnet prepare --embed DETECTOR``: embeddings written as the crops are made, no crop on disk."""

import h5py
import keras
import numpy as np
import pytest

from stadnet_keras.commands.prepare import static_detector_file
from stadnet_keras.config import PreparationConfig
from stadnet_keras.data.embed import embed_features
from stadnet_keras.data.hdf5 import check_file, provenance, read_all
from stadnet_keras.data.isogd import load_isogd
from stadnet_keras.data.prepare import prepare_dataset
from tests.data.helpers import BodyScaledDepth
from tests.keras_helpers import TINY_EMBEDDING_DIM, TINY_IMAGE_SIZE, tiny_static_detector

BATCH = 16
EMBEDDED = ("left_embedding", "right_embedding", "static_left", "static_right")


def _config(synth_set, embed=None):
    return PreparationConfig(crop_size=TINY_IMAGE_SIZE, pose_root=synth_set.root / "pose",
                             static_labels=synth_set.root / "static_labels", embed=embed)


@pytest.fixture(scope="module")
def runs(synth_set, tmp_path_factory):
    """prepare --embed and prepare-then-embed on the same three videos, with one tiny detector."""
    folder = tmp_path_factory.mktemp("prepare_embed")
    keras.utils.set_random_seed(5)
    path = folder / "detector.keras"
    tiny_static_detector(class_names=("p", "q", "r", "s")).save(path)
    embedder = static_detector_file(path)
    records = load_isogd(synth_set.root)[:3]
    embedded = prepare_dataset(records, folder / "embedded.h5", synth_set.class_names,
                               _config(synth_set, embedder.settings(BATCH, TINY_IMAGE_SIZE)), embedder=embedder,
                               depth_estimators=BodyScaledDepth(), progress=False)
    features = prepare_dataset(records, folder / "features.h5", synth_set.class_names, _config(synth_set),
                               depth_estimators=BodyScaledDepth(), progress=False)
    reference = embed_features(features.out, embedder.load(), folder / "reference.h5", batch_size=BATCH, progress=False,
                               static_class_names=["p", "q", "r", "s"], detector_label=str(path.resolve()))
    return {"embedded": embedded, "reference": reference["path"], "detector": path, "folder": folder,
            "embedder": embedder, "records": records}


def test_equals_prepare_then_embed(runs):
    assert (runs["embedded"].done, runs["embedded"].failed) == (3, 0)
    attrs = check_file(runs["embedded"].out, kind="embeddings")  # the schema `stadnet embed` writes
    reference_attrs = check_file(runs["reference"], kind="embeddings")
    origin = provenance(attrs, kind="embeddings")
    assert origin["detector"] == str(runs["detector"].resolve()) and origin["source_features"] == ""
    assert attrs["format_version"] == 2 and attrs["embedding_dim"] == TINY_EMBEDDING_DIM
    for key in ("T", "S", "class_names", "static_class_names", "static_label_class_names", "num_static", "dataset",
                "synthetic", "split_scheme", "layout"):
        assert attrs[key] == reference_attrs[key], key
    assert attrs["config"]["prepare"]["embed"]["sha256"] == runs["embedder"].settings(BATCH, TINY_IMAGE_SIZE)["sha256"]
    embedded, reference = read_all(runs["embedded"].out), read_all(runs["reference"])
    with h5py.File(runs["embedded"].out, "r") as handle:
        assert "left" not in handle and "right" not in handle  # no crop on disk
    for name in ("pose", "hand_present", "label", "length", "video", "split", "fps", "static_left_label"):
        assert np.array_equal(embedded[name], reference[name]), name
    for name in EMBEDDED:
        assert embedded[name].dtype == np.float16
        np.testing.assert_allclose(embedded[name].astype(np.float32), reference[name].astype(np.float32),
                                   rtol=1e-5, atol=1e-5, err_msg=name)
    assert np.abs(embedded["left_embedding"]).sum() > 0
    assert attrs["pose_mean"].tobytes() == reference_attrs["pose_mean"].tobytes()


def test_rerun_resumes_and_another_detector_is_refused(synth_set, runs):
    settings = runs["embedder"].settings(BATCH, TINY_IMAGE_SIZE)
    again = prepare_dataset(runs["records"], runs["embedded"].out, synth_set.class_names, _config(synth_set, settings),
                            embedder=runs["embedder"], depth_estimators=BodyScaledDepth(), progress=False)
    assert (again.done, again.skipped) == (0, 3)
    other = dict(settings, sha256="0" * 64)  # another detector file at the same path
    with pytest.raises(ValueError, match="embed"):
        prepare_dataset(runs["records"], runs["embedded"].out, synth_set.class_names, _config(synth_set, other),
                        embedder=runs["embedder"], depth_estimators=BodyScaledDepth(), progress=False)
    with pytest.raises(ValueError, match="--size 75"):
        runs["embedder"].settings(BATCH, 80)


def test_train_takes_it_directly(runs, tmp_path):
    from stadnet_keras.cli import main

    run_dir = tmp_path / "run"
    overrides = ["model.embedding_dim=16", "model.pose_units=8", "model.fusion_units=8", "model.rnn_units=[8]",
                 "model.dynamic_units=8", "training.batch_size=2", "training.pretrain.enabled=false",
                 "training.phases.head=0", "training.phases.last_rnn=0", "training.phases.all_rnn=0",
                 "training.phases.all=1", "training.run_eagerly=true", "training.verbose=0", "training.jit_compile=false"]
    argv = ["train", "--config", "demo", "--run", str(run_dir), "--embeddings", str(runs["embedded"].out)]
    for item in overrides:
        argv += ["--set", item]
    assert main(argv) == 0
    assert (run_dir / "head.keras").is_file()
    assert (run_dir / "static_detector.keras").read_bytes() == runs["detector"].read_bytes()  # found via provenance
