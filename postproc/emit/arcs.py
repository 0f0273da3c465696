"""Circular interpolation: which CL arcs are written as circular blocks, in which plane.

The reader expands every CL arc (``Toolpath.arcs``) into chord points; the IK solves
them like any other pose. An arc is written as one circular block (G2/G3, Heidenhain
``CC`` + ``C``), or a few when it sweeps more than ``max_arc_sweep``, when the *program's*
coordinates make it a circle the controller can interpolate:

- the rotary words do not change over the arc (no reconfiguration in it), so the block is
  a plain feed move of the linear axes (G94, never G93);
- with the rotary axes held, the tool tip is an affine function of X Y Z (joint output;
  in TCP output X Y Z are the tip itself); that map must be orthogonal (a rigid motion):
  ``|J^T J - I| <= 1e-9``;
- the arc's normal in the program's X Y Z is a principal axis: its tilt times the radius
  is at most ``PLANE_TOL`` (1e-6 mm; the plane's normal may be off by at most 1 nm over
  the radius), and the plane is one the profile allows (``arc_planes``);
- every chord point of the arc, in the program's coordinates, lies on the circle (its
  distance to the centre) and on the helix (the axial coordinate linear in the angle)
  within half the last digit of the linear words; after rounding the start, end and
  centre words, the radii at start and end and the swept angle agree within two digits;
- the joints were not compensated (``joints.meta["compensation"]``: the compensated
  joints of the chord points are not on a circle, so they stay points).

Pieces end at chord points of the CL arc (exact IK poses), each piece at most
``max_arc_sweep`` (default 180 degrees, so no full circle and no ambiguous near-360-degree
end point is ever written).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.emit.geometry import linear_jacobian
from postproc.emit.numfmt import fixed_point
from postproc.emit.setup import OutputSetup
from postproc.intsets import unique_ints
from postproc.kinematics.records import JointPath
from postproc.parse.records import MoveKind, Toolpath, arc_table

PLANE_TOL = 1e-6  # mm: tilt of the arc normal from the principal axis, times the radius
RIGID_TOL = 1e-9  # |J^T J - I| of the tip map with the rotary axes held
IN_PLANE = {2: (0, 1), 1: (2, 0), 0: (1, 2)}  # normal -> (first, second) axis of the plane


@dataclass
class ArcPieces:
    """A circular blocks. start, end (A,) CL indices of each block's start and end point;
    normal (A,) int8 plane normal in X Y Z order (2: G17, 1: G18, 0: G19); ccw (A,) bool
    (right-hand rule about the positive normal, i.e. G3); center (A, 3) mm in the
    program's X Y Z; length (A,) mm path length of the block (helix included); sweep (A,)
    rad swept angle (> 0)."""

    start: np.ndarray
    end: np.ndarray
    normal: np.ndarray
    ccw: np.ndarray
    center: np.ndarray
    length: np.ndarray
    sweep: np.ndarray | None = None  # (A,) rad, > 0

    def __len__(self) -> int:
        return int(self.start.size)


class _PointXYZ:
    """The program's X Y Z (3 columns ``lin`` of ``values`` (N, k)) of the arcs' points
    (CL indices ``idx`` (T,)), read from ``values`` where they are asked for; the (T, 3)
    table itself is made only when points are set (in tilted work planes)."""

    def __init__(self, values: np.ndarray, lin: np.ndarray, idx: np.ndarray) -> None:
        whole = values.shape[1] == 3 and np.array_equal(lin, np.arange(3))
        self.xyz = np.ascontiguousarray(values if whole else values[:, lin])  # (N, 3)
        self.idx = idx
        self.table: np.ndarray | None = None  # (T, 3) once a point is set

    def set(self, points: np.ndarray, xyz: np.ndarray) -> None:
        if self.table is None:
            self.table = self.xyz[self.idx]
        self.table[points] = xyz

    def rows(self, points: np.ndarray) -> np.ndarray:
        """(len(points), 3) X Y Z of the points at flat indices ``points``."""
        if self.table is not None:
            return self.table[points]
        return self.xyz[self.idx[points]]

    def pick(self, cols: np.ndarray) -> np.ndarray:
        """(T,) column ``cols[t]`` of every point ``t`` (a gather on the flat array, which
        numpy does faster than the two-index form)."""
        if self.table is not None:
            return self.table.reshape(-1)[np.arange(cols.size) * 3 + cols]
        return self.xyz.reshape(-1)[self.idx * 3 + cols]


def _empty() -> ArcPieces:
    z = np.zeros(0, dtype=np.int64)
    return ArcPieces(z, z.copy(), np.zeros(0, np.int8), np.zeros(0, bool), np.zeros((0, 3)),
                     np.zeros(0), np.zeros(0))


def arc_pieces(setup: OutputSetup, machine, toolpath: Toolpath, joints: JointPath,
               values: np.ndarray, frames=()) -> tuple[ArcPieces, int]:
    """The circular blocks of the program and the number of CL arcs left as points.
    ``values`` (N, k): output values (mm, degrees) of every CL move. ``frames``: the
    tilted work planes, ``(first CL index, last CL index, R (3, 3))`` each: an arc inside
    one is written in the plane's X Y Z (R^T p), an arc across a plane's edge is points.

    Vectorized over all arcs: every check works on the (T,) points of all arcs at once
    (``owner`` maps a point to its arc); only the rare arc whose equal-share cuts do not
    fit ``max_arc_sweep`` is cut in a Python loop."""
    arcs = toolpath.arcs
    if not setup.arcs or not arcs or "compensation" in joints.meta:
        return _empty(), len(arcs) if setup.arcs else 0
    letters = setup.letters
    rotary = np.array(setup.rotary)
    if any(c not in letters for c in "XYZ") or np.count_nonzero(~rotary) != 3:
        return _empty(), len(arcs)
    n_moves = len(values)
    lin = np.array([letters.index(c) for c in "XYZ"])
    dec = np.array([setup.decimals[j] for j in lin])
    half = 0.5 * 10.0 ** -float(dec.min())  # half the coarsest linear digit, mm
    table = arc_table(arcs)
    start = table.start_index - 1
    end = table.end_index
    keep = (start >= 0) & (end > start) & (end < n_moves)
    sel = np.flatnonzero(keep)
    if sel.size == 0:
        return _empty(), len(arcs)
    start, end = start[sel], end[sel]
    center_w = table.center[sel]
    axis_w = table.axis[sel]
    a_count = sel.size
    count = end - start + 1
    owner = np.repeat(np.arange(a_count), count)  # (T,) arc of each point
    first = np.cumsum(count) - count  # (A,) flat index of each arc's start point
    last = first + count - 1
    flat = np.arange(owner.size)
    at_start = first[owner]  # (T,) flat index of each point's arc start
    idx = flat - at_start
    idx += start[owner]  # (T,) CL index of each point
    interior = flat != at_start
    del flat, at_start  # (T,) temporaries go as soon as they are used (peak memory)

    def any_per_arc(mask):
        return np.bincount(owner, weights=mask, minlength=a_count) > 0

    kinds = np.asarray(toolpath.kinds)
    reconf = np.asarray(joints.reconfigure, dtype=bool)
    bad_point = kinds[idx] != MoveKind.ARC
    bad_point |= reconf[idx]
    bad_point &= interior
    del interior
    for j in np.flatnonzero(rotary):  # the rotary words do not change
        col = fixed_point(values[:, j], setup.decimals[j])
        bad_point |= col[idx] != col[start[owner]]
    pid = None  # (T,) work plane of each point (-1: none), with frames only
    pid_first = np.full(a_count, -1, dtype=np.int64)  # ... of each arc's start point
    if frames:
        plane_id = np.full(n_moves, -1, dtype=np.int64)
        for f, (lo, hi, _) in enumerate(frames):
            plane_id[lo : hi + 1] = f
        pid = plane_id[idx]
        pid_first = pid[first]
        bad_point |= pid != pid_first[owner]
    bad = any_per_arc(bad_point)
    del bad_point

    # --- the affine map workpiece -> program X Y Z of each arc -------------------------
    positions = np.asarray(toolpath.positions, float)
    pts_xyz = _PointXYZ(np.asarray(values, float), lin, idx)  # program X Y Z of the points
    if setup.tcp:  # X Y Z are the tip itself
        tips0 = positions[start]
        maps = np.repeat(np.eye(3)[None], a_count, axis=0)
    else:  # one FK call for every arc: d tip / d XYZ at its start pose
        q = np.asarray(joints.joints, dtype=float)[start]
        tips0, jac = linear_jacobian(machine, q, lin, joints.tool_length)
        gram = np.einsum("aji,ajk->aik", jac, jac)
        rigid = np.abs(gram - np.eye(3)[None]).max(axis=(1, 2)) <= RIGID_TOL
        maps = np.transpose(jac, (0, 2, 1))  # the inverse of an orthogonal map
        in_frame = pid_first >= 0
        bad |= ~rigid & ~in_frame
    if frames:  # in a tilted work plane: X Y Z = R^T tip
        stack = np.array([f[2] for f in frames], dtype=float)  # (F, 3, 3)
        arc_plane = pid_first
        tilted = np.flatnonzero(arc_plane >= 0)
        maps[tilted] = np.transpose(stack[arc_plane[tilted]], (0, 2, 1))
        tips0[tilted] = positions[start[tilted]]
        pts = np.flatnonzero(pid >= 0)
        pts_xyz.set(pts, np.einsum("ti,tij->tj", positions[idx[pts]], stack[pid[pts]]))
    normal = np.einsum("aij,aj->ai", maps, axis_w)
    center = pts_xyz.rows(first) + np.einsum("aij,aj->ai", maps, center_w - tips0)
    k = np.argmax(np.abs(normal), axis=1)
    bad |= ~np.isin(k, np.array(setup.arc_normals, dtype=np.int64))
    along = np.take_along_axis(normal, k[:, None], axis=1)[:, 0]
    tilt = np.sqrt(np.maximum(np.einsum("ai,ai->a", normal, normal) - along**2, 0.0))

    # --- circle and helix in the plane ----------------------------------------------
    ka, kb = _FIRST[k], _SECOND[k]
    rows = np.arange(a_count)
    u = pts_xyz.pick(ka[owner]) - center[rows, ka][owner]
    v = pts_xyz.pick(kb[owner]) - center[rows, kb][owner]
    radius = np.hypot(u, v)
    r0 = radius[first]
    bad |= (r0 <= 10 * half) | (tilt * r0 > PLANE_TOL)
    radius -= r0[owner]
    bad |= np.maximum.reduceat(np.abs(radius, out=radius), first) > half
    del radius
    theta = np.arctan2(v, u)
    del u, v
    step = np.zeros(owner.size)
    step[1:] = (theta[1:] - theta[:-1] + np.pi) % (2 * np.pi) - np.pi
    del theta
    step[first] = 0.0
    turned = np.cumsum(step)
    turned -= turned[first][owner]  # signed angle from each arc's start
    inner = count - 1
    ccw = np.bincount(owner, weights=step > 0, minlength=a_count) == inner
    cw = np.bincount(owner, weights=step < 0, minlength=a_count) == inner
    bad |= ~(ccw | cw) | (inner == 0)
    del step
    angle = np.abs(turned, out=turned)  # (T,) swept angle at each point, rad
    del turned
    total = angle[last]
    w = pts_xyz.pick(k[owner])
    with np.errstate(invalid="ignore", divide="ignore"):
        pred = w[first][owner] + (w[last] - w[first])[owner] * angle / total[owner]
    pred -= w
    bad |= ~(np.maximum.reduceat(np.abs(pred, out=pred), first) <= half)
    del pred
    good = np.flatnonzero(~bad)
    refused = len(arcs) - good.size
    if good.size == 0:
        return _empty(), refused

    # --- pieces of at most max_arc_sweep, cut at chord points near equal shares -------
    limit = min(setup.max_arc_sweep, 0.99 * 2 * np.pi) + 1e-9  # never a full circle
    pieces = np.maximum(1, np.ceil(total[good] / limit - 1e-12).astype(np.int64))
    offset = float(total.max()) + 10.0
    key = angle + owner * offset  # increasing over all points of all arcs
    cut_arc = np.repeat(good, pieces - 1)
    share = np.arange(cut_arc.size) - np.repeat(np.cumsum(pieces - 1) - (pieces - 1),
                                                pieces - 1) + 1
    target = total[cut_arc] * share / np.repeat(pieces, pieces - 1) + cut_arc * offset
    right = np.clip(np.searchsorted(key, target), first[cut_arc] + 1, last[cut_arc])
    left = np.maximum(right - 1, first[cut_arc])
    cut = np.where(np.abs(key[left] - target) <= np.abs(key[right] - target) + 1e-9, left,
                   right)  # near ties (1 nrad): the earlier point
    ends = np.concatenate([first[good], cut, last[good]])
    arc_of = np.concatenate([good, cut_arc, good])
    order = np.lexsort((ends, arc_of))
    ends, arc_of = ends[order], arc_of[order]
    seg = arc_of[1:] == arc_of[:-1]  # consecutive cut points of one arc: a piece
    i0, i1, pa = ends[:-1][seg], ends[1:][seg], arc_of[:-1][seg]
    sweep = angle[i1] - angle[i0]
    piece_bad = (i1 <= i0) | (sweep > limit)
    redo = unique_ints(pa[piece_bad])
    if redo.size:  # equal shares do not fit: cut these arcs one by one
        keep_piece = ~np.isin(pa, redo)
        i0, i1, pa = i0[keep_piece], i1[keep_piece], pa[keep_piece]
        extra = [(a, _cuts(angle[first[a] : last[a] + 1], limit)) for a in redo]
        more = [(first[a] + c0, first[a] + c1, a) for a, cuts in extra if cuts is not None
                for c0, c1 in zip(cuts[:-1], cuts[1:], strict=True)]
        if more:
            m0, m1, ma = (np.array(x, dtype=np.int64) for x in zip(*more, strict=True))
            i0, i1, pa = np.concatenate([i0, m0]), np.concatenate([i1, m1]), np.concatenate(
                [pa, ma])
        failed = [a for a, cuts in extra if cuts is None]
        if failed:
            dropped = np.isin(pa, failed)
            i0, i1, pa = i0[~dropped], i1[~dropped], pa[~dropped]
        order = np.lexsort((i0, pa))
        i0, i1, pa = i0[order], i1[order], pa[order]
        sweep = angle[i1] - angle[i0]
    ok = _rounded_arcs_ok(pts_xyz.rows(i0), pts_xyz.rows(i1), center[pa], dec, ka[pa],
                          kb[pa], sweep, ccw[pa])
    arc_ok = np.ones(a_count, bool)
    arc_ok[pa[~ok]] = False
    take = arc_ok[pa]
    i0, i1, pa, sweep = i0[take], i1[take], pa[take], sweep[take]
    refused = len(arcs) - unique_ints(pa).size
    dw = w[i1] - w[i0]
    return ArcPieces(idx[i0], idx[i1], k[pa].astype(np.int8), ccw[pa], center[pa],
                     np.hypot(r0[pa] * sweep, dw), sweep), refused


_FIRST = np.array([1, 2, 0])  # plane normal -> first in-plane axis (G19 Y, G18 Z, G17 X)
_SECOND = np.array([2, 0, 1])  # and the second (G19 Z, G18 X, G17 Y)


def _rounded_arcs_ok(p0, p1, center, dec, ka, kb, sweep, ccw) -> np.ndarray:
    """(P,) bool: the arc the controller makes of the rounded start, end and centre words
    has the same radius at both ends and the same sweep within two units of the last
    digit, and start and end differ (no full circle). p0, p1, center (P, 3) mm; ka, kb
    (P,) in-plane axes; sweep (P,) rad; ccw (P,) bool."""
    scale = 10.0 ** -dec.astype(float)
    fixed = [np.column_stack([fixed_point(x[:, c], int(dec[c])) * scale[c] for c in range(3)])
             for x in (p0, p1, center)]
    rows = np.arange(len(ka))
    s_r, e_r, c_r = fixed
    su, sv = s_r[rows, ka] - c_r[rows, ka], s_r[rows, kb] - c_r[rows, kb]
    eu, ev = e_r[rows, ka] - c_r[rows, ka], e_r[rows, kb] - c_r[rows, kb]
    unit = np.minimum(scale[ka], scale[kb])
    rs, re = np.hypot(su, sv), np.hypot(eu, ev)
    turn = np.arctan2(su * ev - sv * eu, su * eu + sv * ev)  # (-pi, pi]
    seen = np.where(ccw, turn, -turn)
    seen = np.where(seen <= 0, seen + 2 * np.pi, seen)
    return ((np.abs(rs - re) <= 2 * unit) & (rs >= 10 * unit)
            & (np.hypot(eu - su, ev - sv) >= 2 * unit) & (np.abs(seen - sweep) * rs <= 2 * unit))


def _cuts(angle: np.ndarray, limit: float) -> list[int] | None:
    """Indices of the chord points where the pieces of an arc end (0 first): as few
    pieces as ``limit`` (rad) allows, cut at the points nearest to equal shares."""
    total = float(angle[-1])
    count = max(1, int(np.ceil(total / limit - 1e-12)))
    for pieces in range(count, angle.size):
        # the point nearest to each equal share (near ties: the earlier), by bisection of
        # the non-decreasing ``angle``: O(pieces log points), not O(pieces * points)
        target = total * np.arange(1, pieces) / pieces
        hi = np.minimum(np.searchsorted(angle, target, side="left"), angle.size - 1)
        lo = np.maximum(hi - 1, 0)
        best = np.minimum(np.abs(angle[hi] - target), np.abs(angle[lo] - target))
        j = np.searchsorted(angle, target - best - 1e-9, side="left")
        cuts = np.concatenate([[0], j])
        step = np.diff(angle[cuts])
        if np.any(np.diff(cuts) <= 0) or np.any(step > limit):
            continue
        if angle[-1] - angle[cuts[-1]] <= limit:
            return [*(int(c) for c in cuts), angle.size - 1]
    return None
