"""Metrics against hand-worked examples, brute-force loops and invariances."""

import numpy as np
import pytest

from stadnet_keras import metrics

# Hand-worked example (4 classes, 5 videos):
#   row 0: true 0, argmax 0, p_true 0.70 > 0.65      -> top-1, thresholded
#   row 1: true 1, argmax 1, p_true 0.60 <= 0.65     -> top-1, not thresholded
#   row 2: true 2, argmax 1, 0.30 and 0.40 above it  -> rank 2 (top-3 only)
#   row 3: true 3, argmax 3, p_true 0.80             -> top-1, thresholded
#   row 4: true 3, argmax 0, only 0.50 above it      -> rank 1 (top-2)
PROBABILITIES = np.array(
    [
        [0.70, 0.20, 0.05, 0.05],
        [0.10, 0.60, 0.20, 0.10],
        [0.30, 0.40, 0.20, 0.10],
        [0.05, 0.05, 0.10, 0.80],
        [0.50, 0.10, 0.10, 0.30],
    ]
)
LABELS = np.array([0, 1, 2, 3, 3])


def test_hand_worked_top_k():
    assert metrics.top1_accuracy(PROBABILITIES, LABELS) == pytest.approx(3 / 5)
    assert metrics.top_k_accuracy(PROBABILITIES, LABELS, k=2) == pytest.approx(4 / 5)
    assert metrics.top_k_accuracy(PROBABILITIES, LABELS, k=3) == pytest.approx(1.0)
    # k >= C: every sample is correct.
    assert metrics.top5_accuracy(PROBABILITIES, LABELS) == pytest.approx(1.0)
    np.testing.assert_array_equal(metrics.true_class_ranks(PROBABILITIES, LABELS), [0, 0, 2, 0, 1])


def test_hand_worked_mean_class_and_thresholded():
    # recall: class 0 1/1, class 1 1/1, class 2 0/1, class 3 1/2 -> (1 + 1 + 0 + 0.5) / 4
    assert metrics.mean_class_accuracy(PROBABILITIES, LABELS) == pytest.approx(0.625)
    # rows 0 and 3 only
    assert metrics.thresholded_accuracy(PROBABILITIES, LABELS) == pytest.approx(2 / 5)
    # threshold 0.55 also admits row 1
    assert metrics.thresholded_accuracy(PROBABILITIES, LABELS, threshold=0.55) == pytest.approx(3 / 5)


def test_hand_worked_confusion_and_per_class():
    predictions = metrics.predicted_classes(PROBABILITIES)
    np.testing.assert_array_equal(predictions, [0, 1, 1, 3, 0])
    expected_counts = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 0, 0], [1, 0, 0, 1]])
    np.testing.assert_array_equal(metrics.confusion_matrix(LABELS, predictions, 4, normalize=False), expected_counts)
    expected = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 0, 0], [0.5, 0, 0, 0.5]])
    np.testing.assert_allclose(metrics.confusion_matrix(LABELS, predictions, 4), expected)

    rows = metrics.per_class_table(LABELS, predictions, 4, class_names=["a", "b", "c", "d"])
    assert [row["support"] for row in rows] == [1, 1, 1, 2]
    assert [row["accuracy"] for row in rows] == pytest.approx([1.0, 1.0, 0.0, 0.5])
    assert [row["most_confused"] for row in rows] == [-1, -1, 1, 0]
    assert rows[2]["most_confused_name"] == "b" and rows[0]["most_confused_name"] == ""
    assert rows[3]["most_confused_fraction"] == pytest.approx(0.5)


def test_classification_metrics_summary_matches_the_parts():
    summary = metrics.classification_metrics(PROBABILITIES, LABELS)
    assert summary["num_samples"] == 5 and summary["num_classes"] == 4 and summary["num_classes_present"] == 4
    assert summary["top1_accuracy"] == pytest.approx(0.6)
    assert summary["top5_accuracy"] == pytest.approx(1.0)
    assert summary["mean_class_accuracy"] == pytest.approx(0.625)
    assert summary["thresholded_accuracy"] == pytest.approx(0.4)
    assert summary["threshold"] == 0.65


def test_ties_follow_argmax_order():
    # Equal scores: the lower class index wins, as with np.argmax.
    tied = np.array([[0.5, 0.5], [0.5, 0.5]])
    assert metrics.top1_accuracy(tied, [0, 1]) == pytest.approx(0.5)
    assert metrics.top_k_accuracy(tied, [0, 1], k=2) == pytest.approx(1.0)


