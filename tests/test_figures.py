"""Confusion heat-maps (10 and 249 classes) and training curves with phase boundaries."""

import csv

import numpy as np
import pytest
from matplotlib.image import imread

from stadnet_keras import figures, metrics

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
STATIC_NAMES = ["A", "F", "D", "L", "7", "5", "V", "W", "Y", "none"]


def _noisy_confusion(num_classes, seed=0, accuracy=0.8):
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, num_classes, size=num_classes * 12)
    predictions = np.where(rng.random(labels.size) < accuracy, labels, rng.integers(0, num_classes, size=labels.size))
    return metrics.confusion_matrix(labels, predictions, num_classes)


def _assert_png(path, min_bytes, min_pixels):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > min_bytes
    image = imread(path)
    assert min(image.shape[:2]) >= min_pixels
    # not a blank image
    assert float(np.std(image[..., :3])) > 0.01


def test_confusion_249_classes_no_cell_text_thin_ticks(tmp_path):
    matrix = _noisy_confusion(249)
    path = tmp_path / "confusion.png"
    figure = figures.plot_confusion_matrix(matrix, path=path, title="249 classes")
    _assert_png(path, min_bytes=30_000, min_pixels=1000)
    axes = figure.axes[0]
    assert len(axes.texts) == 0  # no per-cell text
    step = figures.tick_step(249)
    assert step == 10
    np.testing.assert_array_equal(axes.get_xticks(), np.arange(0, 249, step))
    np.testing.assert_array_equal(axes.get_yticks(), np.arange(0, 249, step))
    image = axes.images[0]
    np.testing.assert_array_equal(image.get_array(), matrix)
    assert image.colorbar is not None
    assert image.norm.vmin == 0.0 and image.norm.vmax == 1.0


def test_confusion_10_classes_cell_values_and_names(tmp_path):
    matrix = _noisy_confusion(10, seed=1)
    path = tmp_path / "confusion10.png"
    figure = figures.plot_confusion_matrix(matrix, class_names=STATIC_NAMES, path=path)
    _assert_png(path, min_bytes=20_000, min_pixels=600)
    axes = figure.axes[0]
    assert [label.get_text() for label in axes.get_xticklabels()] == STATIC_NAMES
    assert [label.get_text() for label in axes.get_yticklabels()] == STATIC_NAMES
    texts = {(round(t.get_position()[1]), round(t.get_position()[0])): t.get_text() for t in axes.texts}
    # every non-zero cell and every diagonal cell is written with two decimals
    expected_cells = {(r, c) for r in range(10) for c in range(10) if matrix[r, c] > 0 or r == c}
    assert set(texts) == expected_cells
    for (row, column), text in texts.items():
        assert text == f"{matrix[row, column]:.2f}"
    assert axes.images[0].colorbar is not None


def test_confusion_small_marks_classes_without_samples():
    matrix = np.array([[0.5, 0.5, 0.0], [0.0, 0.0, 0.0], [0.0, 0.25, 0.75]])
    axes = figures.plot_confusion_matrix(matrix, class_names=["a", "b", "c"]).axes[0]
    texts = {(round(t.get_position()[1]), round(t.get_position()[0])): t.get_text() for t in axes.texts}
    assert texts == {(0, 0): "0.50", (0, 1): "0.50", (1, 1): "n/a", (2, 1): "0.25", (2, 2): "0.75"}


def test_confusion_rejects_non_square():
    with pytest.raises(ValueError, match="Received"):
        figures.plot_confusion_matrix(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="Received"):
        figures.plot_confusion_matrix(np.eye(3), class_names=["a", "b"])


PHASES = [("head", 5), ("last_rnn", 3), ("all_rnn", 2), ("all", 5)]


