"""The CL machine state: statements in, toolpath arrays and events out.

Holds the modal state (position, tool axis, feed, one-shot RAPID, cycle, units, frame,
pending arc) and accumulates the moves in numpy chunks. Problems are raised as
:class:`LineError` (the reader turns them into located ``UserError``s).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from postproc.diagnostics import Diagnostics
from postproc.parse import records as rec
from postproc.parse import statements as st
from postproc.parse.arcmoves import ArcBatch, ArcMoves, Fallback  # noqa: F401  (re-exported)
from postproc.parse.modal import (  # noqa: F401  (LineError: re-exported)
    AXIS_TOLERANCE,
    INCH,
    INERT,
    LineError,
    ModalStatements,
)

# the move kinds as plain ints for numpy: an IntEnum scalar makes numpy fill or compare
# through int64 (4-15x slower per call; the same values)
_RAPID, _FEED, _ARC, _CYCLE = (int(k) for k in (rec.MoveKind.RAPID, rec.MoveKind.FEED,
                                                rec.MoveKind.ARC, rec.MoveKind.CYCLE))


class Interpreter(ArcMoves, ModalStatements):
    def __init__(self, *, diag: Diagnostics, policy: str, arc_convention: str,
                 normalize_axes: bool, chord_tolerance: float, cam_system: str | None,
                 units: str, units_explicit: bool, msys: str = "first"):
        self.diag = diag
        self.policy = policy
        self.arc_convention = arc_convention
        self.normalize_axes = normalize_axes
        self.chord_tolerance = chord_tolerance
        self.cam_system = cam_system
        self.units = units
        self.scale = INCH if units == "inch" else 1.0
        self.units_explicit = units_explicit
        self.where = None  # callable(line) -> Location, set by the reader
        self._buffer: list | None = None
        self.catia_rows: list[list[float]] | None = None  # rows of a $$*CATIA0 matrix
        self.catia_line = 0
        self.catia_label = False  # the name line between the marker and the rows was seen
        self.catia_first: np.ndarray | None = None  # the first CATIA0 matrix (4, 4), mm
        # modal state (world frame, mm)
        self.pos: np.ndarray | None = None
        self.axis = np.array([0.0, 0.0, 1.0])
        self.feed = math.nan
        self.pending_pr: st.Fedrat | None = None  # a per-revolution feed before any speed
        self.rapid = False
        self.multax: bool | None = None
        self.cycle: rec.CycleStart | None = None
        self.cycle_feed = math.nan
        self.rpm: float | None = None
        self.spindle_dir = "CW"
        self.spindle_on = False
        self.msys_r: np.ndarray | None = None  # MCS -> world rotation
        self.msys_o = np.zeros(3)  # MCS origin in the program frame, mm
        self.msys_mode = msys  # "first" or "absolute"
        self.msys_first: tuple[np.ndarray, np.ndarray] | None = None  # program frame
        self.pending_arc: st.Stmt | None = None
        self.tool_name: str | None = None
        self.geometry: dict[str, float | None] = {}
        self.last_toolchange: int | None = None  # index into events
        self.start: tuple[float, ...] | None = None
        self.part_name: str | None = None
        # output
        self.count = 0
        self.chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        # (lo, hi) (3,) of the positions of chunks taken out by :meth:`take`, or None
        self.taken_span: tuple[np.ndarray, np.ndarray] | None = None
        self.events: list[rec.Event] = []
        self.arcs: list[rec.Arc] = []
        self.large_sweeps = 0
        self.plain_arcs = 0
        self.feedless = 0  # feed moves with no FEDRAT before them
        self.feedless_line: int | None = None
        self.fast_cut: tuple[float, float, float, int] | None = None  # m/min, d, rpm, line

    # --- helpers ----------------------------------------------------------------------
    def _warn_once(self, key: str, message: str, line: int, order: int | None = None) -> None:
        """Warn once per ``key`` at ``line``. Inside a batch the warning is held back and
        sorted by ``order`` (default ``line``): the line whose statement a line-by-line
        read would be at when it warns (an arc warns at the GOTO that ends it)."""
        if self._buffer is not None:
            self._buffer.append((line if order is None else order, line, key, message))
            return
        if self.diag.warned(key):  # counted only: no location to build
            self.diag.warn_once(key, message)
            return
        self.diag.warn_once(key, message, self.where(line) if self.where else None)

    def snapshot(self) -> tuple:
        """State to :meth:`restore` if a batch of statements fails; warnings are held back
        until :meth:`commit` (so that a failed batch re-run line by line reports exactly
        what reading it line by line reports)."""
        self._buffer = []
        return (dict(self.__dict__), len(self.events), len(self.chunks), len(self.arcs))

    def restore(self, snap: tuple) -> None:
        state, n_events, n_chunks, n_arcs = snap
        del self.events[n_events:]
        del self.chunks[n_chunks:]
        del self.arcs[n_arcs:]
        self.__dict__.update(state)
        self._buffer = None

    def commit(self) -> None:
        """Emit the held-back warnings in line order (the order of a line-by-line read)."""
        buffer, self._buffer = self._buffer, None
        for _, line, key, message in sorted(buffer or (), key=lambda w: w[0]):
            self._warn_once(key, message, line)

    def _event(self, event_type, line: int, **kw) -> None:
        self.events.append(event_type(index=self.count, line=line, **kw))

    def _hazard(self, major: str, line: int, reason: str) -> None:
        if self.policy == "lenient":
            self._warn_once(f"hazard:{major}", f"{reason}; skipped (--lenient): the "
                            "output will differ from the CAM system's path here", line)
            return
        raise LineError(f"{reason} (use --lenient to skip it with a warning)", line)

    def _to_world_points(self, p: np.ndarray) -> np.ndarray:
        """(n, 3) file-frame points in file units -> world mm."""
        p = p * self.scale if self.scale != 1.0 else p.copy()
        if self.msys_r is not None:
            p = self.msys_o[None, :] + _rotate(p, self.msys_r)
        return p

    def _to_world_vectors(self, v: np.ndarray) -> np.ndarray:
        return _rotate(v, self.msys_r) if self.msys_r is not None else v

    def _check_axes(self, ax: np.ndarray, lines: np.ndarray, first_arg: int) -> np.ndarray:
        """Validate (n, 3) tool axes; returns them (normalised under ``normalize_axes``)."""
        norms = np.sqrt(np.einsum("ij,ij->i", ax, ax))
        if (np.abs(norms - 1.0) <= AXIS_TOLERANCE).all():
            return ax  # all unit vectors (a zero or NaN one fails this: the checks below)
        zero = norms < 1e-9
        if zero.any():
            k = int(np.argmax(zero))
            raise LineError("the tool axis (i,j,k) is a zero vector", int(lines[k]), first_arg)
        off = np.abs(norms - 1.0) > AXIS_TOLERANCE
        if off.any():
            k = int(np.argmax(off))
            if not self.normalize_axes:
                raise LineError(
                    f"the tool axis (i,j,k) is not a unit vector (length {norms[k]:.9g}); "
                    "use --normalize-axes to normalise such axes with a warning",
                    int(lines[k]), first_arg)
            self._warn_once("normalize", f"tool axes that are not unit vectors were "
                            f"normalised (first: length {norms[k]:.9g})", int(lines[k]))
            big = np.abs(ax).max(axis=1, keepdims=True)  # scale first: no overflow
            unit = ax / big
            ax = unit / np.sqrt(np.einsum("ij,ij->i", unit, unit))[:, None]
        return ax

    def _append(self, pos, axes, feeds, kinds, lines) -> None:
        self.chunks.append((pos, axes, feeds, kinds, lines))
        self.count += len(pos)
        self.pos = pos[-1].copy()
        self.axis = axes[-1].copy()

    def _motion_kind(self) -> tuple[int, float]:
        if self.cycle is not None:
            return _CYCLE, (self.cycle_feed if math.isfinite(self.cycle_feed)
                                        else self.feed)
        return _FEED, self.feed

    def _before_motion(self, line: int, what: str) -> None:
        if self.pending_arc is not None:
            raise LineError(f"the CIRCLE/MOVARC on line {self.pending_arc.line} is not "
                            f"followed by its GOTO ({what} comes first)",
                            self.pending_arc.line)

    # --- motion -----------------------------------------------------------------------
    def goto_block(self, values: np.ndarray, counts: np.ndarray, lines: np.ndarray,
                   inline: list | tuple = (), arc_batch: ArcBatch | None = None) -> None:
        """Moves from GOTO values (n, 6) (NaN axes where ``counts`` is 3), from ``lines``.

        ``inline``: (row, statement) pairs of RAPID, FEDRAT, ``$$``, arc and event
        statements that came before GOTO row ``row`` (``row == n``: after the last);
        applied in order. ``arc_batch``: more arcs, read from the text as arrays (each
        before a GOTO row ``< n``)."""
        if self.pending_arc is not None:
            if arc_batch is not None:
                if (arc_batch.rows == 0).any():
                    raise Fallback  # an arc before the pending arc's GOTO: line by line
                arc_batch = replace(arc_batch, rows=arc_batch.rows - 1)
            k = 0
            while k < len(inline) and inline[k][0] == 0:
                self.dispatch(inline[k][1])
                k += 1
            self._arc_end(values[0], int(counts[0]), int(lines[0]))
            inline = [(r - 1, s) for r, s in inline[k:]]
            if len(values) == 1:
                for _, s in inline:
                    self.dispatch(s)
                return
            values, counts, lines = values[1:], counts[1:], lines[1:]
        if self.pending_pr is not None:
            self._resolve_feed()
        n = len(values)
        arcs = [(r, x) for r, x in inline if isinstance(x, (st.Movarc, st.Circle))]
        trailing = None
        if arcs:
            inline = [(r, x) for r, x in inline if not isinstance(x, (st.Movarc, st.Circle))]
            if arcs[-1][0] == n:  # an arc after the last GOTO: it ends in the next run
                trailing = arcs.pop()[1]
                if (arcs and arcs[-1][0] == n) or (inline and inline[-1][1].line > trailing.line):
                    raise Fallback  # statements after it: line by line
        if arcs:
            arc_batch = ArcBatch.concat(ArcBatch.of([r for r, _ in arcs], [x for _, x in arcs]),
                                        arc_batch)
        has_axis = counts == 6
        if self.multax is False and has_axis.any():
            self._warn_once("multax-off", "GOTO with 6 values under MULTAX/OFF: read as "
                            "point and tool axis", int(lines[np.argmax(has_axis)]))
        pos = self._to_world_points(values[:, :3])
        axes = np.empty((n, 3))
        if has_axis.all():
            axes[:] = self._to_world_vectors(self._check_axes(values[:, 3:], lines, 3))
        elif has_axis.any():
            given = self._to_world_vectors(self._check_axes(values[has_axis, 3:],
                                                            lines[has_axis], 3))
            idx = np.where(has_axis, np.arange(n), -1)
            np.maximum.accumulate(idx, out=idx)
            rank = np.cumsum(has_axis) - 1  # row -> index into ``given``
            axes[:] = self.axis
            filled = idx >= 0
            axes[filled] = given[rank[idx[filled]]]
        else:
            axes[:] = self.axis
        kind, feed = self._motion_kind()
        kinds = np.full(n, kind, dtype=np.uint8)
        feeds = np.full(n, feed)
        if self.rapid:
            kinds[0] = _RAPID
            self.rapid = False
        first = np.arange(n + 1)  # index of each GOTO row's first move (row n: the end)
        expanded = None
        if arc_batch is not None:
            expanded = self._block_arcs(arc_batch, pos, axes, lines, kinds, inline)
            first = expanded[0]
        fixed_feed = kind == rec.MoveKind.CYCLE and math.isfinite(self.cycle_feed)
        for row, s in inline:
            if isinstance(s, st.Rapid):
                if row < n:
                    kinds[row] = _RAPID
                else:
                    self.rapid = True
            elif isinstance(s, st.Generic | st.Coolnt):
                if isinstance(s, st.Coolnt) or s.major not in INERT:
                    # a pass-through or coolant event before this row's first move
                    base = self.count
                    self.count = base + int(first[row])
                    try:
                        self.dispatch(s)
                    finally:
                        self.count = base
            elif isinstance(s, st.Fedrat):
                self.fedrat(s)
                if self.pending_pr is not None and row < n:
                    self._resolve_feed()
                if not fixed_feed and row < n:
                    feeds[row:] = self.feed
            else:
                self.events.append(rec.Comment(index=self.count + int(first[row]), line=s.line,
                                               text=s.text, source=s.source))
        rapid = kinds == _RAPID
        feeds[rapid] = math.nan
        if kind == rec.MoveKind.FEED:
            unknown = np.isnan(feeds) & ~rapid
            if expanded is not None:
                unknown[expanded[1]] = False  # arcs are not counted as feedless moves
            if unknown.any():
                if self.feedless_line is None:
                    self.feedless_line = int(lines[np.argmax(unknown)])
                self.feedless += int(unknown.sum())
        lines = np.asarray(lines, dtype=np.int32)
        if expanded is None:
            self._append(pos, axes, feeds, kinds, lines)
            if trailing is not None:
                self.dispatch(trailing)
            return
        _, rows, pts, pt_axes, counts, records, arc_lines = expanded
        total = int(first[n])
        start_index = self.count
        per_row = np.diff(first)  # moves of each GOTO row
        is_arc = np.zeros(n, dtype=bool)
        is_arc[rows] = True
        on_arc = np.repeat(is_arc, per_row)
        out_pos = np.repeat(pos, per_row, axis=0)
        out_axes = np.repeat(axes, per_row, axis=0)
        out_pos[on_arc] = pts
        out_axes[on_arc] = pt_axes
        out_kinds = np.repeat(kinds, per_row)
        out_kinds[on_arc] = _ARC
        out_lines = np.repeat(lines, per_row)
        out_lines[on_arc] = np.repeat(arc_lines, counts)
        out_lines[first[rows] + counts - 1] = lines[rows]
        self._append(out_pos, out_axes, np.repeat(feeds, per_row), out_kinds, out_lines)
        assert len(out_pos) == total
        self.arcs.extend(records(start_index + first[rows]))
        if trailing is not None:
            self.dispatch(trailing)

    def _block_arcs(self, arcs: ArcBatch, pos, axes, lines, kinds, inline):
        """The arcs of a GOTO run, each ending at its GOTO row: expanded at once.

        Returns (first move index of every row (n+1,), arc rows, points, axes, counts,
        records, arc lines); raises :class:`Fallback` for what only the line-by-line path
        handles (a RAPID, cycle or RAPID before an arc, two arcs at one GOTO, odd forms)."""
        n = len(pos)
        rows = arcs.rows
        rapid_rows = {r for r, x in inline if isinstance(x, st.Rapid)}
        if (self.cycle is not None or (rows[0] == 0 and self.pos is None)
                or np.any(np.diff(rows) <= 0) or not arcs.plain.all()
                or (kinds[rows] == _RAPID).any()
                or (rapid_rows and rapid_rows.intersection(rows.tolist()))):
            raise Fallback
        prev = rows - 1
        starts = pos[np.maximum(prev, 0)]
        start_axes = axes[np.maximum(prev, 0)]
        if rows[0] == 0:
            starts[0] = self.pos
            start_axes[0] = self.axis
        pts, pt_axes, counts, records = self._arc_rows(arcs, starts, pos[rows], start_axes,
                                                       axes[rows], lines[rows])
        per_row = np.ones(n, dtype=np.int64)
        per_row[rows] = counts
        first = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(per_row, out=first[1:])
        arc_lines = arcs.lines.astype(np.int32)
        return first, rows, pts, pt_axes, counts, records, arc_lines

    def goto(self, s: st.Goto) -> None:
        vals = s.values
        if len(vals) in (3, 6):
            row = np.full((1, 6), np.nan)
            row[0, : len(vals)] = vals
            self.goto_block(row, np.array([len(vals)]), np.array([s.line]))
            return
        # multi-point GOTO: 3k values (MULTAX/OFF) or 6k values (MULTAX/ON)
        width = 6 if self.multax else 3
        if self.multax is None and len(vals) % 6 == 0:
            raise LineError(f"GOTO with {len(vals)} values is ambiguous (points with or "
                            "without axes): the file gives no MULTAX/ON or OFF", s.line)
        if len(vals) % width:
            raise LineError(f"GOTO with {len(vals)} values does not fit MULTAX/"
                            f"{'ON' if self.multax else 'OFF'} ({width} per point)", s.line)
        pts = np.array(vals).reshape(-1, width)
        rows = np.full((len(pts), 6), np.nan)
        rows[:, :width] = pts
        self.goto_block(rows, np.full(len(pts), width), np.full(len(pts), s.line))

    def from_(self, s: st.From) -> None:
        self._before_motion(s.line, "FROM")
        p = self._to_world_points(np.array([s.values[:3]]))[0]
        if len(s.values) == 6:
            a = self._check_axes(np.array([s.values[3:]]), np.array([s.line]), 3)
            self.axis = self._to_world_vectors(a)[0]
        self.pos = p
        self.start = (*map(float, p), *map(float, self.axis))

    def gohome(self, s: st.GoHome) -> None:
        self._before_motion(s.line, "GOHOME")
        if s.values:
            vals = s.values
        elif self.start is not None:
            vals = None
        else:
            self._hazard("GOHOME", s.line, "GOHOME without a point, and no FROM point")
            return
        if vals is None:
            pos = np.array([self.start[:3]])
            axes = np.array([self.start[3:]])
        else:
            pos = self._to_world_points(np.array([vals[:3]]))
            if len(vals) == 6:
                a = self._check_axes(np.array([vals[3:]]), np.array([s.line]), 3)
                axes = self._to_world_vectors(a)
            else:
                axes = self.axis[None, :].copy()
        self.rapid = False
        if self.pending_pr is not None:
            self._resolve_feed()
        self._append(pos, axes, np.array([math.nan]), np.array([_RAPID], np.uint8),
                     np.array([s.line], np.int32))

    def rapid_(self, s: st.Rapid) -> None:
        self._before_motion(s.line, "RAPID")
        self.rapid = True

    # --- modal, non-motion ------------------------------------------------------------
    def dispatch(self, s: st.Stmt) -> None:
        handler = _HANDLERS.get(type(s))
        if handler is None:
            raise AssertionError(f"no handler for {type(s).__name__}")
        handler(self, s)

    # --- the end ------------------------------------------------------------------------
    def check_complete(self) -> None:
        """Raise for a statement left open at the end of the file, or for a coordinate
        that overflowed (a number near 1e308 scaled by the units or a frame)."""
        if self.pending_arc is not None:
            raise LineError("the file ends before the GOTO that ends this arc",
                            self.pending_arc.line)
        _check_overflow(self.chunks)

    def _check_inch_plausible(self) -> None:
        evidence = _inch_evidence(self.fast_cut, self.chunks, self.taken_span)
        if evidence:
            self.diag.warn("the file says UNITS/INCHES but its data look like millimetres: "
                           + "; ".join(evidence) + ". The file's units are followed: check "
                           "UNITS and the CAM system's output units", None)

    def take(self) -> tuple[np.ndarray, ...] | None:
        """The moves read since the last call, taken out of the chunks (positions, axes,
        feeds, kinds, lines; None: none), after :meth:`check_complete`'s overflow check
        of them; the file's span is kept for the inch check of :meth:`finish`."""
        if not self.chunks:
            return None
        chunks, self.chunks = self.chunks, []
        _check_overflow(chunks)
        parts = [list(c) for c in chunks]
        del chunks
        got = (_concat(parts, 0), _concat(parts, 1), _concat(parts, 2),
               _concat(parts, 3).astype(np.uint8, copy=False),
               _concat(parts, 4).astype(np.int32, copy=False))
        if len(got[0]):
            span = (got[0].min(axis=0), got[0].max(axis=0))
            if self.taken_span is not None:
                span = (np.minimum(span[0], self.taken_span[0]),
                        np.maximum(span[1], self.taken_span[1]))
            self.taken_span = span
        return got

    def finish(self, source: str) -> rec.Toolpath:
        """The toolpath (call :meth:`check_complete` first)."""
        if self.feedless:
            self._warn_once("no-feed", f"{self.feedless} feed move(s) before any FEDRAT: "
                            "their feed is unknown (NaN)", self.feedless_line)
        if self.plain_arcs >= 4 and self.large_sweeps * 2 > self.plain_arcs:
            self.diag.warn(f"{self.large_sweeps} of {self.plain_arcs} arcs sweep more than "
                           f"180 degrees with the {self.arc_convention} direction convention: "
                           "check --arc-convention", None)
        if self.units == "inch":
            self._check_inch_plausible()
        if self.chunks:
            chunks = [list(c) for c in self.chunks]  # fields dropped as they are joined
            self.chunks = []
            pos = _concat(chunks, 0)
            axes = _concat(chunks, 1)
            feeds = _concat(chunks, 2)
            kinds = _concat(chunks, 3).astype(np.uint8, copy=False)
            lines = _concat(chunks, 4).astype(np.int32, copy=False)
        else:
            pos = np.zeros((0, 3))
            axes = np.zeros((0, 3))
            feeds = np.zeros(0)
            kinds = np.zeros(0, np.uint8)
            lines = np.zeros(0, np.int32)
        return rec.Toolpath(
            source=source, positions=pos, axes=axes, feeds=feeds, kinds=kinds, lines=lines,
            events=tuple(self.events), arcs=tuple(self.arcs), start=self.start,
            part_name=self.part_name, units=self.units, cam_system=self.cam_system)