def test_thresholded_requires_argmax():
    # Unnormalised scores: the true class is above the threshold but not the argmax.
    assert metrics.thresholded_accuracy([[2.0, 3.0]], [0]) == 0.0
    # Low threshold: the true class passes it but another class is more likely.
    assert metrics.thresholded_accuracy([[0.35, 0.40, 0.25]], [0], threshold=0.3) == 0.0
    # Strictly greater: exactly at the threshold does not count.
    assert metrics.thresholded_accuracy([[0.65, 0.35]], [0]) == 0.0


def test_mean_class_accuracy_ignores_absent_classes():
    # 3 classes, class 1 never occurs in the labels (but is predicted once).
    probabilities = np.array([[0.9, 0.05, 0.05], [0.1, 0.8, 0.1], [0.1, 0.1, 0.8], [0.1, 0.1, 0.8]])
    labels = np.array([0, 0, 2, 2])
    # class 0: 1/2, class 2: 2/2 -> 0.75; a 3-class average would be 0.5
    assert metrics.mean_class_accuracy(probabilities, labels) == pytest.approx(0.75)
    matrix = metrics.confusion_matrix(labels, metrics.predicted_classes(probabilities), 3)
    np.testing.assert_array_equal(matrix[1], [0, 0, 0])


def _brute_force(probabilities, labels, k, threshold):
    num_classes = probabilities.shape[1]
    top_k_hits, threshold_hits = 0, 0
    counts = np.zeros((num_classes, num_classes))
    for row, label in zip(probabilities, labels):
        order = sorted(range(num_classes), key=lambda c: (-row[c], c))
        top_k_hits += label in order[:k]
        threshold_hits += row[label] > threshold and order[0] == label
        counts[label, order[0]] += 1
    recalls = [counts[c, c] / counts[c].sum() for c in range(num_classes) if counts[c].sum() > 0]
    with np.errstate(invalid="ignore"):
        normalised = np.nan_to_num(counts / counts.sum(axis=1, keepdims=True))
    return top_k_hits / len(labels), threshold_hits / len(labels), float(np.mean(recalls)), normalised


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_agrees_with_brute_force_loops_including_ties(seed):
    rng = np.random.default_rng(seed)
    num_samples, num_classes = 60, 7
    # Coarse values create many ties.
    scores = rng.integers(0, 5, size=(num_samples, num_classes)).astype(float) + 0.01
    probabilities = scores / scores.sum(axis=1, keepdims=True)
    labels = rng.integers(0, num_classes, size=num_samples)
    for k in range(1, num_classes + 1):
        expected_top_k, expected_threshold, expected_mean, expected_matrix = _brute_force(probabilities, labels, k, 0.3)
        assert metrics.top_k_accuracy(probabilities, labels, k) == pytest.approx(expected_top_k)
    assert metrics.thresholded_accuracy(probabilities, labels, 0.3) == pytest.approx(expected_threshold)
    assert metrics.mean_class_accuracy(probabilities, labels) == pytest.approx(expected_mean)
    predictions = metrics.predicted_classes(probabilities)
    np.testing.assert_allclose(metrics.confusion_matrix(labels, predictions, num_classes), expected_matrix)


def test_permuting_samples_changes_nothing():
    rng = np.random.default_rng(3)
    probabilities = rng.dirichlet(np.full(12, 0.3), size=80)
    labels = rng.integers(0, 12, size=80)
    order = rng.permutation(80)
    original = metrics.classification_metrics(probabilities, labels)
    permuted = metrics.classification_metrics(probabilities[order], labels[order])
    assert permuted == pytest.approx(original)
    predictions = metrics.predicted_classes(probabilities)
    np.testing.assert_array_equal(
        metrics.confusion_matrix(labels, predictions, 12, normalize=False),
        metrics.confusion_matrix(labels[order], predictions[order], 12, normalize=False),
    )
    assert metrics.per_class_table(labels, predictions, 12) == metrics.per_class_table(labels[order], predictions[order], 12)


def test_perfect_predictions():
    rng = np.random.default_rng(4)
    num_classes = 9
    labels = np.concatenate([np.arange(num_classes), rng.integers(0, num_classes, size=30)])
    probabilities = rng.uniform(0.0, 0.02, size=(labels.size, num_classes))
    probabilities[np.arange(labels.size), labels] = 0.9
    probabilities /= probabilities.sum(axis=1, keepdims=True)
    summary = metrics.classification_metrics(probabilities, labels)
    for key in ("top1_accuracy", "top5_accuracy", "mean_class_accuracy", "thresholded_accuracy"):
        assert summary[key] == 1.0, key
    matrix = metrics.confusion_matrix(labels, metrics.predicted_classes(probabilities), num_classes)
    np.testing.assert_array_equal(matrix, np.eye(num_classes))
    assert all(row["most_confused"] == -1 for row in metrics.per_class_table(labels, labels, num_classes))


