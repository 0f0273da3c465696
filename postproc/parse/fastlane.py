"""Fast lane for the plain lines that make up almost every CL file.

The grammar (``grammars/apt.lark``) defines the language; this module only recognises a
strict subset of it (GOTO with 3 or 6 plain numbers, RAPID, FEDRAT with a value and an
optional unit, ``$$`` comment lines, plain REMARK, MOVARC and CIRCLE lines) and gives
exactly the values the grammar's transformer gives (``tests/test_parse_fastlane.py``
checks this on corpus and generated lines). Anything else returns None and goes through lark.

Runs of GOTO lines are converted in bulk: the numeric text of the whole run is validated
with one ``str.translate`` and converted with one ``numpy.fromstring`` call, so the per-line
Python work is a ``startswith`` and a list append.
"""

from __future__ import annotations

import math
import re
import sys

import numpy as np

from postproc.parse import statements as st
from postproc.parse.grammar import (
    FEED_UNITS,
    NUMBER_RE,
    StatementCache,
    StatementError,
    _plain_statement,
)
from postproc.parse.modal import HAZARDOUS, INERT, KNOWN_PASSTHROUGH, TURNING

#: inert major words (``modal.INERT`` without the ones with their own records) that may
#: sit inside a run of GOTO lines
INERT_MAJORS = frozenset(INERT - {"END", "FINI", "END-OF-PATH", "OPFEATSTART", "OPFEATEND"})
#: known pass-through words (``CUTCOM/LEFT``: an event and a warning, no effect on the
#: motion) that may sit inside a run; the turning and hazardous ones are left out
PASSTHROUGH_MAJORS = frozenset(KNOWN_PASSTHROUGH - set(TURNING) - set(HAZARDOUS))
#: every major word :func:`_inert` may take (``COOLNT``: a ``Coolnt`` record)
RUN_MAJORS = INERT_MAJORS | PASSTHROUGH_MAJORS | {"COOLNT"}
_EVENT_MAJORS = INERT_MAJORS | PASSTHROUGH_MAJORS
_GOTO_PREFIX = re.compile(r"^GOTO[ \t]*/", re.M)
# every character that may remain once the GOTO prefixes are removed
_NUMERIC_TEXT = str.maketrans("", "", "0123456789.,+-eE \t")
_NUMERIC_LINES = str.maketrans("", "", "0123456789.,+-eE \t\n")


def _empty_field(body: str) -> bool:
    """True if the comma-separated ``body`` (one line) has a field of blanks only (C-level
    string operations; a regex over a long run costs more than its numbers)."""
    packed = body.replace(" ", "").replace("\t", "")
    return not packed or ",," in packed or packed[0] == "," or packed[-1] == ","
_RAPID = re.compile(r"RAPID[ \t]*(?:/[ \t]*)?")


def strip_goto_comment(line: str) -> str | None:
    """``GOTO/... $$ text`` -> ``GOTO/...``; None if the line has any other ``$`` use
    (a continuation, or a single ``$``)."""
    k = line.find("$$")
    if k < 0 or "$" in line[:k]:
        return None
    tail = line.rstrip()
    if tail.endswith("$") and not tail.endswith("$$"):
        return None  # continuation of the comment: the pre-pass must join it
    return line[:k]


