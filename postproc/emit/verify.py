"""Deviation of a program's motion blocks from the CL path it was made from.

Every feed block of the program (read back, FK of the nominal or erroneous machine) is
compared with the CL path: the tool tip with the nearest CL segment (or drilling
segment of a hole), the tool axis with the great-circle arc between that segment's CL
axes (so neither depends on where along the segment the block lies).
Every CL pose (not a hole) must also be reached by some block. The allowance of each
block is its **output resolution**: the first-order effect on the tip and axis of
rounding every axis word by half its last digit, sum_j |d pose / d q_j| * 0.5 * 10**-dec_j,
times ``MARGIN`` (1.1: second-order terms, and the CL reference between two CL poses being
interpolated by the verifier, not by the IK that made the inserted pose) plus 1e-6 mm /
1e-7 rad for floating-point noise.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from postproc.emit.geometry import joints_for_tip
from postproc.parse import records as rec
from postproc.parse.records import MoveKind, Toolpath

if TYPE_CHECKING:  # the program reader is imported where a program is read back
    from postproc.emit.readback import ReadBack

MARGIN = 1.1
ARC_FACTOR = 3.0  # points of a circular block: start, end and centre words each rounded


@dataclass
class Deviation:
    """Per feed block (F of them) and overall results. Units: mm and rad."""

    line: np.ndarray  # (F,) program line numbers
    tip: np.ndarray  # (F,) mm
    axis: np.ndarray  # (F,) rad
    tip_allowed: np.ndarray  # (F,) mm
    axis_allowed: np.ndarray  # (F,) rad
    coverage: np.ndarray  # (P,) mm: distance from each CL pose to the nearest block
    coverage_allowed: np.ndarray  # (P,)
    coverage_line: np.ndarray  # (P,) CL lines
    skipped: int  # cycle blocks and blocks before every axis was set
    joints: np.ndarray | None = None  # (F, k) axis values of the feed blocks (mm, rad)

    @property
    def over(self) -> np.ndarray:
        return (self.tip > self.tip_allowed) | (self.axis > self.axis_allowed)

    @property
    def uncovered(self) -> np.ndarray:
        return self.coverage > self.coverage_allowed


def _holes(toolpath: Toolpath) -> list[tuple[np.ndarray, np.ndarray, float, float, float]]:
    """(hole point, axis, depth, RAPTO, clearance = max(RAPTO, RTRCTO)) of every hole."""
    out = []
    cycles = sorted((e for e in toolpath.events if isinstance(e, rec.CycleStart)),
                    key=lambda e: e.index)
    for i in np.flatnonzero(np.asarray(toolpath.kinds) == MoveKind.CYCLE):
        active = [c for c in cycles if c.index <= i]
        params = dict(active[-1].params) if active else {}
        pos = list(active[-1].positional) if active else []
        depth = abs(float(params.get("DEPTH", params.get("FEDTO", pos[0] if pos else 0.0))))
        rapto = float(params.get("RAPTO", params.get("CLEAR", pos[1] if len(pos) > 1 else 2.0)))
        clear = max(rapto, float(params.get("RTRCTO", rapto)))
        out.append((toolpath.positions[i], toolpath.axes[i], depth, rapto, clear))
    return out


def _cycle_moves(toolpath: Toolpath) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) (T, 3): the moves of the CL's drilling cycles between its holes, with each
    hole at its clearance, max(RAPTO, RTRCTO) up its axis, where a cycle leaves the tool
    before and after the hole (G98/G99, MCALL, CYCL CALL, the expanded G0 moves): from
    each hole to the next hole of the same cycle (consecutive CYCLE moves, no cycle start
    or end and no tool change between them), into the first hole from the CL point before
    it, and from the last hole to the CL point after it (the CAM's rapid after a cycle
    starts where the cycle left the tool, not at the hole's surface point)."""
    kinds = np.asarray(toolpath.kinds)
    cycle = np.flatnonzero(kinds == MoveKind.CYCLE)
    if cycle.size == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    p = np.asarray(toolpath.positions, float)
    tops = np.array([q + clear * k for q, k, _d, _r, clear in _holes(toolpath)])
    events = [e for e in toolpath.events
              if isinstance(e, (rec.CycleStart, rec.CycleEnd, rec.ToolChange))]
    breaks = np.array(sorted({e.index for e in events}), dtype=np.int64)
    changes = np.array(sorted({e.index for e in events if isinstance(e, rec.ToolChange)}),
                       dtype=np.int64)
    pair = np.flatnonzero((cycle[1:] == cycle[:-1] + 1) & ~np.isin(cycle[1:], breaks))
    a, b = [tops[pair]], [tops[pair + 1]]
    before = (cycle > 0) & ~np.isin(cycle, changes)
    before[before] &= kinds[cycle[before] - 1] != MoveKind.CYCLE
    a.append(p[cycle[before] - 1])
    b.append(tops[before])
    after = (cycle + 1 < len(p)) & ~np.isin(cycle + 1, changes)
    after[after] &= kinds[cycle[after] + 1] != MoveKind.CYCLE
    a.append(tops[after])
    b.append(p[cycle[after] + 1])
    return np.vstack(a), np.vstack(b)


