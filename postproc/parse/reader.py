"""Read a CL file: line pre-pass, fast lane / lark per statement, interpreter.

The pre-pass normalises line ends, joins ``$`` continuations (also of ``$$`` comment
lines, before any comment is stripped), skips blank lines and recognised NX listing
header/footer lines, and keeps the physical line of every piece so that an error points
at ``file:line:col`` of the offending token.
"""

from __future__ import annotations

import gc
import re
from pathlib import Path

import numpy as np

from postproc.diagnostics import Diagnostics, Location, UserError
from postproc.parse import fastlane
from postproc.parse import statements as st
from postproc.parse.dialect import detect_cam_system, detect_units
from postproc.parse.grammar import StatementError, shared_parser
from postproc.parse.interpret import ArcBatch, Fallback, Interpreter, LineError
from postproc.parse.records import Toolpath

POLICIES = ("default", "lenient", "strict")
CONVENTIONS = ("nx", "rhr")
BLOCK = 8192  # GOTO lines converted per numpy call (bounds the temporary memory)
PIECES_ABOVE = 32 << 20  # bytes: larger files are read in pieces (parse/pieces.py)
PIECE_BYTES = 16 << 20  # bytes of text per piece

# the end of a run: a line that is neither GOTO nor a possible plain fast-lane statement
_INERT_WORDS = "|".join(sorted(fastlane.RUN_MAJORS, key=len, reverse=True))
_RUN_END = re.compile(r"\n(?!GOTO|RAPID|FEDRAT|REMARK|MOVARC|CIRCLE|\$\$|(?:"
                      + _INERT_WORDS + r")\b)")
_NOT_GOTO = re.compile(r"\n(?!GOTO)([^\n]*)")  # a line after the first that is no GOTO
_LISTING = re.compile(
    r"(Information listing created by\b.*|Date\t.*|Current work part\t.*|Node name\t.*"
    r"|Tool Path Listing has \d+ lines\.?|={5,}|-{5,})")


def read_toolpath(path, *, diag: Diagnostics, policy: str = "default",
                  arc_convention: str | None = None, normalize_axes: bool = False,
                  chord_tolerance: float = 0.001, msys: str = "first",
                  require_motion: bool = True, piece_bytes: int | None = None) -> Toolpath:
    """Read the CL file at ``path`` into a :class:`Toolpath` (mm, mm/min, world frame).

    A file over ``PIECES_ABOVE`` bytes (or any, with ``piece_bytes``) is read in pieces of
    about ``piece_bytes`` (``parse/pieces.py``: the text is never whole in memory); the
    toolpath is the same.

    ``msys``: "first" (the first NX MSYS is the program frame, later ones are mapped into
    it) or "absolute" (every MSYS is mapped into NX's absolute frame). Raises
    :class:`UserError` located at ``file:line:col`` for bad input.
    """
    p = Path(path)
    if piece_bytes is not None or _size(p) > PIECES_ABOVE:
        from postproc.parse.pieces import read_in_pieces

        return read_in_pieces(p, diag=diag, policy=policy, arc_convention=arc_convention,
                              normalize_axes=normalize_axes, chord_tolerance=chord_tolerance,
                              msys=msys, require_motion=require_motion,
                              piece_bytes=piece_bytes or PIECE_BYTES)
    return parse_text(_read_text(p), str(p), diag=diag, policy=policy,
                      arc_convention=arc_convention, normalize_axes=normalize_axes,
                      chord_tolerance=chord_tolerance, msys=msys,
                      require_motion=require_motion)


def _size(p: Path) -> int:
    try:
        return p.stat().st_size
    except OSError:
        return 0  # _read_text reports it


def _read_text(p: Path) -> str:
    try:
        with open(p, "rb", buffering=0) as f:  # the whole file in one read (no pathlib
            data = f.readall()  # wrapper, no buffer: ~10 us of a small file's ~350)
    except OSError as err:
        raise UserError(f"cannot read the CL file: {err.strerror or err}",
                        Location(str(p))) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def parse_text(text: str, source: str, *, diag: Diagnostics, policy: str = "default",
               arc_convention: str | None = None, normalize_axes: bool = False,
               chord_tolerance: float = 0.001, msys: str = "first",
               fast_lane: bool = True, require_motion: bool = True) -> Toolpath:
    """Parse CL ``text`` (named ``source`` in messages) into a :class:`Toolpath`.

    ``fast_lane=False`` sends every statement through lark (for tests: the result must
    be identical). A program with no motion is an error unless ``require_motion=False``
    (for reading fragments)."""
    check_options(policy, arc_convention, chord_tolerance, msys)
    reader = _Reader(text, source, diag, policy, arc_convention, normalize_axes,
                     chord_tolerance, msys)
    reader.fast = fast_lane
    if not fast_lane:
        reader.parser = shared_parser(fast=False)
    del text  # the reader keeps the lines only (peak memory)
    # the reader builds many small objects and no reference cycles: the cyclic garbage
    # collector's passes over them would be 10-15 % of the time for nothing
    collecting = gc.isenabled()
    gc.disable()
    try:
        toolpath = reader.run()
    finally:
        if collecting:
            gc.enable()
    return require_moves(toolpath, policy, source, require_motion)


