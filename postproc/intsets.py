"""Sets of integers as sorted arrays: ``numpy.unique`` and ``numpy.union1d`` for integer
(and bool) arrays, the same values and dtype, without what numpy 2's ``unique`` does on
its first call for a plain array: import ``numpy.ma`` (20-40 ms of a run's start) to ask
whether the array is masked."""

from __future__ import annotations

import numpy as np


def unique_ints(values) -> np.ndarray:
    """``numpy.unique(values)`` (sorted, each value once, flattened) for an integer or
    bool array; other dtypes go to ``numpy.unique``."""
    a = np.asarray(values).ravel()
    if a.dtype.kind not in "biu":
        return np.unique(a)
    s = np.sort(a)
    if s.size < 2:
        return s
    keep = np.empty(s.size, dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def union_ints(a, b) -> np.ndarray:
    """``numpy.union1d(a, b)`` for integer or bool arrays."""
    return unique_ints(np.concatenate((a, b), axis=None))
