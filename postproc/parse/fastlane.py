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
_EMPTY_FIELD = re.compile(r"(?:^|,)[ \t]*(?:,|$)", re.M)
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


def goto_text(joined: str, n: int) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`goto_block` of ``n`` lines already joined with newlines."""
    body = None
    if joined.startswith("GOTO/"):
        body = joined[5:].replace("\nGOTO/", ",")
        if body.translate(_NUMERIC_TEXT):
            body = None  # another spelling of the prefix (or bad text): slow path below
    if body is None:
        body, found = _GOTO_PREFIX.subn("", joined)
        if found != n:
            return None
        body = body.replace("\n", ",")
        if body.translate(_NUMERIC_TEXT):
            return None
    raw = np.frombuffer(joined.encode("ascii"), dtype=np.uint8)
    bounds = np.empty(n + 1, dtype=np.int64)
    newlines = np.flatnonzero(raw == 10)
    if newlines.size != n - 1:
        return None
    bounds[0] = 0
    bounds[1:-1] = newlines
    bounds[-1] = raw.size
    counts = np.diff(np.searchsorted(np.flatnonzero(raw == 44), bounds)) + 1
    if not np.all((counts == 3) | (counts == 6)):
        return None
    try:
        flat = np.fromstring(body, dtype=np.float64, sep=",")
    except ValueError:
        return None
    total = int(counts.sum())
    if flat.size != total or not np.isfinite(flat).all():
        return None
    if (flat == -1.0).any() and _EMPTY_FIELD.search(body):
        return None  # numpy reads an empty field as -1
    values = np.full((n, 6), np.nan)
    if np.all(counts == counts[0]):
        width = int(counts[0])
        values[:, :width] = flat.reshape(n, width)
    else:
        rows = np.repeat(np.arange(n), counts)
        starts = np.cumsum(counts) - counts
        cols = np.arange(total) - np.repeat(starts, counts)
        values[rows, cols] = flat
    return values, counts.astype(np.int8)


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
