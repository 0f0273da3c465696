"""``intsets``: numpy's unique / union1d for integers, without importing numpy.ma."""

from __future__ import annotations

import numpy as np

from postproc.intsets import union_ints, unique_ints


def test_the_same_as_numpy():
    rng = np.random.default_rng(3)
    for dtype in (np.int64, np.int32, np.uint8, bool):
        for size in (0, 1, 2, 7, 1000):
            a = rng.integers(0, 50, size).astype(dtype)
            b = rng.integers(0, 50, size // 2 + 1).astype(dtype)
            got, want = unique_ints(a), np.unique(a)
            assert got.dtype == want.dtype and np.array_equal(got, want)
            got, want = union_ints(a, b), np.union1d(a, b)
            assert got.dtype == want.dtype and np.array_equal(got, want)
    assert np.array_equal(unique_ints(np.array([[3, 1], [1, 2]])), [1, 2, 3])  # flattened
    floats = np.array([2.0, np.nan, 1.0, np.nan])
    assert np.array_equal(unique_ints(floats), np.unique(floats), equal_nan=True)
