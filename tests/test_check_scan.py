"""The program check's word scan: the numba kernel (large programs) and the numpy path
give the same words and bits, and both read numbers as Python's float() does."""

from __future__ import annotations

import random
import re
from pathlib import Path

import numpy as np
import pytest

from postproc.emit import check
from postproc.machine import load_machine

GOLDEN = sorted(Path(__file__).parent.glob("golden/*/expected.*"))
ALPHABET = "XYZABCFSTHDNG0123456789.-+ \n(;)=nanifNAN\x01\x07%O"


def corrupted(text: str, rng: random.Random, edits: int = 6) -> str:
    chars = list(text)
    for _ in range(edits):
        chars[rng.randrange(len(chars))] = rng.choice(ALPHABET)
    return "".join(chars)


def bodies() -> list[bytes]:
    rng = random.Random(7)
    out = []
    for path in GOLDEN:
        text = path.read_text()
        out.append(text.encode())
        out += [corrupted(text, rng).encode() for _ in range(8)]
    out += [b"", b"X", b"X-", b"X\x01\x01", b"X+.", b"X1.2.3 Y-.5 Z12345678901234567 F.",
            b"A\x01\x01-1.5\nB1", b"G1X1Y2", b"x1 _X2 .X3 9X4 X5"]
    return out


def test_the_golden_programs_are_there():
    assert len(GOLDEN) >= 30


def test_kernel_and_numpy_paths_give_the_same_words():
    pytest.importorskip("numba")
    from postproc.emit._scankernel import scan

    check._SCAN_KERNEL = scan
    for body in bodies():
        numpy_path = check._scan_chunks(body)
        kernel_path = check._scan_with_kernel(body, threads=1 + len(body) % 3)
        if numpy_path is None:
            assert kernel_path is None, body[:60]
            continue
        assert kernel_path is not None, body[:60]
        for name, a, b in zip(("starts", "letters", "values", "rows", "lengths"),
                              numpy_path, kernel_path, strict=True):
            assert a.dtype.kind == b.dtype.kind, name
            assert np.array_equal(a, b, equal_nan=name == "values"), (name, body[:80])


def test_numbers_are_read_as_float_reads_them():
    rng = np.random.default_rng(3)
    values = np.concatenate([rng.uniform(-2000, 2000, 2000),
                             [0.0, -0.0, 1e-6, 99999999.999, 1234567.345]])
    words = [f"X{v:.{int(d)}f}" for v, d in zip(values, rng.integers(0, 7, values.size),
                                                strict=True)]
    body = " ".join(words).encode()
    expected = np.array([float(w[1:]) for w in words])
    for path in ("numpy", "kernel"):
        if path == "kernel":
            pytest.importorskip("numba")
            from postproc.emit._scankernel import scan

            check._SCAN_KERNEL = scan
            got = check._scan_with_kernel(body)
        else:
            got = check._scan_chunks(body)
        assert np.array_equal(got[2], expected), path  # bit for bit, up to 15 digits


def test_a_large_program_is_scanned_by_the_kernel_with_the_same_verdict(monkeypatch):
    """scan_program above SCAN_JIT_MIN_BYTES (here lowered to 0) reports what the numpy
    path reports, violations and axis ranges."""
    pytest.importorskip("numba")
    rng = random.Random(11)
    for path in GOLDEN[::4]:
        machine = load_machine(path.parent / "machine.toml")
        text = corrupted(path.read_text(), rng, edits=3)
        monkeypatch.setattr(check, "SCAN_JIT_MIN_BYTES", 1 << 40)
        numpy_found, numpy_ranges = check.scan_program(text, machine)
        monkeypatch.setattr(check, "SCAN_JIT_MIN_BYTES", 0)
        kernel_found, kernel_ranges = check.scan_program(text, machine)
        assert kernel_found == numpy_found, path
        assert kernel_ranges == numpy_ranges, path


def test_plane_and_skip_lines_are_found_by_their_literals():
    """The literal keys stand for every line the skip patterns can match."""
    for pattern, keys in ((check._HH_SKIP, check._HH_KEYS), (check._ISO_SKIP, check._ISO_KEYS)):
        for path in GOLDEN:
            body = path.read_bytes()
            matched = {body.count(b"\n", 0, m.start() + len(re.match(rb"\s*", body[m.start():])
                                                                .group(0)))
                       for m in pattern.finditer(body)}
            newlines = np.flatnonzero(np.frombuffer(body, dtype=np.uint8) == 10)
            candidates = {int(np.searchsorted(newlines, first))
                          for first, _ in check._lines_with(bytearray(body), newlines,
                                                            check._find_all(body, keys))}
            assert matched <= candidates, path


def test_one_line_programs_are_scanned():
    """A program of one line (no line end) holding a skip key or a plane key."""
    machine = load_machine("generic-3axis")
    for text in ("%", "G1 X1 CYCLE81(1)", "G68.2 X0 Y0 Z0 I0 J0 K0", "N10 G1 X1e9"):
        found, _ = check.scan_program(text, machine)
        old_style = check.scan_program(text + "\n", machine)[0]
        assert [(v.line, v.message) for v in found] == [(v.line, v.message) for v in old_style]
    found, _ = check.scan_program("G1 X99999", machine)
    assert found and "X99999" in found[0].message


