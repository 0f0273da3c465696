"""Where compensation holds a rotary axis, and how it blends in and out of the hold.

Near the singular direction (the tool axis within ``HOLD_CONE_DEG`` of a rotary axis: C
on an A/C table with a nearly vertical tool) that axis hardly turns the tool, so the
exact orientation would need a correction of (orientation error) / sin(angle) of it: a
*swing*. The solver (newton.py, jitnewton.py) holds it at those poses. Holding every pose
of the cone throws away corrections that cost only a degree of C, and switching from
held to free between two poses makes the correction jump (docs/compensation.md).

:func:`blend_holds` decides per held pose instead, from the swing that releasing it
would need:

- swing <= ``RELEASE_FULL_DEG``: released, the orientation made exact;
- swing >= ``RELEASE_NONE_DEG``: held, as the solver left it;
- in between: a smooth share ``w`` of the swing (C1 smoothstep in the swing), the held
  axis fixed at ``q_held + w * (q_free - q_held)`` and the rest solved again, so the
  position stays exact and the orientation is corrected as far as the other axes can.

Then every feed move that touches such a pose is measured on the erroneous machine (its
joint interpolation at the interior fractions linearisation uses, against the CL segment
and great circle) and must not depart more than the profile's linearisation tolerance,
or, next to a pose that stays held, more than that pose's own error plus the nominal
move's own departure. Where a move departs more, the share of its blended or released
ends is halved (toward the held solution, which changes nothing of the nominal motion)
and the moves are measured again.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

RELEASE_FULL_DEG = 2.0  # a held pose whose release needs at most this swing is released
RELEASE_NONE_DEG = 6.0  # ... at least this: it stays held (a smooth share in between)
BLEND_ROUNDS = 12  # at most this many halvings of the shares on departing moves
MIN_SHARE = 1.0 / 64  # a share halved below this is dropped (the pose is held)
CONVERGED_URAD = 1e-3  # a release whose orientation is off by more did not converge


@dataclass(frozen=True)
class BlendReport:
    """What :func:`blend_holds` did; figures in degrees, um and urad."""

    candidates: int  # poses the solver held
    released: int  # ... now exact (share 1)
    blended: int  # ... corrected by a share 0 < w < 1 of their swing
    held: int  # ... still held (share 0)
    max_swing_released_deg: float  # the largest correction of a held axis applied
    held_min_swing_deg: float  # the smallest swing of a pose left held (inf: none)
    rounds: int  # departure checks made
    # (candidates (M,) pose indices, share (M,), swing (M,) rad): for merged_blend
    poses: tuple | None = field(default=None, repr=False, compare=False)

    def as_dict(self) -> dict:
        out = asdict(self)
        out.pop("poses")
        return out

    def summary(self) -> str:
        need = (f"a swing of >= {self.held_min_swing_deg:.2f} deg"
                if math.isfinite(self.held_min_swing_deg) else "a swing Newton cannot follow")
        held = f"; {self.held} held (releasing them needs {need})" if self.held else ""
        return (f"singular cone: of {self.candidates} poses near the singular direction"
                f" {self.released} released (orientation exact), {self.blended} blended in"
                f" (largest correction of the weak axis {self.max_swing_released_deg:.3f}"
                f" deg){held}")


def smooth_share(swing: np.ndarray) -> np.ndarray:
    """(M,) share in [0, 1] of a swing (M,) rad: 1 up to RELEASE_FULL_DEG, 0 from
    RELEASE_NONE_DEG, a C1 smoothstep between."""
    lo, hi = math.radians(RELEASE_FULL_DEG), math.radians(RELEASE_NONE_DEG)
    x = np.clip((hi - np.asarray(swing, float)) / (hi - lo), 0.0, 1.0)
    return np.where(np.isfinite(swing), x * x * (3.0 - 2.0 * x), 0.0)


def wrap(x: np.ndarray) -> np.ndarray:
    """Angles to [-pi, pi)."""
    return (x + np.pi) % (2.0 * np.pi) - np.pi


def release_start(machine, model, q_held: np.ndarray, target_p: np.ndarray,
                  target_k: np.ndarray, tool_length: float | None) -> np.ndarray:
    """(M, k) starting joints for releasing held poses ``q_held`` (M, k): the nominal IK
    of the CL axis pre-distorted by the orientation error the held solution leaves
    (first order: command ``k_nominal - (k_actual - k_target)``), on the IK branch that
    moves the rotary axes least from ``q_held``; linear axes from the nominal IK. Works at
    the singular direction itself, where the error decides the direction of the tilt."""
    from postproc.kinematics import tool_pose
    from postproc.kinematics.inverse import linear_joints, rotary_geometry, rotary_solutions

    _, ka = model.tool_pose(q_held, tool_length)
    _, kn = tool_pose(machine, q_held, tool_length)
    k = target_k / np.linalg.norm(target_k, axis=1, keepdims=True)
    cmd = kn - (ka - k)
    cmd /= np.linalg.norm(cmd, axis=1, keepdims=True)
    geo = rotary_geometry(machine)
    sol = rotary_solutions(machine, cmd, geo)  # theta (B, M, r), product order
    cur = q_held[:, list(geo.rotary)]
    delta = wrap(sol.theta - cur[None])  # (B, M, r)
    branch = np.argmin(np.abs(delta).sum(axis=2), axis=0)
    rows = np.arange(q_held.shape[0])
    start = q_held.copy()
    start[:, list(geo.rotary)] = cur + delta[branch, rows]
    return linear_joints(machine, target_p, start, tool_length)


def blend_holds(machine, model, toolpath, q0: np.ndarray, q_held: np.ndarray,
                after_held: np.ndarray, held: np.ndarray, tool_length: float | None,
                solve) -> tuple[np.ndarray, np.ndarray, np.ndarray, BlendReport]:
    """Release or blend the poses the solver held (see the module docstring).

    q0 (N, k) nominal joints; q_held (N, k), after_held (N, 6) and held (N,) the solver's
    result with the cone hold; ``solve(q_start (M, k), rows (M,), hold (M,) bool) ->
    (q (M, k), after (M, 6))`` solves poses ``rows`` from ``q_start``, holding the weak
    rotary axis where ``hold`` (at its starting value) and holding nothing elsewhere.

    Returns ``(q (N, k), after (N, 6), held (N,) bool, BlendReport)``; ``held`` marks the
    poses whose orientation is not exact (share < 1)."""
    from postproc.compensate.problem import ORIENTATION_ARM
    from postproc.kinematics.inverse import linear_joints

    cand = np.flatnonzero(held)
    q, after, still = q_held.copy(), after_held.copy(), held.copy()
    empty = blend_report(np.zeros(cand.size), np.full(cand.size, np.inf), 0, cand)
    rot = np.flatnonzero(machine.rotary_mask)
    if cand.size == 0 or rot.size != 2:
        return q, after, still, empty
    positions = np.asarray(toolpath.positions, float)
    axes = np.asarray(toolpath.axes, float)
    start = release_start(machine, model, q_held[cand], positions[cand], axes[cand],
                          tool_length)
    q_free, after_free = solve(start, cand, np.zeros(cand.size, dtype=bool))
    orient = np.linalg.norm(after_free[:, 3:], axis=1) / ORIENTATION_ARM
    tip = np.linalg.norm(after_free[:, :3], axis=1)
    ok = (orient < CONVERGED_URAD * 1e-6) & (tip < 1e-6)
    d = q_free - q_held[cand]
    d[:, rot] = wrap(d[:, rot])
    swing = np.where(ok, np.abs(d[:, rot]).max(axis=1), np.inf)
    share = smooth_share(swing)

    moves = _feed_moves(toolpath, cand, len(q0))
    nominal = _departure(machine, None, toolpath, q0, moves, tool_length)
    tol = (float(machine.motion.linearize_tol_mm),
           math.radians(float(machine.motion.linearize_tol_deg)))
    rounds = 0
    applied = np.full(cand.size, -1.0)  # the share each pose of q / after holds now
    while True:
        # only the poses whose share changed are solved again (each pose is solved on its
        # own, so the others keep their values), and only the moves ending at one of them
        # are judged again (the others' verdict stands)
        changed = share != applied
        q[cand[changed]], after[cand[changed]] = q_held[cand[changed]], after_held[cand[changed]]
        full = changed & (share >= 1.0)
        q[cand[full]], after[cand[full]] = q_free[full], after_free[full]
        part = changed & (share > 0.0) & (share < 1.0)
        if part.any():
            qs = q_held[cand[part]] + share[part, None] * d[part]
            qs = linear_joints(machine, positions[cand[part]], qs, tool_length)
            q[cand[part]], after[cand[part]] = solve(qs, cand[part],
                                                     np.ones(int(part.sum()), dtype=bool))
        applied = share.copy()
        if moves.size == 0 or rounds >= BLEND_ROUNDS:
            break
        rounds += 1
        touched = np.zeros(len(q0), dtype=bool)
        touched[cand[changed]] = True
        judged = touched[moves] | touched[moves - 1]
        bad = np.zeros(moves.size, dtype=bool)
        bad[judged] = _departing(machine, model, toolpath, q, after, moves[judged],
                                 nominal[0][judged], nominal[1][judged], tol, tool_length)
        ends = np.unique(np.concatenate([moves[bad] - 1, moves[bad]]))
        idx = np.clip(np.searchsorted(cand, ends), 0, cand.size - 1)
        local = idx[cand[idx] == ends]
        local = local[share[local] > 0.0]
        if local.size == 0:
            break
        # (only the halved shares: zeroing every small share here made a pose's share
        # depend on whether any move of the whole path departed, far away or not)
        share[local] *= 0.5
        share[local[share[local] < MIN_SHARE]] = 0.0
    still = held.copy()
    still[cand] = share < 1.0
    return q, after, still, blend_report(share, swing, rounds, cand)


def blend_report(share: np.ndarray, swing: np.ndarray, rounds: int,
                 candidates: np.ndarray | None = None) -> BlendReport:
    """The BlendReport of candidates with their final ``share`` and ``swing`` (rad)
    (M,), after ``rounds`` departure checks; ``candidates`` (M,) their pose indices,
    kept on the report's ``poses`` (not in ``as_dict``) for a run that reports over part
    of its poses (``merged_blend``)."""
    applied = np.where(share > 0, share * np.where(np.isfinite(swing), swing, 0.0), 0.0)
    report = BlendReport(
        int(share.size), int((share >= 1.0).sum()), int(((share > 0) & (share < 1)).sum()),
        int((share == 0).sum()), float(np.degrees(applied.max())) if applied.size else 0.0,
        float(np.degrees(swing[share == 0].min())) if (share == 0).any() else math.inf,
        rounds)
    return report if candidates is None else replace(report, poses=(candidates, share, swing))


def merged_blend(parts: list[tuple[BlendReport, int, int]]) -> BlendReport:
    """One BlendReport over several runs' poses ``lo:hi`` each (``(report, lo, hi)``;
    the reports of :func:`blend_holds`); rounds: the most any run needed."""
    shares, swings, rounds = [np.zeros(0)], [np.zeros(0)], 0
    for report, lo, hi in parts:
        rounds = max(rounds, report.rounds)
        if report.poses is None:
            continue
        cand, share, swing = report.poses
        inside = (cand >= lo) & (cand < hi)
        shares.append(share[inside])
        swings.append(swing[inside])
    return blend_report(np.concatenate(shares), np.concatenate(swings), rounds)


def _feed_moves(toolpath, poses: np.ndarray, n: int) -> np.ndarray:
    """Indices i (pose i ends the move) of the feed moves with an end among ``poses``."""
    from postproc.parse.records import MoveKind

    ends = np.unique(np.concatenate([poses, poses + 1]))
    ends = ends[(ends >= 1) & (ends < n)]
    kinds = np.asarray(toolpath.kinds)[ends]
    return ends[(kinds == MoveKind.FEED) | (kinds == MoveKind.ARC)]


def move_departure(machine, model, toolpath, q: np.ndarray, moves: np.ndarray,
                   tool_length: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(M,) tip (mm) and axis (rad) departure of the joint interpolation of the moves
    ending at ``moves`` (M,) from the CL segment and great circle, at the interior
    fractions linearisation samples, on the erroneous machine ``model`` (None: the
    nominal machine)."""
    return _departure(machine, model, toolpath, q, moves, tool_length)


