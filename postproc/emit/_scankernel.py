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


@_njit
def find_marks(b, keys, key_start, key_len, key_set, first_byte, pos_out, set_out, nan_inf):
    """One pass over the program bytes ``b`` for what the check looks up besides words:

    - every occurrence of each key (``keys[key_start[k]:key_start[k] + key_len[k]]``, of
      the set ``key_set[k]``), found as ``bytes.find`` finds them one after another (a
      key's next occurrence starts after its last), written in order into ``pos_out`` and
      ``set_out`` while they have room (``first_byte`` (256,) bool: a key starts with the
      byte); returns the number found (more than the room: call again with more);
    - ``nan_inf[0]`` / ``[1]``: the first ``nan`` / ``inf`` (any case) with no ASCII
      letter just before or after it, else -1."""
    n = b.size
    nk = key_start.size
    nxt = np.zeros(nk, np.int64)
    count = 0
    cap = pos_out.size
    nan_inf[0] = -1
    nan_inf[1] = -1
    for i in range(n):
        c = b[i]
        if first_byte[c]:
            for k in range(nk):
                m = key_len[k]
                if i < nxt[k] or i + m > n:
                    continue
                at = key_start[k]
                j = 0
                while j < m and b[i + j] == keys[at + j]:
                    j += 1
                if j == m:
                    if count < cap:
                        pos_out[count] = i
                        set_out[count] = key_set[k]
                    count += 1
                    nxt[k] = i + m
        low = c | 32 if 65 <= c <= 90 else c
        if (low == 110 or low == 105) and i + 3 <= n:  # n(an) / i(nf)
            slot = 0 if low == 110 else 1
            if nan_inf[slot] < 0:
                c1 = b[i + 1] | 32 if 65 <= b[i + 1] <= 90 else b[i + 1]
                c2 = b[i + 2] | 32 if 65 <= b[i + 2] <= 90 else b[i + 2]
                if (slot == 0 and c1 == 97 and c2 == 110) or (slot == 1 and c1 == 110
                                                                and c2 == 102):
                    ok = True
                    if i > 0:
                        p = b[i - 1] | 32
                        ok = not (97 <= p <= 122)
                    if ok and i + 3 < n:
                        q = b[i + 3] | 32
                        ok = not (97 <= q <= 122)
                    if ok:
                        nan_inf[slot] = i
    return count
