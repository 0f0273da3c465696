"""Reading a large CL file in pieces: the same toolpath, without the whole text in memory.

The whole-file reader (``reader.parse_text``) holds the text and its list of lines: about
170 bytes per line over the arrays it builds. Here the file is read in blocks to find its
encoding and units as the whole-file reader finds them, then in pieces of about
``piece_bytes``, each cut after a line end (never inside a ``$`` continuation). The file
is read, not mapped: mapped pages count as the process's memory. One ``_Reader`` and its
``Interpreter`` read the pieces in order, each seen through :class:`PieceLines` (the
file's physical line numbers), so the modal state, frames, pending arcs, warnings-once
and move indices run on across pieces. A file that is not UTF-8 is read as Latin-1, as
the whole-file reader does. ``tests/test_parse_pieces.py`` compares both readers over the
corpus, in pieces of a few lines.
"""

from __future__ import annotations

import codecs
import gc
import re
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from postproc.diagnostics import Diagnostics, Location, UserError
from postproc.parse import reader as rd
from postproc.parse.dialect import _FEED_LABEL, _INCH_WORDS, _UNITS, HEAD, detect_cam_system
from postproc.parse.records import Toolpath

_FEED_LABEL_BYTES = re.compile(_FEED_LABEL.pattern.encode("ascii"),
                               _FEED_LABEL.flags & ~re.UNICODE)


class PieceLines:
    """The lines of one piece, indexed by the file's physical line index (0-based); the
    lines of earlier pieces read as empty (only their locations' texts need them)."""

    __slots__ = ("lines", "base")

    def __init__(self, lines: list[str], base: int):
        self.lines, self.base = lines, base

    def __len__(self) -> int:
        return self.base + len(self.lines)

    def __getitem__(self, i):
        if isinstance(i, slice):
            start = None if i.start is None else max(i.start - self.base, 0)
            stop = None if i.stop is None else max(i.stop - self.base, 0)
            return self.lines[start:stop:i.step]
        if i < 0:
            i += len(self)
        return self.lines[i - self.base] if i >= self.base else ""


def _units(head: str, path: Path) -> tuple[str, bool]:
    """``dialect.detect_units`` of the whole file."""
    m = _UNITS.search(head)
    if m:
        return ("inch" if m.group(1).upper() in _INCH_WORDS else "mm"), True
    for block in _blocks(path, BLOCK_BYTES):  # whole lines: a match lies in one block
        m = _FEED_LABEL_BYTES.search(block)
        if m:
            return ("inch" if m.group(1).upper().startswith(b"I") else "mm"), False
    return "mm", False


def _encoding(path: Path) -> str:
    """"utf-8", or "latin-1" when the bytes are not UTF-8 (as ``reader._read_text``);
    ASCII blocks are not decoded."""
    decoder = codecs.getincrementaldecoder("utf-8")()
    try:
        for block in _blocks(path, BLOCK_BYTES, lines=False):
            if not decoder.getstate()[0] and block.isascii():
                continue
            decoder.decode(block)
        decoder.decode(b"", final=True)
    except UnicodeDecodeError:
        return "latin-1"
    return "utf-8"


BLOCK_BYTES = 16 << 20  # bytes read at a time by the checks over the whole file


def _blocks(path: Path, size: int, lines: bool = True, continued: bool = False):
    """The file's bytes in blocks of about ``size``, read in order (``read``, not mapped:
    mapped pages would count as the process's memory); ``lines``: each block ends after a
    line end (or at the file's end), and with ``continued`` not after a line that a
    ``$`` continues (the pre-pass joins those)."""
    with open(path, "rb") as f:
        rest = b""
        while True:
            got = f.read(size)
            data = rest + got if rest else got
            if not got:
                if data:
                    yield data
                return
            if not lines:
                yield data
                continue
            cut = _cut(data, continued)
            rest = data[cut:]
            if cut:
                yield data[:cut]


def _cut(data: bytes, continued: bool) -> int:
    """Where a block of ``data`` may end: after its last line end (after the last one
    not ending a continued line, with ``continued``); 0: nowhere yet."""
    end = data.rfind(b"\n") + 1
    while continued and end:
        start = data.rfind(b"\n", 0, end - 1) + 1
        line = data[start:end - 1].rstrip()
        if not (line.endswith(b"$") and not line.endswith(b"$$")):
            break
        end = start
    return end


