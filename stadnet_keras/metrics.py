"""Classification metrics for dynamic gestures, on scikit-learn (no Keras import).

Confusion matrices, per-class recall, mean class accuracy and the per-class report are
computed by :mod:`sklearn.metrics` (``confusion_matrix``, ``balanced_accuracy_score``,
``classification_report``); this module adds input checks with "Received:" errors,
the paper's thresholded score, and one hand-written piece: the rank of the true class
(:func:`true_class_ranks`, behind top-k). ``sklearn.metrics.top_k_accuracy_score``
breaks ties towards the *higher* class index (a reversed stable ``argsort``) while
``np.argmax`` and every predicted class here take the *lower* one, so with tied scores
its top-1 would not equal the accuracy of the predictions we report; it also refuses
``k >= C`` and two-column scores. The tests compare top-k with sklearn on untied scores.

All functions take class scores ``probabilities`` of shape ``(N, C)`` (one row per
video, normally the softmax output ``p_dyn``) and integer ``labels`` of shape ``(N,)``
holding 0-based class indices, or (for the confusion-matrix family) integer
``predictions`` of shape ``(N,)``.

Conventions used everywhere in this module:

- **Ties.** A sample's predicted class is ``np.argmax`` of its row, i.e. the lowest
  class index among equal maxima. Top-k uses the same order: classes are ranked by
  decreasing score, ties broken by increasing class index, and a sample is correct
  when its true class is among the first ``k``. So top-1 always equals the accuracy
  of ``np.argmax`` predictions. When ``k >= C`` every sample is correct.
- **Mean class accuracy** is the mean, over the classes that occur in ``labels``, of
  the per-class recall (correct / support). Classes with no sample are left out (they
  have no recall), whether or not they are predicted.
- **Thresholded exact-match score** (see :func:`thresholded_accuracy`): a sample counts
  as correct when the score of its true class is strictly greater than the threshold
  (0.65 by default) *and* the true class is the argmax.
- **Confusion matrix.** Rows are true classes, columns predicted classes;
  the normalised form divides each row by its sum, so a row is the distribution of
  predictions for that true class and its diagonal entry is the class recall. Rows
  of classes without samples are all zeros.

Reference:
    Mazhar, Ramdani, Cherubini, "A Deep Learning Framework for Recognizing both Static
    and Dynamic Gestures", Sensors 21(6), 2021, Section "Results" (top-1 accuracy,
    normalised confusion matrices).
"""

from __future__ import annotations

import csv
import io
import warnings

import numpy as np
from sklearn import metrics as sklearn_metrics

#: The paper's threshold on the predicted probability for the "exact match" score.
PAPER_THRESHOLD = 0.65


def _describe(array) -> str:
    array = np.asarray(array)
    return f"array of shape {array.shape} and dtype {array.dtype}"


def _check_probabilities(probabilities, name: str = "probabilities") -> np.ndarray:
    array = np.asarray(probabilities)
    if array.ndim != 2 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(
            f"`{name}` must be a 2-D array (num_samples, num_classes) with at least one "
            f"sample and one class. Received: {_describe(array)}"
        )
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise ValueError(f"`{name}` must hold real numbers. Received: {_describe(array)}")
    array = array.astype(np.float64, copy=False)
    if not np.all(np.isfinite(array)):
        bad = int(np.argwhere(~np.isfinite(array))[0, 0])
        raise ValueError(f"`{name}` must be finite; sample {bad} is not. Received: {array[bad]!r}")
    return array


def _check_labels(labels, num_samples: int | None, num_classes: int | None, name: str = "labels") -> np.ndarray:
    array = np.asarray(labels)
    if array.ndim != 1:
        raise ValueError(f"`{name}` must be a 1-D array of class indices. Received: {_describe(array)}")
    if array.size and not np.issubdtype(array.dtype, np.integer):
        if not np.issubdtype(array.dtype, np.floating) or not np.all(np.isfinite(array)) or np.any(array != np.round(array)):
            raise ValueError(f"`{name}` must hold integer class indices. Received: {_describe(array)} {array[:5]!r}")
    array = array.astype(np.int64)
    if num_samples is not None and array.shape[0] != num_samples:
        raise ValueError(
            f"`{name}` must have one entry per sample ({num_samples}). Received: {array.shape[0]} entries"
        )
    if array.size:
        low, high = int(array.min()), int(array.max())
        upper = num_classes if num_classes is not None else high + 1
        if low < 0 or high >= upper:
            raise ValueError(
                f"`{name}` must be 0-based class indices in [0, {upper - 1}]. Received: values in [{low}, {high}]"
            )
    return array


