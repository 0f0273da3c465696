"""The program check: judge a program as a machinist would, before it is written.

Three gates, each raising ``UserError`` at the CL line responsible (exit 2, no output):

- ``check_toolpath``: the CL file's own words before anything is computed: moves
  present; spindle speeds, tool numbers, dwells, cycle parameters finite and inside the
  profile's ranges; no control characters in text bound for the program.
- ``check_compensation``: a compensated path must be better than the uncompensated one
  (modelled tool-tip error) and its correction small (``MAX_CORRECTION_MM`` /
  ``MAX_CORRECTION_DEG`` per axis and pose); corrected joints inside the limits.
- ``check_program``: the emitted text itself, every block (header, transitions,
  retracts, cycles, footer included): axis words inside the travel, S / F / T / H / D
  and dwell words inside the profile's ranges, no NaN or inf, no control characters,
  numbered blocks within the block-number range. It reads words, not emitter internals,
  so it holds whatever wrote the blocks; a violating block is traced back to its CL
  line through the program's motion blocks (``cl_line_of``).

Ranges come from the profile (``[controller] max_spindle_speed``, ``max_tool_number``,
``max_dwell``, ``max_feed``, ``rapid_feed``, ``max_inverse_feed``, axis ``limits``); see
``docs/errors.md`` for every message.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from postproc.diagnostics import Location, UserError
from postproc.intsets import unique_ints
from postproc.machine.model import MAX_COORDINATE
from postproc.parse import records as rec
from postproc.parse.records import Toolpath

UNLIMITED_ROTARY_DEG = 1e6  # a rotary axis with no limits: words within +-1e6 deg (2,777 turns)
MAX_CORRECTION_MM = 5.0  # largest correction of a linear axis by compensation, per pose
# largest correction of a rotary axis by compensation, per pose: near the singular tool
# axis a tilt error of a few microradians needs a swing of the first rotary axis of some
# degrees, which compensate/hold.py releases up to its RELEASE_NONE_DEG (6 deg) and holds
# beyond; anything larger is not a geometric error map's doing
MAX_CORRECTION_DEG = 6.0
WORSE_SLACK_UM = 0.01  # compensation "not improving": after > before + this (um)
MAX_CYCLE_LENGTH = 1e4  # mm: depth, clearance, retract, peck of a drilling cycle
MAX_INVERSE_FEED = 1e6  # 1/min: largest G93 F when the profile gives none
_CONTROL = re.compile(r"[\x00-\x08\x0a-\x1f\x7f]")  # C0 controls and DEL, TAB allowed
# the bytes of a program that are not control characters (C0 and DEL; TAB and LF allowed)
_NOT_CONTROL = bytes(c for c in range(256) if not (c < 32 and c not in (9, 10) or c == 127))


def _where(toolpath: Toolpath, line: int) -> Location:
    return Location(toolpath.source, int(line), 1 if line else 0)


# --- the CL file's words ----------------------------------------------------------------

def check_toolpath(toolpath: Toolpath, machine) -> None:
    """Refuse a toolpath whose own words make an absurd program (see the module doc)."""
    ctrl = machine.controller
    if len(toolpath) == 0:
        raise UserError("the CL file has no moves (GOTO, CIRCLE, cycle points): there is "
                        "no program to write", Location(toolpath.source, 1, 1))
    for event in toolpath.events:
        where = _where(toolpath, event.line)
        if isinstance(event, rec.Spindle) and event.rpm is not None:
            _in_range(event.rpm, 0.0, ctrl.max_spindle_speed, "spindle speed", "rpm",
                      "[controller] max_spindle_speed", where,
                      negative="give the direction with CLW / CCW, not a sign")
        elif isinstance(event, rec.ToolChange | rec.ToolPreselect):
            _tool_number(event.tool, ctrl.max_tool_number, where)
            for name in ("length", "diameter", "corner_radius"):
                value = getattr(event, name, None)
                if value is not None:
                    _in_range(value, -MAX_CYCLE_LENGTH, MAX_CYCLE_LENGTH, f"tool {name}",
                              "mm", "", where)
        elif isinstance(event, rec.Dwell):
            _in_range(event.seconds, 0.0, ctrl.max_dwell, "dwell", "s",
                      "[controller] max_dwell", where)
        elif isinstance(event, rec.CycleStart):
            _cycle(event, ctrl, where)
        elif isinstance(event, rec.Comment):
            _text(event.text, where)
        elif isinstance(event, rec.Passthrough):
            _text(event.raw, where)
    _arc_words(toolpath.arcs, toolpath.source)
    if toolpath.part_name is not None:
        _text(toolpath.part_name, Location(toolpath.source, 1, 1))


def _arc_words(arcs: tuple[rec.Arc, ...], source: str) -> None:
    """Refuse the first arc whose centre or radius is out of range (a centre far off is a
    typo the arc words would carry): all arcs checked at once, the first bad one again
    on its own for the message."""
    if not arcs:
        return
    table = rec.arc_table(arcs)
    ok = (np.all(np.abs(table.center) <= MAX_COORDINATE, axis=1) & (table.radius >= 0.0)
          & (table.radius <= MAX_COORDINATE))  # NaN fails every comparison
    if ok.all():
        return
    arc = arcs[int(np.argmax(~ok))]
    where = Location(source, arc.line, 1)
    for name, value in zip("XYZ", arc.center, strict=True):
        _in_range(value, -MAX_COORDINATE, MAX_COORDINATE, f"arc centre {name}", "mm", "",
                  where)
    _in_range(arc.radius, 0.0, MAX_COORDINATE, "arc radius", "mm", "", where)


def _in_range(value: float, low: float, high: float, what: str, unit: str, field: str,
              where: Location, negative: str | None = None) -> None:
    if not math.isfinite(value):
        raise UserError(f"{what} {value} is not a finite number", where)
    if value < low:
        hint = f"; {negative}" if negative and value < 0 else ""
        raise UserError(f"{what} {value:.6g} {unit} is below {low:g} {unit}{hint}", where)
    if value > high:
        limit = f" ({field})" if field else ""
        raise UserError(f"{what} {value:.6g} {unit} is above the largest {high:g} "
                        f"{unit}{limit}", where)


def _tool_number(tool: int, largest: int, where: Location) -> None:
    if not 0 <= tool <= largest:
        shown = str(tool) if len(str(tool)) <= 20 else f"{str(tool)[:12]}... ({len(str(tool))}"\
            " digits)"
        raise UserError(f"tool number {shown} is outside 0..{largest} "
                        "([controller] max_tool_number)", where)


def _cycle(event: rec.CycleStart, ctrl, where: Location) -> None:
    for key, value in event.params.items():
        if not math.isfinite(value):
            raise UserError(f"cycle parameter {key} {value} is not a finite number", where)
        if key in ("MMPM", "IPM", "FEED", "FEDRAT", "MMPR", "IPR"):
            if key in ("MMPR", "IPR"):
                _in_range(value, 0.0, 100.0, f"cycle feed per revolution {key}", "mm",
                          "", where)
            else:
                _in_range(value, 0.0, ctrl.max_feed, "cycle feed", "mm/min",
                          "[controller] max_feed", where)
        elif key == "DWELL":
            _in_range(value, 0.0, ctrl.max_dwell, "cycle dwell", "s",
                      "[controller] max_dwell", where)
        elif key in ("RPM", "SFM", "SMM"):
            _in_range(value, 0.0, ctrl.max_spindle_speed, f"cycle {key}", "rpm",
                      "[controller] max_spindle_speed", where)
        elif abs(value) > MAX_CYCLE_LENGTH:
            raise UserError(f"cycle parameter {key} {value:.6g} is beyond +-"
                            f"{MAX_CYCLE_LENGTH:g} mm", where)
    for value in event.positional:
        if not (math.isfinite(value) and abs(value) <= MAX_CYCLE_LENGTH):
            raise UserError(f"cycle value {value:.6g} is not a finite number within +-"
                            f"{MAX_CYCLE_LENGTH:g}", where)


def _text(text: str, where: Location) -> None:
    found = _CONTROL.search(text)
    if found:
        raise UserError(f"control character {found.group(0)!r} in text bound for the "
                        "program (a controller may stop or misread the block)", where)


# --- compensation ------------------------------------------------------------------------

def check_compensation(machine, toolpath: Toolpath, before: np.ndarray, after: np.ndarray,
                       report) -> None:
    """Refuse a compensation that does not improve the modelled tool-tip error, whose
    correction (``after - before``, (N, k) mm / rad) exceeds the stated bounds, or whose
    joints leave the travel. ``report``: the ``CompensationReport``."""
    lines = np.asarray(toolpath.lines)
    after = np.asarray(after, dtype=float)
    before = np.asarray(before, dtype=float)
    bad = ~np.all(np.isfinite(after), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UserError("compensation gave a joint value that is not finite",
                        _where(toolpath, lines[i]))
    if report is not None and report.after_max_um > report.before_max_um + WORSE_SLACK_UM:
        raise UserError(
            f"compensation does not improve the modelled tool-tip error (max "
            f"{report.before_max_um:.6g} -> {report.after_max_um:.6g} um); the error map "
            "does not fit this machine or is in the wrong units", Location(
                toolpath.source, int(lines[0]) if len(lines) else 1, 1))
    rotary = np.asarray(machine.rotary_mask, dtype=bool)
    step = after - before
    step[:, rotary] = (step[:, rotary] + np.pi) % (2 * np.pi) - np.pi
    bound = np.where(rotary, math.radians(MAX_CORRECTION_DEG), MAX_CORRECTION_MM)
    over = np.abs(step) > bound[None, :]
    if over.any():
        i, j = (int(v[0]) for v in np.nonzero(over))
        axis = machine.axes[j]
        size = math.degrees(step[i, j]) if axis.rotary else step[i, j]
        unit = "deg" if axis.rotary else "mm"
        raise UserError(f"compensation corrects axis {axis.letter} by {size:+.6g} {unit}, "
                        f"more than the {bound[j] if not axis.rotary else MAX_CORRECTION_DEG:g}"
                        f" {unit} a geometric error map may ask for; check the map",
                        _where(toolpath, lines[i]))
    limits = machine.limits_internal
    out = (after < limits[None, :, 0] - 1e-9) | (after > limits[None, :, 1] + 1e-9)
    out[:, [a.modulo for a in machine.axes]] = False
    if out.any():
        i, j = (int(v[0]) for v in np.nonzero(out))
        axis = machine.axes[j]
        value = math.degrees(after[i, j]) if axis.rotary else after[i, j]
        raise UserError(f"compensated axis {axis.letter} {value:.6g} "
                        f"{'deg' if axis.rotary else 'mm'} is outside its limits "
                        f"{list(axis.limits)}", _where(toolpath, lines[i]))


# --- the emitted program -----------------------------------------------------------------

_COMMENT_PAREN = re.compile(rb"\([^)\n]*\)")
_COMMENT_SEMI = re.compile(rb";[^\n]*")
_HH_SKIP = re.compile(rb"(?m)^(\s*\d+\s+)?(?:CC |BLK FORM|BEGIN PGM|END PGM|CYCL DEF|PLANE|"
                      rb"FUNCTION)[^\n]*")
_ISO_SKIP = re.compile(rb"(?m)^(\s*N\d+\s+)?(?:[^\n]*G68\.2|O\d|%|[^\n]*CYCLE\d)[^\n]*")
# literal pieces of the two patterns: only lines holding one can match
_HH_KEYS = (b"CC ", b"BLK FORM", b"BEGIN PGM", b"END PGM", b"CYCL DEF", b"PLANE", b"FUNCTION")
_ISO_KEYS = (b"G68.2", b"O", b"%", b"CYCLE")
_HH_TOOL = re.compile(rb"(?m)TOOL (?:CALL|DEF) +(\d+)")
_HH_DWELL = re.compile(rb"(?m)DWELL(?: TIME)? *([+-]?\d+\.?\d*)")
# a tilted work plane opens / closes at these (literal) words
_PLANE_OPEN_KEYS = (b"PLANE SPATIAL", b"G68.2", b"CYCLE800(")
_PLANE_CLOSE_KEYS = (b"PLANE RESET", b"G69", b'CYCLE800(1,"",0,57,0,0,0,0,0,')


FEW_COMMENTS = 4096  # programs with fewer comment marks are blanked by find, not regex


def blank_comments(data: bytes) -> bytes:
    """``data`` with every comment, ``(...)`` on one line and ``;`` to the line's end,
    turned into as many blanks (every other byte keeps its place): what
    ``_COMMENT_PAREN`` then ``_COMMENT_SEMI`` substitute, found with ``bytes.find`` where
    there are few (a long program has a handful; the two regex passes took 0.2 s over
    60 MB)."""
    first = data.find(b"(")
    semi = data.find(b";")
    if first < 0 and semi < 0:
        return data
    marks = (data.count(b"(", first) if first >= 0 else 0) + (
        data.count(b";", semi) if semi >= 0 else 0)
    if marks > FEW_COMMENTS:
        body = _COMMENT_PAREN.sub(lambda m: b" " * len(m.group(0)), data)
        return _COMMENT_SEMI.sub(lambda m: b" " * len(m.group(0)), body)
    buf = bytearray(data)
    at = first
    while at >= 0:  # "(" up to the first ")" before the line's end
        close, end = buf.find(b")", at + 1), buf.find(b"\n", at + 1)
        if close >= 0 and (end < 0 or close < end):
            buf[at:close + 1] = b" " * (close + 1 - at)
            at = buf.find(b"(", close + 1)
        else:
            at = buf.find(b"(", at + 1)
    at = buf.find(b";")
    while at >= 0:  # ";" to the line's end
        end = buf.find(b"\n", at)
        end = len(buf) if end < 0 else end
        buf[at:end] = b" " * (end - at)
        at = buf.find(b";", end)
    return bytes(buf)


def _find_all(body: bytes | bytearray, keys: tuple[bytes, ...]) -> list[int]:
    """Sorted offsets of every occurrence of each of ``keys`` in ``body``."""
    hits = []
    for key in keys:
        at = body.find(key)
        while at >= 0:
            hits.append(at)
            at = body.find(key, at + len(key))
    return sorted(hits)


def _lines_with(body: bytearray, newlines: np.ndarray, hits: list[int]
                ) -> list[tuple[int, int]]:
    """(first, last) byte offsets (line start, its line end) of the lines of ``body`` that
    hold one of the offsets ``hits`` (sorted), in order; ``newlines`` the offsets of its
    line ends."""
    if not hits:
        return []
    if newlines.size == 0:  # one line
        return [(0, len(body))]
    rows = unique_ints(np.searchsorted(newlines, hits))
    starts = np.where(rows > 0, newlines[np.maximum(rows - 1, 0)] + 1, 0)
    ends = np.where(rows < newlines.size, newlines[np.minimum(rows, newlines.size - 1)],
                    len(body))
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


@dataclass(frozen=True)
class Violation:
    line: int  # 1-based line of the program
    col: int  # 1-based column of the word
    message: str


def program_violations(text: str, machine) -> list[Violation]:
    """Every word of ``text`` (a program for ``machine``) outside its range, in order of
    the program's lines (first few per kind)."""
    return scan_program(text, machine)[0]