def _check_overflow(chunks) -> None:
    """LineError at the first move of ``chunks`` whose coordinate or feed overflowed."""
    for pos, axes, feeds, _kinds, lines in chunks:
        if np.isfinite(pos).all() and np.isfinite(axes).all() and not np.isinf(feeds).any():
            continue  # the usual case, without the row-wise reductions
        bad = ~(np.isfinite(pos).all(axis=1) & np.isfinite(axes).all(axis=1)
                & ~np.isinf(feeds))
        if bad.any():
            raise LineError("a coordinate or feed is out of range (overflow)",
                            int(lines[np.argmax(bad)]))


def _rotate(v: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``v @ r.T`` for (n, 3) rows, written out so that a row gives the same bits alone or
    among many (a BLAS product may sum in another order for larger n)."""
    return v[:, 0:1] * r[:, 0] + v[:, 1:2] * r[:, 1] + v[:, 2:3] * r[:, 2]


#: above these, inch data are plainly millimetres: cutting speed (m/min), part size (mm)
IMPLAUSIBLE_CUTTING_SPEED = 3000.0
IMPLAUSIBLE_SPAN = 2500.0


def _inch_evidence(fast_cut, chunks, taken=None) -> list[str]:
    """Why a file that says inches looks like millimetres (empty: it does not);
    ``taken``: (lo, hi) of the positions already taken out of the chunks."""
    evidence = []
    if fast_cut is not None and fast_cut[0] > IMPLAUSIBLE_CUTTING_SPEED:
        speed, d, rpm, line = fast_cut
        evidence.append(f"a {d:g} in cutter at {rpm:g} rpm (line {line}) would cut at "
                        f"{speed:,.0f} m/min ({speed / INCH:,.0f} m/min if the data are mm)")
    if chunks or taken is not None:
        spans = [(c[0].min(axis=0), c[0].max(axis=0)) for c in chunks if len(c[0])]
        if taken is not None:
            spans.append(taken)
        lo = np.min([a for a, _ in spans], axis=0) if spans else np.zeros(3)
        hi = np.max([b for _, b in spans], axis=0) if spans else np.zeros(3)
        span = hi - lo
        k = int(np.argmax(span))
        if span[k] > IMPLAUSIBLE_SPAN:
            evidence.append(f"the path spans {span[k] / 1000:,.1f} m in {'XYZ'[k]} "
                            f"({span[k] / INCH:,.0f} mm if the data are mm)")
    return evidence


def _concat(chunks: list[list], k: int) -> np.ndarray:
    """Concatenate field ``k`` of the chunks and drop it from them (peak memory: the
    chunks and the whole arrays are held together one field at a time)."""
    parts = [c[k] for c in chunks]
    for c in chunks:
        c[k] = None
    return np.concatenate(parts)


_HANDLERS = {
    st.Goto: Interpreter.goto,
    st.From: Interpreter.from_,
    st.GoHome: Interpreter.gohome,
    st.Rapid: Interpreter.rapid_,
    st.Fedrat: Interpreter.fedrat,
    st.Spindl: Interpreter.spindl,
    st.LoadTool: Interpreter.load_tool,
    st.SelectTool: Interpreter._select,
    st.ToolGeometry: Interpreter.tool_geometry,
    st.Tlaxis: Interpreter.tlaxis,
    st.Multax: Interpreter._multax,
    st.Coolnt: Interpreter.coolnt,
    st.Circle: Interpreter.circle,
    st.Movarc: Interpreter.movarc,
    st.Cycle: Interpreter.cycle_,
    st.Units: Interpreter.units_,
    st.Text: Interpreter.text,
    st.ToolPathStart: Interpreter.tool_path,
    st.Msys: Interpreter.msys,
    st.Csys: Interpreter.csys,
    st.Rotabl: Interpreter._rotabl,
    st.Delay: Interpreter._delay,
    st.Stop: Interpreter._stop,
    st.Bare: Interpreter._bare,
    st.Generic: Interpreter.unknown,
    st.CommentStmt: Interpreter.comment,
    st.Structured: Interpreter.structured,
}
