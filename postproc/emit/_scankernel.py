"""numba kernel of the program check's word scan (``check._scan_chunks``), for large
programs only; imported on first use (see ``check.scan_words``).

One pass over the program's bytes does what the numpy path does in whole-text passes:
find each address word (an upper-case letter not preceded by a letter, digit, ``_`` or
``.``, then after any 0x01 filler an optional sign and a run of digits and points), read
its number as one exact integer divided by a power of ten (the same arithmetic as
``check._read_numbers``, so both paths give the same bits), and count the line.
"""

from __future__ import annotations

import numba
import numpy as np

from postproc.emit.check import WIDTH  # longer numbers are read as inf


def _njit(fn):
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
    except RuntimeError:  # no writable cache location
        return numba.njit(cache=False, nogil=True, error_model="numpy")(fn)


@_njit
def scan(b, pow10, classes, starts, letters, values, rows, lengths, base, offset, row0):
    """Words of the bytes ``b`` (uint8 (n,)) written into ``starts``, ``letters``,
    ``values``, ``rows``, ``lengths`` from index ``base`` on (room for n // 2 + 1 words:
    a word takes two bytes at least); returns their count. ``offset`` and ``row0`` are
    added to the starts and rows (``b`` a piece of a longer text). ``pow10[p + WIDTH]``
    is 10**p; ``classes`` (256,) the byte classes of check.py (1 digit, 2 point, 4 upper
    case, 8 part of a name)."""
    n = b.size
    count = base
    row = 0
    prev_name = False
    i = 0
    while i < n:
        c = b[i]
        if c == 10:
            row += 1
        k = classes[c]
        if (k & 4) != 0 and not prev_name and i + 1 < n:
            first = i + 1
            while first < n and b[first] == 1:
                first += 1
            if first < n:
                sign = 1 if (b[first] == 43 or b[first] == 45) else 0
                start = first + sign
                if start > n - 1:
                    start = n - 1
                if (classes[b[start]] & 3) != 0:
                    end = start
                    mantissa = 0
                    digits = 0
                    after = 0
                    point = False
                    while end < n and (classes[b[end]] & 3) != 0:
                        if end - start < WIDTH:
                            d = b[end]
                            if d == 46:
                                point = True
                            else:
                                mantissa = mantissa * 10 + (d - 48)
                                digits += 1
                                if point:
                                    after += 1
                        end += 1
                    length = end - start
                    if length > WIDTH:
                        value = np.inf
                    elif digits == 0:
                        value = np.nan
                    else:
                        value = mantissa / pow10[after + WIDTH]
                    if sign == 1 and b[first] == 45:
                        value = -value
                    starts[count] = i + offset
                    letters[count] = c
                    values[count] = value
                    rows[count] = row + row0
                    lengths[count] = length + sign
                    count += 1
                    i = end  # the number's bytes start no word; its last is a name byte
                    prev_name = True
                    continue
        prev_name = (k & 8) != 0
        i += 1
    return count - base