@dataclass
class ScanState:
    """What the program's words carry from one piece of a program into the next (a
    window of a long one, ``postproc/windowed.py``): whether the feed mode in force is
    inverse time (G93 since the last G93 / G94 word)."""

    inverse: bool = False


def scan_program(text: str | bytes, machine, state: ScanState | None = None
                 ) -> tuple[list[Violation], dict[str, tuple[float, float]]]:
    """``program_violations`` of ``text`` (or its UTF-8 bytes), and the range (lowest,
    highest) of every axis letter's words in the blocks outside tilted work planes (mm /
    degrees as written; machine-coordinate retracts included), for the run summary.
    ``state``: the text continues a program in that state (updated to the text's end)."""
    carry = ScanState() if state is None else state
    ctrl = machine.controller
    data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    out: list[Violation] = []

    def line_of(pos: int) -> tuple[int, int]:
        start = data.rfind(b"\n", 0, pos) + 1
        return data.count(b"\n", 0, pos) + 1, pos - start + 1

    control = data.translate(None, _NOT_CONTROL)  # the control characters, in one pass
    if control:
        pos = min(data.find(bytes([c])) for c in set(control))
        out.append(Violation(*line_of(pos), f"control character {chr(data[pos])!r} in the "
                             "block"))
    # blank comments keeping every byte's position (line and column stay right)
    body = blank_comments(data)
    heidenhain = ctrl.dialect == "heidenhain"
    if heidenhain:
        for m in _HH_TOOL.finditer(body):
            if int(m.group(1)) > ctrl.max_tool_number:
                out.append(Violation(*line_of(m.start(1)), f"tool number {m.group(1).decode()}"
                                     f" is above {ctrl.max_tool_number} ([controller] "
                                     "max_tool_number)"))
        for m in _HH_DWELL.finditer(body):
            seconds = float(m.group(1))
            if not 0 <= seconds <= ctrl.max_dwell:
                out.append(Violation(*line_of(m.start(1)), f"dwell {m.group(1).decode()} s "
                                     f"is outside 0..{ctrl.max_dwell:g} s"))
    skip_keys = _HH_KEYS if heidenhain else _ISO_KEYS
    (open_at, close_at, skip_at), not_finite = program_marks(
        body, (_PLANE_OPEN_KEYS, _PLANE_CLOSE_KEYS, skip_keys))
    for at in not_finite:
        out.append(Violation(*line_of(at), "a value that is not a finite number"))
    newlines = np.flatnonzero(np.frombuffer(body, dtype=np.uint8) == 10)
    lines_total = newlines.size + 1
    plane = np.zeros(0, dtype=bool)
    opens = np.searchsorted(newlines, open_at)
    closes = np.searchsorted(newlines, close_at)
    if opens.size:  # lines inside a tilted work plane: X Y Z are in the plane's frame
        depth = np.zeros(lines_total + 1, dtype=np.int64)
        np.add.at(depth, opens, 1)
        both = np.isin(closes, opens)
        np.add.at(depth, closes, np.where(both, -2, -1))
        plane = np.cumsum(depth)[:lines_total] > 0
    body = bytearray(body)
    skip = _HH_SKIP if heidenhain else _ISO_SKIP
    for first, last in _lines_with(body, newlines, skip_at):
        m = skip.match(body, first, last)  # a line whose words are not positions or ranges
        if m is None:
            continue
        lead = re.match(rb"\s*N?\d*\s*", bytes(body[first:last]))
        keep = first + (lead.end() if lead and not heidenhain else 0)
        body[keep:last] = b" " * (last - keep)
    for prefix in (b"=DC(", b"=ACP(", b"=ACN(", b"=AC(", b"=IC(") if b"=" in body else ():
        # Sinumerik B=DC(10.)
        at = body.find(prefix)
        while at >= 0:
            body[at:at + len(prefix)] = b"\x01" * len(prefix)
            at = body.find(prefix, at + len(prefix))
    words = scan_words(body)  # the bytearray itself (a copy would be the text again)
    if words is None:
        return out, {}
    starts, letters, values, row, digits = words
    ranges = {}
    outside = ~plane[np.minimum(row, plane.size - 1)] if plane.size else np.ones(row.size, bool)
    for axis in machine.axes:
        mask = (letters == ord(axis.letter)) & outside & np.isfinite(values)
        if mask.any():
            ranges[axis.letter] = (float(values[mask].min()), float(values[mask].max()))
    found, carry.inverse = _word_violations(machine, letters, values, row,
                                            np.ones(letters.size, bool), digits, plane,
                                            carry.inverse)
    out.extend(found)
    if any(v.col < 0 for v in out):  # columns of the reported words
        fixed = []
        for v in out:
            if v.col < 0:
                pos = int(starts[-v.col - 1])
                v = Violation(v.line, pos - (body.rfind(b"\n", 0, pos) + 1) + 1, v.message)
            fixed.append(v)
        out = fixed
    return sorted(out, key=lambda v: (v.line, v.col)), ranges