def _check_num_classes(num_classes) -> int:
    if isinstance(num_classes, bool) or not isinstance(num_classes, (int, np.integer)) or num_classes < 1:
        raise ValueError(f"`num_classes` must be a positive integer. Received: num_classes={num_classes!r}")
    return int(num_classes)


def predicted_classes(probabilities) -> np.ndarray:
    """Predicted class per sample: ``argmax`` of each row (lowest index on ties).

    Args:
        probabilities: scores, shape ``(N, C)``.

    Returns:
        ``(N,)`` int64 array.
    """
    return np.argmax(_check_probabilities(probabilities), axis=1).astype(np.int64)


def true_class_ranks(probabilities, labels) -> np.ndarray:
    """0-based rank of the true class in each row (0 = predicted class).

    The rank is the number of classes scored strictly higher than the true class,
    plus the number of classes with an equal score and a lower index (the order of
    ``np.argmax``).

    Args:
        probabilities: scores, shape ``(N, C)``.
        labels: true classes, shape ``(N,)``, 0-based.

    Returns:
        ``(N,)`` int64 array with values in ``[0, C)``.
    """
    probabilities = _check_probabilities(probabilities)
    num_samples, num_classes = probabilities.shape
    labels = _check_labels(labels, num_samples, num_classes)
    true_scores = probabilities[np.arange(num_samples), labels][:, None]
    lower_index = np.arange(num_classes)[None, :] < labels[:, None]
    ahead = (probabilities > true_scores) | ((probabilities == true_scores) & lower_index)
    return ahead.sum(axis=1).astype(np.int64)


