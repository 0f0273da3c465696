"""Circular and helical arcs, many at once: sweeps from start/end/centre/axis, and the
chord-tolerance points.

All vectors in mm in one frame, as ``(m, 3)`` arrays (one row per arc); ``axis`` rows are
unit vectors and the motion turns by the right-hand rule about them (counter-clockwise
seen from the tip). Dot and cross products are written out per component so that one arc
alone and the same arc among many give bit-identical results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MAX_ARC_POINTS = 5_000_000  # per arc; beyond this the arc is surely a mistake
TWO_PI = 2.0 * math.pi


class ArcError(ValueError):
    """An arc that cannot be expanded; ``index`` is its row."""

    def __init__(self, message: str, index: int):
        super().__init__(message)
        self.index = index


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.column_stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]])


def norms(v: np.ndarray) -> np.ndarray:
    """(m,) lengths of the rows of ``v`` (m, 3)."""
    return np.sqrt(_dot(v, v))


@dataclass(frozen=True)
class ArcGeometry:
    """Per-arc arrays, shape (m,) or (m, 3)."""

    sweep: np.ndarray  # rad, > 0, full turns included
    r_start: np.ndarray  # mm, distance of the start point from the axis line
    r_end: np.ndarray  # mm, distance of the end point from the axis line
    s_start: np.ndarray  # mm, axial coordinate of the start point relative to the centre
    s_end: np.ndarray  # mm, axial coordinate of the end point relative to the centre
    e1: np.ndarray  # (m, 3) unit, centre -> start, in the arc plane
    e2: np.ndarray  # (m, 3) unit, axis x e1
    partial: np.ndarray  # rad in [0, 2 pi): the sweep without full turns


def arc_geometry_rows(start: np.ndarray, end: np.ndarray, center: np.ndarray,
                      axis: np.ndarray, *, turns: np.ndarray, full_chord: float) -> ArcGeometry:
    """Geometry of arcs from ``start`` to ``end`` (m, 3) about ``center``/``axis`` (m, 3).

    ``turns`` (m,) full turns are added to the partial sweep; an end that coincides with
    the start in the arc plane (in-plane chord below ``full_chord`` mm) is a full circle,
    ``2 pi * max(turns, 1)``, never a zero sweep. Raises :class:`ArcError` for an arc
    that starts on its own centre line."""
    d0 = start - center
    d1 = end - center
    s0 = _dot(d0, axis)
    s1 = _dot(d1, axis)
    a = d0 - s0[:, None] * axis
    b = d1 - s1[:, None] * axis
    r0 = norms(a)
    r1 = norms(b)
    bad = ~(r0 > 1e-9)
    if bad.any():
        raise ArcError("the arc starts on its own centre line", int(np.argmax(bad)))
    e1 = a / r0[:, None]
    e2 = _cross(axis, e1)
    partial = np.arctan2(_dot(b, e2), _dot(b, e1))
    partial = np.where(partial < 0.0, partial + TWO_PI, partial)
    turns = np.asarray(turns, dtype=float)
    full = norms(b - a) < full_chord
    partial = np.where(full, 0.0, partial)
    sweep = np.where(full, TWO_PI * np.maximum(turns, 1.0), partial + TWO_PI * turns)
    return ArcGeometry(sweep, r0, r1, s0, s1, e1, e2, partial)


def segment_counts(radius: np.ndarray, sweep: np.ndarray, chord_tolerance: float) -> np.ndarray:
    """(m,) number of chords so that each chord's sagitta stays within ``chord_tolerance``
    (steps of at most 90 degrees); int64, capped at 10**15."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        # 2 acos(1 - t/r) written as 4 asin(sqrt(t / 2r)): no underflow to 0 for huge radii
        step = np.where(radius <= chord_tolerance, math.pi / 2,
                        4.0 * np.arcsin(np.sqrt(0.5 * chord_tolerance
                                                / np.maximum(radius, 1e-300))))
        step = np.minimum(step, math.pi / 2)
        n = sweep / step
    n = np.where(n < 1e15, n, 1e15)  # NaN and inf (a zero step) too
    return np.maximum(1, np.ceil(n - 1e-12)).astype(np.int64)


def arc_points_rows(center: np.ndarray, axis: np.ndarray, geo: ArcGeometry, end: np.ndarray,
                    counts: np.ndarray) -> np.ndarray:
    """Points (sum(counts), 3): for each arc its ``counts`` points after the start, up to
    and including its ``end`` (exactly); radius and axial position vary linearly with the
    angle (helix / spiral)."""
    total = int(counts.sum())
    last = np.cumsum(counts) - 1

    def per_point(x: np.ndarray) -> np.ndarray:
        return np.repeat(x, counts)

    t = _fractions(counts, total)
    phi = t * per_point(geo.sweep)
    rad = _blend(geo.r_start, geo.r_end, t, per_point)
    s = _blend(geo.s_start, geo.s_end, t, per_point)
    rc = rad * np.cos(phi)
    rs = rad * np.sin(phi)
    del rad, phi
    # column by column: per element center + s axis + rc e1 + rs e2, in this order, as
    # one arc alone gives it
    pts = np.empty((total, 3))
    for c in range(3):
        col = per_point(center[:, c])
        col += s * per_point(axis[:, c])
        col += rc * per_point(geo.e1[:, c])
        col += rs * per_point(geo.e2[:, c])
        pts[:, c] = col
    pts[last] = end
    return pts