WIDTH = 16  # characters of a number read; longer numbers are out of every range
_POW10 = 10.0 ** np.arange(-WIDTH, WIDTH + 1)  # 10**p for p in [-WIDTH, WIDTH]


SCAN_JIT_MIN_BYTES = 16 << 20  # programs from this size are scanned by the numba kernel
SCAN_JIT_MIN_BYTES_LOADED = 2 << 20  # ... from this size when numba is imported already
_SCAN_KERNEL = None
_RUN_BYTES = 0  # the size of the whole program a window of which is being checked


@contextmanager
def program_size(nbytes: int) -> Iterator[None]:
    """Inside: the texts checked are windows of a program of about ``nbytes`` bytes
    (``postproc/windowed.py``), and the scan is chosen by that size, not the window's:
    windows of a long program are scanned by the kernel as the whole program would be
    (a 4 MB window: 0.21 s on the numpy path, 0.009 s in the kernel)."""
    global _RUN_BYTES
    kept, _RUN_BYTES = _RUN_BYTES, int(nbytes)
    try:
        yield
    finally:
        _RUN_BYTES = kept


def _kernels(size: int):
    """The numba kernels module (``_scankernel``) for a program of ``size`` bytes, or None
    for the numpy path (see :func:`scan_words`)."""
    global _SCAN_KERNEL
    least = SCAN_JIT_MIN_BYTES_LOADED if "numba" in sys.modules else SCAN_JIT_MIN_BYTES
    if max(size, _RUN_BYTES) < min(least, SCAN_JIT_MIN_BYTES) or _SCAN_KERNEL is False:
        return None
    from postproc.jit import numba_enabled

    if not numba_enabled():
        return None
    try:
        from postproc.emit import _scankernel
    except Exception:  # noqa: BLE001 - numba missing or broken: the numpy path
        _SCAN_KERNEL = False
        return None
    if _SCAN_KERNEL is None:
        _SCAN_KERNEL = _scankernel.scan
    return _scankernel