def _write_history(path, first_epoch=0, repeat_epoch=None):
    rng = np.random.default_rng(0)
    rows = []
    epoch = first_epoch
    for phase, count in PHASES:
        for _ in range(count):
            rows.append([epoch, phase, 2.0 / (1 + epoch) + rng.random() * 0.1, epoch / 20, 2.2 / (1 + epoch), epoch / 25, 1e-3])
            epoch += 1
    if repeat_epoch is not None:  # a resumed run logged this epoch again: the later row wins
        rows.insert(repeat_epoch - first_epoch + 1, [repeat_epoch, rows[repeat_epoch - first_epoch][1], 9.0, 0.0, 9.0, 0.0, 1e-3])
        rows.append([repeat_epoch, rows[repeat_epoch - first_epoch][1], 7.0, 0.1, 7.0, 0.1, 1e-3])  # last
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["epoch", "phase", "loss", "accuracy", "val_loss", "val_accuracy", "lr"])
        writer.writerows(rows)
    return rows


def _expected_boundaries(rows):
    by_epoch = {}
    for row in rows:
        by_epoch[int(row[0])] = row[1]
    epochs = sorted(by_epoch)
    return [
        (epochs[i - 1] + epochs[i]) / 2 for i in range(1, len(epochs)) if by_epoch[epochs[i]] != by_epoch[epochs[i - 1]]
    ]


@pytest.mark.parametrize("first_epoch", [0, 1])
def test_training_curves_phase_boundaries(tmp_path, first_epoch):
    history_path = tmp_path / "history.csv"
    rows = _write_history(history_path, first_epoch=first_epoch)
    expected = _expected_boundaries(rows)
    assert expected == [first_epoch + 4.5, first_epoch + 7.5, first_epoch + 9.5]
    png = tmp_path / "curves.png"
    figure = figures.plot_training_curves(history_path, path=png, title="curves")
    _assert_png(png, min_bytes=20_000, min_pixels=500)
    loss_axes, accuracy_axes = figure.axes[:2]
    for axes in (loss_axes, accuracy_axes):
        lines = [line for line in axes.lines if line.get_gid() == figures.PHASE_BOUNDARY_GID]
        positions = sorted(float(line.get_xdata()[0]) for line in lines)
        assert positions == pytest.approx(expected)
    # phase names annotated once each, inside their own span
    names = [t for t in loss_axes.texts if t.get_gid() == "phase_name"]
    assert [t.get_text() for t in names] == [phase for phase, _ in PHASES]
    edges = [first_epoch - 0.5] + expected + [first_epoch + len(rows) - 0.5]
    for text, low, high in zip(names, edges[:-1], edges[1:]):
        assert low < text.get_position()[0] < high
    # the plotted curves are the CSV columns
    data_lines = {line.get_label(): line for line in loss_axes.lines + accuracy_axes.lines if line.get_gid() is None}
    np.testing.assert_allclose(data_lines["train loss"].get_ydata(), [row[2] for row in rows])
    np.testing.assert_allclose(data_lines["validation accuracy"].get_ydata(), [row[5] for row in rows])
    np.testing.assert_array_equal(data_lines["train loss"].get_xdata(), [row[0] for row in rows])


def test_history_repeated_epoch_keeps_last_row(tmp_path):
    path = tmp_path / "history.csv"
    rows = _write_history(path, repeat_epoch=3)
    history = figures.read_history(path)
    np.testing.assert_array_equal(history["epoch"], np.arange(15))
    assert rows[3][2] != 7.0 and history["loss"][3] == 7.0
    assert list(figures.phase_boundaries(history["epoch"], history["phase"])) == [4.5, 7.5, 9.5]


def test_history_missing_validation_and_bad_rows(tmp_path):
    path = tmp_path / "history.csv"
    path.write_text("epoch,phase,loss,accuracy,val_loss,val_accuracy,lr\n0,head,1.0,0.5,,,0.001\n1,head,0.8,0.6,,,0.001\n")
    figure = figures.plot_training_curves(path)
    labels = [line.get_label() for line in figure.axes[0].lines]
    assert labels == ["train loss"]  # no validation line without values
    assert [line for line in figure.axes[0].lines if line.get_gid() == figures.PHASE_BOUNDARY_GID] == []
    path.write_text("epoch,phase,loss\n0,head,abc\n")
    with pytest.raises(ValueError, match="Received"):
        figures.read_history(path)
    path.write_text("loss,accuracy\n1,2\n")
    with pytest.raises(ValueError, match="Received"):
        figures.read_history(path)
