"""The numba reader of the fast lane's GOTO numbers gives numpy.fromstring's values bit for
bit, or refuses (and fromstring reads the text)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from postproc.parse import fastlane

numba = pytest.importorskip("numba")
from postproc.parse._numkernel import read_csv  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "corpus"


def kernel_values(text: str, total: int) -> np.ndarray | None:
    out = np.empty(total)
    got = read_csv(np.frombuffer(text.encode("ascii"), dtype=np.uint8), out, fastlane._POW10)
    return out if got == total else None


def check_same(text: str) -> bool:
    """True when the kernel read ``text`` (and then gave fromstring's bits)."""
    expected = np.fromstring(text, dtype=np.float64, sep=",")
    got = kernel_values(text, expected.size)
    if got is None:
        return False
    assert np.array_equal(got.view(np.int64), expected.view(np.int64)), text[:120]
    return True


def test_random_numbers_in_every_spelling():
    rng = np.random.default_rng(5)
    values = np.concatenate([rng.uniform(-5000, 5000, 3000), rng.normal(0, 1e-3, 1000),
                             [0.0, -0.0, 1.0, -1.0, 123456789.0]])
    spellings = []
    for v, style in zip(values, rng.integers(0, 6, values.size), strict=True):
        spellings.append([f"{v:.4f}", f"{v:.7f}", f"{v:.6e}", f"{v:.3E}", f" {v:.2f}\t",
                          f"{v:+.5f}"][style])
    assert check_same(",".join(spellings))


@pytest.mark.parametrize("text", ["1.,.5,-.5,+0,0.000,-0.0", "1e5,1E-5,2.5e+22,3e-22",
                                  "0.0000000000000000000012,5", " 7 , 8 ,9"])
def test_edge_spellings_are_read(text):
    assert check_same(text)


@pytest.mark.parametrize("text", ["1,,2", "1,-,2", "1,.,2", "1e,2", "1.2.3,4",
                                  "1234567890.1234567,1", "1e23,1", "1e-23,1", "1;2"])
def test_what_the_fast_path_cannot_read_is_refused(text):
    total = text.count(",") + 1
    assert kernel_values(text, total) is None


def test_reading_stops_at_the_expected_count():
    assert kernel_values("1,2,3", 2) is None


def corpus_goto_numbers() -> list[str]:
    out = []
    for folder in ("cl", "cl-2"):
        for path in sorted((SHARED / folder).glob("*")):
            if path.name == "SOURCES.md" or not path.is_file():
                continue
            text = path.read_bytes().decode("latin-1")
            rows = re.findall(r"(?m)^GOTO\s*/\s*([-+0-9.,eE \t]+)$", text)
            if rows:
                out.append(",".join(rows))
    return out


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/corpus is not here")
def test_every_corpus_goto_number():
    texts = corpus_goto_numbers()
    assert len(texts) >= 20
    read = sum(check_same(t) for t in texts)
    assert read >= len(texts) // 2  # the rest: refused, read by fromstring


def test_a_large_file_reads_the_same_with_and_without_the_kernel(tmp_path, monkeypatch):
    from postproc.diagnostics import Diagnostics
    from postproc.parse import read_toolpath

    rng = np.random.default_rng(9)
    rows = rng.uniform(-300, 300, (5000, 3))
    axes = rng.normal(size=(5000, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    lines = ["FEDRAT/1000.0"] + [f"GOTO/{p[0]:.4f},{p[1]:.4f},{p[2]:.4f},"
                                 f"{k[0]:.7f},{k[1]:.7f},{k[2]:.7f}"
                                 for p, k in zip(rows, axes, strict=True)]
    path = tmp_path / "big.cls"
    path.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(fastlane, "PARSE_JIT_MIN_CHARS", 0)
    monkeypatch.setattr(fastlane, "PARSE_JIT_MIN_CHARS_LOADED", 0)
    with_kernel = read_toolpath(path, diag=Diagnostics(quiet=True))
    monkeypatch.setattr(fastlane, "_KERNEL", False)
    without = read_toolpath(path, diag=Diagnostics(quiet=True))
    assert np.array_equal(with_kernel.positions, without.positions)
    assert np.array_equal(with_kernel.axes, without.axes)
    assert np.array_equal(with_kernel.positions[:, 0], np.round(rows[:, 0], 4))