def _blend(a: np.ndarray, b: np.ndarray, t: np.ndarray, per_point) -> np.ndarray:
    """``a + (b - a) * t`` per point (``a``, ``b`` per arc, ``per_point`` repeats them):
    the difference taken per arc (the same value as per point); where no arc changes,
    ``a + 0.0`` (what ``(b - a) * t`` adds then)."""
    step = b - a
    if not step.any():
        return per_point(a + 0.0)
    out = per_point(step)
    out *= t
    return per_point(a) + out


def _fractions(counts: np.ndarray, total: int) -> np.ndarray:
    """(total,) ``j / k`` for j = 1..k of every arc with k = ``counts``."""
    first = np.cumsum(counts) - counts
    local = np.arange(1, total + 1, dtype=np.int64) - np.repeat(first, counts)
    return local.astype(float) / np.repeat(counts, counts).astype(float)


def interpolate_axes_rows(a0: np.ndarray, a1: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(sum(counts), 3) unit tool axes, for each arc from after ``a0`` to ``a1`` (m, 3)
    (a normalised linear blend; the last one exactly ``a1``)."""
    total = int(counts.sum())
    out = np.repeat(a1, counts, axis=0)
    same = np.all(np.abs(a0 - a1) <= 1e-12 + 1e-5 * np.abs(a1), axis=1)
    if same.all():
        return out
    t = _fractions(counts, total)[:, None]
    v = (1 - t) * np.repeat(a0, counts, axis=0) + t * out
    n = norms(v)[:, None]
    n[n < 1e-12] = 1.0
    v = v / n
    v[np.cumsum(counts) - 1] = a1
    blend = ~np.repeat(same, counts)
    out[blend] = v[blend]
    return out


# --- one arc (1-D vectors, scalar geometry): the same functions with one row ------------

def arc_geometry(start: np.ndarray, end: np.ndarray, center: np.ndarray, axis: np.ndarray,
                 *, turns: int, full_chord: float) -> ArcGeometry:
    """:func:`arc_geometry_rows` of one arc given as (3,) vectors; scalar fields, (3,)
    ``e1``/``e2``. Raises ValueError (:class:`ArcError`) for a start on the centre line."""
    g = arc_geometry_rows(np.asarray(start, float)[None], np.asarray(end, float)[None],
                          np.asarray(center, float)[None], np.asarray(axis, float)[None],
                          turns=np.array([turns], dtype=float), full_chord=full_chord)
    return ArcGeometry(float(g.sweep[0]), float(g.r_start[0]), float(g.r_end[0]),
                       float(g.s_start[0]), float(g.s_end[0]), g.e1[0], g.e2[0],
                       float(g.partial[0]))


def segment_count(radius: float, sweep: float, chord_tolerance: float) -> int:
    """Number of chords so that each chord's sagitta stays within ``chord_tolerance``."""
    return int(segment_counts(np.array([radius], float), np.array([sweep], float),
                              chord_tolerance)[0])


def arc_points(center: np.ndarray, axis: np.ndarray, geo: ArcGeometry, end: np.ndarray,
               chord_tolerance: float) -> np.ndarray:
    """Points (k, 3) of one arc after its start, up to and including ``end`` (exactly),
    with as many points as the chord tolerance needs (ValueError beyond
    :data:`MAX_ARC_POINTS`)."""
    k = segment_count(max(geo.r_start, geo.r_end), geo.sweep, chord_tolerance)
    if k > MAX_ARC_POINTS:
        raise ValueError(f"expanding this arc within the chord tolerance needs {k} points "
                         f"(more than {MAX_ARC_POINTS}): check its radius, sweep and TIMES, "
                         "or use a larger chord tolerance")
    rows = ArcGeometry(*(np.atleast_1d(np.asarray(x, float)) for x in (
        geo.sweep, geo.r_start, geo.r_end, geo.s_start, geo.s_end)),
        np.asarray(geo.e1, float)[None], np.asarray(geo.e2, float)[None],
        np.atleast_1d(np.asarray(geo.partial, float)))
    return arc_points_rows(np.asarray(center, float)[None], np.asarray(axis, float)[None],
                           rows, np.asarray(end, float)[None], np.array([k]))


def interpolate_axes(a0: np.ndarray, a1: np.ndarray, k: int) -> np.ndarray:
    """(k, 3) unit tool axes from after ``a0`` to ``a1`` (normalised linear blend)."""
    return interpolate_axes_rows(np.asarray(a0, float)[None], np.asarray(a1, float)[None],
                                 np.array([k]))
