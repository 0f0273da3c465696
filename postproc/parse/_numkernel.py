"""numba kernel reading the comma-separated numbers of a run of GOTO lines (the fast lane's
``numpy.fromstring`` call), for large files only; imported on first use
(``fastlane.read_numbers``).

Each number is read as an exact integer mantissa (at most 15 significant digits) times
an exact power of ten (at most 22): one multiplication or division, hence the correctly
rounded value, the one ``numpy.fromstring`` and ``float()`` give (Clinger's fast path).
A run with any number outside that (more digits, a larger exponent, an empty field, a
lone sign or point) is refused (-1) and read by ``numpy.fromstring`` as before.
"""

from __future__ import annotations

import numba


def _njit(fn):
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
    except RuntimeError:  # no writable cache location
        return numba.njit(cache=False, nogil=True, error_model="numpy")(fn)


@_njit
def read_csv(b, out, pow10):
    """Numbers of the bytes ``b`` (uint8, ``number , number , ...``, blanks and tabs
    around each) into ``out`` (float64, its size the expected count); ``pow10[p]`` is
    10**p for p in 0..22. Returns the count read, or -1 where the fast path does not
    apply (the caller then reads the text with numpy.fromstring)."""
    n = b.size
    i = 0
    count = 0
    while True:
        while i < n and (b[i] == 32 or b[i] == 9):
            i += 1
        negative = False
        if i < n and (b[i] == 43 or b[i] == 45):
            negative = b[i] == 45
            i += 1
        mantissa = 0
        digits = 0  # significant digits in the mantissa
        seen = 0  # digits of the number, leading zeros included
        scale = 0  # power of ten of the mantissa's last digit
        point = False
        while i < n:  # digits, with one point among them
            if b[i] == 46 and not point:
                point = True
                i += 1
                continue
            if not 48 <= b[i] <= 57:
                break
            d = b[i] - 48
            if digits > 0 or d != 0:
                mantissa = mantissa * 10 + d
                digits += 1
            seen += 1
            if point:
                scale -= 1
            i += 1
        if seen == 0 or digits > 15:
            return -1
        if i < n and (b[i] == 101 or b[i] == 69):  # e E
            i += 1
            exp_negative = False
            if i < n and (b[i] == 43 or b[i] == 45):
                exp_negative = b[i] == 45
                i += 1
            exponent = 0
            exp_digits = 0
            while i < n and 48 <= b[i] <= 57:
                if exponent < 10000:
                    exponent = exponent * 10 + (b[i] - 48)
                exp_digits += 1
                i += 1
            if exp_digits == 0:
                return -1
            scale += -exponent if exp_negative else exponent
        if mantissa == 0:
            value = 0.0
        elif 0 <= scale <= 22:
            value = mantissa * pow10[scale]
        elif -22 <= scale < 0:
            value = mantissa / pow10[-scale]
        else:
            return -1
        if count >= out.size:
            return -1
        out[count] = -value if negative else value
        count += 1
        while i < n and (b[i] == 32 or b[i] == 9):
            i += 1
        if i >= n:
            return count
        if b[i] != 44:  # anything but a comma between numbers
            return -1
        i += 1