def test_normalised_rows_sum_to_one_or_zero():
    rng = np.random.default_rng(5)
    labels = rng.integers(0, 6, size=50)
    labels[labels == 4] = 0  # class 4 absent
    predictions = rng.integers(0, 6, size=50)
    matrix = metrics.confusion_matrix(labels, predictions, 6)
    sums = matrix.sum(axis=1)
    np.testing.assert_allclose(sums[[0, 1, 2, 3, 5]], 1.0)
    assert sums[4] == 0.0


@pytest.mark.parametrize(
    "call",
    [
        lambda: metrics.top1_accuracy(np.array([0.2, 0.8]), [1]),  # 1-D scores
        lambda: metrics.top1_accuracy(np.ones((3, 2)), [0, 1]),  # length mismatch
        lambda: metrics.top1_accuracy(np.ones((2, 2)), [0, 2]),  # label out of range
        lambda: metrics.top1_accuracy(np.ones((2, 2)), [0, -1]),  # negative label
        lambda: metrics.top1_accuracy(np.array([[np.nan, 1.0]]), [0]),  # not finite
        lambda: metrics.top1_accuracy(np.ones((1, 2)), [0.5]),  # non-integer label
        lambda: metrics.top_k_accuracy(np.ones((1, 2)), [0], k=0),
        lambda: metrics.thresholded_accuracy(np.ones((1, 2)), [0], threshold="high"),
        lambda: metrics.confusion_matrix([0, 1], [0], num_classes=2),
        lambda: metrics.confusion_matrix([0, 1], [0, 1], num_classes=0),
        lambda: metrics.normalize_confusion(np.ones((2, 3))),
        lambda: metrics.per_class_table([0, 1], [0, 1], 2, class_names=["only one"]),
    ],
)
def test_bad_input_raises_value_error_with_received(call):
    with pytest.raises(ValueError, match="Received"):
        call()


def test_integer_valued_float_labels_are_accepted():
    assert metrics.top1_accuracy(PROBABILITIES, LABELS.astype(float)) == pytest.approx(0.6)


def test_top_k_agrees_with_sklearn_without_ties_and_keeps_argmax_order_with_ties():
    from sklearn.metrics import top_k_accuracy_score

    generator = np.random.default_rng(3)
    probabilities = generator.random((200, 7))  # continuous scores: no ties
    labels = generator.integers(0, 7, 200)
    for k in (1, 2, 3, 6):
        assert metrics.top_k_accuracy(probabilities, labels, k=k) == pytest.approx(
            top_k_accuracy_score(labels, probabilities, k=k, labels=np.arange(7))
        )
    # a tie between classes 0 and 1: argmax (and so our prediction) is class 0, and top-1
    # must agree with it; sklearn ranks class 1 first here, which is why ranks stay ours
    tied = np.array([[0.4, 0.4, 0.2]])
    assert metrics.top1_accuracy(tied, [0]) == 1.0
    assert metrics.top1_accuracy(tied, [1]) == 0.0
    assert top_k_accuracy_score([1], tied, k=1, labels=[0, 1, 2]) == 1.0


def test_classification_report_hand_worked():
    predictions = metrics.predicted_classes(PROBABILITIES)  # [0, 1, 1, 3, 0], truth [0, 1, 2, 3, 3]
    report = metrics.classification_report(LABELS, predictions, 5, class_names=list("abcde"))
    # a: predicted twice, right once -> precision 1/2, recall 1/1, F1 2/3
    assert report["a"]["precision"] == pytest.approx(0.5)
    assert report["a"]["recall"] == pytest.approx(1.0)
    assert report["a"]["f1-score"] == pytest.approx(2 / 3)
    # c: never predicted -> precision 0 (zero_division=0), recall 0
    assert report["c"]["precision"] == 0 and report["c"]["support"] == 1
    # e: a class without samples still gets its row
    assert report["e"]["support"] == 0
    assert report["accuracy"] == pytest.approx(3 / 5)
    with pytest.raises(ValueError, match="class_names"):
        metrics.classification_report(LABELS, predictions, 4, class_names=["a"])