def top_k_accuracy(probabilities, labels, k: int = 1) -> float:
    """Fraction of samples whose true class is among the ``k`` best-scored classes.

    Args:
        probabilities: scores, shape ``(N, C)``.
        labels: true classes, shape ``(N,)``, 0-based.
        k: positive integer; ``k >= C`` gives 1.0.

    Returns:
        Accuracy in ``[0, 1]``.

    Example:
        >>> top_k_accuracy([[0.1, 0.7, 0.2], [0.5, 0.2, 0.3]], [2, 0], k=2)
        1.0
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"`k` must be a positive integer. Received: k={k!r}")
    return float(np.mean(true_class_ranks(probabilities, labels) < k))


def top1_accuracy(probabilities, labels) -> float:
    """Top-1 accuracy (the paper's "top-1 accuracy"); see :func:`top_k_accuracy`."""
    return top_k_accuracy(probabilities, labels, k=1)


def top5_accuracy(probabilities, labels) -> float:
    """Top-5 accuracy; see :func:`top_k_accuracy`."""
    return top_k_accuracy(probabilities, labels, k=5)


def per_class_recall(labels, predictions, num_classes: int) -> np.ndarray:
    """Recall of each class (correct / support); NaN for classes without samples.

    Args:
        labels: true classes, shape ``(N,)``.
        predictions: predicted classes, shape ``(N,)``.
        num_classes: number of classes ``C``.

    Returns:
        ``(C,)`` float64 array.
    """
    counts = confusion_counts(labels, predictions, num_classes)
    support = counts.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(support > 0, np.diagonal(counts) / np.maximum(support, 1), np.nan)


def mean_class_accuracy(probabilities, labels) -> float:
    """Mean of the per-class recall over the classes present in ``labels``.

    Args:
        probabilities: scores, shape ``(N, C)``.
        labels: true classes, shape ``(N,)``, 0-based.

    Returns:
        Balanced accuracy in ``[0, 1]``.

    Example:
        >>> # class 0: 1 of 2 right, class 1: 1 of 1 right -> (0.5 + 1) / 2
        >>> mean_class_accuracy([[0.9, 0.1], [0.2, 0.8], [0.3, 0.7]], [0, 0, 1])
        0.75
    """
    probabilities = _check_probabilities(probabilities)
    labels = _check_labels(labels, probabilities.shape[0], probabilities.shape[1])
    with warnings.catch_warnings():  # "y_pred contains classes not in y_true": those are left out, as documented
        warnings.simplefilter("ignore", UserWarning)
        return float(sklearn_metrics.balanced_accuracy_score(labels, np.argmax(probabilities, axis=1)))


def thresholded_accuracy(probabilities, labels, threshold: float = PAPER_THRESHOLD) -> float:
    """The thresholded exact-match score: confident *and* correct predictions.

    A sample counts when both hold:

    1. ``probabilities[i, labels[i]] > threshold`` (strictly), and
    2. ``labels[i]`` is the argmax of row ``i`` (lowest index on ties).

    The paper's source only says "prediction > 0.65"; this is the reading used here.
    For rows that are probability distributions (softmax outputs, summing to 1) and a
    threshold of at least 0.5, condition 1 implies condition 2, so the score is simply
    "probability of the true class above the threshold"; condition 2 matters for
    unnormalised scores or low thresholds. The score is never above top-1 accuracy.

    Args:
        probabilities: class probabilities, shape ``(N, C)``.
        labels: true classes, shape ``(N,)``, 0-based.
        threshold: probability threshold, 0.65 in the paper.

    Returns:
        Fraction of samples in ``[0, 1]``.

    Example:
        >>> thresholded_accuracy([[0.7, 0.3], [0.6, 0.4], [0.2, 0.8]], [0, 0, 0])
        0.3333333333333333
    """
    probabilities = _check_probabilities(probabilities)
    num_samples = probabilities.shape[0]
    labels = _check_labels(labels, num_samples, probabilities.shape[1])
    try:
        threshold = float(threshold)
    except (TypeError, ValueError):
        raise ValueError(f"`threshold` must be a number. Received: threshold={threshold!r}") from None
    if not np.isfinite(threshold):
        raise ValueError(f"`threshold` must be finite. Received: threshold={threshold!r}")
    true_scores = probabilities[np.arange(num_samples), labels]
    hits = (true_scores > threshold) & (np.argmax(probabilities, axis=1) == labels)
    return float(np.mean(hits))


def confusion_counts(labels, predictions, num_classes: int) -> np.ndarray:
    """Confusion matrix of counts: ``counts[t, p]`` = samples of class ``t`` predicted ``p``.

    Args:
        labels: true classes, shape ``(N,)``.
        predictions: predicted classes, shape ``(N,)``.
        num_classes: number of classes ``C``.

    Returns:
        ``(C, C)`` int64 array.
    """
    num_classes = _check_num_classes(num_classes)
    labels = _check_labels(labels, None, num_classes)
    predictions = _check_labels(predictions, labels.shape[0], num_classes, name="predictions")
    if labels.size == 0:
        return np.zeros((num_classes, num_classes), np.int64)
    return sklearn_metrics.confusion_matrix(labels, predictions, labels=np.arange(num_classes)).astype(np.int64)


def normalize_confusion(counts) -> np.ndarray:
    """Divide each row of a confusion matrix by its sum (empty rows stay zero).

    Args:
        counts: ``(C, C)`` non-negative counts, rows = true classes.

    Returns:
        ``(C, C)`` float64 array whose non-empty rows sum to 1.
    """
    counts = np.asarray(counts)
    if counts.ndim != 2 or counts.shape[0] != counts.shape[1] or counts.shape[0] < 1:
        raise ValueError(f"`counts` must be a square (C, C) matrix. Received: {_describe(counts)}")
    counts = counts.astype(np.float64)
    if not np.all(np.isfinite(counts)) or np.any(counts < 0):
        raise ValueError("`counts` must be finite and non-negative. Received: a matrix with negative or non-finite entries")
    row_sums = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, row_sums, out=np.zeros_like(counts), where=row_sums > 0)


def confusion_matrix(labels, predictions, num_classes: int, normalize: bool = True) -> np.ndarray:
    """Confusion matrix, rows = true class, columns = predicted class.

    Args:
        labels: true classes, shape ``(N,)``.
        predictions: predicted classes, shape ``(N,)``.
        num_classes: number of classes ``C``.
        normalize: divide each row by its sum (the paper's "normalized confusion
            matrix"); rows of classes without samples are zeros.

    Returns:
        ``(C, C)`` array: float64 when normalised, int64 counts otherwise.

    Example:
        >>> confusion_matrix([0, 0, 1], [0, 1, 1], num_classes=2)
        array([[0.5, 0.5],
               [0. , 1. ]])
    """
    counts = confusion_counts(labels, predictions, num_classes)
    return normalize_confusion(counts) if normalize else counts


