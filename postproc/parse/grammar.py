"""The parser of ``grammars/apt.lark`` into typed statements: the plain statements
without lark, the others by lark's parser (``larkparser``, imported on first use).

One logical statement (continuations already joined) is parsed at a time, with the
transformer running inside the LALR parser (no tree). Every problem comes out as
:class:`StatementError` carrying the logical column of the offending token; the reader
maps it to ``file:line:col``.
"""

from __future__ import annotations

import math
import re
import threading
from functools import lru_cache

from postproc.parse import statements as st
from postproc.parse.builders import (  # noqa: F401  (re-exported)
    _BUILDERS,
    FEED_UNITS,
    NUMBER_RE,
    Arg,
    StatementError,
    _plain,
    new_arg,
)
from postproc.resources import grammar_path


def text_statement(line: int, major: str, text: str | None) -> st.Stmt:
    """The record of a text statement ``MAJOR/text`` (the grammar's ``text_stmt``):
    ``major`` as written (TEXT_MAJOR), ``text`` the TEXT token, None when there is none."""
    major = re.sub(r"[ \t]+", " ", major.upper())
    text = (text or "").strip()
    if len(text) >= 2 and text[0] == "'" and text[-1] == "'" and "'" not in text[1:-1]:
        text = text[1:-1]
    if major == "REMARK":
        return st.CommentStmt(line, text, "REMARK")
    if major in ("STOP", "OPSTOP"):  # CATIA: STOP/(message for the operator)
        if text.startswith("(") and text.endswith(")"):
            text = text[1:-1].strip()
        return st.Stop(line, major == "OPSTOP", text or None)
    if major == "TOOL PATH":
        op, sep, tool = _partition_ci(text, ",TOOL,")
        return st.ToolPathStart(line, op.strip(), tool.strip() if sep else None)
    return st.Text(line, major, text)


def _partition_ci(text: str, sep: str) -> tuple[str, str, str]:
    k = text.upper().find(sep)
    if k < 0:
        return text, "", ""
    return text[:k], sep, text[k + len(sep):]


# --- the parser -------------------------------------------------------------------------

class StatementParser:
    """Parses one logical statement into a :mod:`statements` record (or None if empty).

    The plain word statements (``MAJOR[/atom,atom,...]``: no strings, groups, prefix
    words, comments or blank-separated items) are split without lark by
    :func:`_plain_statement`, which builds the same arguments the transformer builds and
    calls the same builder; everything else goes through lark. ``fast=False`` sends
    every statement through lark (the tests compare the two)."""

    def __init__(self, fast: bool = True) -> None:
        self._tx = None  # lark's transformer (larkparser.ToStatements), with the parser
        self._lark_parser = None
        self._blank = False
        self.fast = fast

    @property
    def lark(self):
        """lark's LALR parser of the grammar, built on first use (~30 ms, and lark's
        import: most files never need it, their statements all being plain)."""
        if self._lark_parser is None:
            from postproc.parse import larkparser

            self._tx = larkparser.ToStatements()
            self._lark_parser = larkparser.build(self._tx)
        return self._lark_parser

    def parse(self, text: str, line: int) -> st.Stmt | None:
        """Return the record of ``text``; raises :class:`StatementError` with a column.

        Sets ``blank_separated`` when a field held blank-separated items."""
        self._blank = False
        if self.fast:
            stmt = _FAST_CACHE.get(text, line, _fast_statement)
            if stmt is not None:
                return stmt
        parser = self.lark
        from postproc.parse import larkparser

        tx = self._tx
        tx.blank_separated = False
        tx.line = line
        try:
            stmt = larkparser.parse(parser, text)
        finally:
            self._blank = tx.blank_separated
        if isinstance(stmt, st.Generic) and not stmt.raw:
            stmt = st.Generic(stmt.line, stmt.major, _strip_comment(text), stmt.args)
        return stmt

    @property
    def blank_separated(self) -> bool:
        return self._blank


def _fast_statement(text: str, line: int) -> st.Stmt | None:
    """A plain word statement (:func:`_plain_statement`) or a plain text statement
    ``TEXT_MAJOR/text`` (what the transformer's ``text_stmt`` makes of lark's tokens),
    built without lark; None for anything else."""
    stmt = _plain_statement(text, line)
    if stmt is not None:
        return stmt
    m = _PLAIN_TEXT.fullmatch(text)
    if m is None or not text.isascii() or _NOT_TEXT.search(text):
        return None
    return text_statement(line, m.group(1), m.group(2) or None)


_LOCAL = threading.local()


def shared_parser(fast: bool = True) -> StatementParser:
    """This thread's parser (building lark's LALR tables costs ~20-30 ms: once per
    thread, not once per file, and only when a statement needs lark; the transformer
    holds per-parse state, so not across threads). ``fast=False``: the lark-only
    parser."""
    name = "fast" if fast else "lark"
    parser = getattr(_LOCAL, name, None)
    if parser is None:
        parser = StatementParser(fast=fast)
        setattr(_LOCAL, name, parser)
    return parser


#: major words the grammar reads as free text (TEXT_MAJOR), never as word statements
_TEXT_MAJORS = {"PARTNO", "PPRINT", "INSERT", "TPRINT", "OPFEATSTART", "OPFEATEND", "REMARK",
                "TOOL", "STOP", "OPSTOP"}