def read_in_pieces(path: Path, *, diag: Diagnostics, policy: str = "default",
                   arc_convention: str | None = None, normalize_axes: bool = False,
                   chord_tolerance: float = 0.001, msys: str = "first",
                   require_motion: bool = True, piece_bytes: int = rd.PIECE_BYTES
                   ) -> Toolpath:
    """``reader.read_toolpath`` of ``path``, reading its text ``piece_bytes`` at a time:
    the :func:`toolpath_pieces` joined."""
    pieces = list(toolpath_pieces(path, diag=diag, policy=policy,
                                  arc_convention=arc_convention, normalize_axes=normalize_axes,
                                  chord_tolerance=chord_tolerance, msys=msys,
                                  require_motion=require_motion, piece_bytes=piece_bytes))
    last = pieces[-1]
    events = tuple(e for p in pieces for e in p.events)
    arcs = tuple(a for p in pieces for a in p.arcs)
    columns = {name: [getattr(p, name) for p in pieces] for name in _MOVE_FIELDS}
    del pieces
    joined = {}
    for name in _MOVE_FIELDS:  # one field at a time (peak memory: the pieces and one field)
        parts = columns.pop(name)
        joined[name] = parts[0] if len(parts) == 1 else np.concatenate(parts)
        del parts
    return replace(last, events=events, arcs=arcs, **joined)


_MOVE_FIELDS = ("positions", "axes", "feeds", "kinds", "lines")


def toolpath_pieces(path: Path, *, diag: Diagnostics, policy: str = "default",
                    arc_convention: str | None = None, normalize_axes: bool = False,
                    chord_tolerance: float = 0.001, msys: str = "first",
                    require_motion: bool = True, piece_bytes: int = rd.PIECE_BYTES,
                    on_bytes: Callable[[int, int], None] | None = None):
    """The toolpath of ``path`` as it is read, piece by piece: Toolpaths of the moves of
    each piece, whose events and arcs (those the piece's lines made) keep the indices of
    the whole path; the pieces joined are ``read_toolpath``'s toolpath (at least one
    piece). Raises UserError as ``read_toolpath`` does (a file without moves, with
    ``require_motion``: after its last piece). ``on_bytes(read, size)``: told the bytes
    read so far and the file's size after each piece (progress)."""
    source = str(path)
    rd.check_options(policy, arc_convention, chord_tolerance, msys)
    try:
        encoding = _encoding(path)
        with open(path, "rb") as f:
            head_bytes = f.read(4 * HEAD)
        size = path.stat().st_size
        head = head_bytes.decode(encoding, errors="ignore")[:HEAD]
        detected = (detect_cam_system(head), _units(head, path))
        reader = rd._Reader("", source, diag, policy, arc_convention, normalize_axes,
                            chord_tolerance, msys, detected=detected, size=size)
        interp = reader.interp
        events = arcs = count = 0  # taken so far

        def piece(got) -> Toolpath:
            nonlocal events, arcs, count
            pos, axes, feeds, kinds, lines = got
            out = Toolpath(source=source, positions=pos, axes=axes, feeds=feeds,
                           kinds=kinds, lines=lines, events=tuple(interp.events[events:]),
                           arcs=tuple(interp.arcs[arcs:]), start=interp.start,
                           part_name=interp.part_name, units=interp.units,
                           cam_system=interp.cam_system)
            events, arcs, count = len(interp.events), len(interp.arcs), count + len(pos)
            return out

        def read_piece():
            reader._loop()
            return interp.take()

        def read_end() -> Toolpath:
            interp.check_complete()
            return interp.finish(source)

        done = 0
        for data in _blocks(path, piece_bytes, continued=True):
            base = len(reader.lines)
            done += len(data)
            lines = rd.split_lines(data.decode(encoding))
            del data
            reader.lines = PieceLines(lines, base) if base else lines
            reader.base = base
            got = _quietly(reader, read_piece)
            if on_bytes is not None:
                on_bytes(done, size)
            if got is not None:
                yield piece(got)
        last = _quietly(reader, read_end)
    except OSError as err:
        raise UserError(f"cannot read the CL file: {err.strerror or err}",
                        Location(source)) from None
    if not count + len(last):
        rd.require_moves(last, policy, source, require_motion)  # no moves: the error
    if len(last) or len(interp.events) > events or len(interp.arcs) > arcs or not count:
        yield piece((last.positions, last.axes, last.feeds, last.kinds, last.lines))


def _quietly(reader, work):
    """``work()`` as the whole-file reader runs its loop: numpy's floating-point
    warnings off (overflow is checked, not printed), the cyclic garbage collector
    paused, a LineError turned into the located UserError. Not across a ``yield``: the
    caller's work between pieces runs with neither."""
    collecting = gc.isenabled()
    gc.disable()
    try:
        with np.errstate(all="ignore"):
            try:
                return work()
            except rd.LineError as err:
                raise reader._line_error(err) from None
    finally:
        if collecting:
            gc.enable()
