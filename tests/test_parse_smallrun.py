"""The fast lane's small-run number path (``float()`` per field, for runs of up to
``fastlane.SMALL_RUN`` lines) gives what its numpy path gives, bit for bit, and declines
the same texts."""

from __future__ import annotations

import random
import warnings

import numpy as np
import pytest

from postproc.parse import fastlane


def _field(rnd: random.Random) -> str:
    x = rnd.uniform(-1e4, 1e4)
    odd = [f"{x:e}", f"{x:.3E}", f"{int(x)}", f"{int(x)}.", f".{abs(int(x))}",
           f"+{abs(x):.2f}", f"{x:.17g}", "0", "-0", "-1", "-1.0", "1e308", "1e309", "",
           " ", "1.2.3", "1e", "--1", "+", ".", "-.", "1 2", f" {x:.3f}", f"{x:.3f} ",
           "\t5", "5\t", "1e+05", "1E-5", "0000.5", "5e-400"]
    return rnd.choice(odd) if rnd.random() < 0.4 else f"{x:.4f}"


@pytest.mark.parametrize("allowed", [(3, 6), (6, 7, 11)])
def test_small_runs_read_as_numpy_reads_them(monkeypatch, allowed):
    rnd = random.Random(allowed[0])
    agreed = 0
    for _ in range(3000):
        n = rnd.randint(1, 6)
        body = "\n".join(",".join(_field(rnd) for _ in range(rnd.choice([3, 4, 6, 7, 11])))
                         for _ in range(n))
        if body.translate(fastlane._NUMERIC_LINES):
            continue  # the callers refuse other characters first
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy's on text it cannot read
            monkeypatch.setattr(fastlane, "SMALL_RUN", 0)
            want = fastlane._number_rows(body, n, allowed)
        monkeypatch.setattr(fastlane, "SMALL_RUN", 24)
        got = fastlane._number_rows(body, n, allowed)
        assert (got is None) == (want is None), body
        if got is not None:
            agreed += 1
            assert got[0].shape == want[0].shape and got[1].dtype == want[1].dtype
            assert np.array_equal(got[0].view(np.int64), want[0].view(np.int64)), body
            assert np.array_equal(got[1], want[1]), body
    assert agreed > 100
