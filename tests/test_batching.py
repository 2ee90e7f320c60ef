"""Padding rows to a fixed batch: the one rule of every fixed-shape model call."""

import numpy as np

from stadnet_keras.batching import bucket_rows, pad_rows


def test_pad_rows_appends_zero_rows_of_the_same_dtype():
    rows = np.arange(6, dtype=np.uint8).reshape(2, 3) + 1
    padded = pad_rows(rows, 4)
    assert padded.dtype == np.uint8 and padded.shape == (4, 3)
    assert padded.tolist() == [[1, 2, 3], [4, 5, 6], [0, 0, 0], [0, 0, 0]]
    images = np.ones((1, 2, 2, 3), np.float32)
    assert pad_rows(images, 3)[1:].sum() == 0.0 and pad_rows(images, 3).shape == (3, 2, 2, 3)
    assert pad_rows(np.zeros((0, 5), np.float32), 2).shape == (2, 5)  # nothing real: all padding


def test_pad_rows_leaves_a_full_batch_alone():
    rows = np.ones((4, 2))
    assert pad_rows(rows, 4) is rows and pad_rows(rows, 3) is rows  # never cut: the caller slices outputs
    assert pad_rows([[1, 2]], 2).tolist() == [[1, 2], [0, 0]]  # lists are arrays too


def test_bucket_rows_is_the_next_power_of_two_from_the_minimum():
    assert [bucket_rows(rows) for rows in (0, 1, 7, 8, 9, 16, 17, 40, 64, 65)] == [8, 8, 8, 8, 16, 16, 32, 64, 64, 128]
    assert [bucket_rows(rows, minimum=1) for rows in (1, 2, 3, 5)] == [1, 2, 4, 8]