def goto_block(lines: list[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """Values of a run of plain GOTO lines, or None if any line is not plain.

    Returns ``values`` (n, 6) float64 (columns 3..5 NaN on 3-value lines) and ``counts``
    (n,) int8 (3 or 6), in the file's units and frame.
    """
    return goto_text("\n".join(lines), len(lines))


PARSE_JIT_MIN_CHARS = 16 << 20  # CL texts from this size read their numbers with numba
PARSE_JIT_MIN_CHARS_LOADED = 2 << 20  # ... from this size when numba is imported already
_POW10 = 10.0 ** np.arange(23)
_KERNEL = None


def numbers_kernel(text_size: int):
    """The numba number reader (``_numkernel.read_csv``) for a CL text of ``text_size``
    characters, or None: below PARSE_JIT_MIN_CHARS (PARSE_JIT_MIN_CHARS_LOADED once numba
    is imported) numba's import costs more than it saves; never with ``POSTPROC_NUMBA=0``
    or without numba."""
    global _KERNEL
    least = PARSE_JIT_MIN_CHARS_LOADED if "numba" in sys.modules else PARSE_JIT_MIN_CHARS
    if text_size < min(least, PARSE_JIT_MIN_CHARS) or _KERNEL is False:
        return None
    if _KERNEL is None:
        from postproc.jit import numba_enabled

        if not numba_enabled():
            return None
        try:
            from postproc.parse._numkernel import read_csv

            _KERNEL = read_csv
        except Exception:  # noqa: BLE001 - numba broken: numpy.fromstring it is
            _KERNEL = False
            return None
    return _KERNEL


def read_numbers(body: str, total: int, kernel=None) -> np.ndarray:
    """The ``total`` comma-separated numbers of ``body`` (float64): by ``kernel`` (see
    :func:`numbers_kernel`) where its fast path reads them all, else by
    ``numpy.fromstring`` (the same values; ``ValueError`` on text it cannot read)."""
    if kernel is not None:
        out = np.empty(total)
        if kernel(np.frombuffer(body.encode("ascii"), dtype=np.uint8), out, _POW10) == total:
            return out
    return np.fromstring(body, dtype=np.float64, sep=",")


def goto_text(joined: str, n: int, kernel=None) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`goto_block` of ``n`` lines already joined with newlines; ``kernel``: the
    number reader of :func:`numbers_kernel`, or None (numpy)."""
    body = None
    if joined.startswith("GOTO/"):
        body = joined[5:].replace("\nGOTO/", "\n")
        if body.translate(_NUMERIC_LINES):
            body = None  # another spelling of the prefix (or bad text): slow path below
    if body is None:
        body, found = _GOTO_PREFIX.subn("", joined)
        if found != n:
            return None
        if body.translate(_NUMERIC_LINES):
            return None
    return _number_rows(body, n, _GOTO_COUNTS, kernel)


_GOTO_COUNTS = (3, 6)
_CIRCLE_COUNTS = (6, 7, 11)


def _number_rows(body: str, n: int, allowed: tuple[int, ...], kernel=None
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """``n`` lines of comma-separated numbers only (``body``: prefixes removed, lines
    joined with newlines, already checked to hold only number characters) as values
    (n, max(allowed)) float64 (NaN-padded) and counts (n,) int8; None if a line has a
    count not in ``allowed``, an empty field or a number numpy reads differently.
    ``kernel``: the number reader of :func:`numbers_kernel`, or None (numpy)."""
    if n <= SMALL_RUN:
        return _small_number_rows(body, n, allowed)
    raw = np.frombuffer(body.encode("ascii"), dtype=np.uint8)
    bounds = np.empty(n + 1, dtype=np.int64)
    newlines = np.flatnonzero(raw == 10)
    if newlines.size != n - 1:
        return None
    bounds[0] = 0
    bounds[1:-1] = newlines
    bounds[-1] = raw.size
    counts = np.diff(np.searchsorted(np.flatnonzero(raw == 44), bounds)) + 1
    ok = counts == allowed[0]
    for c in allowed[1:]:
        ok |= counts == c
    if not ok.all():
        return None
    body = body.replace("\n", ",")
    total = int(counts.sum())
    try:
        flat = read_numbers(body, total, kernel)
    except ValueError:
        return None
    if flat.size != total or not np.isfinite(flat).all():
        return None
    if (flat == -1.0).any() and _empty_field(body):
        return None  # numpy reads an empty field as -1
    values = np.full((n, max(allowed)), np.nan)
    if np.all(counts == counts[0]):
        width = int(counts[0])
        values[:, :width] = flat.reshape(n, width)
    else:
        rows = np.repeat(np.arange(n), counts)
        starts = np.cumsum(counts) - counts
        cols = np.arange(total) - np.repeat(starts, counts)
        values[rows, cols] = flat
    return values, counts.astype(np.int8)


SMALL_RUN = 24  # lines: up to this many, numbers are read by float() (no numpy call each)


def _small_number_rows(body: str, n: int, allowed: tuple[int, ...]
                       ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_number_rows` of a few lines, each field by ``float()`` (the same correctly
    rounded value as ``numpy.fromstring``; on the characters ``body`` may hold it reads
    exactly the grammar's numbers), the arrays built once; None where a line has a count
    not in ``allowed``, a field that is no number (an empty one too) or an infinite one."""
    width = max(allowed)
    rows: list[list[float]] = []
    counts: list[int] = []
    pad = [math.nan] * width
    for line in body.split("\n"):
        fields = line.split(",")
        count = len(fields)
        if count not in allowed:
            return None
        try:
            row = [float(f) for f in fields]
        except ValueError:
            return None
        if not all(map(math.isfinite, row)):
            return None
        rows.append(row + pad[count:])
        counts.append(count)
    if len(rows) != n:
        return None
    return np.array(rows, dtype=np.float64), np.array(counts, dtype=np.int8)


def arc_text(joined: str, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``n`` plain MOVARC lines (``MOVARC/cx,cy,cz,i,j,k,r,ANGLE,deg``) or ``n`` plain
    CIRCLE lines (``CIRCLE/`` and 6, 7 or 11 numbers, no minor words), joined with
    newlines, all of one word: (values (n, 7) float64 in file units, NaN radius where
    none is given; counts (n,) of numbers given (MOVARC: 7); angles (n,) degrees (0 for
    CIRCLE)), exactly the numbers of the grammar's records; None for anything else (then
    each line goes its own way)."""
    head = joined[:7]
    if head not in ("MOVARC/", "CIRCLE/"):
        return None
    body = joined[7:].replace("\n" + head, "\n")
    if len(body) != len(joined) - 7 * n:
        return None  # a line of another spelling
    if head == "CIRCLE/":
        if body.translate(_NUMERIC_LINES):
            return None
        got = _number_rows(body, n, _CIRCLE_COUNTS)
        if got is None:
            return None
        values, counts = got
        return values[:, :7], counts.astype(np.int64), np.zeros(n)
    # MOVARC: the word ANGLE as the 8th field of every line, blanks allowed around it
    if (body.count("ANGLE") != n
            or body.count(",ANGLE") + body.count(" ANGLE") + body.count("\tANGLE") != n
            or body.count("ANGLE,") + body.count("ANGLE ") + body.count("ANGLE\t") != n):
        return None
    if body.replace("ANGLE", "").translate(_NUMERIC_LINES):
        return None
    # "inf" cannot come from the text (letters other than e/E are refused above), so an
    # infinity in column 7 and nowhere else puts every ANGLE in its place
    got = _number_rows_inf(body.replace("ANGLE", "inf"), n)
    if got is None:
        return None
    return got[:, [0, 1, 2, 3, 4, 5, 6]], np.full(n, 7, dtype=np.int64), got[:, 8].copy()


def _number_rows_inf(body: str, n: int) -> np.ndarray | None:
    """(n, 9) values of MOVARC bodies whose ANGLE became ``inf``; None unless column 7 is
    +inf on every line and every other value is finite."""
    raw = np.frombuffer(body.encode("ascii"), dtype=np.uint8)
    if int(np.count_nonzero(raw == 44)) != 8 * n:
        return None
    newlines = np.flatnonzero(raw == 10)
    bounds = np.concatenate(([0], newlines, [raw.size]))
    per_line = np.diff(np.searchsorted(np.flatnonzero(raw == 44), bounds))
    if newlines.size != n - 1 or not (per_line == 8).all():
        return None
    flat_text = body.replace("\n", ",")
    try:
        flat = np.fromstring(flat_text, dtype=np.float64, sep=",")
    except ValueError:
        return None
    if flat.size != 9 * n:
        return None
    v = flat.reshape(n, 9)
    if not (v[:, 7] == np.inf).all() or not np.isfinite(v[:, [0, 1, 2, 3, 4, 5, 6, 8]]).all():
        return None
    if (flat == -1.0).any() and _empty_field(flat_text):
        return None
    return v


def _number(text: str) -> float | None:
    t = text.strip(" \t")
    if NUMBER_RE.fullmatch(t):
        v = float(t)
        if v - v == 0.0:  # finite
            return v
    return None


_N = r"[ \t]*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)[ \t]*"
#: Autodesk's MOVARC/cx,cy,cz,nx,ny,nz,r,ANGLE,deg with plain numbers
_MOVARC = re.compile(r"MOVARC[ \t]*/" + ",".join([_N] * 7) + r",[ \t]*(?i:ANGLE)[ \t]*," + _N)


def _arc(t: str, lineno: int) -> st.Stmt | None:
    """A plain MOVARC/CIRCLE statement (the grammar's own record, built without lark), or
    None (anything unusual, errors included, is left to the grammar)."""
    m = _MOVARC.fullmatch(t)
    if m is not None:
        v = tuple(map(float, m.groups()))
        if math.isfinite(sum(v)):
            return st.Movarc(lineno, v[:7], v[7])
        return None
    try:
        stmt = _plain_statement(t, lineno)
    except StatementError:
        return None
    return stmt if isinstance(stmt, (st.Movarc, st.Circle)) else None


def _inert(t: str, lineno: int) -> st.Stmt | None:
    """A plain statement of a known inert major word (``PAINT/COLOR,3``: no effect on the
    program, dropped by the interpreter), of a known pass-through word (``CUTCOM/LEFT``)
    or a ``COOLNT``: statements that add an event at most, never change the motion;
    else None."""
    if t.partition("/")[0].rstrip(" \t") not in RUN_MAJORS:
        return None
    try:
        stmt = _plain_statement(t, lineno)
    except StatementError:
        return None
    if isinstance(stmt, st.Generic):
        return stmt if stmt.major in _EVENT_MAJORS else None
    return stmt if isinstance(stmt, st.Coolnt) else None


def _remark(t: str, lineno: int) -> st.CommentStmt | None:
    """``REMARK text`` (the grammar's TEXT_MAJOR form) as a comment; None for the forms
    left to the grammar (a slash, ``$``, quotes, ``->`` records, unusual blanks)."""
    rest = t[6:]
    if rest and rest[0] not in " \t":
        return None
    if not rest.isascii() or any(c in rest for c in "$'\f\v\r"):
        return None
    text = rest.strip(" \t")
    if text.startswith("/") or text.startswith("->"):
        return None
    return st.CommentStmt(lineno, text, "REMARK")


_CACHE = StatementCache()


def statement(line: str, lineno: int) -> st.Stmt | None:
    """RAPID, FEDRAT/value[,unit] | FEDRAT/unit,value, REMARK, ``$$`` comment, plain
    MOVARC/CIRCLE and inert lines; else None (through :class:`StatementCache`: a line seen
    before costs a dictionary look-up)."""
    return _CACHE.get(line, lineno, _statement)


def _statement(line: str, lineno: int) -> st.Stmt | None:
    """:func:`statement` without the cache."""
    t = line.rstrip()
    c = t[:1]
    if c == "R":
        if _RAPID.fullmatch(t):
            return st.Rapid(lineno)
        if t.startswith("REMARK"):
            return _remark(t, lineno)
        return None
    if c == "F":
        if not t.startswith("FEDRAT") or "$" in t or "'" in t or "(" in t:
            return None
        head, sep, rest = t.partition("/")
        if not sep or head.rstrip(" \t") != "FEDRAT" or "/" in rest:
            return None
        parts = rest.split(",")
        if len(parts) == 1:
            v = _number(parts[0])
            return None if v is None else st.Fedrat(lineno, v, None)
        if len(parts) != 2:
            return None
        a, b = parts[0].strip(" \t"), parts[1].strip(" \t")
        v = _number(a)
        if v is not None and b.upper() in FEED_UNITS:
            return st.Fedrat(lineno, v, b.upper())
        v = _number(b)
        if v is not None and a.upper() in FEED_UNITS:
            return st.Fedrat(lineno, v, a.upper())
        return None
    if c == "M" or c == "C":
        if t.startswith("MOVARC") or t.startswith("CIRCLE"):
            return _arc(t, lineno)
    if c.isalpha():
        return _inert(t, lineno)
    s = t.lstrip(" \t")
    if s.startswith("$$") and not s.startswith("$$->"):
        if t.endswith("$") and not t.endswith("$$"):
            return None  # continued comment
        text = s[2:].strip()
        if text[:7].upper() == "*CATIA0":
            return None  # starts a frame block: not inline in a run of GOTOs
        return st.CommentStmt(lineno, text)
    return None