def check_options(policy: str, arc_convention: str | None, chord_tolerance: float,
                  msys: str) -> None:
    """UserError for a reading option out of its values."""
    if policy not in POLICIES:
        raise UserError(f"unknown policy {policy!r} (expected one of {', '.join(POLICIES)})")
    if arc_convention is not None and arc_convention not in CONVENTIONS:
        raise UserError(f"unknown arc convention {arc_convention!r} (expected nx or rhr)")
    if not chord_tolerance > 0:
        raise UserError("the chord tolerance must be positive")
    if msys not in ("first", "absolute"):
        raise UserError(f"unknown MSYS handling {msys!r} (expected first or absolute)")


def require_moves(toolpath: Toolpath, policy: str, source: str, require_motion: bool
                  ) -> Toolpath:
    """``toolpath``, or UserError when it has no moves (and ``require_motion``)."""
    if require_motion and not len(toolpath):
        hint = (" (--lenient skipped the statements that do not parse or cannot be honoured;"
                " an APT source program must go through an APT processor first)"
                if policy == "lenient" else "")
        raise UserError("the CL file has no moves, so the program would have no motion (no "
                        f"GOTO, arc, GOHOME or cycle point): nothing to post{hint}",
                        Location(source, 1, 1))
    return toolpath


class _Reader:
    def __init__(self, text, source, diag, policy, arc_convention, normalize_axes, chord_tol,
                 msys="first", detected=None, size=None):
        """``detected``: (cam system, (units, explicit)) and ``size`` (characters) of the
        whole file, when ``text`` is its first piece (``parse/pieces.py``)."""
        self.lines = split_lines(text)
        self.base = 0  # physical lines before self.lines (a piece of a file)
        self.source = source
        self.diag = diag
        self.policy = policy
        if detected is None:
            cam = detect_cam_system(text)
            units, explicit = detect_units(text)
        else:
            cam, (units, explicit) = detected
        if arc_convention is None:
            arc_convention = "nx" if cam == "nx" else "rhr" if cam else "auto"
        self.interp = Interpreter(diag=diag, policy=policy, arc_convention=arc_convention,
                                  normalize_axes=normalize_axes, chord_tolerance=chord_tol,
                                  cam_system=cam, units=units, units_explicit=explicit,
                                  msys=msys)
        self.interp.where = self.location
        self.parser = shared_parser()
        self.noted_listing = False
        self.skipped = 0  # statements skipped under lenient because they do not parse
        self.fast = True
        self.kernel = fastlane.numbers_kernel(len(text) if size is None else size)
        if self.kernel is not None:
            from postproc.jit import cached

            if not cached(self.kernel):
                diag.note("compiling the CL number reader (numba; once per install, a few "
                          "seconds; `python -m postproc.compensate.jitnewton` does it ahead "
                          "of time)")

    # --- locations --------------------------------------------------------------------
    def location(self, line: int, col: int = 0) -> Location:
        ok = self.base < line <= len(self.lines)  # (a line of an earlier piece: no text)
        text = self.lines[line - 1].rstrip() if ok else None
        return Location(self.source, line, col, text)

    def _major_col(self, line: int) -> int:
        text = self.lines[line - 1] if self.base < line <= len(self.lines) else ""
        return len(text) - len(text.lstrip(" \t")) + 1

    def _line_error(self, err: LineError) -> UserError:
        col = self._major_col(err.line)
        if err.arg is not None:
            # re-read the statement through the grammar to find the argument's column
            try:
                text, segments, _ = self._logical(err.line - 1)
                stmt = self.parser.parse(text, err.line)
                cols = getattr(stmt, "cols", ())
                if err.arg < len(cols):
                    line, col = _physical(segments, cols[err.arg])
                    return UserError(err.message, self.location(line, col))
            except (StatementError, UserError):
                pass
        return UserError(err.message, self.location(err.line, col))

    # --- the pre-pass -------------------------------------------------------------------
    def _logical(self, i: int) -> tuple[str, list[tuple[int, int]], int]:
        """Logical statement starting at physical index ``i``: (text, segments, next i).

        ``segments``: (offset in text, physical line number) of every joined piece."""
        parts: list[str] = []
        segments: list[tuple[int, int]] = []
        offset = 0
        lines = self.lines
        k = i
        while True:
            t = lines[k].rstrip()
            if t.endswith("$") and not t.endswith("$$"):
                piece = t[:-1]
                segments.append((offset, k + 1))
                parts.append(piece)
                offset += len(piece)
                k += 1
                if k >= len(lines):
                    raise UserError("the file ends inside a '$' continuation",
                                    self.location(k, len(t)))
                continue
            segments.append((offset, k + 1))
            parts.append(t)
            return "".join(parts), segments, k + 1

    # --- main loop ------------------------------------------------------------------------
    def run(self) -> Toolpath:
        # overflow in absurd input is caught by check_complete, not printed by numpy
        with np.errstate(all="ignore"):
            try:
                self._loop()
                self.interp.check_complete()
            except LineError as err:
                raise self._line_error(err) from None
            self.lines = []  # free the text before the arrays are concatenated
            return self.interp.finish(self.source)

    def _loop(self) -> None:
        lines = self.lines
        n = len(lines)
        interp = self.interp
        statement = fastlane.statement
        i = self.base
        if not self.fast:
            while i < n:
                i = self._slow(i)
            return
        while i < n:
            s = lines[i]
            if s.startswith("GOTO"):
                # a run of plain GOTO lines, with the plain RAPID/FEDRAT/$$ lines among them
                j, text, count, inline, numbers, arcs = self._run(i) or self._gather(i)
                if j == i:  # the GOTO line itself is not plain
                    i = self._slow(i)
                    continue
                got = fastlane.goto_text(text, count, self.kernel) if count else None
                if got is None:
                    k = i
                    while k < j:
                        k = self._one(k)
                    i = j
                    continue
                if numbers is None:
                    rows = np.arange(count)
                    numbers = i + 1 + rows
                    if inline:
                        at = np.array([r for r, _ in inline])
                        numbers += np.searchsorted(at, rows, side="right")
                snap = interp.snapshot()
                try:
                    interp.goto_block(got[0], got[1], numbers, inline, arcs)
                except Fallback:
                    interp.restore(snap)
                    k = i
                    while k < j:
                        k = self._one(k)
                    i = j
                    continue
                except LineError:
                    # report exactly what a line-by-line read reports
                    interp.restore(snap)
                    k = i
                    while k < j:
                        k = self._one(k)
                    raise AssertionError("a failing batch passed line by line") from None
                interp.commit()
                i = j
                continue
            if s[:1] in "RF$ \t" or s[:1].isalpha():
                stmt = statement(s, i + 1)
                if stmt is not None:
                    interp.dispatch(stmt)
                    i += 1
                    continue
            i = self._slow(i)

    def _run(self, i: int):
        """The run of candidate lines from GOTO line ``i``, found by C-level string
        searches (no Python work per line): (next i, joined GOTO lines, their count,
        inline statements), or None when the run holds a ``$`` (see :meth:`_gather`)."""
        lines = self.lines
        limit = min(len(lines), i + BLOCK)
        width = 64
        while True:
            stop = min(limit, i + width)
            chunk = "\n".join(lines[i:stop])
            m = _RUN_END.search(chunk)
            if m is not None or stop == limit:
                break
            width *= 4
        end = m.start() if m is not None else len(chunk)
        k = chunk.find("$", 0, end)
        while k >= 0:  # a '$' is fine on a `$$` comment line, not on a GOTO line
            if not chunk.startswith("$$", chunk.rfind("\n", 0, k) + 1):
                return None
            k = chunk.find("\n", k, end)
            if k < 0:
                break
            k = chunk.find("$", k, end)
        if "\nMOVARC/" in chunk[:end] or "\nCIRCLE/" in chunk[:end]:
            got = self._run_arcs(i, chunk[:end])
            if got is not None:
                return got
        total = chunk.count("\n", 0, end) + 1
        inline: list[tuple[int, object]] = []
        pieces: list[str] = []
        count = 0  # GOTO lines so far
        pos = 0  # start of the GOTO text not yet taken into ``pieces``
        lineno = 0  # physical offset of ``pos``
        for other in _NOT_GOTO.finditer(chunk, 0, end):
            start = other.start() + 1  # where the line starts
            offset = lineno + chunk.count("\n", pos, start)
            stmt = fastlane.statement(other.group(1), i + offset + 1)
            gotos_before = count + (offset - lineno)
            if start - 1 > pos:
                pieces.append(chunk[pos:start - 1])
            count = gotos_before
            if stmt is None:  # not a plain statement: the run ends before it
                total = offset
                pos = -1
                break
            inline.append((count, stmt))
            pos = other.end() + 1
            lineno = offset + 1
        if pos >= 0:
            if pos < end:
                pieces.append(chunk[pos:end])
            count += total - lineno
        return i + total, "\n".join(pieces), count, inline, None, None

    def _run_arcs(self, i: int, body: str):
        """:meth:`_run` of a run with MOVARC/CIRCLE lines (``body``: its lines joined):
        the lines are told apart by their first bytes in numpy, the GOTO lines and the
        plain arc lines are each joined and converted in bulk (:func:`fastlane.arc_text`),
        only the other lines one by one. Also returns the GOTOs' line numbers and the
        :class:`ArcBatch`; None when a bulk conversion declines (then :meth:`_run`)."""
        data = body.encode("utf-8")  # one byte per character on every line but comments
        size = len(data)
        raw = np.frombuffer(data + b"\0\0\0\0", dtype=np.uint8)
        nl = np.flatnonzero(raw[:size] == 10)
        starts = np.concatenate(([0], nl + 1))
        c0, c1, c2, c3 = (raw[starts + k] for k in range(4))
        is_goto = c0 == 71  # G: every line of a run starts with one of its words
        is_movarc = (c0 == 77) & (c1 == 79) & (c2 == 86) & (c3 == 65)  # MOVA
        is_circle = (c0 == 67) & (c1 == 73) & (c2 == 82)  # CIR
        other = ~(is_goto | is_movarc | is_circle)
        gotos_before = np.cumsum(is_goto) - is_goto
        cut = len(starts)
        inline: list[tuple[int, object]] = []
        where: list[int] = []  # the line of each inline statement
        statement = fastlane.statement
        lines = self.lines
        for k in np.flatnonzero(other).tolist():
            stmt = statement(lines[i + k], i + k + 1)
            if stmt is None:  # not a plain statement: the run ends before it
                cut = k
                break
            inline.append((int(gotos_before[k]), stmt))
            where.append(k)
        last_goto = int(np.flatnonzero(is_goto[:cut])[-1])
        if (is_movarc[last_goto:cut] | is_circle[last_goto:cut]).any():
            # an arc after the last GOTO ends in the next run: this one stops at that GOTO
            cut = last_goto + 1
            inline = [x for x, k in zip(inline, where, strict=True) if k < cut]
        count = int(np.count_nonzero(is_goto[:cut]))
        batch = None
        for flag in (is_movarc[:cut], is_circle[:cut]):
            rows = np.flatnonzero(flag)
            if not rows.size:
                continue
            text = "\n".join([lines[i + k] for k in rows.tolist()])
            got = fastlane.arc_text(text, rows.size) if text.isascii() else None
            if got is None:
                return None
            values, nvalues, angle = got
            m = rows.size
            movarc = bool(is_movarc[rows[0]])
            part = ArcBatch(gotos_before[rows].astype(np.int64), i + 1 + rows, values, nvalues,
                            np.full(m, movarc), angle, np.zeros(m), np.zeros(m, dtype=bool),
                            angle > 0 if movarc else np.ones(m, dtype=bool))
            batch = ArcBatch.concat(batch, part)
        goto_rows = np.flatnonzero(is_goto[:cut])
        text = "\n".join([lines[i + k] for k in goto_rows.tolist()])
        return i + cut, text, count, inline, (i + 1 + goto_rows).astype(np.int64), batch

    def _gather(self, i: int):
        """Like :meth:`_run`, line by line (GOTO lines with ``$$`` comments, and GOTOs
        continued over several lines with ``$``, which Creo writes for every 5-axis
        GOTO); also returns the GOTOs' line numbers."""
        lines = self.lines
        n = len(lines)
        statement = fastlane.statement
        strip_comment = fastlane.strip_goto_comment
        block: list[str] = []
        numbers: list[int] = []
        inline: list[tuple[int, object]] = []
        j = i
        limit = min(n, i + BLOCK)
        while j < limit:
            t = lines[j]
            if t.startswith("GOTO"):
                nxt = j + 1
                if "$" in t:
                    t, nxt = self._joined(j)
                    if t is None:
                        break  # the file ends inside it: the slow path reports it
                    if "$" in t:
                        t = strip_comment(t)
                        if t is None:
                            break
                block.append(t)
                numbers.append(j + 1)
                j = nxt
                continue
            nxt = j + 1
            if "$" in t and (t.startswith("CIRCLE") or t.startswith("MOVARC")):
                t, nxt = self._joined(j)  # Creo continues every CIRCLE
                if t is None:
                    break
            stmt = statement(t, j + 1) if t[:1] in "RF$" or t[:1].isalpha() else None
            if stmt is None:
                break
            inline.append((len(block), stmt))
            j = nxt
        return (j, "\n".join(block), len(block), inline, np.array(numbers, dtype=np.int64),
                None)

    def _joined(self, j: int) -> tuple[str | None, int]:
        """Line ``j`` with its ``$`` continuation lines joined literally, as the pre-pass
        does (:meth:`_logical`), and the index after them; (None, j) if the file ends
        inside it. A line without a continuation comes back stripped on the right."""
        lines = self.lines
        t = lines[j].rstrip()
        nxt = j + 1
        if not (t.endswith("$") and not t.endswith("$$")):
            return t, nxt
        parts = [t[:-1]]
        while nxt < len(lines):
            u = lines[nxt].rstrip()
            nxt += 1
            if u.endswith("$") and not u.endswith("$$"):
                parts.append(u[:-1])
                continue
            parts.append(u)
            return "".join(parts), nxt
        return None, j

    def _one(self, k: int) -> int:
        """The statement at physical line ``k`` (a GOTO or a plain fast-lane statement)
        on its own; returns the index after it."""
        t = self.lines[k]
        if t.startswith("GOTO"):
            if "$" in t:
                t = fastlane.strip_goto_comment(t)
            single = fastlane.goto_block([t]) if t is not None else None
            if single is not None:
                self.interp.goto_block(single[0], single[1], np.array([k + 1]))
                return k + 1
        else:
            stmt = fastlane.statement(t, k + 1)
            if stmt is not None:
                self.interp.dispatch(stmt)
                return k + 1
        return self._slow(k)

    def _slow(self, i: int) -> int:
        """Handle the logical statement at physical index ``i`` through lark; returns the
        index after it."""
        text, segments, nxt = self._logical(i)
        stripped = text.strip()
        if not stripped:
            return nxt
        if len(segments) == 1 and _LISTING.fullmatch(stripped):
            if not self.noted_listing:
                self.noted_listing = True
                self.diag.note("NX information-listing header/footer lines skipped",
                               self.location(i + 1))
            return nxt
        line = i + 1
        try:
            stmt = self.parser.parse(text, line)
        except StatementError as err:
            pl, pc = _physical(segments, err.col) if err.col else (line, 0)
            if self.policy == "lenient":
                self.skipped += 1
                if self.skipped <= 10:
                    more = " (further ones are not listed)" if self.skipped == 10 else ""
                    self.diag.warn(f"{err.message}; statement skipped (--lenient){more}",
                                   self.location(pl, pc))
                return nxt
            raise UserError(err.message, self.location(pl, pc)) from None
        if stmt is None:
            return nxt
        if self.parser.blank_separated:
            if self.policy == "strict":
                raise UserError("arguments separated by blanks instead of commas (--strict)",
                                self.location(line, self._major_col(line)))
            self.interp._warn_once("blanks", "arguments separated by blanks instead of "
                                   "commas: read as separate arguments", line)
        if isinstance(stmt, st.CommentStmt) and stmt.text.startswith("->"):
            stmt = self._structured(stmt)
        self.interp.dispatch(stmt)
        return nxt

    def _structured(self, stmt: st.CommentStmt) -> st.Stmt:
        payload = stmt.text[2:].strip()
        try:
            inner = self.parser.parse(payload, stmt.line)
        except StatementError:
            return stmt
        if inner is None or isinstance(inner, st.CommentStmt):
            return stmt
        return st.Structured(stmt.line, inner, payload)


def split_lines(text: str) -> list[str]:
    """The physical lines of ``text`` (line ends normalised; no empty last line for the
    file's final line end)."""
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def _physical(segments: list[tuple[int, int]], col: int) -> tuple[int, int]:
    """Logical column (1-based) -> (physical line, physical column)."""
    off = col - 1
    line = segments[0][1]
    start = 0
    for seg_off, seg_line in segments:
        if seg_off <= off:
            line, start = seg_line, seg_off
        else:
            break
    return line, off - start + 1
