"""The arcs as arrays (``records.arc_table``) and the box around an arc's points that lets
the safe envelope skip the arcs inside it (``emit.verify._arc_box``)."""

from __future__ import annotations

import numpy as np

from postproc.emit.verify import _arc_box
from postproc.parse.arcs import arc_geometry_rows, arc_points_rows, segment_counts
from postproc.parse.records import Arc, arc_table


def _random_arcs(rng: np.random.Generator, m: int):
    axis = rng.normal(size=(m, 3))
    axis[: m // 3] = [0.0, 0.0, 1.0]  # principal planes, as most CL arcs
    axis[m // 3 : m // 2] = [0.0, -1.0, 0.0]
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    center = rng.normal(scale=200.0, size=(m, 3))
    radius = 10.0 ** rng.uniform(-1, 3, m)
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(axis, e1)
    angle = rng.uniform(0, 2 * np.pi, m)
    sweep = np.concatenate([rng.uniform(0, 0.05, m // 4), rng.uniform(0, 2 * np.pi, m - m // 4)])
    lift = rng.normal(scale=5.0, size=m) * (rng.random(m) < 0.5)  # some helices
    grow = 1.0 + rng.normal(scale=0.2, size=m) * (rng.random(m) < 0.3)  # some spirals
    start = center + radius[:, None] * (np.cos(angle)[:, None] * e1
                                        + np.sin(angle)[:, None] * e2)
    end_angle = angle + sweep
    end = (center + lift[:, None] * axis + (radius * grow)[:, None]
           * (np.cos(end_angle)[:, None] * e1 + np.sin(end_angle)[:, None] * e2))
    return start, end, center, axis, np.floor(rng.uniform(0, 1.3, m))


def test_arc_box_holds_every_point_of_every_arc():
    rng = np.random.default_rng(7)
    start, end, center, axis, turns = _random_arcs(rng, 400)
    geo = arc_geometry_rows(start, end, center, axis, turns=turns, full_chord=2e-4)
    counts = np.minimum(segment_counts(np.maximum(geo.r_start, geo.r_end), geo.sweep, 1e-3),
                        4000)
    points = arc_points_rows(center, axis, geo, end, counts)
    owner = np.repeat(np.arange(len(counts)), counts)
    lo, hi = _arc_box(center, axis, geo)
    assert np.all(points >= lo[owner]) and np.all(points <= hi[owner])
    assert np.all(start >= lo) and np.all(start <= hi)
    # and tight: a short arc's box is about its chord's size, not its circle's
    short = geo.sweep < 0.05
    chord = np.linalg.norm(end - start, axis=1)
    lift = np.abs(geo.s_end - geo.s_start)
    span = (hi - lo).max(axis=1)
    assert np.all(span[short] <= 1.5 * chord[short] + lift[short] + 1e-6)


def test_arc_table_is_the_records():
    arcs = tuple(Arc(10 + i, (1.0 * i, -2.0, 3.5), (0.0, 0.0, 1.0), 2.0 + i, 0.5, 3 * i + 1,
                     3 * i + 3) for i in range(5))
    table = arc_table(arcs)
    assert arc_table(arcs) is table  # built once per tuple
    assert table.line.tolist() == [a.line for a in arcs]
    assert table.center.tolist() == [list(a.center) for a in arcs]
    assert table.axis.tolist() == [list(a.axis) for a in arcs]
    assert table.radius.tolist() == [a.radius for a in arcs]
    assert table.sweep.tolist() == [a.sweep for a in arcs]
    assert table.start_index.tolist() == [a.start_index for a in arcs]
    assert table.end_index.tolist() == [a.end_index for a in arcs]
    assert arc_table(()).center.shape == (0, 3)


def test_envelope_keeps_the_stacked_reductions_zero():
    """An extreme at 0 with +0.0 and -0.0 among the points: the envelope keeps the zero
    the stacked reduction (feed points, then their predecessors) keeps."""
    from postproc.emit.verify import safe_envelope
    from postproc.parse.records import MoveKind, Toolpath

    rng = np.random.default_rng(5)
    for _ in range(20):
        n = 40
        p = rng.uniform(0.0, 5.0, (n, 3))
        p[rng.integers(0, n, 6), 0] = 0.0
        p[rng.integers(0, n, 6), 0] = -0.0
        p[rng.integers(0, n, 6), 2] = -0.0
        kinds = np.where(rng.random(n) < 0.2, MoveKind.RAPID, MoveKind.FEED).astype(np.uint8)
        kinds[1] = MoveKind.FEED
        tp = Toolpath("t.cls", p, np.tile([0.0, 0.0, 1.0], (n, 1)), np.full(n, 100.0), kinds,
                      np.arange(1, n + 1, dtype=np.int32))
        feed = np.flatnonzero(kinds == MoveKind.FEED)
        stacked = np.vstack([p[feed], p[feed[feed > 0] - 1]])
        env = safe_envelope(tp)
        assert np.array_equal(env.lo.view(np.int64), stacked.min(axis=0).view(np.int64))
        assert np.array_equal(env.hi.view(np.int64), stacked.max(axis=0).view(np.int64))