def _hole_segments(toolpath: Toolpath) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(top, bottom, axis) of every drilled hole, from the cycle parameters."""
    return [(p + clear * k, p - depth * k, k) for p, k, depth, _r, clear in _holes(toolpath)]


def _arc_segments(toolpath: Toolpath, sagitta: float = 1e-5):
    """Chords (a, b, ka, kb) of every CL arc at chord error <= ``sagitta`` mm: the true
    arcs, beside their chord-tolerance expansion (a circular block follows the arc, a
    point block its chords). All arcs at once (``parse.arcs`` row functions); an arc
    that starts on its own centre line is left out."""
    from postproc.parse.arcs import interpolate_axes_rows

    got = _arc_rows(toolpath, sagitta)
    if got is None:
        return None
    p, k, s, e, center, axis, geo, counts = got
    points = _arc_points(center, axis, geo, p[e], counts)
    axes = interpolate_axes_rows(k[s], k[e], counts)
    return (_predecessors(points, p[s], counts), points, _predecessors(axes, k[s], counts),
            axes)


def _predecessors(rows: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Each row's predecessor in ``rows`` (the points of arcs of ``counts`` points each,
    one after the other), the arc's start (``starts``) for an arc's first point."""
    out = np.empty_like(rows)
    out[1:] = rows[:-1]
    out[np.cumsum(counts) - counts] = starts
    return out


def _arc_points(center, axis, geo, end, counts) -> np.ndarray:
    from postproc.parse.arcs import arc_points_rows

    return arc_points_rows(center, axis, geo, end, counts)


def _arc_rows(toolpath: Toolpath, sagitta: float, inside=None):
    """The arcs of :func:`_arc_segments` (those that do not start on their centre line):
    (positions, axes, start and end indices, centres, axes, ``ArcGeometry``, point counts
    at ``sagitta``), or None when there are none. ``inside``: a box (lo, hi) (3,) mm;
    arcs that lie inside it whole (their centre +- the largest distance of a point from
    it) are left out as well, and of the others (their point counts checked) those whose
    every point is inside it by :func:`_arc_box` (the envelope needs only the arcs that
    may widen it)."""
    from postproc.parse.arcs import (
        MAX_ARC_POINTS,
        _dot,
        arc_geometry_rows,
        norms,
        segment_counts,
    )

    p, k = np.asarray(toolpath.positions, float), np.asarray(toolpath.axes, float)
    table = rec.arc_table(toolpath.arcs)
    s, e = table.start_index - 1, table.end_index
    keep = (s >= 0) & (e < len(p))
    s, e = s[keep], e[keep]
    if not s.size:
        return None
    center, axis, sweep = table.center[keep], table.axis[keep], table.sweep[keep]
    d0 = p[s] - center
    ok = norms(d0 - _dot(d0, axis)[:, None] * axis) > 1e-9  # else: on its centre line
    if inside is not None:  # every point of an arc is within `reach` of its centre
        s0, s1 = _dot(d0, axis), _dot(p[e] - center, axis)
        r0 = norms(d0 - s0[:, None] * axis)
        r1 = norms(p[e] - center - s1[:, None] * axis)
        reach = (np.hypot(np.maximum(r0, r1), np.maximum(np.abs(s0), np.abs(s1)))
                 * (1 + 1e-9) + 1e-9)
        lo, hi = inside
        ok &= ~(np.all(center - reach[:, None] > lo, axis=1)
                & np.all(center + reach[:, None] < hi, axis=1))
    s, e, center, axis, sweep = s[ok], e[ok], center[ok], axis[ok], sweep[ok]
    if s.size == 0:
        return None
    turns = np.floor(sweep / (2 * np.pi) + 1e-9)
    geo = arc_geometry_rows(p[s], p[e], center, axis, turns=turns, full_chord=2e-4)
    geo = type(geo)(**{**geo.__dict__, "sweep": np.where(np.abs(geo.sweep - sweep) > 1e-6,
                                                         sweep, geo.sweep)})
    counts = segment_counts(np.maximum(geo.r_start, geo.r_end), geo.sweep, sagitta)
    if (counts > MAX_ARC_POINTS).any():
        raise ValueError(f"expanding this arc within the chord tolerance needs "
                         f"{int(counts[counts > MAX_ARC_POINTS][0])} points (more than "
                         f"{MAX_ARC_POINTS}): check its radius, sweep and TIMES, or use a "
                         "larger chord tolerance")
    if inside is not None:
        lo_arc, hi_arc = _arc_box(center, axis, geo)
        ok = ~(np.all(lo_arc > inside[0], axis=1) & np.all(hi_arc < inside[1], axis=1))
        s, e, center, axis, counts = s[ok], e[ok], center[ok], axis[ok], counts[ok]
        geo = type(geo)(**{name: value[ok] for name, value in geo.__dict__.items()})
        if s.size == 0:
            return None
    return p, k, s, e, center, axis, geo, counts