def _departure(machine, model, toolpath, q, moves, tool_length):
    from postproc.kinematics import tool_pose
    from postproc.kinematics.linearize import (
        SAMPLES,
        arc_angle,
        moves_joint_steps,
        segment_distance,
    )

    if moves.size == 0:
        return np.zeros(0), np.zeros(0)
    steps = moves_joint_steps(machine, q, moves)
    qs = q[moves - 1][:, None, :] + SAMPLES[None, :, None] * steps[:, None, :]
    flat = qs.reshape(-1, q.shape[1])
    pos, ax = (tool_pose(machine, flat, tool_length) if model is None
               else model.tool_pose(flat, tool_length))
    pos = pos.reshape(moves.size, SAMPLES.size, 3)
    ax = ax.reshape(moves.size, SAMPLES.size, 3)
    p = np.asarray(toolpath.positions, float)
    k = np.asarray(toolpath.axes, float)
    k0, k1 = k[moves - 1], k[moves]
    k0 = k0 / np.linalg.norm(k0, axis=1, keepdims=True)
    k1 = k1 / np.linalg.norm(k1, axis=1, keepdims=True)
    tip = segment_distance(pos, p[moves - 1], p[moves]).max(axis=1)
    ang = arc_angle(ax, k0, k1).max(axis=1)
    return tip, ang


def _departing(machine, model, toolpath, q, after, moves, nominal_tip, nominal_ang, tol,
               tool_length):
    """(M,) bool: moves departing more than allowed (module docstring); ``nominal_tip``,
    ``nominal_ang`` (M,) the nominal machine's departure of the same moves."""
    from postproc.compensate.problem import ORIENTATION_ARM

    tip, ang = _departure(machine, model, toolpath, q, moves, tool_length)
    a0, a1 = after[moves - 1], after[moves]
    own_tip = np.maximum(np.linalg.norm(a0[:, :3], axis=1),
                         np.linalg.norm(a1[:, :3], axis=1)) + nominal_tip
    own_ang = np.maximum(np.linalg.norm(a0[:, 3:], axis=1) / ORIENTATION_ARM,
                         np.linalg.norm(a1[:, 3:], axis=1) / ORIENTATION_ARM) + nominal_ang
    return (tip > np.maximum(tol[0], own_tip)) | (ang > np.maximum(tol[1], own_ang))
