"""Vectorized fixed-point formatting: whole columns of numbers to G-code words at once.

A program's motion blocks are built as a byte matrix: every byte position of every word
is one (N,) uint8 array over all N blocks, NUL where a block does not have that byte (a
word left out by modal suppression, a leading digit a shorter number does not need); the
text is the matrix, transposed in cache-sized blocks, with the NUL bytes deleted
(``bytes.translate``). Numbers are formatted from int64 fixed-point values (the value
times ``10**decimals``) through 3-digit lookup tables, so a column of N values costs a
handful of numpy calls and no Python loop.

Rounding rule (the only one in the project's G-code): **round half away from zero of the
float64 product ``value * 10**decimals``**. The product is rounded to float64 first, so
``0.0045`` with 3 decimals gives ``0.005`` (``4.5`` exactly), where Python's ``'%.3f'``
(correctly rounded from the binary value 0.00449999...) gives ``0.004``. Zero is always
written without a sign (never ``-0.000``); a forced sign writes ``+0.000``.
"""

from __future__ import annotations

import math

import numpy as np

# (1000, 3) ASCII digits of 0..999, zero padded
_LUT3 = (np.arange(1000)[:, None] // np.array([100, 10, 1]) % 10 + 48).astype(np.uint8)
_MAX_FIXED = 10**15  # |value * 10**decimals| limit: exact in float64 and int64


def fixed_point(values: np.ndarray, decimals: int) -> np.ndarray:
    """int64 fixed-point values ``round_half_away(values * 10**decimals)``, shape of
    ``values``. NaN or out-of-range values raise ValueError (a programming error)."""
    scaled = np.asarray(values, dtype=np.float64) * (10.0**decimals)
    if scaled.size and not np.all(np.abs(scaled) < _MAX_FIXED):
        raise ValueError("value not finite or too large to format")
    rounded = np.rint(scaled)  # half to even; the exact ties are moved away from zero
    tie = np.abs(scaled - rounded) == 0.5
    if tie.any():
        rounded[tie] = scaled[tie] + np.copysign(0.5, scaled[tie])
    return rounded.astype(np.int64)


def fixed_point_scalar(value: float, decimals: int) -> int:
    """:func:`fixed_point` of one number in Python floats (the same IEEE operations: a
    product, round half to even, ties moved away from zero), without numpy's per-call
    cost; ``tests/test_numfmt.py`` compares the two."""
    scaled = float(value) * (10.0**decimals)
    if not abs(scaled) < _MAX_FIXED:
        raise ValueError("value not finite or too large to format")
    rounded = float(round(scaled))
    if abs(scaled - rounded) == 0.5:
        rounded = scaled + math.copysign(0.5, scaled)
    return int(rounded)


def format_fixed(value: float, decimals: int, *, sign: bool = False,
                 strip_zeros: bool = False, point: bool = False) -> str:
    """One number with the same rule as the vectorized formatter (for the few words
    written outside the motion table: cycle parameters, dwell times, work planes)."""
    v = fixed_point_scalar(value, decimals)
    digits = f"{abs(v):0{decimals + 1}d}"
    whole, frac = digits[: len(digits) - decimals], digits[len(digits) - decimals :]
    if strip_zeros:
        frac = frac.rstrip("0")
    text = whole + ("." + frac if frac else ("." if point else ""))
    if v < 0:
        return "-" + text
    return ("+" if sign else "") + text


def _digit_rows(magnitude: np.ndarray, width: int) -> list[np.ndarray]:
    """Decimal digits of non-negative int64 ``magnitude`` (N,) as ASCII, most significant
    first, zero padded: ``width`` arrays of shape (N,) uint8."""
    groups = -(-width // 3)
    rows: list[np.ndarray] = []
    rest = magnitude
    for _ in range(groups):
        rest, low = np.divmod(rest, 1000)
        rows[:0] = [np.take(_LUT3[:, j], low) for j in range(3)]
    return rows[groups * 3 - width :]


def _lead_table(last: bool) -> np.ndarray:
    """(1000, 3) digits of 0..999 with the leading zeros as NUL; ``last``: the group
    holding the units digit, where 0 is written as ``0``."""
    table = _LUT3.copy()
    table[:100, 0] = 0  # 0..99: no hundreds digit
    table[:10, 1] = 0  # 0..9: no tens digit
    if not last:
        table[0, 2] = 0  # 0 in a leading group: nothing
    return table


_LEAD_LAST = _lead_table(True)
_LEAD_NUL = _lead_table(False)


def _integer_rows(whole: np.ndarray, width: int) -> list[np.ndarray]:
    """Digits of non-negative int64 ``whole`` (N,) without leading zeros (NUL there; 0 is
    ``0``), most significant first, as (N,) uint8 arrays: 3 per group of 3 digits."""
    groups = max(1, -(-width // 3))
    values = []
    rest = whole
    for _ in range(groups):
        rest, low = np.divmod(rest, 1000)
        values.insert(0, low)
    rows: list[np.ndarray] = []
    higher_zero = None
    for g, value in enumerate(values):
        lead = _LEAD_LAST if g == groups - 1 else _LEAD_NUL
        for j in range(3):
            row = np.take(lead[:, j], value)
            if higher_zero is not None:
                row = np.where(higher_zero, row, np.take(_LUT3[:, j], value))
            rows.append(row)
        zero = value == 0
        higher_zero = zero if higher_zero is None else higher_zero & zero
    return rows


class BlockMatrix:
    """N text lines assembled word by word; ``render()`` gives the text.

    The lines are built column-major: every byte position of every word is one (N,)
    uint8 array over all lines, NUL where the line does not have that byte (a word left
    out by modal suppression, the leading digits a shorter number does not need). The
    program text is the transposed matrix with the NUL bytes deleted
    (``bytes.translate``), so variable-width words cost no per-line Python work. G-code
    text never contains NUL. Every ``present`` argument is an (N,) bool mask (None:
    every line).
    """

    def __init__(self, n: int):
        self.n = n
        self._rows: list[np.ndarray | int] = []  # (N,) uint8 arrays, or a constant byte

    def _bytes(self, byte: int, present: np.ndarray | None) -> np.ndarray | int:
        if present is None:
            return byte
        return np.asarray(present, dtype=bool).view(np.uint8) * np.uint8(byte)

    def text(self, text: str, present: np.ndarray | None = None) -> None:
        """A constant word (e.g. ``" G1"``) on the lines where ``present``."""
        if present is not None:
            present = np.ascontiguousarray(present, dtype=bool)
        self._rows.extend(self._bytes(b, present) for b in text.encode("ascii"))

    def choice(self, options: list[str], index: np.ndarray,
               present: np.ndarray | None = None) -> None:
        """One of several constant words per line: ``options[index[i]]``."""
        width = max(1, max(len(o) for o in options))
        table = np.zeros((width, len(options)), dtype=np.uint8)
        for i, option in enumerate(options):
            table[: len(option), i] = np.frombuffer(option.encode("ascii"), dtype=np.uint8)
        index = np.asarray(index, dtype=np.intp)
        p8 = None if present is None else np.asarray(present, dtype=bool).view(np.uint8)
        for j in range(width):
            row = np.take(table[j], index)
            self._rows.append(row if p8 is None else row * p8)

    def number(self, fixed: np.ndarray, decimals: int, *, sign: bool = False,
               strip_zeros: bool = False, point: bool = False,
               present: np.ndarray | None = None) -> None:
        """A column of fixed-point numbers (int64, value * 10**decimals).

        sign: write ``+`` for values >= 0; strip_zeros: drop trailing fraction zeros;
        point: always write the decimal point (Fanuc ``X10.``)."""
        fixed = np.asarray(fixed, dtype=np.int64)
        magnitude = np.abs(fixed)
        top = int(magnitude.max()) if self.n else 0
        width = max(len(str(top)), decimals + 1)
        int_width = width - decimals
        p8 = None if present is None else np.asarray(present, dtype=bool).view(np.uint8)
        negative = fixed < 0
        if sign:
            sign_row = np.where(negative, np.uint8(ord("-")), np.uint8(ord("+")))
        else:
            sign_row = negative.view(np.uint8) * np.uint8(ord("-"))
        rows = [sign_row]
        if decimals:
            whole, part = np.divmod(magnitude, 10**decimals)
        else:
            whole, part = magnitude, None
        rows.extend(_integer_rows(whole, int_width))
        digits = _digit_rows(part, decimals) if decimals else []
        if decimals > 0 or point:
            fraction = digits
            if strip_zeros and decimals:
                trailing = np.ones(self.n, dtype=bool)
                kept = []
                for row in reversed(fraction):
                    trailing &= row == ord("0")
                    kept.append(row * (~trailing).view(np.uint8))
                fraction = kept[::-1]
                # after the loop ``trailing`` marks lines whose whole fraction is zero
                dot = np.uint8(46) if point else (~trailing).view(np.uint8) * np.uint8(46)
                rows.append(dot)
            else:
                rows.append(np.uint8(ord(".")))
            rows.extend(fraction)
        for row in rows:
            if p8 is None:
                self._rows.append(row)
            else:
                self._rows.append(row * p8)

    def render_chunks(self, lines: np.ndarray | None = None, block: int = 32768):
        """Yield the text (bytes) of the lines where ``lines`` (all when None), each line
        ending in ``\\n``, ``block`` lines at a time (cache-sized work, reused buffers)."""
        rows = [*self._rows, 10]
        keep = None if lines is None else np.asarray(lines, dtype=bool).view(np.uint8)
        width = len(rows)
        columns = np.empty((width, block), dtype=np.uint8)
        matrix = np.empty((block, width), dtype=np.uint8)
        for start in range(0, self.n, block):
            stop = min(self.n, start + block)
            size = stop - start
            for j, row in enumerate(rows):
                if isinstance(row, int | np.integer):
                    columns[j, :size] = row
                else:
                    columns[j, :size] = row[start:stop]
            if keep is not None:
                columns[:, :size] *= keep[start:stop]
            matrix[:size] = columns[:, :size].T
            yield matrix[:size].tobytes().translate(None, b"\0")

    def render(self, lines: np.ndarray | None = None) -> tuple[bytes, np.ndarray]:
        """The text of the lines where ``lines`` (all when None), each ending in ``\\n``,
        and the end offset of every kept line in the text, shape (M,), M = kept lines."""
        text = b"".join(self.render_chunks(lines))
        ends = np.flatnonzero(np.frombuffer(text, dtype=np.uint8) == 10) + 1
        return text, ends