ANGLE_SLACK = 1e-6  # rad: an extreme this close outside an arc's sweep is taken as on it


def _arc_box(center: np.ndarray, axis: np.ndarray, geo) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (m, 3) mm: a box around every point of each arc (the helix or spiral of
    ``arc_points_rows``: centre + s(t) axis + rad(t) (cos phi e1 + sin phi e2), phi in
    [0, sweep], s and rad linear in t), per coordinate: the extremes of cos phi e1 +
    sin phi e2 over the sweep (at an end, or its amplitude where the sweep passes the
    peak), times the radius range, plus the axial range; widened by 1e-9 relative and
    1e-9 mm, far beyond the rounding of the points."""
    e1, e2 = geo.e1, geo.e2
    sweep = geo.sweep[:, None]
    amplitude = np.hypot(e1, e2)
    peak = np.arctan2(e2, e1)  # cos(phi - peak) is 1 there

    def passes(angle: np.ndarray) -> np.ndarray:
        d = np.mod(angle, 2 * np.pi)
        return ((sweep >= 2 * np.pi - ANGLE_SLACK) | (d <= sweep + ANGLE_SLACK)
                | (d >= 2 * np.pi - ANGLE_SLACK))

    at_end = e1 * np.cos(sweep) + e2 * np.sin(sweep)
    g_hi = np.where(passes(peak), amplitude, np.maximum(e1, at_end))
    g_lo = np.where(passes(peak + np.pi), -amplitude, np.minimum(e1, at_end))
    r_lo = np.minimum(geo.r_start, geo.r_end)[:, None]
    r_hi = np.maximum(geo.r_start, geo.r_end)[:, None]
    up = np.where(g_hi >= 0, r_hi * g_hi, r_lo * g_hi)
    down = np.where(g_lo <= 0, r_hi * g_lo, r_lo * g_lo)
    a0, a1 = geo.s_start[:, None] * axis, geo.s_end[:, None] * axis
    slack = (np.abs(center) + np.abs(a0) + np.abs(a1) + r_hi) * 1e-9 + 1e-9
    return (center + np.minimum(a0, a1) + down - slack,
            center + np.maximum(a0, a1) + up + slack)


def _segments(toolpath: Toolpath):
    p, k = np.asarray(toolpath.positions, float), np.asarray(toolpath.axes, float)
    a, b, ka, kb = p[:-1], p[1:], k[:-1], k[1:]
    arcs = _arc_segments(toolpath) if toolpath.arcs and len(p) > 1 else None
    if arcs is not None:
        a, b = np.vstack([a, arcs[0]]), np.vstack([b, arcs[1]])
        ka, kb = np.vstack([ka, arcs[2]]), np.vstack([kb, arcs[3]])
    holes = _hole_segments(toolpath)
    if holes:
        top, bottom, axis = (np.array(x) for x in zip(*holes, strict=True))
        a, b = np.vstack([a, top]), np.vstack([b, bottom])
        ka, kb = np.vstack([ka, axis]), np.vstack([kb, axis])
    if len(p) == 1:
        a, b, ka, kb = p, p, k, k
    return a, b, ka, kb


def arc_angle(axes: np.ndarray, k0: np.ndarray, k1: np.ndarray) -> np.ndarray:
    """Angle (n,) rad from unit vectors ``axes`` (n, 3) to the shorter great-circle arc
    from k0 to k1 (each (n, 3)): the angle to the arc's plane when the axis projects
    inside the arc, else to the nearer end."""
    def angle(u, v):
        return np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ni,ni->n", u, v))

    normal = np.cross(k0, k1)
    norm = np.linalg.norm(normal, axis=1)
    ends = np.minimum(angle(axes, k0), angle(axes, k1))
    ok = norm > 1e-12
    normal = normal / np.where(ok, norm, 1.0)[:, None]
    height = np.einsum("ni,ni->n", axes, normal)
    projected = axes - height[:, None] * normal
    plen = np.linalg.norm(projected, axis=1)
    projected = projected / np.where(plen > 0, plen, 1.0)[:, None]
    inside = ok & (plen > 0) & (
        angle(k0, projected) + angle(projected, k1) <= angle(k0, k1) + 1e-12)
    off = np.arcsin(np.clip(np.abs(height), 0.0, 1.0))
    return np.where(inside, off, ends)


def path_deviation(tips: np.ndarray, axes: np.ndarray, toolpath: Toolpath,
                   candidates: int = 16, allowed: tuple[np.ndarray, np.ndarray] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Distance (F,) mm from each tip (F, 3) to the nearest CL segment, and the angle
    (F,) rad between each axis and the CL axis interpolated there. Candidate segments
    come from a k-d tree of points sampled along the path (spacing <= 0.25 mm or
    path length / 2e6), so a block near two passes is compared with both.
    ``allowed``: (tip (F,) mm, axis (F,) rad) allowances; a block that its nearest
    candidate puts over them is compared with the candidate it fits best relative to them
    (near the singular direction the axis tie-break below can pick a segment a few tenths
    of a micrometre farther than the block's own)."""
    a, b, ka, kb = _segments(toolpath)
    length = np.linalg.norm(b - a, axis=1)
    total = float(length.sum())
    spacing = max(0.25, total / 2e6)
    count = np.maximum(1, np.ceil(length / spacing).astype(np.int64)) + 1
    seg = np.repeat(np.arange(a.shape[0]), count)
    start = np.repeat(np.cumsum(count) - count, count)
    frac = (np.arange(seg.size) - start) / np.repeat(count - 1, count)
    samples = a[seg] + frac[:, None] * (b - a)[seg]
    from scipy.spatial import cKDTree  # lazy: 0.27 s of import for a run
    tree = cKDTree(samples)
    kq = min(candidates, samples.shape[0])
    chunk = 65536  # blocks per query: (chunk, kq, 3) work arrays stay small
    if tips.shape[0] > chunk:
        parts = [_nearest(tree, seg, a, b, ka, kb, tips[i : i + chunk], axes[i : i + chunk], kq,
                          None if allowed is None else
                          (allowed[0][i : i + chunk], allowed[1][i : i + chunk]))
                 for i in range(0, tips.shape[0], chunk)]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    return _nearest(tree, seg, a, b, ka, kb, tips, axes, kq, allowed)


