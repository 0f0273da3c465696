"""Linearisation of simultaneous rotary moves.

A controller in joint output interpolates every axis linearly between two blocks. When
rotary axes move, the tool tip of that joint-space interpolation leaves the straight CL
segment and the tool axis leaves the great circle between the two CL axes. This module
inserts intermediate CL poses (interpolated linearly in position and by slerp in axis,
then solved by the inverse kinematics with the rest of the path, so branch choice and
unwrapping stay consistent) until both deviations stay within the profile's tolerances.

Deviation of one move, sampled at interior fractions s of the joint interpolation:
- tip:  distance from FK(q(s)) to the CL segment [p0, p1] (mm);
- axis: angle between the FK tool axis and the great circle through k0 and k1 (rad).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from postproc.diagnostics import Diagnostics, Location
from postproc.kinematics.records import JointPath
from postproc.kinematics.resolve import inserted_joints, stretch_joints
from postproc.parse.records import Arc, MoveKind, Toolpath

SAMPLES = np.linspace(0.0, 1.0, 11)[1:-1]  # interior fractions where a move is checked
MIDPOINT = np.array([0.5])
STUCK = 0.7  # a split move whose pieces keep this share of its deviation ...
MIN_PIECE_MM = 1e-6  # ... and that is shorter than this in position ...
MIN_PIECE_RAD = 1e-9  # ... and in tool axis is a jump of the joints: it will not converge
MAX_ROUNDS = 12
MAX_SPLIT = 64  # at most this many pieces for one move in one round
SOLVE_INSERTED_ONLY = True  # rounds solve only the poses they put in, where that is exact


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (M, S) from points (M, S, 3) to segments a-b, each (M, 3)."""
    ab = (b - a)[:, None, :]
    ap = points - a[:, None, :]
    denom = np.einsum("msi,msi->ms", ab, ab)
    t = np.where(denom > 0, np.einsum("msi,msi->ms", ap, ab) / np.where(denom > 0, denom, 1), 0)
    closest = a[:, None, :] + np.clip(t, 0.0, 1.0)[..., None] * ab
    return np.linalg.norm(points - closest, axis=-1)


def great_circle_angle(axes: np.ndarray, k0: np.ndarray, k1: np.ndarray) -> np.ndarray:
    """Angle (M, S), rad, from unit axes (M, S, 3) to the shorter great-circle arc k0-k1."""
    normal = np.cross(k0, k1)
    norm = np.linalg.norm(normal, axis=-1, keepdims=True)
    degenerate = norm[:, 0] < 1e-12
    normal = np.where(degenerate[:, None], 0.0, normal / np.where(norm > 0, norm, 1.0))
    off_plane = np.arcsin(np.clip(np.abs(np.einsum("msi,mi->ms", axes, normal)), 0.0, 1.0))
    to_k0 = np.arccos(np.clip(np.einsum("msi,mi->ms", axes, k0), -1.0, 1.0))
    return np.where(degenerate[:, None], to_k0, off_plane)


def arc_angle(axes: np.ndarray, k0: np.ndarray, k1: np.ndarray) -> np.ndarray:
    """Angle (M, S), rad, from unit axes (M, S, 3) to the shorter great-circle *arc* from
    k0 to k1 (each (M, 3)): the angle to the arc's plane where the axis projects inside
    the arc, else to the nearer end. The measure `postproc verify` uses (emit/verify.py
    ``arc_angle``), so a move linearisation accepts is one verify would accept; the angle
    to the whole great circle (:func:`great_circle_angle`) misses an axis that overshoots
    an end of the arc, as a rotary axis turning the long way round does."""
    def angle(u, v):
        return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1),
                          np.einsum("...i,...i->...", u, v))

    k0s = np.broadcast_to(k0[:, None, :], axes.shape)
    k1s = np.broadcast_to(k1[:, None, :], axes.shape)
    normal = np.cross(k0, k1)
    norm = np.linalg.norm(normal, axis=-1)
    ok = norm > 1e-12
    normal = normal / np.where(ok, norm, 1.0)[:, None]
    height = np.einsum("msi,mi->ms", axes, normal)
    projected = axes - height[..., None] * normal[:, None, :]
    plen = np.linalg.norm(projected, axis=-1)
    projected = projected / np.where(plen > 0, plen, 1.0)[..., None]
    inside = ok[:, None] & (plen > 0) & (
        angle(k0s, projected) + angle(projected, k1s) <= angle(k0, k1)[:, None] + 1e-12)
    off = np.arcsin(np.clip(np.abs(height), 0.0, 1.0))
    ends = np.minimum(angle(axes, k0s), angle(axes, k1s))
    return np.where(inside, off, ends)


