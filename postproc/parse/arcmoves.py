"""CIRCLE/MOVARC statements and their expansion into moves, one arc or many at once.

:class:`ArcMoves` is a mixin of :class:`~postproc.parse.interpret.Interpreter`. An arc is
bound to the GOTO that follows it (its end point). :meth:`ArcMoves._arc_rows` expands any
number of arcs in numpy (geometry, warnings, chord-tolerance points, blended axes); the
line-by-line path calls it with one arc and the GOTO runs of the fast lane with all the
arcs of the run, so both give the same bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from postproc.parse import records as rec
from postproc.parse import statements as st
from postproc.parse.arcs import (
    MAX_ARC_POINTS,
    TWO_PI,
    ArcError,
    arc_geometry_rows,
    arc_points_rows,
    interpolate_axes_rows,
    norms,
    segment_counts,
)
from postproc.parse.modal import LineError

_CIRCLE_WORDS = {"CLOCKWISE", "COUNTERCLOCKWISE", "CLW", "CCLW"}


class Fallback(Exception):
    """A batch the vectorised path leaves to the line-by-line path (rare forms)."""


@dataclass(frozen=True)
class ArcBatch:
    """``m`` CIRCLE/MOVARC statements as arrays, one row per arc in line order.

    Built from records (:meth:`of`) or straight from the text of a run of plain lines
    (:func:`postproc.parse.fastlane.arc_text`: no record per arc)."""

    rows: np.ndarray  # (m,) int64: the GOTO row (of its run) that ends each arc
    lines: np.ndarray  # (m,) int64: physical line of each statement
    values: np.ndarray  # (m, 7) float64, file units: centre, axis, radius (NaN: none given)
    nvalues: np.ndarray  # (m,) int64: numbers the statement gave (CIRCLE 6, 7 or 11)
    movarc: np.ndarray  # (m,) bool: MOVARC (else CIRCLE)
    angle: np.ndarray  # (m,) float64, degrees (MOVARC; 0 for CIRCLE)
    times: np.ndarray  # (m,) float64: full turns (TIMES,n; else 0)
    has_times: np.ndarray  # (m,) bool: a TIMES word was given
    plain: np.ndarray  # (m,) bool: a form ``circle``/``movarc`` accept as it is
    words: tuple | None = None  # (m,) tuples of CIRCLE minor words; None: none has any

    @classmethod
    def of(cls, rows, stmts: list) -> ArcBatch:
        """The batch of records ``stmts`` (Circle/Movarc) ending at GOTO ``rows``."""
        m = len(stmts)
        values = np.full((m, 7), np.nan)
        nvalues = np.zeros(m, dtype=np.int64)
        movarc = np.zeros(m, dtype=bool)
        angle = np.zeros(m)
        times = np.zeros(m)
        has_times = np.zeros(m, dtype=bool)
        plain = np.zeros(m, dtype=bool)
        words = []
        for j, s in enumerate(stmts):
            v = s.values[:7]
            values[j, :len(v)] = v
            nvalues[j] = len(s.values)
            if isinstance(s, st.Movarc):
                movarc[j] = True
                angle[j] = s.angle
                words.append(())
            else:
                words.append(s.words)
                if s.times is not None:
                    has_times[j] = True
                    times[j] = s.times
            plain[j] = ArcMoves.plain_arc(s)
        return cls(np.asarray(rows, dtype=np.int64),
                   np.array([s.line for s in stmts], dtype=np.int64), values, nvalues, movarc,
                   angle, times, has_times, plain, tuple(words) if any(words) else None)

    @staticmethod
    def concat(a: ArcBatch | None, b: ArcBatch | None) -> ArcBatch | None:
        """The arcs of both, in line order."""
        if a is None or b is None:
            return a if b is None else b
        order = np.argsort(np.concatenate([a.lines, b.lines]), kind="stable")
        words = None
        if a.words is not None or b.words is not None:
            both = (a.words or ((),) * len(a.lines)) + (b.words or ((),) * len(b.lines))
            words = tuple(both[k] for k in order.tolist())
        return ArcBatch(*(np.concatenate([x, y])[order] for x, y in (
            (a.rows, b.rows), (a.lines, b.lines), (a.values, b.values),
            (a.nvalues, b.nvalues), (a.movarc, b.movarc), (a.angle, b.angle),
            (a.times, b.times), (a.has_times, b.has_times), (a.plain, b.plain))), words)


def arc_records(lines, center, axis, radius, sweep, counts, start_indices) -> list[rec.Arc]:
    """:class:`rec.Arc` records of ``m`` expanded arcs (arrays (m,) and (m, 3)); each
    built without the frozen ``__init__`` (the same fields, about 5x faster)."""
    out = []
    new = object.__new__
    set_dict = object.__setattr__  # the instance dict in one step (a frozen record)
    Arc = rec.Arc
    for ln, c, a, r, sw, k, s0 in zip(lines.tolist(), map(tuple, center.tolist()),
                                      map(tuple, axis.tolist()), radius.tolist(),
                                      sweep.tolist(), counts.tolist(),
                                      np.asarray(start_indices).tolist(), strict=True):
        arc = new(Arc)
        set_dict(arc, "__dict__", {"line": ln, "center": c, "axis": a, "radius": r,
                                   "sweep": sw, "start_index": s0, "end_index": s0 + k - 1})
        out.append(arc)
    return out


class ArcMoves:
    """Arc handlers of the interpreter."""

    # --- statements ------------------------------------------------------------------
    def circle(self, s: st.Circle) -> None:
        self._before_motion(s.line, "another CIRCLE")
        if self.pos is None:
            raise LineError("CIRCLE before any position: the arc has no start point", s.line)
        n = len(s.values)
        if n not in (6, 7, 11):
            self._hazard("CIRCLE", s.line, f"unknown CIRCLE form with {n} numbers (expected "
                         "6 (SOLIDWORKS), 7 (Creo/CAMWorks) or 11 (NX))")
            return
        unknown = set(s.words) - {"TIMES"} - _CIRCLE_WORDS
        if unknown:
            self._hazard("CIRCLE", s.line, f"unknown CIRCLE minor word {sorted(unknown)[0]}")
            return
        self.pending_arc = s

    def movarc(self, s: st.Movarc) -> None:
        self._before_motion(s.line, "another MOVARC")
        if self.pos is None:
            raise LineError("MOVARC before any position: the arc has no start point", s.line)
        if not s.angle > 0:
            raise LineError("MOVARC needs a positive ANGLE", s.line)
        self.pending_arc = s

    @staticmethod
    def plain_arc(s: st.Stmt) -> bool:
        """True if ``s`` is an arc that :meth:`circle`/:meth:`movarc` accept as it is."""
        if isinstance(s, st.Movarc):
            return s.angle > 0
        return (isinstance(s, st.Circle) and len(s.values) in (6, 7, 11)
                and not set(s.words) - {"TIMES"} - _CIRCLE_WORDS)

    # --- one arc (line by line) -------------------------------------------------------
    def _arc_end(self, row: np.ndarray, count: int, goto_line: int) -> None:
        s = self.pending_arc
        self.pending_arc = None
        if self.pending_pr is not None:
            self._resolve_feed()
        end = self._to_world_points(row[None, :3])
        if count == 6:
            a = self._check_axes(row[None, 3:6], np.array([goto_line]), 3)
            end_axis = self._to_world_vectors(a)
        else:
            end_axis = self.axis[None, :]
        if self.rapid:
            self._warn_once("rapid-arc", "RAPID before an arc: the arc is cut at the feed",
                            s.line)
            self.rapid = False
        pts, axes, counts, records = self._arc_rows(
            ArcBatch.of([0], [s]), self.pos[None, :], end, self.axis[None, :], end_axis,
            np.array([goto_line]))
        k = len(pts)
        lines = np.full(k, s.line, dtype=np.int32)
        lines[-1] = goto_line
        start_index = self.count
        self._append(pts, axes, np.full(k, self.feed), np.full(k, int(rec.MoveKind.ARC), np.uint8),
                     lines)
        self.arcs.extend(records(np.array([start_index])))

    # --- many arcs ----------------------------------------------------------------------
    def _arc_rows(self, arcs: ArcBatch, starts: np.ndarray, ends: np.ndarray,
                  start_axes: np.ndarray, end_axes: np.ndarray, end_lines: np.ndarray):
        """Expand the ``m`` arcs of ``arcs`` (world-frame ``starts``/``ends`` and tool axes
        (m, 3); ``end_lines`` (m,): the line of each one's GOTO, where a line-by-line read
        warns about it).

        Returns the points (sum(counts), 3), their tool axes, ``counts`` (m,) and a
        function ``(start_indices (m,)) -> list[Arc]`` for the records. Warnings as line
        by line (the first offender of each kind); errors raise :class:`LineError`."""
        lines = arcs.lines
        is_movarc = arcs.movarc
        vals = arcs.values
        center = self._to_world_points(vals[:, :3])
        raw_axis = vals[:, 3:6]
        norm = norms(raw_axis)
        zero = norm < 1e-9
        if zero.any():
            raise LineError("the arc axis is a zero vector", int(lines[np.argmax(zero)]), 3)
        off = np.abs(norm - 1.0) > 1e-4
        if off.any():
            j = int(np.argmax(off))
            self._warn_once("arc-axis", "arc axis is not a unit vector; normalised",
                            int(lines[j]), order=int(end_lines[j]))
        axis = self._to_world_vectors(raw_axis / norm[:, None])
        given_r = vals[:, 6] * self.scale
        turns = arcs.times.copy()
        nx = self.arc_convention == "nx"
        auto = self.arc_convention == "auto"
        # NX: clockwise about (i,j,k); "auto": the 11-number (NX) form is
        clockwise = ~is_movarc & (nx | (auto & (arcs.nvalues == 11)))
        if arcs.words is not None:
            for j, words in enumerate(arcs.words):
                if is_movarc[j] or not words:
                    continue
                if "CLOCKWISE" in words or "CLW" in words:
                    clockwise[j] = True
                elif "COUNTERCLOCKWISE" in words or "CCLW" in words:
                    clockwise[j] = False
        if clockwise.any():
            axis = np.where(clockwise[:, None], -axis, axis)
        try:
            geo = arc_geometry_rows(starts, ends, center, axis, turns=turns,
                                    full_chord=2e-4 * self.scale)
        except ArcError as err:
            raise LineError(str(err), int(lines[err.index])) from None
        sweep = geo.sweep
        if is_movarc.any():
            angle = arcs.angle
            given = np.radians(angle)
            expected = np.fmod(given, TWO_PI)
            d = geo.partial - expected
            diff = np.abs(d - TWO_PI * np.round(d / TWO_PI))
            r0 = geo.r_start
            bad = (is_movarc & (diff * r0 > np.maximum(0.01, 1e-3 * r0))
                   & ~((geo.partial == 0.0) & (np.abs(expected) < 1e-6)))
            if bad.any():
                j = int(np.argmax(bad))
                self._warn_once("movarc-angle", f"MOVARC ANGLE {float(angle[j]):g} does not "
                                f"match its end point ({math.degrees(geo.partial[j]):.4f} deg)",
                                int(lines[j]), order=int(end_lines[j]))
            sweep = np.where(is_movarc, given, sweep)
        plain = ~is_movarc & ~arcs.has_times
        if plain.any():
            self.plain_arcs += int(plain.sum())
            self.large_sweeps += int((plain & (sweep > math.pi + 1e-9)).sum())
        tol_r = np.maximum(0.005, 1e-4 * np.maximum(geo.r_start, 1.0))
        bad = np.abs(given_r - geo.r_start) > tol_r  # NaN (no radius given): False
        if bad.any():
            j = int(np.argmax(bad))
            self._warn_once("arc-radius", f"arc radius {given_r[j]:.6g} mm differs from the "
                            f"distance of its start point to the centre ({geo.r_start[j]:.6g} "
                            "mm)", int(lines[j]), order=int(end_lines[j]))
        bad = np.abs(geo.r_end - geo.r_start) > tol_r
        if bad.any():
            j = int(np.argmax(bad))
            self._warn_once("arc-end", "arc end point is not at the start point's distance "
                            f"from the centre ({geo.r_end[j]:.6g} vs {geo.r_start[j]:.6g} mm); "
                            "the radius is blended along the arc", int(lines[j]),
                            order=int(end_lines[j]))
        geo = type(geo)(sweep, geo.r_start, geo.r_end, geo.s_start, geo.s_end, geo.e1, geo.e2,
                        geo.partial)
        counts = segment_counts(np.maximum(geo.r_start, geo.r_end), sweep, self.chord_tolerance)
        big = counts > MAX_ARC_POINTS
        if big.any():
            j = int(np.argmax(big))
            raise LineError(f"expanding this arc within the chord tolerance needs "
                            f"{int(counts[j])} points (more than {MAX_ARC_POINTS}): check its "
                            "radius, sweep and TIMES, or use a larger chord tolerance",
                            int(lines[j]))
        pts = arc_points_rows(center, axis, geo, ends, counts)
        axes = interpolate_axes_rows(start_axes, end_axes, counts)

        def records(start_indices: np.ndarray) -> list[rec.Arc]:
            return arc_records(lines, center, axis, geo.r_start, sweep, counts, start_indices)

        return pts, axes, counts, records