def program_marks(body: bytes, key_sets: tuple[tuple[bytes, ...], ...]
                  ) -> tuple[list[list[int]], list[int]]:
    """What the check looks up in the program bytes ``body`` besides its words: the sorted
    offsets of every occurrence of the keys of each of ``key_sets`` (as ``bytes.find``
    finds them), and the offsets of the first ``nan`` and the first ``inf`` (any case, no
    ASCII letter next to it), those found. Programs the kernel scans (:func:`scan_words`)
    in one compiled pass; the others with ``bytes.find``."""
    kernels = _kernels(len(body))
    if kernels is None:
        lower = body.lower()
        first = []
        for token in (b"nan", b"inf"):
            at = lower.find(token)
            while at >= 0:
                before = lower[at - 1:at] if at else b" "
                after = lower[at + 3:at + 4]
                if not before.isalpha() and not after.isalpha():
                    first.append(at)
                    break
                at = lower.find(token, at + 1)
        return [_find_all(body, keys) for keys in key_sets], first
    keys = [k for ks in key_sets for k in ks]
    flat = np.frombuffer(b"".join(keys), dtype=np.uint8)
    length = np.array([len(k) for k in keys], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(length)[:-1]]).astype(np.int64)
    which = np.repeat(np.arange(len(key_sets)), [len(ks) for ks in key_sets]).astype(np.int64)
    first_byte = np.zeros(256, dtype=np.bool_)
    first_byte[[k[0] for k in keys]] = True
    b = np.frombuffer(body, dtype=np.uint8)
    b.flags.writeable = False  # the kernel's cached type
    nan_inf = np.empty(2, np.int64)
    room = 4096
    while True:
        pos, sets = np.empty(room, np.int64), np.empty(room, np.int64)
        count = kernels.find_marks(b, flat, start, length, which, first_byte, pos, sets,
                                   nan_inf)
        if count <= room:
            break
        room = count
    pos, sets = pos[:count], sets[:count]
    hits = [np.sort(pos[sets == j]).tolist() for j in range(len(key_sets))]
    return hits, [int(x) for x in nan_inf if x >= 0]


