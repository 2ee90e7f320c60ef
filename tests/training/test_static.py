"""``stadnet train-static``: data sources, augmentation, metrics and the training run."""

import csv
import json

import cv2
import h5py
import keras
import numpy as np
import pytest

from stadnet_keras import cli
from stadnet_keras.metrics import confusion_counts as confusion_matrix, normalize_confusion as normalise_confusion
from stadnet_keras.training.static import (
    Augmentation,
    FeaturesSource,
    FolderSource,
    background_mask,
    train_static_detector,
)

SIZE = 75


# ------------------------------------------------------------------------- helpers


def hand_like_crop(label, rng, size=SIZE):
    """A crop with a class-specific pattern inside a rotated square, zero outside."""
    image = np.zeros((size, size, 3), np.uint8)
    colour = [(220, 60, 60), (60, 220, 60), (60, 60, 220)][label]
    cv2.circle(image, (size // 2 + rng.integers(-5, 6), size // 2), 12 + 6 * label, colour, -1)
    outside = np.ones((size, size), np.uint8)
    box = cv2.boxPoints(((size / 2, size / 2), (size * 0.8, size * 0.8), float(rng.uniform(0, 45))))
    cv2.fillPoly(outside, [box.astype(np.int32)], 0)
    image[(image.sum(-1) == 0) & (outside == 0)] = (90, 80, 70)  # skin-ish inside the crop
    image[outside == 1] = 0
    return image


def write_static_features(path, seed=0):
    rng = np.random.default_rng(seed)
    count, steps = 4, 3
    labels = rng.integers(0, 3, (count, steps, 2)).astype(np.int16)
    labels[0, 0, 0] = -1
    labels[2, 1, 1] = -1
    present = np.ones((count, steps, 2), np.uint8)
    present[1, 2, 0] = 0
    crops = np.zeros((count, steps, 2, SIZE, SIZE, 3), np.uint8)
    for index in np.ndindex(count, steps, 2):
        if present[index] and labels[index] >= 0:
            crops[index] = hand_like_crop(int(labels[index]), rng)
    with h5py.File(path, "w") as handle:
        handle["left"] = crops[:, :, 0]
        handle["right"] = crops[:, :, 1]
        handle["static_left"] = labels[..., 0]
        handle["static_right"] = labels[..., 1]
        handle["hand_present"] = present
        handle["pose"] = np.zeros((count, steps, 129), np.float32)
        handle["split"] = np.array(["train", "train", "valid", "test"], dtype=h5py.string_dtype())
        handle.attrs["static_class_names"] = json.dumps(["fist", "palm", "vee"])
    usable = (labels >= 0) & present.astype(bool)
    return {"train": int(usable[:2].sum()), "valid": int(usable[2].sum())}


# ------------------------------------------------------------------------- units


def test_confusion_matrix_hand_worked():
    counts = confusion_matrix([0, 0, 1, 2, 2, 2], [0, 1, 1, 2, 2, 0], 4)
    np.testing.assert_array_equal(counts[:3, :3], [[1, 1, 0], [0, 1, 0], [1, 0, 2]])
    assert counts[3].sum() == 0 and counts.sum() == 6
    normalised = normalise_confusion(counts)
    np.testing.assert_allclose(normalised[0, :2], [0.5, 0.5])
    np.testing.assert_allclose(normalised[2, [0, 2]], [1 / 3, 2 / 3])
    np.testing.assert_array_equal(normalised[3], 0.0)  # no samples: a zero row, no NaN


def test_background_mask_from_zeros_or_alpha():
    image = np.zeros((4, 4, 3), np.uint8)
    image[1:3, 1:3] = (5, 0, 0)
    image[0, 0] = (0, 0, 1)
    mask = background_mask(image)
    assert mask.sum() == 16 - 4 - 1 and not mask[1, 1] and not mask[0, 0]
    alpha = np.full((4, 4), 255, np.uint8)
    alpha[3] = 0
    np.testing.assert_array_equal(background_mask(image, alpha), np.arange(4)[:, None].repeat(4, 1) == 3)


def test_augmentation_paints_only_the_background_and_does_not_flip_by_default():
    rng = np.random.default_rng(0)
    image = hand_like_crop(1, rng)
    mask = background_mask(image)
    assert mask.any() and (~mask).any()
    painted = Augmentation(max_rotation=0, brightness=0, background_probability=1.0)
    changed_background = 0
    for _ in range(5):
        output = painted(image, mask, rng)
        np.testing.assert_array_equal(output[~mask], image[~mask])
        changed_background += int((output[mask] != 0).any())
    assert changed_background >= 4
    asymmetric = image.copy()
    asymmetric[:, :10] = 200
    plain = Augmentation(max_rotation=0, brightness=0, background_probability=0.0)
    for _ in range(10):
        np.testing.assert_array_equal(plain(asymmetric, background_mask(asymmetric), rng), asymmetric)
    flipping = Augmentation(max_rotation=0, brightness=0, background_probability=0.0, flip=True)
    outputs = [flipping(asymmetric, background_mask(asymmetric), rng) for _ in range(10)]
    assert any(np.array_equal(output, asymmetric[:, ::-1]) for output in outputs)


def test_rotation_uncovers_background_that_gets_painted():
    full = np.full((SIZE, SIZE, 3), 128, np.uint8)  # no background at all
    assert not background_mask(full).any()
    rotated, mask = Augmentation.rotate(full, background_mask(full), 20.0)
    assert mask[0, 0] and mask[-1, -1] and mask[0, -1] and not mask[SIZE // 2, SIZE // 2]
    assert rotated[mask].mean() < 20  # uncovered corners are (nearly) zero after rotation
    np.testing.assert_array_equal(rotated[SIZE // 2, SIZE // 2], 128)
    rng = np.random.default_rng(1)
    painter = Augmentation(max_rotation=0, brightness=0, background_probability=1.0)
    first, second = painter(rotated, mask, rng), painter(rotated, mask, rng)
    np.testing.assert_array_equal(first[~mask], rotated[~mask])
    assert not np.array_equal(first[mask], second[mask])  # random backgrounds


def test_folder_source_classes_split_and_alpha(tmp_path):
    rng = np.random.default_rng(2)
    for label, name in enumerate(["b_class", "a_class"]):
        folder = tmp_path / name
        folder.mkdir()
        for index in range(5):
            rgba = np.zeros((40, 60, 4), np.uint8)
            rgba[..., :3] = hand_like_crop(label, rng, 40)[:, :, ::-1].repeat(2, axis=1)[:, :60]
            rgba[:, 10:50, 3] = 255
            cv2.imwrite(str(folder / f"{index}.png"), rgba)
        (folder / "notes.txt").write_text("not an image")
    (tmp_path / ".hidden").mkdir()
    cv2.imwrite(str(tmp_path / ".hidden" / "x.png"), np.zeros((5, 5, 3), np.uint8))
    (tmp_path / "LICENSE.txt").write_text("ignored")
    source = FolderSource(tmp_path)
    assert source.class_names == ("a_class", "b_class") and len(source) == 10
    train, valid = source.split(0.2, np.random.default_rng(0))
    assert len(valid) == 2 and sorted(source.labels[valid]) == [0, 1]
    assert not set(train) & set(valid) and len(train) + len(valid) == 10
    image, mask = source.load(0, SIZE)
    assert image.shape == (SIZE, SIZE, 3) and image.dtype == np.uint8
    # 40x60 padded to 60x60 (rows 10..49 hold the image) and alpha 255 only in columns 10..49.
    assert mask[:5].all() and mask[:, :5].all() and not mask[SIZE // 2, SIZE // 2]
    with pytest.raises(ValueError, match="at least 2 class folders"):
        FolderSource(tmp_path / "a_class")


def test_features_source_uses_labelled_present_crops_and_file_splits(tmp_path):
    path = tmp_path / "features.h5"
    sizes = write_static_features(path)
    source = FeaturesSource(path)
    assert source.class_names == ("fist", "palm", "vee")
    train, valid = source.split(0.2, np.random.default_rng(0))
    assert (len(train), len(valid)) == (sizes["train"], sizes["valid"])
    assert set(source.sample[valid]) == {2} and 3 not in set(source.sample[train])  # test split unused
    image, mask = source.load(int(train[0]), SIZE)
    assert image.any() and mask.any()
    source.close()


# ------------------------------------------------------------------------- training runs


@pytest.mark.slow
@pytest.mark.mediapipe
def test_train_on_real_photos_of_people_writes_all_outputs(shared_data, tmp_path):
    pytest.importorskip("mediapipe", reason="photos of people are cropped with MediaPipe Holistic and Hands")
    photos = shared_data("gesture_photos")
    out = tmp_path / "static"
    argv = ["train-static", str(photos), "--out", str(out), "--input-size", "75", "--weights", "none",
            "--epochs", "1", "--batch-size", "32", "--run-eagerly"]
    assert cli.main(argv) == 0
    for name in ("static_detector.keras", "metrics.json", "confusion.csv", "confusion.png", "history.csv",
                 "hand_crops.csv", "failures.csv"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["class_names"] == ["call", "four", "none", "rock"]
    # whole-person photos: each is cropped at the hand (tests/data/test_hand_photos.py checks where)
    assert metrics["photos"]["mode"] == "auto" and metrics["photos"]["crop"] == 0
    assert metrics["photos"]["hit_rate"] >= 39 / 40
    assert metrics["num_train"] + metrics["num_valid"] == 40 - metrics["photos"]["no_hand"]
    assert metrics["num_valid"] == 8 and all(item.endswith(".jpg.png") for item in metrics["evaluated_items"])
    counts = np.asarray(metrics["confusion_counts"])
    assert counts.sum() == 8 and (counts.sum(axis=1) == 2).all()
    assert metrics["accuracy"] == pytest.approx(np.trace(counts) / counts.sum())
    with open(out / "confusion.csv") as stream:
        rows = list(csv.reader(stream))
    assert rows[0][1:] == metrics["class_names"]
    table = np.array([[float(value) for value in row[1:]] for row in rows[1:]])
    np.testing.assert_allclose(table, normalise_confusion(counts), atol=1e-6)
    np.testing.assert_allclose(table.sum(axis=1), 1.0)
    assert cv2.imread(str(out / "confusion.png")) is not None

    # The saved detector reproduces the reported predictions.
    detector = keras.saving.load_model(out / "static_detector.keras", safe_mode=True)
    assert detector.class_names == ("call", "four", "none", "rock") and detector.crop_size == 75
    source = FolderSource(out / "hand_crops")  # the 75-px crops it trained on
    names = [source.item_name(index) for index in range(len(source))]
    indices = [names.index(item) for item in metrics["evaluated_items"]]
    images = np.stack([source.load(index, 75)[0] for index in indices]).astype("float32") / 255.0
    predicted = keras.ops.convert_to_numpy(detector(images, training=False)["static_gesture"]).argmax(-1)
    np.testing.assert_array_equal(predicted, metrics["evaluated_predictions"])
    np.testing.assert_array_equal(confusion_matrix(source.labels[indices], predicted, 4), counts)


def _crop_folder(root, count=4):
    rng = np.random.default_rng(5)
    for label, name in enumerate(["a_class", "b_class"]):
        (root / name).mkdir(parents=True)
        for index in range(count):
            cv2.imwrite(str(root / name / f"{index}.png"), hand_like_crop(label, rng)[:, :, ::-1])
    return root


def test_folder_source_from_files_needs_two_classes_and_a_label_per_image(tmp_path):
    root = _crop_folder(tmp_path / "crops", 2)
    paths = sorted(root.rglob("*.png"))
    source = FolderSource.from_files(root, ("a_class", "b_class"), paths, [0, 0, 1, 1], description="photos/")
    assert len(source) == 4 and source.item_name(2) == "b_class/0.png" and source.description == "photos/"
    assert source.load(0, SIZE)[0].shape == (SIZE, SIZE, 3)
    with pytest.raises(ValueError, match=r"at least 2 classes. Received: 1 \(\['a_class'\]\)"):
        FolderSource.from_files(root, ("a_class", "b_class"), paths[:2], [0, 0])
    with pytest.raises(ValueError, match="one label per image"):
        FolderSource.from_files(root, ("a_class", "b_class"), paths, [0, 1])


@pytest.mark.slow
def test_ready_crops_are_used_as_they_are(tmp_path):
    root = _crop_folder(tmp_path / "crops")
    metrics = train_static_detector(root, tmp_path / "out", crop_size=SIZE, weights=None, epochs=1, batch_size=4,
                                    verbose=0, run_eagerly=True, photos="crops", bn_recalibration_batches=1)
    assert "photos" not in metrics and not (tmp_path / "out" / "hand_crops").exists()
    assert all(item.endswith(".png") and not item.endswith(".png.png") for item in metrics["evaluated_items"])
    with pytest.raises(ValueError, match="auto, people, crops"):
        train_static_detector(root, tmp_path / "out", crop_size=SIZE, weights=None, photos="faces")


@pytest.mark.slow
@pytest.mark.mediapipe
def test_auto_takes_square_images_without_a_body_for_ready_crops(tmp_path):
    pytest.importorskip("mediapipe", reason="auto looks for a body with MediaPipe")
    root = _crop_folder(tmp_path / "crops")
    metrics = train_static_detector(root, tmp_path / "out", crop_size=SIZE, weights=None, epochs=1, batch_size=4,
                                    verbose=0, run_eagerly=True, bn_recalibration_batches=1)
    assert metrics["photos"]["crop"] == 8 and metrics["photos"]["hit_rate"] is None
    for item in metrics["evaluated_items"]:  # copied as they are
        assert (tmp_path / "out" / "hand_crops" / item).read_bytes() == (root / item).read_bytes()


@pytest.mark.slow
def test_train_on_features_file(tmp_path):
    path = tmp_path / "features.h5"
    sizes = write_static_features(path)
    metrics = train_static_detector(path, tmp_path / "out", crop_size=SIZE, weights=None, epochs=1,
                                    batch_size=32, verbose=0, run_eagerly=True)
    assert metrics["class_names"] == ["fist", "palm", "vee"]
    assert (metrics["num_train"], metrics["num_valid"]) == (sizes["train"], sizes["valid"])
    assert metrics["evaluated_on"] == "validation"
    assert all(item.startswith("2:") for item in metrics["evaluated_items"])
    assert (tmp_path / "out" / "static_detector.keras").is_file()
    assert np.asarray(metrics["confusion_counts"]).sum() == sizes["valid"]


def test_bad_data(tmp_path):
    path = tmp_path / "no_labels.h5"
    with h5py.File(path, "w") as handle:
        handle["left"] = np.zeros((1, 2, SIZE, SIZE, 3), np.uint8)
        handle["right"] = np.zeros((1, 2, SIZE, SIZE, 3), np.uint8)
    with pytest.raises(ValueError, match="static_left.*Received"):
        train_static_detector(path, tmp_path / "out", crop_size=SIZE, weights=None)
    with pytest.raises(FileNotFoundError):
        train_static_detector(tmp_path / "missing", tmp_path / "out", crop_size=SIZE, weights=None)


def test_input_size_is_still_accepted_as_the_old_name_of_crop_size(tmp_path, monkeypatch):
    from stadnet_keras.training import static as static_module

    class Built(Exception):
        pass

    def fake_build_detector(crop_size, **kwargs):
        raise Built(crop_size)

    monkeypatch.setattr(static_module, "build_detector", fake_build_detector)
    path = tmp_path / "features.h5"
    write_static_features(path)
    with pytest.raises(Built, match="^80$"):
        train_static_detector(path, tmp_path / "out", input_size=80, weights=None)
    with pytest.raises(TypeError, match=r"Received: \['crop_sizes'\]"):
        train_static_detector(path, tmp_path / "out", crop_sizes=80, weights=None)


def test_recalibrate_batch_norm_sets_moving_statistics_to_the_batch_average():
    """Precise BN: after the pass, moving mean / variance = mean of the per-batch statistics."""
    import keras

    from stadnet_keras.training.static import recalibrate_batch_norm

    inputs = keras.Input((3,))
    norm = keras.layers.BatchNormalization(momentum=0.99, name="norm")
    model = keras.Model(inputs, norm(keras.layers.Dense(2, name="dense")(inputs)))
    rng = np.random.default_rng(0)
    batches = [(rng.normal(loc=5.0, size=(16, 3)).astype("float32"), None) for _ in range(4)]
    dense = model.get_layer("dense")
    activations = [np.asarray(dense(x)) for x, _ in batches]
    kernel_before = np.array(dense.kernel)
    assert recalibrate_batch_norm(model, batches, max_batches=10) == 4
    np.testing.assert_allclose(np.array(norm.moving_mean), np.mean([a.mean(0) for a in activations], 0), rtol=1e-5)
    np.testing.assert_allclose(np.array(norm.moving_variance), np.mean([a.var(0) for a in activations], 0), rtol=1e-4)
    assert norm.momentum == 0.99 and np.array_equal(np.array(dense.kernel), kernel_before)


def test_every_kth_frame_keeps_the_crops_of_frames_divisible_by_k(tmp_path):
    from stadnet_keras.training.static import every_kth_frame

    path = tmp_path / "features.h5"
    write_static_features(path)
    source = FeaturesSource(path)
    everything = np.arange(len(source))
    kept = every_kth_frame(source, everything, 2)
    assert len(kept) and set(source.frame[kept]) <= {0, 2}  # 3 frames per video: 0 and 2 stay
    np.testing.assert_array_equal(kept, everything[source.frame % 2 == 0])
    np.testing.assert_array_equal(every_kth_frame(source, everything, 1), everything)
    source.close()


def test_imagenet_weights_offline_is_one_line_naming_the_local_file_option(tmp_path, monkeypatch, capsys):
    from stadnet_keras.models import static_detector

    def offline(**kwargs):
        assert kwargs["weights"] == "imagenet"
        raise Exception("URL fetch failure on https://storage.googleapis.com/tensorflow/keras-applications/"
                        "inception_v3/inception_v3_weights_tf_dim_ordering_tf_kernels_notop.h5: None -- "
                        "[Errno -3] Temporary failure in name resolution")

    monkeypatch.setattr(static_detector, "build_static_detector", offline)
    assert cli.main(["train-static", "--out", str(tmp_path / "out"), "--epochs", "0", "--input-size", "75",
                     "--weights", "imagenet"]) == 2
    message = capsys.readouterr().err.strip()
    assert "\n" not in message and message.startswith("stadnet train-static: error: --weights imagenet needs")
    assert "--weights /path/to/inception_v3_weights_tf_dim_ordering_tf_kernels_notop.h5" in message
    assert "--weights none" in message and "Temporary failure in name resolution" in message
    assert not (tmp_path / "out").exists()


def test_train_static_downloads_nothing_by_default(tmp_path, monkeypatch):
    from stadnet_keras.models import static_detector

    asked = []
    monkeypatch.setattr(static_detector, "build_static_detector", lambda **kwargs: asked.append(kwargs) or keras.Sequential())
    monkeypatch.setattr(keras.Sequential, "save", lambda self, path: open(path, "wb").close())
    assert cli.main(["train-static", "--out", str(tmp_path / "out"), "--epochs", "0", "--input-size", "75"]) == 0
    assert asked[0]["weights"] is None  # --weights none: Inception V3 from scratch


def test_batches_do_not_depend_on_the_thread_or_order_that_reads_them(tmp_path):
    """Each batch draws its augmentation from (seed, epoch, batch): reading batch 1 before
    batch 0, or twice, gives the same pixels; the next epoch draws new ones."""
    from stadnet_keras.training.augmentation import Augmentation, crop_dataset_class

    path = tmp_path / "features.h5"
    write_static_features(path)
    source = FeaturesSource(path)
    dataset_class = crop_dataset_class()
    indices = np.arange(len(source))

    def batches(order):
        data = dataset_class(source, indices, 4, SIZE, Augmentation(), shuffle=True, seed=3)
        return {index: data[index][0] for index in order}, data

    forward, first = batches([0, 1])
    backward, _ = batches([1, 0, 1])
    for index in (0, 1):
        np.testing.assert_array_equal(forward[index], backward[index])
    before = first[0][0]
    first.on_epoch_end()
    assert not np.array_equal(first[0][0], before)
    source.close()


def test_validation_uses_the_same_frame_stride_as_training(tmp_path):
    path = tmp_path / "features.h5"
    sizes = write_static_features(path)
    metrics = train_static_detector(path, tmp_path / "out", crop_size=SIZE, weights=None, epochs=1, batch_size=32,
                                    verbose=0, run_eagerly=True, frame_stride=2, bn_recalibration_batches=0)
    source = FeaturesSource(path)
    frames = [int(item.split(":")[1]) for item in metrics["evaluated_items"]]
    assert frames and all(frame % 2 == 0 for frame in frames)  # 3 frames per video: 0 and 2 are checked
    assert metrics["num_valid"] == sizes["valid"] and metrics["num_evaluated"] < sizes["valid"]
    assert np.asarray(metrics["confusion_counts"]).sum() == metrics["num_evaluated"]
    source.close()


def test_training_batches_are_full_and_prediction_batches_are_padded(tmp_path):
    """Every call has the batch's shape, so Keras traces the step function once."""
    from stadnet_keras.training.augmentation import crop_dataset_class

    path = tmp_path / "features.h5"
    write_static_features(path)
    source = FeaturesSource(path)
    dataset_class = crop_dataset_class()
    indices = np.arange(len(source))
    batch = 4
    assert len(indices) % batch  # a partial last batch exists
    dropped = dataset_class(source, indices, batch, SIZE, shuffle=True, seed=1, full_batches="drop")
    assert len(dropped) == len(indices) // batch
    assert all(dropped[index][0].shape[0] == batch for index in range(len(dropped)))
    padded = dataset_class(source, indices, batch, SIZE, full_batches="pad")
    plain = dataset_class(source, indices, batch, SIZE)
    last = len(plain) - 1
    rows = len(indices) - last * batch
    images, labels = padded[last]
    assert images.shape[0] == batch and not images[rows:].any() and not labels[rows:].any()
    np.testing.assert_array_equal(images[:rows], plain[last][0])
    np.testing.assert_array_equal(labels[:rows], source.labels[indices[last * batch:]])
    few = dataset_class(source, indices[: batch - 1], batch, SIZE, full_batches="drop")  # fewer crops than a batch
    assert len(few) == 1 and few[0][0].shape[0] == batch - 1
    source.close()


# ------------------------------------------------------------------------- short runs from scratch


def test_batch_norm_momentum_is_overridden_inside_the_block_only():
    from stadnet_keras.training.static import override_batch_norm_momentum

    inputs = keras.Input((3,))
    inner = keras.Sequential([keras.layers.BatchNormalization(momentum=0.99)])
    model = keras.Model(inputs, keras.layers.BatchNormalization(momentum=0.95)(inner(inputs)))
    layers = [layer for layer in model._flatten_layers() if isinstance(layer, keras.layers.BatchNormalization)]
    with override_batch_norm_momentum(model, 0.9) as count:
        assert count == 2 and [layer.momentum for layer in layers] == [0.9, 0.9]  # nested models too
    assert sorted(layer.momentum for layer in layers) == [0.95, 0.99]
    with pytest.raises(RuntimeError), override_batch_norm_momentum(model, 0.5):
        raise RuntimeError("fit failed")
    assert sorted(layer.momentum for layer in layers) == [0.95, 0.99]
    with override_batch_norm_momentum(model, None):
        assert sorted(layer.momentum for layer in layers) == [0.95, 0.99]


def test_a_lower_momentum_moves_the_moving_mean_further_in_a_fit():
    """Keras reads the momentum when it traces the step: the override must hold during fit."""
    from stadnet_keras.training.static import override_batch_norm_momentum

    def moving_mean_after_fit(momentum):
        keras.utils.set_random_seed(0)
        inputs = keras.Input((2,))
        norm = keras.layers.BatchNormalization(momentum=0.99)
        model = keras.Model(inputs, keras.layers.Dense(1)(norm(inputs)))
        model.compile(optimizer="sgd", loss="mse")
        x = np.full((40, 2), 10.0, "float32")
        with override_batch_norm_momentum(model, momentum):
            model.fit(x, np.zeros((40, 1), "float32"), batch_size=8, epochs=1, verbose=0)
        return float(np.asarray(norm.moving_mean)[0]), norm.momentum

    # 5 steps from 0 towards a batch mean of 10: 10 * (1 - m^5)
    slow, kept = moving_mean_after_fit(None)
    fast, restored = moving_mean_after_fit(0.5)
    assert slow == pytest.approx(10 * (1 - 0.99**5), rel=1e-4)
    assert fast == pytest.approx(10 * (1 - 0.5**5), rel=1e-4)
    assert kept == restored == 0.99


def test_without_graph_optimizer_restores_the_previous_setting():
    import tensorflow as tf

    from stadnet_keras.training.static import without_graph_optimizer

    before = bool(tf.config.optimizer.get_experimental_options().get("disable_meta_optimizer", False))
    with without_graph_optimizer():
        assert tf.config.optimizer.get_experimental_options()["disable_meta_optimizer"] is True
        # a function first run here still computes the same result
        assert float(tf.function(lambda x: tf.reduce_sum(x * 2.0))(tf.ones(3))) == 6.0
    assert bool(tf.config.optimizer.get_experimental_options().get("disable_meta_optimizer", False)) == before


def test_train_static_records_the_short_run_settings_and_rejects_a_bad_momentum(tmp_path):
    path = tmp_path / "features.h5"
    write_static_features(path)
    with pytest.raises(ValueError, match=r"batch_norm_momentum.*\[0, 1\).*Received: batch_norm_momentum=1.0"):
        train_static_detector(path, tmp_path / "bad", crop_size=SIZE, weights=None, batch_norm_momentum=1.0)
    metrics = train_static_detector(path, tmp_path / "out", crop_size=SIZE, weights=None, epochs=1, batch_size=4,
                                    verbose=0, run_eagerly=True, bn_recalibration_batches=0,
                                    batch_norm_momentum=0.9, graph_optimizer=False)
    assert (metrics["batch_norm_momentum"], metrics["graph_optimizer"]) == (0.9, False)
    detector = keras.saving.load_model(tmp_path / "out" / "static_detector.keras", safe_mode=True)
    momenta = {layer.momentum for layer in detector._flatten_layers() if isinstance(layer, keras.layers.BatchNormalization)}
    assert momenta == {0.99}  # the saved detector keeps Inception V3's momentum