def test_kernel_and_find_give_the_same_marks(monkeypatch):
    """``program_marks``: the keys' offsets and the first nan / inf, found in one compiled
    pass (large programs) as ``bytes.find`` finds them, over the golden programs (and
    corrupted copies, with nan, inf and key letters strewn in) and odd texts."""
    pytest.importorskip("numba")
    odd = [b"nan", b"NaN inf", b"Xnan Yinf", b"xnan1 naninf", b"(nan)", b"X1NAN\nY-INF",
           b"infinity nan", b"CYCLE800(CYCLE800(1,\"\",0,57,0,0,0,0,0,", b"OO%O%%",
           b"PLANE SPATIALPLANE RESET", b"G68.2G68.2G69", b"CC CC CC  CC", b"\xc3nan\xc3"]
    sets = (check._PLANE_OPEN_KEYS, check._PLANE_CLOSE_KEYS, check._HH_KEYS, check._ISO_KEYS)
    for body in bodies() + odd:
        monkeypatch.setattr(check, "SCAN_JIT_MIN_BYTES", 1 << 40)
        by_find = check.program_marks(body, sets)
        monkeypatch.setattr(check, "SCAN_JIT_MIN_BYTES", 0)
        assert check.program_marks(body, sets) == by_find, body[:80]
    monkeypatch.setattr(check, "SCAN_JIT_MIN_BYTES", 0)
    hits, first = check.program_marks(b"Xnan X nan Y-INF (a letter before: not a value)",
                                      sets)
    assert first == [7, 13] and hits == [[], [], [], []]


def test_the_first_control_character_is_reported():
    """Of several control characters, the first in the program (line and column)."""
    machine = load_machine("generic-3axis")
    found, _ = check.scan_program("G1 X1\nG1 X2\x1b\nG1 \x07X3 \x1b\x7f\n", machine)
    assert [(v.line, v.col, v.message) for v in found] == [
        (2, 6, "control character '\\x1b' in the block")]
    found, _ = check.scan_program("G1 X1\nG1 X2\tY3\n", machine)
    assert found == []  # TAB and the line ends are allowed


def test_comments_are_blanked_as_the_regex_blanks_them(monkeypatch):
    """``blank_comments`` by find (few comments) and by regex (many) give the same bytes."""
    odd = [b"(a)(b) ;c(d)\n(e;f)\n((g)\n(h\n)i;", b"(", b";", b"x(y", b";;\n;", b"()",
           b"(a\n(b)", b"N10 (TOOL 1) G1 X1 ; note (x)\n"]
    for body in bodies() + odd:
        monkeypatch.setattr(check, "FEW_COMMENTS", 1 << 40)
        by_find = check.blank_comments(body)
        monkeypatch.setattr(check, "FEW_COMMENTS", -1)
        by_regex = check.blank_comments(body)
        assert by_find == by_regex and len(by_find) == len(body), body[:80]


def test_the_ahead_of_time_compile_covers_the_marks_kernel(monkeypatch):
    """``python -m postproc.compensate.jitnewton`` (``jit.compile_text_kernels``) compiles
    the lookup kernel for the types the check calls it with: a first large run loads it
    from the cache rather than compiling it (1.3 s here)."""
    pytest.importorskip("numba")
    from postproc.emit._scankernel import find_marks
    from postproc.jit import compile_text_kernels

    compile_text_kernels()
    before = list(find_marks.signatures)
    monkeypatch.setattr(check, "SCAN_JIT_MIN_BYTES", 0)
    check.program_marks(b"N10 G1 X1 CC X1\n", (check._HH_KEYS, check._PLANE_OPEN_KEYS))
    assert list(find_marks.signatures) == before and len(before) == 1


def test_a_piece_of_a_program_is_checked_in_the_state_the_pieces_before_left():
    """``ScanState``: the feed mode (G93 / G94) carries from one piece of a program into
    the next, as it does within one text (and a tilted plane in a piece does not
    disturb it)."""
    machine = load_machine("generic-3axis")
    top = machine.controller.max_feed
    first = f"G68.2 X0 Y0 Z0 I0 J0 K0\nG69\nG93 G1 X1 F{top * 5:g}\n"
    second = f"G1 X2 F{top * 5:g}\nG94\nG1 X3 F{top * 5:g}\n"
    whole, _ = check.scan_program(first + second, machine)
    assert [v.line for v in whole] == [6]  # the G94 move only
    state = check.ScanState()
    assert check.scan_program(first, machine, state)[0] == [] and state.inverse
    found, _ = check.scan_program(second, machine, state)
    assert [v.line for v in found] == [3] and not state.inverse
    alone, _ = check.scan_program(second, machine)  # without the state: read as mm/min
    assert [v.line for v in alone] == [1, 3]
