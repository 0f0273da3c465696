"""lark's LALR parser of ``grammars/apt.lark`` and its transformer into typed statements
(imported by ``grammar.StatementParser`` for the statements that are not plain: most
files need none, and then lark is not even imported).

One logical statement (continuations already joined) is parsed at a time, with the
transformer running inside the LALR parser (no tree). Every problem comes out as
:class:`StatementError` carrying the logical column of the offending token; the reader
maps it to ``file:line:col``.
"""

from __future__ import annotations

import math

from lark import Lark, Token, Transformer
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from postproc.parse import statements as st
from postproc.parse.builders import _BUILDERS, NUMBER_RE, Arg, StatementError, _plain
from postproc.parse.grammar import lark_source, text_statement


class ToStatements(Transformer):
    """Builds :mod:`statements` records; ``line`` is set by the caller before each parse."""

    line = 0
    blank_separated = False  # set when a field held several blank-separated items

    # --- generic structure ---------------------------------------------------------
    def start(self, children):
        stmt = None
        comment = None
        for child in children:
            if isinstance(child, Token) and child.type == "COMMENT":
                comment = child
            else:
                stmt = child
        if stmt is None:
            if comment is None:
                return None
            return st.CommentStmt(self.line, str(comment)[2:].strip())
        return stmt

    def field(self, items):
        if len(items) > 1:
            self.blank_separated = True
        return [_atom_arg(i) if isinstance(i, Token) else i for i in items]

    def arglist(self, children):
        args: list[Arg] = []
        comma_col = 0  # column of the comma before the current field (0: the first field)
        for child in children:
            if isinstance(child, Token):
                comma_col = child.column
            elif child:
                args.extend(child)
            else:
                args.append(Arg("empty", None, comma_col + 1 if comma_col else 0))
        return args

    def group(self, children):
        major = children[1]
        args = children[3]
        return Arg("group", (str(major).upper(), args), children[0].column, "(group)")

    def text_stmt(self, children):
        text = None
        for child in children[1:]:
            if child.type == "TEXT":
                text = str(child)
        return text_statement(self.line, str(children[0]), text)

    def word_stmt(self, children):
        major_tok = children[0]
        major = str(major_tok).upper()
        prefix: list[str] = []
        args: list[Arg] = []
        it = iter(children[1:])
        for child in it:
            if isinstance(child, Token):
                if child.type == "ATOM":
                    prefix.append(str(child).upper())
                continue
            args = child
        slash = next((c for c in children if isinstance(c, Token) and c.type == "SLASH"), None)
        if args and args[0].kind == "empty" and not args[0].col and slash is not None:
            args[0] = Arg("empty", None, slash.column + 1)
        if len(args) == 1 and args[0].kind == "empty":
            args = []  # RAPID/ or NURBS/
        if prefix:
            return st.Generic(self.line, ",".join([major, *prefix]), "", tuple(_plain(args)))
        builder = _BUILDERS.get(major)
        if builder is None:
            return st.Generic(self.line, major, "", tuple(_plain(args)))
        return builder(self.line, major, major_tok.column, args)


def _atom_arg(tok: Token) -> Arg:
    s = str(tok)
    col = tok.column
    if tok.type == "STRING":
        return Arg("str", s[1:-1], col, s)
    if NUMBER_RE.fullmatch(s):
        v = float(s)
        if not math.isfinite(v):
            raise StatementError(f"number {s!r} is out of range", col)
        return Arg("num", v, col, s)
    return Arg("word", s.upper(), col, s)


def build(transformer: ToStatements) -> Lark:
    """The LALR parser of the grammar with ``transformer`` inside (~20-30 ms)."""
    return Lark(lark_source(), parser="lalr", lexer="contextual", transformer=transformer,
                maybe_placeholders=False)


def parse(parser: Lark, text: str) -> st.Stmt | None:
    """The record of ``text`` by ``parser``; raises :class:`StatementError` located at
    the offending token's column."""
    try:
        return parser.parse(text)
    except StatementError:
        raise
    except UnexpectedInput as err:
        raise syntax_error(err, text) from None


def syntax_error(err: UnexpectedInput, text: str) -> StatementError:
    col = getattr(err, "column", 0) or 0
    if isinstance(err, UnexpectedCharacters):
        ch = text[col - 1] if 0 < col <= len(text) else ""
        if ch == "$":
            return StatementError("a single '$' is only allowed at the end of a line "
                                  "(continuation); comments start with '$$'", col)
        if ch == "'":
            return StatementError("unterminated quoted string", col)
        return StatementError(f"unexpected character {ch!r}", col)
    if isinstance(err, UnexpectedEOF):
        return StatementError("statement ends too early", len(text) + 1)
    if isinstance(err, UnexpectedToken):
        tok = err.token
        if tok.type == "$END":
            return StatementError("statement ends too early", len(text.rstrip()) + 1)
        ch = str(tok)[:1]
        if tok.type == "TEXT" and "TEXT" not in (err.expected or set()):
            # the contextual lexer found nothing that fits here
            if ch == "$":
                return StatementError("a single '$' is only allowed at the end of a line "
                                      "(continuation); comments start with '$$'", tok.column)
            if ch == "'":
                return StatementError("unterminated quoted string", tok.column)
            return StatementError(f"unexpected character {ch!r}", tok.column)
        expected = err.expected or set()
        what = {"SLASH": "'/'", "COMMA": "','", "RPAR": "')'"}
        names = sorted(what.get(e, e) for e in expected if e in what)
        hint = f" (expected {' or '.join(names)})" if names else ""
        return StatementError(f"unexpected {str(tok)!r}{hint}", tok.column or col)
    return StatementError("syntax error", col)