def scan_words(body: bytes | bytearray):
    """``_scan_chunks`` of ``body``; programs of SCAN_JIT_MIN_BYTES and more (the whole
    program's size inside :func:`program_size`) by the numba kernel of ``_scankernel.py``
    (the same words and bits; below that size numba's import costs more than it saves:
    docs/performance.md), from SCAN_JIT_MIN_BYTES_LOADED when numba is imported already
    (a compensation of that run used it), unless ``POSTPROC_NUMBA=0`` or numba cannot be
    loaded."""
    if _kernels(len(body)) is not None:
        return _scan_with_kernel(body)
    return _scan_chunks(body)


# The kernel can scan pieces of a text in threads (``threads``); measured on 60 MB it
# gains nothing (0.14-0.20 s on two threads against 0.14-0.16 s on one: the scan waits on
# memory), so one thread it is unless asked.
SCAN_THREADS = 1


def _scan_with_kernel(body: bytes | bytearray, threads: int | None = None):
    """The kernel's words of ``body``: pieces cut at line ends (a word never spans one)
    scanned in threads (the kernel runs without the GIL) into one set of arrays, each
    piece into its own stretch (room for piece // 2 + 1 words), then moved together."""
    b = np.frombuffer(body, dtype=np.uint8)
    b.flags.writeable = False  # the kernel's cached type (a bytearray's view is writable)
    threads = SCAN_THREADS if threads is None else threads
    cuts = [0]
    for t in range(1, threads):
        at = body.find(b"\n", b.size * t // threads)
        if at < 0 or at + 1 <= cuts[-1]:
            break
        cuts.append(at + 1)
    cuts.append(b.size)
    spans = list(zip(cuts[:-1], cuts[1:], strict=True))
    bases = np.cumsum([0] + [(hi - lo) // 2 + 1 for lo, hi in spans])
    total = int(bases[-1])  # pages never written cost no memory
    out = (np.empty(total, np.int64), np.empty(total, np.uint8), np.empty(total, np.float64),
           np.empty(total, np.int64), np.empty(total, np.int64))
    rows0 = [0]
    for lo, hi in spans[:-1]:
        rows0.append(rows0[-1] + int(np.count_nonzero(b[lo:hi] == 10)))

    def piece(j: int) -> int:
        lo, hi = spans[j]
        return _SCAN_KERNEL(b[lo:hi], _POW10, _CLASS, *out, int(bases[j]), lo, rows0[j])

    if len(spans) == 1:
        counts = [piece(0)]
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(len(spans)) as pool:
            counts = list(pool.map(piece, range(len(spans))))
    filled = 0
    for j, count in enumerate(counts):  # move each piece's words after the ones before
        if count and int(bases[j]) != filled:
            for arr in out:
                arr[filled:filled + count] = arr[int(bases[j]):int(bases[j]) + count]
        filled += count
    if filled == 0:
        return None
    return tuple(arr[:filled] for arr in out)


# byte classes of the scan (one table lookup per byte)
_DIGIT, _POINT, _UPPER, _NAME, _FILLER = 1, 2, 4, 8, 16
_CLASS = np.zeros(256, dtype=np.uint8)
_CLASS[48:58] = _DIGIT | _NAME
_CLASS[46] = _POINT | _NAME
_CLASS[65:91] = _UPPER | _NAME
_CLASS[97:123] = _NAME
_CLASS[95] = _NAME
_CLASS[1] = _FILLER


def _scan_chunks(body: bytes | bytearray):
    """Every address word of the program bytes ``body`` (comments blanked, 0x01 filler
    after a Sinumerik modulo prefix): (starts, letters, values, rows, lengths) over the W
    words, or None. A word: an upper-case letter not preceded by a letter, digit, ``_`` or
    ``.``, then (after any filler) a decimal number: optional sign, digits and points.

    Whole-text passes over the bytes (one class lookup per byte) find the words; the
    numbers are read as integers digit by digit over the (W, width) table of their bytes
    (``_read_numbers``), one column at a time."""
    b = np.frombuffer(body, dtype=np.uint8)
    n = b.size
    if n < 2:
        return None
    cls = _CLASS[b]
    numch = (cls & (_DIGIT | _POINT)) != 0
    start_ok = (cls & _UPPER) != 0
    start_ok[1:] &= (cls[:-1] & _NAME) == 0
    start_ok[-1] = False
    cand = np.flatnonzero(start_ok)
    if cand.size == 0:
        return None
    first = cand + 1
    if (cls & _FILLER).any():  # skip the 0x01 run after a letter (a blanked =AC( prefix)
        idx = np.arange(n, dtype=np.int64)
        filler = (cls & _FILLER) != 0
        nxt = np.minimum.accumulate(np.where(filler, n - 1, idx)[::-1])[::-1]
        first = nxt[first]
    lead = b[first]
    sign = (lead == 43) | (lead == 45)
    body_start = np.minimum(first + sign, n - 1)
    ok = numch[body_start]
    cand, first, sign, body_start = cand[ok], first[ok], sign[ok], body_start[ok]
    if cand.size == 0:
        return None
    negative = sign & (b[first] == 45)
    # end of each number: the first byte after body_start that is not a digit or point
    run_end = np.flatnonzero(numch[:-1] & ~numch[1:]) + 1
    if numch[-1]:
        run_end = np.append(run_end, n)
    end = run_end[np.searchsorted(run_end, body_start, side="right")]
    length = end - body_start
    value = _read_numbers(b, body_start, length)
    value = np.where(negative, -value, value)
    rows = np.searchsorted(np.flatnonzero(b == 10), cand)
    return cand, b[cand], value, rows, length + sign


def _read_numbers(b: np.ndarray, start: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Unsigned numbers (W,) of ``length[i]`` digits and points from ``b[start[i]]``:
    the digits read as one integer, divided by 10 to the number of digits after the first
    point (a second point is skipped, as a digit-less number is NaN and one longer than
    WIDTH characters inf). Up to 15 significant digits the result is the correctly rounded
    decimal (one exact integer, one division), what ``float()`` gives."""
    w = start.size
    value = np.full(w, np.nan)
    if w == 0:
        return value
    width = int(min(length.max(), WIDTH))
    padded = np.concatenate([b, np.zeros(width, dtype=np.uint8)])
    table = np.lib.stride_tricks.sliding_window_view(padded, width)[start].T  # (width, W)
    mantissa = np.zeros(w, dtype=np.int64)
    after = np.zeros(w, dtype=np.int64)  # digits after the first point
    seen_point = np.zeros(w, dtype=bool)
    digits = np.zeros(w, dtype=np.int64)
    for col in range(width):
        c = table[col]
        inside = col < length
        d = c.astype(np.int64) - 48
        is_digit = inside & (d >= 0) & (d <= 9)
        mantissa = np.where(is_digit, mantissa * 10 + d, mantissa)
        digits += is_digit
        after += is_digit & seen_point
        seen_point |= inside & (c == 46)
    value = mantissa / _POW10[np.clip(after, 0, WIDTH) + WIDTH]
    value = np.where(digits > 0, value, np.nan)
    return np.where(length > WIDTH, np.inf, value)


def _word_violations(machine, letters, values, row, word, digits, plane,
                     inverse_before: bool = False) -> tuple[list[Violation], bool]:
    """The violations of the words, and whether inverse time is in force after them
    (``inverse_before``: before them)."""
    ctrl = machine.controller
    out: list[Violation] = []
    char = {c: (letters == ord(c)) & word for c in "GFPSTHDNX"}

    def report(mask: np.ndarray, what) -> None:
        for i in np.flatnonzero(mask)[:3]:  # col: the token index, resolved by the caller
            out.append(Violation(int(row[i]) + 1, -int(i) - 1, what(i)))

    # dwell words: the F (Sinumerik) or P (Fanuc ms, LinuxCNC s) of a G4 block
    g4_rows = unique_ints(row[char["G"] & (values == 4)])
    in_g4 = np.isin(row, g4_rows)
    dwell_letter = {"sinumerik": "F", "fanuc": "P", "linuxcnc": "P"}.get(ctrl.dialect)
    scale = 1e-3 if ctrl.dialect == "fanuc" else 1.0
    if dwell_letter:
        dwell = char[dwell_letter] & in_g4
        report(dwell & ~((values * scale >= 0) & (values * scale <= ctrl.max_dwell)),
               lambda i: f"{dwell_letter}{_shown(values[i])} dwells {values[i] * scale:.6g}"
               f" s, outside 0..{ctrl.max_dwell:g} s ([controller] max_dwell)")
    else:
        dwell = np.zeros_like(word)
    # feeds: G94 mm/min up to the rapid or the largest feed; G93 inverse time
    feed = char["F"] & ~dwell
    modal = np.flatnonzero(char["G"] & ((values == 93) | (values == 94)))  # G93 / G94 words
    modes = np.concatenate([[inverse_before], values[modal] == 93])  # in force from each
    inverse = np.zeros(letters.size, dtype=bool)
    feeds = np.flatnonzero(feed)
    inverse[feeds] = modes[np.searchsorted(modal, feeds, side="right")]
    inverse_after = bool(modes[-1])
    top = max(ctrl.max_feed, ctrl.rapid_feed) * (1 + 1e-9) + 1.0
    inv_top = (ctrl.max_inverse_feed or MAX_INVERSE_FEED) * (1 + 1e-9) + 1e-3
    report(feed & ~inverse & ~((values > 0) & (values <= top)),
           lambda i: f"F{_shown(values[i])} is outside the feed range (0, {top - 1:g}] "
           "mm/min ([controller] max_feed, rapid_feed)")
    report(feed & inverse & ~((values > 0) & (values <= inv_top)),
           lambda i: f"F{_shown(values[i])} (inverse time) is outside (0, {inv_top:g}] 1/min")
    report(char["S"] & ~((values >= 0) & (values <= ctrl.max_spindle_speed)),
           lambda i: f"S{_shown(values[i])} is outside the spindle speed range 0.."
           f"{ctrl.max_spindle_speed:g} rpm ([controller] max_spindle_speed)")
    for c in "THD":
        whole = np.ones(letters.size, dtype=bool)
        at = np.flatnonzero(char[c])
        whole[at] = values[at] == np.round(values[at])
        report(char[c] & ~((values >= 0) & (values <= ctrl.max_tool_number) & whole),
               lambda i, c=c: f"{c}{_shown(values[i])} is outside the tool / offset numbers"
               f" 0..{ctrl.max_tool_number} ([controller] max_tool_number)")
    report(char["N"] & ~((values >= 0) & (values <= 99_999_999)),
           lambda i: f"N{_shown(values[i])} is outside the block numbers 0..99999999")
    report(word & (digits > WIDTH), lambda i: f"{chr(letters[i])}... a number of "
           f"{digits[i]} characters")
    # axis words: inside the travel (joint output, outside tilted work planes); tool-tip
    # coordinates (TCP output, a tilted plane's X Y Z) inside the machine's reach
    tcp = ctrl.output_mode == "tcp"
    in_plane = plane[np.minimum(row, plane.size - 1)] if plane.size else np.zeros_like(word)
    reach = _reach(machine)
    for axis in machine.axes:
        mask = (letters == ord(axis.letter)) & word
        if not mask.any():
            continue
        dec = ctrl.axis_decimals.get(axis.letter, axis.decimals)
        if dec is None:
            dec = ctrl.rotary_decimals if axis.rotary else ctrl.linear_decimals
        slack = 0.5 * 10.0 ** -dec + 1e-9
        if axis.rotary and axis.modulo:
            low, high = -360.0, 720.0  # a modulo word is the angle modulo 360
        elif axis.limits is not None:
            low, high = axis.limits
        elif axis.rotary:  # an endless axis: any number of turns, but not absurdly many
            low, high = -UNLIMITED_ROTARY_DEG, UNLIMITED_ROTARY_DEG
        else:
            low, high = -reach, reach
        strict = mask & ~in_plane if axis.rotary or not tcp else np.zeros_like(mask)
        loose = mask & ~strict
        report(strict & ~((values >= low - slack) & (values <= high + slack)),
               lambda i, a=axis, lo=low, hi=high: _axis_message(a, values[i], (lo, hi)))
        report(loose & ~((values >= -reach) & (values <= reach)),
               lambda i, a=axis: f"{a.letter}{_shown(values[i])} is beyond the machine's "
               f"reach +-{reach:g} mm")
    return out, inverse_after


def _reach(machine) -> float:
    """mm: a bound for tool-tip coordinates (TCP output, tilted planes): the travel plus the
    mount offsets; a coordinate beyond it cannot be reached by any pose."""
    total = 1000.0 + float(machine.tool_length)
    total += float(np.linalg.norm(machine.tool.gauge_point))
    total += float(np.linalg.norm(machine.workpiece.origin))
    for a in machine.axes:
        if not a.rotary:
            total += max(abs(a.limits[0]), abs(a.limits[1])) if a.limits else 1e5
    return total


def _axis_message(axis, value: float, limits) -> str:
    unit = "deg" if axis.rotary else "mm"
    return (f"{axis.letter}{_shown(value)} is outside the {axis.letter} travel "
            f"[{limits[0]:g}, {limits[1]:g}] {unit}")


def _shown(value: float) -> str:
    text = f"{value:.6g}"
    return text if len(text) <= 20 else text[:20] + "..."


def check_program(text: str | bytes, machine, toolpath: Toolpath, joints=None,
                  state: ScanState | None = None) -> dict[str, tuple[float, float]]:
    """Raise ``UserError`` at the CL line of the first block of ``text`` (or its UTF-8
    bytes) outside the profile's ranges (see ``program_violations``); else return the
    axis word ranges of ``scan_program``. ``state``: see ``scan_program``."""
    found, ranges = scan_program(text, machine, state)
    if not found:
        return ranges
    if not isinstance(text, str):
        text = bytes(text).decode("utf-8")
    first = found[0]
    lines = text.split("\n")
    block = lines[first.line - 1].strip() if first.line <= len(lines) else ""
    if len(block) > 60:
        block = block[:57] + "..."
    cl_line = cl_line_of(text, machine, toolpath, joints, first.line)
    more = f" [and {len(found) - 1} more]" if len(found) > 1 else ""
    raise UserError(f"program line {first.line} col {first.col} ({block!r}): "
                    f"{first.message}; no program written{more}",
                    _where(toolpath, cl_line))


def cl_line_of(text: str, machine, toolpath: Toolpath, joints, program_line: int) -> int:
    """The CL line a program line comes from: the CL move whose axis values a motion block
    at or after it states (a block written before a move belongs to it), else the last
    one before it. Read back block by block: only used to report a violation."""
    lines = np.asarray(toolpath.lines)
    if not len(lines):
        return 1
    try:
        from postproc.emit.readback import read_program

        rb = read_program(text, machine)
    except Exception:  # noqa: BLE001 - a program we cannot read back: the nearest guess
        return int(lines[-1])
    if joints is None or not len(rb):
        return int(lines[min(len(lines) - 1, 0)])
    q = np.asarray(joints.joints, dtype=float)
    rotary = np.asarray(rb.rotary, dtype=bool)
    target = np.where(rotary[None, :], np.degrees(q), q)
    got = np.asarray(rb.values, dtype=float)
    modulo = np.array([a.modulo for a in machine.axes], dtype=bool)
    target[:, modulo] %= 360.0
    got = got.copy()
    got[:, modulo] %= 360.0
    after = np.flatnonzero(rb.line >= program_line)
    before = np.flatnonzero(rb.line < program_line)[::-1]
    for rows in (after, before):
        for r in rows[:2000]:
            if not np.all(np.isfinite(got[r])):
                continue
            dist = np.max(np.abs(target - got[r][None, :]), axis=1)
            best = int(np.argmin(dist))
            if dist[best] <= 2e-3:
                return int(lines[best])
    return int(lines[0])