def slerp(k0: np.ndarray, k1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit vectors k0, k1 (M, 3) at fractions s (M,)."""
    cos = np.clip(np.einsum("mi,mi->m", k0, k1), -1.0, 1.0)
    angle = np.arccos(cos)
    small = angle < 1e-9
    sin = np.where(small, 1.0, np.sin(angle))
    w0 = np.where(small, 1.0 - s, np.sin((1.0 - s) * angle) / sin)
    w1 = np.where(small, s, np.sin(s * angle) / sin)
    out = w0[:, None] * k0 + w1[:, None] * k1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def joint_steps(machine, q: np.ndarray) -> np.ndarray:
    """(N-1, k) joint change of each move as the controller interpolates it: modulo
    rotary axes take the shortest way (wrapped to [-pi, pi))."""
    step = np.diff(q, axis=0)
    modulo = np.array([a.rotary and a.modulo for a in machine.axes], dtype=bool)
    if modulo.any():
        step[:, modulo] = (step[:, modulo] + np.pi) % (2 * np.pi) - np.pi
    return step


def moves_joint_steps(machine, q: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """(M, k) ``joint_steps`` of the moves ending at poses ``moves`` (M,) only (the same
    values, without the whole path's differences)."""
    step = q[moves] - q[moves - 1]
    modulo = np.array([a.rotary and a.modulo for a in machine.axes], dtype=bool)
    if modulo.any():
        step[:, modulo] = (step[:, modulo] + np.pi) % (2 * np.pi) - np.pi
    return step


def deviation_at(
    machine, toolpath: Toolpath, joints: JointPath, steps: np.ndarray, moves: np.ndarray,
    fractions: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Worst tip deviation (M,) in mm and axis deviation (M,) in rad of the joint-space
    moves ending at poses ``moves`` (M,), sampled at interior ``fractions`` (S,)."""
    from postproc.kinematics import tool_pose

    if moves.size == 0:
        return np.zeros(0), np.zeros(0)
    q = joints.joints
    qs = q[moves - 1][:, None, :] + fractions[None, :, None] * steps[moves - 1][:, None, :]
    pos, axes = tool_pose(machine, qs.reshape(-1, q.shape[1]), joints.tool_length)
    pos = pos.reshape(moves.size, fractions.size, 3)
    axes = axes.reshape(moves.size, fractions.size, 3)
    p, k = toolpath.positions, toolpath.axes
    k0, k1 = k[moves - 1], k[moves]
    k0 = k0 / np.linalg.norm(k0, axis=1, keepdims=True)  # CL files round the axis
    k1 = k1 / np.linalg.norm(k1, axis=1, keepdims=True)
    tip = segment_distance(pos, p[moves - 1], p[moves]).max(axis=1)
    ang = arc_angle(axes, k0, k1).max(axis=1)
    return tip, ang


def move_deviation(
    machine, toolpath: Toolpath, joints: JointPath
) -> tuple[np.ndarray, np.ndarray]:
    """Tip deviation (N,) in mm and axis deviation (N,) in rad of the joint-space move
    that ends at each pose (0 for the first pose and for moves that are not checked)."""
    n = len(toolpath)
    tip = np.zeros(n)
    ang = np.zeros(n)
    if n < 2 or not any(joints.rotary):
        return tip, ang
    steps = joint_steps(machine, joints.joints)
    checked = np.flatnonzero(moves_to_check(toolpath, joints, steps))
    tip[checked], ang[checked] = deviation_at(machine, toolpath, joints, steps, checked, SAMPLES)
    return tip, ang


def deviation_ratio(
    machine, toolpath: Toolpath, joints: JointPath, moves: np.ndarray, tol: tuple[float, float]
) -> np.ndarray:
    """(M,) worst deviation of the moves ending at ``moves`` as a multiple of the
    tolerance ``(mm, rad)``. Every move is screened at its midpoint (where a joint
    interpolation deviates most for small steps); only moves that come within a quarter
    of the tolerance there are sampled at every fraction of SAMPLES."""
    from postproc.parallel import MAX_ROWS_PER_PIECE, map_rows

    steps = joint_steps(machine, joints.joints)
    tip, ang = map_rows(  # row-wise: the cores share the moves, the same values
        lambda part: deviation_at(machine, toolpath, joints, steps, part, MIDPOINT), moves)
    ratio = np.maximum(tip / tol[0], ang / tol[1])
    close = ratio > 0.25
    tip, ang = map_rows(
        lambda part: deviation_at(machine, toolpath, joints, steps, part, SAMPLES),
        moves[close], max_rows=MAX_ROWS_PER_PIECE // SAMPLES.size)
    ratio[close] = np.maximum(ratio[close], np.maximum(tip / tol[0], ang / tol[1]))
    return ratio


def moves_to_check(toolpath: Toolpath, joints: JointPath, steps: np.ndarray) -> np.ndarray:
    """(N,) bool: feed moves (linear or arc) whose rotary axes change, not after a
    reconfiguration (the emitter retracts there) and not the first pose.
    ``steps``: (N-1, k) joint change of each move (:func:`joint_steps`)."""
    rot = np.asarray(joints.rotary, dtype=bool)
    mask = np.zeros(len(toolpath), dtype=bool)
    if len(toolpath) < 2 or not rot.any():
        return mask
    moving = np.abs(steps[:, rot]).max(axis=1) > 1e-12
    kinds = toolpath.kinds[1:]
    feed = (kinds == MoveKind.FEED) | (kinds == MoveKind.ARC)
    mask[1:] = moving & feed & ~joints.reconfigure[1:]
    return mask


def changed_poses(machine, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(N,) bool: poses whose joints (N, k) differ between two solves by more than 1e-12
    (modulo rotary axes modulo a turn)."""
    diff = new - old
    modulo = np.array([a.rotary and a.modulo for a in machine.axes], dtype=bool)
    if modulo.any():
        diff[:, modulo] = (diff[:, modulo] + np.pi) % (2 * np.pi) - np.pi
    return np.abs(diff).max(axis=1) > 1e-12


def degenerate_moves(toolpath: Toolpath, moves: np.ndarray | None = None) -> np.ndarray:
    """(M,) bool: of the moves ending at poses ``moves`` (default: every pose), those too
    short in position and tool axis to be split further (MIN_PIECE_MM, MIN_PIECE_RAD).
    A move whose deviation does not shrink when split is only given up on once it is that
    short: near the singular direction the first rotary axis turns fast over a short
    stretch of the path (up to 180 degrees where the tool axis passes the singular
    direction closely), and the pieces that hold that stretch keep most of the deviation
    for a round or two before it shrinks."""
    p = np.asarray(toolpath.positions, float)
    k = np.asarray(toolpath.axes, float)
    moves = np.arange(len(toolpath)) if moves is None else np.asarray(moves, dtype=np.int64)
    out = np.ones(moves.size, dtype=bool)
    later = moves > 0  # the first pose ends no move
    end = moves[later]
    if end.size:
        dp = np.linalg.norm(p[end] - p[end - 1], axis=1)
        k0, k1 = k[end - 1], k[end]
        k0 = k0 / np.linalg.norm(k0, axis=1, keepdims=True)
        k1 = k1 / np.linalg.norm(k1, axis=1, keepdims=True)
        dk = np.linalg.norm(k1 - k0, axis=1)
        out[later] = (dp < MIN_PIECE_MM) & (dk < MIN_PIECE_RAD)
    return out


def subdivide(toolpath: Toolpath, pieces: np.ndarray) -> tuple[Toolpath, np.ndarray]:
    """Split move i into ``pieces[i]`` moves (1 = unchanged) by inserting poses on the CL
    segment (linear positions, slerp axes). Returns the new toolpath and, for each old
    pose, its new index."""
    n = len(toolpath)
    pieces = np.maximum(pieces.astype(np.int64), 1)
    new_index = np.cumsum(pieces) - 1  # old pose i lands here
    total = int(new_index[-1]) + 1
    split = np.flatnonzero(pieces > 1)
    if split.size <= SPLICE_MAX_MOVES:  # few moves split: the arrays put together in blocks
        counts = pieces[split] - 1
        at = np.repeat(split, counts)  # the old move each inserted pose is in
        step = np.arange(at.size) - np.repeat(np.cumsum(counts) - counts, counts)
        f = (step + 1) / pieces[at]  # 0 < f < 1, as below
        p0, p1 = toolpath.positions[np.maximum(at - 1, 0)], toolpath.positions[at]

        def put(old: np.ndarray, rows: np.ndarray) -> np.ndarray:
            return spliced(old, split, counts, rows)

        positions = put(toolpath.positions, p0 + f[:, None] * (p1 - p0))
        axes = put(toolpath.axes, slerp(toolpath.axes[np.maximum(at - 1, 0)],
                                        toolpath.axes[at], f))
        feeds, kinds, lines = (put(a, a[at]) for a in
                               (toolpath.feeds, toolpath.kinds, toolpath.lines))
    else:
        owner = np.repeat(np.arange(n), pieces)  # which old move each new pose belongs to
        step = np.arange(total) - np.repeat(new_index - pieces + 1, pieces)  # 0..pieces-1
        frac = (step + 1) / pieces[owner]  # 1 for the original pose itself
        positions = toolpath.positions[owner]  # the original poses keep their values
        axes = toolpath.axes[owner]
        inserted = np.flatnonzero(frac != 1.0)
        if inserted.size:  # the poses put in: on the segment (position), by slerp (axis)
            at, f = owner[inserted], frac[inserted]
            prev = np.maximum(at - 1, 0)
            p0, p1 = toolpath.positions[prev], toolpath.positions[at]
            positions[inserted] = p0 + f[:, None] * (p1 - p0)
            axes[inserted] = slerp(toolpath.axes[prev], toolpath.axes[at], f)
        feeds, kinds, lines = toolpath.feeds[owner], toolpath.kinds[owner], toolpath.lines[owner]

    def remap(event):
        index = int(new_index[event.index] - pieces[event.index] + 1) if event.index < n else total
        return event if index == event.index else dataclasses.replace(event, index=index)

    def remap_arc(arc: Arc) -> Arc:
        start = int(new_index[arc.start_index] - pieces[arc.start_index] + 1)
        return dataclasses.replace(arc, start_index=start, end_index=int(new_index[arc.end_index]))

    refined = dataclasses.replace(
        toolpath,
        positions=positions,
        axes=axes,
        feeds=feeds,
        kinds=kinds,
        lines=lines,
        events=tuple(remap(e) for e in toolpath.events),
        arcs=tuple(remap_arc(a) for a in toolpath.arcs),
    )
    return refined, new_index


SPLICE_MAX_MOVES = 4096  # up to this many split moves, refined arrays are put in blocks


def spliced(old: np.ndarray, before: np.ndarray, counts: np.ndarray, rows: np.ndarray,
            axis: int = 0) -> np.ndarray:
    """``old`` with ``rows`` put in along ``axis``: ``counts[j]`` of them (in order) before
    old row ``before[j]`` (increasing), as one concatenation of blocks (the same values as
    a gather, at copying speed when the blocks are few)."""
    parts, start, r = [], 0, 0
    take = (slice(None),) * axis
    for b, c in zip(before.tolist(), counts.tolist(), strict=True):
        parts.append(old[take + (slice(start, b),)])
        parts.append(rows[take + (slice(r, r + c),)])
        start, r = b, r + c
    parts.append(old[take + (slice(start, None),)])
    return np.concatenate(parts, axis=axis)


def refined_solutions(machine, toolpath: Toolpath, new_index: np.ndarray, previous):
    """Rotary solutions of ``toolpath`` (a path ``subdivide`` refined; ``new_index`` where
    each old pose went): the old poses' from ``previous`` (None: all solved here), only the
    inserted poses solved (each pose is solved on its own: the same values)."""
    from postproc.kinematics.inverse import rotary_solutions

    axes = np.asarray(toolpath.axes, dtype=float)
    if previous is None:
        return rotary_solutions(machine, axes)
    inserted = np.ones(len(toolpath), dtype=bool)
    inserted[new_index] = False
    new = np.flatnonzero(inserted)
    solved = rotary_solutions(machine, axes[new])
    counts = np.diff(new_index, prepend=-1) - 1  # poses put in before each old one
    before = np.flatnonzero(counts)
    if before.size > SPLICE_MAX_MOVES:
        return previous.placed(len(toolpath), new_index, solved, new)
    from postproc.kinematics.inverse import RotarySolutions

    c = counts[before]
    return RotarySolutions(spliced(previous.theta, before, c, solved.theta, axis=1),
                           spliced(previous.singular, before, c, solved.singular),
                           spliced(previous.miss, before, c, solved.miss))


def solved_solutions(joints: JointPath):
    """The rotary solutions ``solve_joints`` solved ``joints`` from (None when it did not
    keep them). Their singular poses' second angle is the one it set; any later solve sets
    it again, and the other functions here do not read it."""
    kept = joints.meta.get("solved_rows")
    return kept if kept is not None and kept.theta.shape[1] == len(joints) else None


def linearize(machine, toolpath: Toolpath, joints: JointPath, *, diag: Diagnostics,
              prev: np.ndarray | None = None, index_map: bool = False):
    """Return ``(toolpath, joints)`` refined so that the joint interpolation of every
    feed move stays within ``machine.motion`` tip (mm) and axis (deg) tolerances.

    In TCP output the controller interpolates the tool tip itself, so nothing is added.
    ``prev`` (r,) rad: the unwrapped rotary angles before the first pose, as
    ``solve_joints`` took them (a window of a longer path, ``postproc/windowed.py``).
    ``index_map``: put ``meta["refined_index"]`` (N,) int64, the refined index of every
    pose of ``toolpath``, into the returned joints."""
    from postproc.kinematics import solve_joints

    refined = np.arange(len(toolpath), dtype=np.int64)
    if index_map:
        joints.meta["refined_index"] = refined
    if machine.controller.output_mode == "tcp":
        return toolpath, joints
    tol_mm = float(machine.motion.linearize_tol_mm)
    tol_rad = np.radians(float(machine.motion.linearize_tol_deg))
    original = len(toolpath)
    quiet = Diagnostics(quiet=True)  # re-solves repeat what the first solve reported
    steps = joint_steps(machine, joints.joints) if len(toolpath) > 1 else np.zeros((0, 0))
    pending = moves_to_check(toolpath, joints, steps)  # (N,) moves still to evaluate
    parent = np.full(len(toolpath), np.inf)  # ratio of the move a piece was split from
    stuck = np.zeros(len(toolpath), dtype=bool)
    solutions = solved_solutions(joints)  # rotary solutions of the path as last solved
    for rounds_left in range(MAX_ROUNDS, -1, -1):
        moves = np.flatnonzero(pending)
        ratio = np.zeros(len(toolpath))
        ratio[moves] = deviation_ratio(machine, toolpath, joints, moves, (tol_mm, tol_rad))
        over = ratio > 1.0
        # Splitting a smooth move shrinks the deviation of its pieces with the square of
        # their length; pieces that keep most of it sit on a jump of the joints.
        suspect = np.flatnonzero(over & (ratio > STUCK * parent))
        stuck[suspect] |= degenerate_moves(toolpath, suspect)
        split = over & ~stuck
        if not split.any():
            break
        if rounds_left == 0:
            worst = int(np.argmax(np.where(split, ratio, 0.0)))
            diag.warn(
                f"linearisation stopped after {MAX_ROUNDS} rounds with {int(split.sum())} "
                f"move(s) still {ratio[worst]:.2f} x the tolerance off the CL segment",
                Location(toolpath.source, int(toolpath.lines[worst])),
            )
            break
        pieces = np.where(split, np.minimum(np.ceil(np.sqrt(ratio) * 1.05), MAX_SPLIT), 1)
        # a piece that kept most of its move's deviation holds a fast turn of a rotary
        # axis (near the singular direction): split it as finely as a round allows, so
        # that the rounds (each a solve of the whole path) stay few
        pieces = np.where(split & (ratio > STUCK * parent), MAX_SPLIT, pieces)
        toolpath, new_index = subdivide(toolpath, pieces)
        refined = new_index[refined]
        owner = np.repeat(np.arange(pieces.size), pieces.astype(np.int64))
        solutions = refined_solutions(machine, toolpath, new_index, solutions)
        resolved = None
        if SOLVE_INSERTED_ONLY:  # what the whole solve gives, solving only what can change
            resolved = inserted_joints(machine, toolpath, joints, new_index, solutions)
            if resolved is not None:  # every old pose as it was
                joints, moved = resolved, np.zeros(new_index.size, dtype=bool)
            else:
                # (a stretch never reaches the first pose, where ``prev`` would count)
                stretched = stretch_joints(machine, toolpath, joints, new_index, solutions)
                if stretched is not None:  # old poses of the stretches may have moved
                    joints, moved = stretched
                    resolved = joints
        if resolved is None:
            before = joints.joints
            joints = solve_joints(machine, toolpath, diag=quiet,
                                  tool_length=joints.tool_length, solutions=solutions.copy(),
                                  prev=prev)
            # the pieces, and every old move whose joints the new solve changed (inserted
            # poses move run boundaries, and with them the branch or the bridged held angle)
            moved = changed_poses(machine, before, joints.joints[new_index])
        again = np.zeros(len(toolpath), dtype=bool)
        again[new_index] = moved
        again[new_index[1:]] |= moved[:-1] & (pieces[1:] == 1)
        pending = (split[owner] | again) & moves_to_check(
            toolpath, joints, joint_steps(machine, joints.joints)
        )
        parent = np.where(split, ratio, np.inf)[owner]
        stuck = stuck[owner] & (np.arange(owner.size) == new_index[owner])
    bad = np.flatnonzero(stuck)
    tip = ang = np.zeros(0)
    if bad.size:
        steps = joint_steps(machine, joints.joints)
        tip, ang = deviation_at(machine, toolpath, joints, steps, bad, SAMPLES)
    if index_map:  # a window: the caller tells of the moves over its own poses
        joints.meta["refined_index"] = refined
        joints.meta["unlinearised"] = (bad, tip, ang, np.asarray(toolpath.lines)[bad])
    else:
        warn_unlinearised(machine, diag, toolpath.source, bad.size, tip, ang,
                          np.asarray(toolpath.lines)[bad])
    note_added(machine, diag, len(toolpath) - original)
    return toolpath, joints


def warn_unlinearised(machine, diag: Diagnostics, source: str, count: int, tip: np.ndarray,
                      ang: np.ndarray, lines: np.ndarray) -> None:
    """The warning of ``count`` moves linearisation could not refine; ``tip`` (mm) and
    ``ang`` (rad) (S,): how far each is off its CL segment, ``lines`` (S,) their CL lines
    (the worst is reported)."""
    if not count:
        return
    tol_mm = float(machine.motion.linearize_tol_mm)
    tol_rad = np.radians(float(machine.motion.linearize_tol_deg))
    worst = int(np.argmax(np.maximum(tip / tol_mm, ang / tol_rad)))
    diag.warn(
        f"{count} move(s) cannot be linearised (the joints jump within the move, "
        f"e.g. through the singular direction); worst: {tip[worst]:.4f} mm / "
        f"{np.degrees(ang[worst]):.4f} deg off the CL segment",
        Location(source, int(lines[worst])),
    )


def note_added(machine, diag: Diagnostics, added: int) -> None:
    """The note of ``added`` points linearisation inserted (none when 0)."""
    if added:
        tol_mm = float(machine.motion.linearize_tol_mm)
        tol_rad = np.radians(float(machine.motion.linearize_tol_deg))
        diag.note(f"linearisation added {added} points (tolerance {tol_mm} mm, "
                  f"{np.degrees(tol_rad):.4g} deg)")