_PLAIN_MAJOR = re.compile(r"[ \t]*([A-Za-z][A-Za-z0-9_\-]*)[ \t]*(?:/|$)")
_ATOM = re.compile(r"[^,\s/()'$]+")
#: an atom, group 1 set when it is a number (``_ATOM`` and ``NUMBER_RE`` in one match)
_FIELD = re.compile(r"(" + NUMBER_RE.pattern + r")|[^,\s/()'$]+")
#: characters that make a statement more than plain (left to lark)
_NOT_PLAIN = re.compile(r"[$'()\f\v\r\n]")


def _plain_statement(text: str, line: int) -> st.Stmt | None:
    """The grammar's record of a plain word statement ``MAJOR[/atom,atom,...]``, built
    without lark (same :class:`Arg` values and columns, same builder), or None when the
    statement is not plain (then lark decides, errors included)."""
    if not text.isascii() or _NOT_PLAIN.search(text):
        return None
    m = _PLAIN_MAJOR.match(text)
    if m is None:
        return None
    major = m.group(1).upper()
    if major in _TEXT_MAJORS:
        return None
    major_col = m.start(1) + 1
    slash = m.end()
    if slash == len(text) and not text.endswith("/"):
        if text[m.end(1):].strip(" \t"):
            return None
        fields = None  # MAJOR alone
    else:
        fields = text[slash:].split(",")
    args: list[Arg] = []
    if fields is not None:
        pos = slash  # 0-based offset of the current field
        for k, field in enumerate(fields):
            body = field.strip(" \t")
            if not body:
                # an empty field: the column after its comma (the first: after the slash)
                args.append(new_arg("empty", None, pos + 1 if k else slash + 1, ""))
            else:
                atom = _FIELD.fullmatch(body)
                if atom is None:
                    return None  # blank-separated items, or characters lark must judge
                col = pos + (len(field) - len(field.lstrip(" \t"))) + 1
                if atom.group(1) is not None:
                    v = float(body)
                    if not math.isfinite(v):
                        raise StatementError(f"number {body!r} is out of range", col)
                    args.append(new_arg("num", v, col, body))
                else:
                    args.append(new_arg("word", body.upper(), col, body))
            pos += len(field) + 1
        if len(args) == 1 and args[0].kind == "empty":
            args = []  # RAPID/ or NURBS/
    builder = _BUILDERS.get(major)
    if builder is None:
        return st.Generic(line, major, text.strip(), tuple(_plain(args)))
    stmt = builder(line, major, major_col, args)
    if isinstance(stmt, st.Generic) and not stmt.raw:
        stmt = st.Generic(stmt.line, stmt.major, text.strip(), stmt.args)
    return stmt


class StatementCache:
    """Records of statement texts seen before, keyed on the exact text: a record depends
    on its text and on its line only, and the line is only its ``line`` field, so a hit
    is the stored record with ``line`` replaced (about 0.3 us instead of 5-40 us for
    splitting and building it again). Bounded: cleared when ``size`` entries are held.
    Errors are never stored (they are raised afresh). Thread-safe by the GIL (a lost
    race stores the same record twice)."""

    instances: list[StatementCache] = []

    def __init__(self, size: int = 8192) -> None:
        self.size = size
        self.table: dict[str, st.Stmt | None] = {}
        StatementCache.instances.append(self)

    def get(self, text: str, line: int, build) -> st.Stmt | None:
        """``build(text, line)``'s record (or None) for ``text`` at ``line``."""
        table = self.table
        try:
            template = table[text]
        except KeyError:
            template = build(text, line)
            if len(table) >= self.size:
                table.clear()
            table[text] = template
            return template
        return at_line(template, line)


def at_line(template: st.Stmt | None, line: int) -> st.Stmt | None:
    """``template`` with its ``line`` field set to ``line`` (frozen records: a new one,
    built without re-running ``__init__``; every other field shared, all immutable)."""
    if template is None or template.line == line:
        return template
    out = object.__new__(type(template))
    object.__setattr__(out, "__dict__", {**template.__dict__, "line": line})
    return out


_PLAIN_CACHE = StatementCache()
_FAST_CACHE = StatementCache()
#: ``TEXT_MAJOR / text`` as the grammar reads it (TEXT may not start with a blank, ``/`` or
#: ``$``); with no ``$`` anywhere (no comment) and no other white space (see _NOT_TEXT)
_PLAIN_TEXT = re.compile(r"[ \t]*(TOOL[ \t]+PATH|PARTNO|PPRINT|INSERT|TPRINT|OPFEATSTART"
                         r"|OPFEATEND|REMARK|STOP|OPSTOP)[ \t]*/[ \t]*([^\s/$][^$]*)?", re.I)
_NOT_TEXT = re.compile(r"[$\f\v\r\n]")


def clear_caches() -> None:
    """Empty every statement cache (benchmarks time a first read with this)."""
    for cache in StatementCache.instances:
        cache.table.clear()


def plain_statement_cached(text: str, line: int) -> st.Stmt | None:
    """:func:`_plain_statement` through :class:`StatementCache`."""
    return _PLAIN_CACHE.get(text, line, _plain_statement)


def _strip_comment(text: str) -> str:
    k = text.find("$$")
    return (text[:k] if k >= 0 else text).strip()


@lru_cache(maxsize=4)
def lark_source() -> str:
    """The grammar's text."""
    return grammar_path().read_text(encoding="utf-8")