def per_class_table(labels, predictions, num_classes: int, class_names=None) -> list[dict]:
    """One row per class: support, accuracy (recall) and most confused class.

    Args:
        labels: true classes, shape ``(N,)``.
        predictions: predicted classes, shape ``(N,)``.
        num_classes: number of classes ``C``.
        class_names: optional sequence of ``C`` names (default: the index as text).

    Returns:
        List of ``C`` dicts with keys ``class`` (index), ``name``, ``support``,
        ``correct``, ``accuracy`` (NaN without samples), ``most_confused`` (the class
        that samples of this class are most often wrongly predicted as, lowest index on
        ties; -1 when there are no errors), ``most_confused_name`` (``""`` when -1),
        ``most_confused_count`` and ``most_confused_fraction`` (of the support).
    """
    counts = confusion_counts(labels, predictions, num_classes)
    num_classes = counts.shape[0]
    if class_names is None:
        class_names = [str(index) for index in range(num_classes)]
    class_names = [str(name) for name in class_names]
    if len(class_names) != num_classes:
        raise ValueError(f"`class_names` must have {num_classes} entries. Received: {len(class_names)} names")
    support = counts.sum(axis=1)
    correct = np.diagonal(counts).copy()
    errors = counts.copy()
    np.fill_diagonal(errors, 0)
    confused = np.argmax(errors, axis=1)
    confused_count = errors[np.arange(num_classes), confused]
    confused = np.where(confused_count > 0, confused, -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        accuracy = np.where(support > 0, correct / np.maximum(support, 1), np.nan)
        fraction = np.where(support > 0, confused_count / np.maximum(support, 1), np.nan)
    return [
        {
            "class": index,
            "name": class_names[index],
            "support": int(support[index]),
            "correct": int(correct[index]),
            "accuracy": float(accuracy[index]),
            "most_confused": int(confused[index]),
            "most_confused_name": class_names[confused[index]] if confused[index] >= 0 else "",
            "most_confused_count": int(confused_count[index]),
            "most_confused_fraction": float(fraction[index]),
        }
        for index in range(num_classes)
    ]


def classification_report(labels, predictions, num_classes: int, class_names=None) -> dict:
    """Precision, recall, F1 and support per class, and their averages (scikit-learn's report).

    Args:
        labels: true classes, shape ``(N,)``.
        predictions: predicted classes, shape ``(N,)``.
        num_classes: number of classes ``C``; every class gets a row, absent ones with
            support 0 and scores 0.
        class_names: optional ``C`` names used as the row keys (default: the index).

    Returns:
        ``sklearn.metrics.classification_report(..., output_dict=True)``: one entry per
        class name with ``precision``, ``recall``, ``f1-score``, ``support``, then
        ``accuracy``, ``macro avg`` and ``weighted avg``.
    """
    num_classes = _check_num_classes(num_classes)
    labels = _check_labels(labels, None, num_classes)
    predictions = _check_labels(predictions, labels.shape[0], num_classes, name="predictions")
    names = [str(index) for index in range(num_classes)] if class_names is None else [str(name) for name in class_names]
    if len(names) != num_classes:
        raise ValueError(f"`class_names` must have {num_classes} entries. Received: {len(names)} names")
    return sklearn_metrics.classification_report(
        labels, predictions, labels=np.arange(num_classes), target_names=names, output_dict=True, zero_division=0
    )


def classification_metrics(probabilities, labels, threshold: float = PAPER_THRESHOLD) -> dict:
    """All scalar metrics of one evaluation, as a JSON-ready dict.

    Args:
        probabilities: class probabilities, shape ``(N, C)``.
        labels: true classes, shape ``(N,)``, 0-based.
        threshold: threshold of :func:`thresholded_accuracy`.

    Returns:
        Dict with ``num_samples``, ``num_classes``, ``num_classes_present``,
        ``top1_accuracy``, ``top5_accuracy``, ``mean_class_accuracy``,
        ``thresholded_accuracy`` and ``threshold`` (fractions, not percentages).
    """
    probabilities = _check_probabilities(probabilities)
    labels = _check_labels(labels, probabilities.shape[0], probabilities.shape[1])
    ranks = true_class_ranks(probabilities, labels)
    return {
        "num_samples": int(labels.shape[0]),
        "num_classes": int(probabilities.shape[1]),
        "num_classes_present": int(np.unique(labels).size),
        "top1_accuracy": float(np.mean(ranks < 1)),
        "top5_accuracy": float(np.mean(ranks < 5)),
        "mean_class_accuracy": mean_class_accuracy(probabilities, labels),
        "thresholded_accuracy": thresholded_accuracy(probabilities, labels, threshold),
        "threshold": float(threshold),
    }


def confusion_csv(matrix, class_names, digits: int | None = None) -> str:
    """A confusion matrix as CSV text: header ``true\\predicted,<names>``, one row per true class.

    Args:
        matrix: ``(C, C)`` counts or fractions.
        class_names: ``C`` names.
        digits: decimals for fractions; None writes integer counts.
    """
    names = [str(name) for name in class_names]
    matrix = np.asarray(matrix)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["true\\predicted"] + names)
    for row in range(matrix.shape[0]):
        values = matrix[row]
        writer.writerow([names[row]] + [f"{value:.{digits}f}" if digits is not None else str(int(value)) for value in values])
    return buffer.getvalue()