def _nearest(tree, seg, a, b, ka, kb, tips, axes, kq, allowed=None):
    """(distance, angle) of each block to its best candidate segment."""
    _, idx = tree.query(tips, k=kq)
    idx = np.asarray(idx).reshape(tips.shape[0], kq)
    cand = seg[idx]  # (F, kq)
    ca, cb = a[cand], b[cand]
    ab = cb - ca
    denom = np.einsum("fki,fki->fk", ab, ab)
    t = np.where(denom > 0, np.einsum("fki,fki->fk", tips[:, None, :] - ca, ab)
                 / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = ca + t[..., None] * ab
    dist = np.linalg.norm(tips[:, None, :] - closest, axis=2)
    ang = arc_angle(np.repeat(axes, kq, axis=0), ka[cand].reshape(-1, 3),
                    kb[cand].reshape(-1, 3)).reshape(dist.shape)
    # nearest in tip first; among near-equal tips (within 1 um) the best axis
    best_tip = dist.min(axis=1, keepdims=True)
    score = np.where(dist <= best_tip + 1e-3, ang, np.inf)
    best_ang = score.min(axis=1, keepdims=True)
    # among the candidates with that axis angle (to 1 nrad), the nearest tip
    pick = np.argmin(np.where(score <= best_ang + 1e-9, dist, np.inf), axis=1)
    rows = np.arange(tips.shape[0])
    if allowed is not None:
        ratio = np.maximum(dist / allowed[0][:, None], ang / allowed[1][:, None])
        pick = np.where(ratio[rows, pick] > 1.0, np.argmin(ratio, axis=1), pick)
    return dist[rows, pick], ang[rows, pick]


def _arc_coverage(targets, cov, near, tips, arc_id):
    """Distance of CL poses to the chords next to their nearest point when that point
    belongs to a circular block (points <= 1e-5 mm chord error apart)."""
    out = cov.copy()
    for side in (0, 1):  # chord (near-1, near) and (near, near+1)
        i0 = near - 1 + side
        i1 = i0 + 1
        ok = (i0 >= 0) & (i1 < len(tips))
        i0c, i1c = np.clip(i0, 0, len(tips) - 1), np.clip(i1, 0, len(tips) - 1)
        ok &= arc_id[i1c] >= 0
        a, b = tips[i0c], tips[i1c]
        ab = b - a
        den = np.einsum("ni,ni->n", ab, ab)
        t = np.clip(np.einsum("ni,ni->n", targets - a, ab) / np.where(den > 0, den, 1.0),
                    0.0, 1.0)
        d = np.linalg.norm(targets - (a + t[:, None] * ab), axis=1)
        out = np.where(ok, np.minimum(out, d), out)
    return out


def resolution_bound(pose, joints: np.ndarray, decimals: np.ndarray, rotary: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """First-order tip (M,) mm and axis (M,) rad change of rounding every axis by half
    its last digit: sum_j |d pose / d q_j| * h_j (central differences of ``pose``)."""
    half = 0.5 * 10.0 ** (-np.asarray(decimals, float))
    half = np.where(rotary, np.radians(half), half)
    m, k = joints.shape
    tip_b = np.zeros(m)
    axis_b = np.zeros(m)
    eps = np.where(rotary, 1e-6, 1e-4)
    for j in range(k):
        up, down = joints.copy(), joints.copy()
        up[:, j] += eps[j]
        down[:, j] -= eps[j]
        pu, au = pose(up)
        pd, ad = pose(down)
        tip_b += np.linalg.norm(pu - pd, axis=1) / (2 * eps[j]) * half[j]
        axis_b += np.linalg.norm(au - ad, axis=1) / (2 * eps[j]) * half[j]
    return tip_b, axis_b


def program_deviation(machine, readback: ReadBack, toolpath: Toolpath, pose,
                      decimals: np.ndarray, *, nominal_pose=None, slack_mm: float = 1e-6,
                      slack_rad: float = 1e-7) -> Deviation:
    """Compare the blocks of ``readback`` with ``toolpath``. ``pose(joints (M,k)) ->
    (tips, axes)`` is the machine's FK (nominal, or with an error map); ``nominal_pose``
    the nominal FK the controller's TCP function inverts (default: ``pose``). Blocks in a
    tilted work plane are checked with the plane's nominal pose."""
    nominal_pose = nominal_pose or pose
    from postproc.emit.readback import expand_arcs

    readback = expand_arcs(readback)  # circular blocks as points along their arcs
    rotary = np.array(readback.rotary, dtype=bool)
    in_plane = (np.all(np.isfinite(readback.plane_tip), axis=1)
                if readback.plane_tip is not None else np.zeros(len(readback), bool))
    usable = ~readback.cycle & (np.all(np.isfinite(readback.values), axis=1) | in_plane)
    joints = np.nan_to_num(readback.joints[usable])  # plane blocks: poses from the plane
    tcp = readback.tcp[usable]
    if tcp.any():  # TCP blocks: X Y Z are the tip; the controller finds the linear axes
        lin = [readback.letters.index(c) for c in "XYZ"]
        tips_cmd = readback.values[usable][tcp][:, lin]
        joints[tcp] = joints_for_tip(machine, joints[tcp], rotary, tips_cmd, None,
                                     pose=lambda _m, q, _t: nominal_pose(q))
    tips, axes = pose(joints) if len(joints) else (np.zeros((0, 3)), np.zeros((0, 3)))
    tip_b, axis_b = resolution_bound(pose, joints, decimals, rotary) if len(joints) else (
        np.zeros(0), np.zeros(0))
    if readback.plane_tip is not None:  # tilted work plane: the pose is the plane's
        planar = in_plane[usable]
        if planar.any():
            tips[planar] = readback.plane_tip[usable][planar]
            axes[planar] = readback.plane_axis[usable][planar]
            lin_half = 0.5 * 10.0 ** (-np.asarray(decimals, float)[~rotary])
            rot_half = np.radians(0.5 * 10.0 ** (-np.asarray(decimals, float)[rotary].min()))
            reach = np.linalg.norm(tips[planar], axis=1)
            tip_b[planar] = float(np.linalg.norm(lin_half)) + 2 * rot_half * reach
            axis_b[planar] = 2 * rot_half
    if tcp.any():  # the written tip is rounded directly, not through the linear axes
        lin_half = 0.5 * 10.0 ** (-np.asarray(decimals, float)[~rotary])
        tip_b = np.where(tcp, float(np.linalg.norm(lin_half)), tip_b)
    arc_rows = readback.arc_id[usable] >= 0
    # a point of a circular block depends on the rounding of its start, end and centre
    tip_b = np.where(arc_rows, ARC_FACTOR * tip_b, tip_b)
    tip_b, axis_b = tip_b * MARGIN, axis_b * MARGIN
    feed = ~readback.rapid[usable]
    dist, ang = path_deviation(tips[feed], axes[feed], toolpath, allowed=(
        tip_b[feed] + slack_mm, axis_b[feed] + slack_rad)) if feed.any() else (
        np.zeros(0), np.zeros(0))
    kinds = np.asarray(toolpath.kinds)
    poses = np.flatnonzero(kinds != MoveKind.CYCLE)
    if len(tips) and poses.size:
        from scipy.spatial import cKDTree  # lazy: 0.27 s of import for a run
        tree = cKDTree(tips)
        targets = np.asarray(toolpath.positions)[poses]
        cov, near = tree.query(targets, k=1)
        cov_allowed = tip_b[near] + slack_mm
        if arc_rows.any():  # between two points of a circular block: the arc's chord
            cov = np.asarray(cov, float)
            _, nearby = tree.query(targets, k=min(8, len(tips)))
            nearby = np.asarray(nearby).reshape(len(targets), -1)
            for c in range(nearby.shape[1]):
                cov = _arc_coverage(targets, cov, nearby[:, c], tips, readback.arc_id[usable])
    else:
        cov = np.full(poses.size, np.inf)
        cov_allowed = np.zeros(poses.size)
    return Deviation(
        line=readback.line[usable][feed],
        tip=dist,
        axis=ang,
        tip_allowed=tip_b[feed] + slack_mm,
        axis_allowed=axis_b[feed] + slack_rad,
        coverage=np.asarray(cov, float),
        coverage_allowed=np.asarray(cov_allowed, float),
        coverage_line=np.asarray(toolpath.lines)[poses],
        skipped=int(np.count_nonzero(~usable)),
        joints=joints[feed],
    )


# --- safety: every move the control makes, against the CL's safe envelope ---------------

DEPTH_TOL = 0.01  # mm: a tip this little below the envelope's top is on it
OWN_TOL = 0.05  # mm: a tip this close to the CL path is on one of the CL's own moves
SAMPLE_SPACING = 0.5  # mm between consecutive tool-tip samples of a move


@dataclass
class Envelope:
    """Axis-aligned box (workpiece frame, mm): the CL's feed moves (and the feed part of
    every drilled hole), inflated by the largest tool radius on every side but the top."""

    lo: np.ndarray
    hi: np.ndarray
    radius: float


@dataclass
class UnsafeBlock:
    line: int
    text: str
    kind: str
    depth: float  # mm below the envelope (rise along machine +Z that clears it)


@dataclass
class Safety:
    blocks: int  # motion blocks simulated
    moves: int
    samples: int
    envelope: Envelope | None
    unsafe: list[UnsafeBlock]

    @property
    def worst(self) -> float:
        return max((u.depth for u in self.unsafe), default=0.0)


def _tool_radius(toolpath: Toolpath) -> float:
    radii = [e.diameter / 2 for e in toolpath.events
             if isinstance(e, rec.ToolChange) and e.diameter]
    return float(max(radii, default=0.0))


def safe_envelope(toolpath: Toolpath) -> Envelope | None:
    """The envelope of ``toolpath``, or None when it has no feed move."""
    p = np.asarray(toolpath.positions, float)
    kinds = np.asarray(toolpath.kinds)
    feed = (kinds == MoveKind.FEED) | (kinds == MoveKind.ARC)
    ends = feed.copy()  # feed moves and the points they start from
    ends[:-1] |= feed[1:]
    holes = [np.vstack([hole + rapto * k, hole - depth * k]).reshape(-1, 3)
             for hole, k, depth, rapto, _clear in _holes(toolpath)]  # RAPTO to the depth
    parts = [p[ends].reshape(-1, 3), *holes]
    arcs = []
    if toolpath.arcs:  # only arcs that may reach out of the box of the points so far
        got = _arc_rows(toolpath, 1e-5, inside=_extremes(parts))
        if got is not None:  # their points (the starts are feed-move starts, in pts)
            q, _k, s, e, center, axis, geo, counts = got
            points = _arc_points(center, axis, geo, q[e], counts)
            arcs = [_predecessors(points, q[s], counts)]
    box = _extremes(parts + arcs)
    if box is None:
        return None
    if not (box[0].all() and box[1].all()):
        # an extreme at 0: which zero (+0.0 or -0.0) the reduction keeps depends on the
        # order it sees them in; that of the stacked points, as it always was
        feed_at = np.flatnonzero(feed)
        stacked = np.vstack([x.reshape(-1, 3) for x in (p[feed_at], p[feed_at[feed_at > 0] - 1],
                                                        *holes, *arcs)])
        box = stacked.min(axis=0), stacked.max(axis=0)
    r = _tool_radius(toolpath)
    return Envelope(box[0] - r, box[1] + np.array([r, r, 0.0]), r)


def _extremes(parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """The lowest and highest coordinates (3,) of all points of ``parts`` (each (n, 3)),
    or None when there are none: ``min(axis=0)``/``max(axis=0)`` of the stacked points,
    column by column without stacking them (the same values; numpy's reduction over the
    first axis of a narrow array is 20x slower)."""
    parts = [x for x in parts if len(x)]
    if not parts:
        return None
    lo = np.array([np.min([x[:, c].min() for x in parts]) for c in range(3)])
    hi = np.array([np.max([x[:, c].max() for x in parts]) for c in range(3)])
    return lo, hi


def depth_below(env: Envelope, tips: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(M,) mm: how far each tip (M, 3) must rise along machine +Z (``up`` (M, 3), unit,
    workpiece frame) to leave the box from above; 0 where the vertical line above the tip
    misses the box (slab method)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / up
        t1 = (env.lo - tips) * inv
        t2 = (env.hi - tips) * inv
    flat = np.abs(up) < 1e-12
    inside = (tips >= env.lo) & (tips <= env.hi)
    t_lo = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_hi = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    near, far = t_lo.max(axis=1), t_hi.min(axis=1)
    hit = (far > np.maximum(near, 0.0))
    return np.where(hit, far, 0.0)


def _own_segments(toolpath: Toolpath):
    """(a, b) (S, 3): the CL's own moves: consecutive CL points (not across a tool
    change), its arcs, the drilled holes and the cycles' moves between them with each
    hole at its clearance, and every CL point."""
    p = np.asarray(toolpath.positions, float)
    keep = np.ones(max(len(p) - 1, 0), bool)
    for e in toolpath.events:
        if isinstance(e, rec.ToolChange) and 0 < e.index < len(p):
            keep[e.index - 1] = False
    a, b = [p[:-1][keep]], [p[1:][keep]]
    arcs = _arc_segments(toolpath) if toolpath.arcs and len(p) > 1 else None
    if arcs is not None:
        a.append(arcs[0])
        b.append(arcs[1])
    for top, bottom, _k in _hole_segments(toolpath):
        a.append(top[None])
        b.append(bottom[None])
    traverse = _cycle_moves(toolpath)
    a.append(traverse[0])
    b.append(traverse[1])
    a.append(p)
    b.append(p)
    return np.vstack(a), np.vstack(b)


class SegmentDistance:
    """Distance (M,) mm from points (M, 3) to the nearest of the segments a-b (S, 3), with
    candidates from a k-d tree of points sampled along them (spacing <= 0.25 mm, or the
    total length / 2e6), built once."""

    def __init__(self, a: np.ndarray, b: np.ndarray, candidates: int = 16):
        self.a, self.ab = a, b - a
        length = np.linalg.norm(self.ab, axis=1)
        spacing = max(0.25, float(length.sum()) / 2e6)
        count = np.maximum(1, np.ceil(length / spacing).astype(np.int64)) + 1
        self.seg = np.repeat(np.arange(a.shape[0]), count)
        start = np.repeat(np.cumsum(count) - count, count)
        frac = (np.arange(self.seg.size) - start) / np.repeat(count - 1, count)
        from scipy.spatial import cKDTree  # lazy: 0.27 s of import for a run
        self.tree = cKDTree(a[self.seg] + frac[:, None] * self.ab[self.seg]) if len(a) else None
        self.kq = min(candidates, self.seg.size)
        self.spacing = spacing

    def within(self, points: np.ndarray, tol: float) -> np.ndarray:
        """(M,) bool: the point is within ``tol`` mm of a segment. Exact: every segment
        that close has a sample within ``tol`` + spacing / 2 (a ball query)."""
        out = np.zeros(len(points), bool)
        if self.tree is None or not len(points):
            return out
        for i in range(0, len(points), 20000):
            pts = points[i:i + 20000]
            hits = self.tree.query_ball_point(pts, tol + self.spacing / 2)
            counts = np.fromiter((len(h) for h in hits), np.int64, len(hits))
            if not counts.sum():
                continue
            row = np.repeat(np.arange(len(pts)), counts)
            cand = self.seg[np.concatenate([np.asarray(h, np.int64) for h in hits if h])]
            ca, ab = self.a[cand], self.ab[cand]
            den = np.einsum("ni,ni->n", ab, ab)
            t = np.clip(np.einsum("ni,ni->n", pts[row] - ca, ab) / np.where(den > 0, den, 1.0),
                        0.0, 1.0)
            close = np.linalg.norm(pts[row] - (ca + t[:, None] * ab), axis=1) <= tol
            out[i:i + 20000] = np.bincount(row[close], minlength=len(pts)) > 0
        return out

    def __call__(self, points: np.ndarray) -> np.ndarray:
        out = np.full(len(points), np.inf)
        if self.tree is None:
            return out
        for i in range(0, len(points), 65536):
            pts = points[i:i + 65536]
            _, idx = self.tree.query(pts, k=self.kq)
            cand = self.seg[np.asarray(idx).reshape(len(pts), self.kq)]
            ca, ab = self.a[cand], self.ab[cand]
            den = np.einsum("mki,mki->mk", ab, ab)
            t = np.clip(np.einsum("mki,mki->mk", pts[:, None] - ca, ab)
                        / np.where(den > 0, den, 1.0), 0.0, 1.0)
            out[i:i + 65536] = np.linalg.norm(pts[:, None] - (ca + t[..., None] * ab),
                                              axis=2).min(axis=1)
        return out


def _along_tool_axis(machine, sim, moves: np.ndarray, tips: np.ndarray,
                     distance: SegmentDistance, pose) -> np.ndarray:
    """(D,) bool: samples ``tips`` (D, 3) of ``moves`` (D,) on the tool axis above the
    move's start pose (a retract along the tool axis: the tool's body was there), or above
    its end pose when that is a CL pose (an approach along the tool axis to the CL), within
    ``OWN_TOL``."""
    from postproc.emit.simulate import TOOL_CHANGE, tip_pose

    out = np.zeros(len(moves), bool)
    for point, need_cl in ((moves - 1, False), (moves, True)):
        uniq, inv = np.unique(point, return_inverse=True)
        p = np.empty((len(uniq), 3))
        k = np.empty((len(uniq), 3))
        length_of = sim.length[uniq + (0 if need_cl else 1)]  # the tool of the move
        for length in np.unique(length_of):
            rows = length_of == length
            p[rows], k[rows] = (pose or tip_pose)(machine, sim.q[uniq[rows]], float(length))
        ok = distance.within(p, OWN_TOL) if need_cl else sim.kind[uniq] != TOOL_CHANGE
        d = tips - p[inv]
        along = np.einsum("ni,ni->n", d, k[inv])
        perp = np.linalg.norm(d - along[:, None] * k[inv], axis=1)
        out |= ok[inv] & (along >= -OWN_TOL) & (perp <= OWN_TOL)
    return out


def judge_safety(machine, sim, toolpath: Toolpath, spacing: float = SAMPLE_SPACING,
                 pose=None) -> Safety:
    """Every move of the simulated program ``sim`` (``postproc.emit.simulate``) sampled
    (``spacing`` mm), and every block whose tool tip goes more than ``DEPTH_TOL`` below
    the envelope of ``toolpath`` at a point farther than ``OWN_TOL`` from the CL's own
    moves and from the tool's body at every CL pose (tool changes: wherever they are),
    with its worst depth. ``pose``: the FK to use (see ``sample_moves``)."""
    from postproc.emit.simulate import KIND_NAMES, TOOL_CHANGE, sample_moves

    env = safe_envelope(toolpath)
    seg, tips, up, _q = sample_moves(machine, sim, spacing, pose=pose)
    if env is None or not len(seg):
        return Safety(sim.blocks, max(len(sim) - 1, 0), len(seg), env, [])
    depth = depth_below(env, tips, up)
    deep = np.flatnonzero(depth > DEPTH_TOL)
    if deep.size:
        distance = SegmentDistance(*_own_segments(toolpath))
        own = distance.within(tips[deep], OWN_TOL)
        own |= _along_tool_axis(machine, sim, seg[deep], tips[deep], distance, pose)
        own &= sim.kind[seg[deep]] != TOOL_CHANGE
        deep = deep[~own]
    unsafe: dict[int, UnsafeBlock] = {}
    if deep.size:
        order = np.argsort(-depth[deep], kind="stable")
        for i in deep[order]:
            line = int(sim.line[seg[i]])
            if line not in unsafe:
                unsafe[line] = UnsafeBlock(line, sim.texts.get(line, ""),
                                           KIND_NAMES[int(sim.kind[seg[i]])], float(depth[i]))
    blocks = sorted(unsafe.values(), key=lambda u: u.line)
    return Safety(sim.blocks, len(sim) - 1, len(seg), env, blocks)


def report_safety(safety: Safety, *, top: int, out=None) -> bool:
    """Print the safety part of the report; True when no block is unsafe."""
    out = out or sys.stdout
    w = out.write
    env = safety.envelope
    w(f"simulated: {safety.blocks} motion blocks, {safety.moves} moves, {safety.samples} "
      f"tool-tip samples (<= {SAMPLE_SPACING} mm apart)\n")
    if env is None:
        w("safe envelope: none (no feed move in the CL)\n")
        return True
    box = " ".join(f"{c} {lo:.3f}..{hi:.3f}" for c, lo, hi in zip("XYZ", env.lo, env.hi,
                                                                  strict=True))
    w(f"safe envelope (workpiece frame, mm): {box} (feed moves + tool radius "
      f"{env.radius:.3f}), judged from above along machine +Z\n")
    if not safety.unsafe:
        w("unsafe segments: 0\n")
        return True
    w(f"unsafe segments: {len(safety.unsafe)} (tool tip below the envelope outside the CL's "
      f"own moves; worst {safety.worst:.3f} mm)\n")
    for u in sorted(safety.unsafe, key=lambda u: -u.depth)[:top]:
        w(f"  line {u.line}: {u.depth:.3f} mm below ({u.kind}): {u.text}\n")
    return False
