"""The measurement design: rotary positions, touches per position, the moves of each touch.

Default positions: a grid of candidate rotary positions (a full-turn axis every 30
degrees, a limited axis every 15 degrees inside its limits), reduced to the feasible ones:
every touch at least ``STEM_CLEARANCE`` from the sphere's stem; the machine's +Z within
``DESCENT_CONE`` of the tool axis, so that the transitions come down from above the
sphere; every move inside the axis limits. From those, positions are chosen greedily (home
first) until the touch budget (all setups together) is spent: for the largest determinant
of the information matrix of the identifiable errors (D-optimal) until it has full rank,
then for the smallest largest standard uncertainty relative to U_LENGTH / U_ANGLE
(minimax); then chosen positions are exchanged for others while that lowers the minimax
value. The information is that of identify.py's fit: one row per touch (the apparent
centre's shift along the touch normal), the sphere centre and contact radius of each setup
as unknowns. The condition number reported is that of those rows, scaled, at the chosen
design.

Touches at one position: the pole along the tool axis and ``touches - 1`` points
``elevation`` above the equator (geometry.touch_normals). Each starts ``clearance`` mm
outside the sphere along its normal and probes inwards by ``clearance + overtravel``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from postproc.calibrate.geometry import (
    joints_for_tip,
    linear_index,
    linear_jacobian,
    rotary_index,
    table_up,
    tip_axis,
    touch_normals,
)
from postproc.calibrate.identify import (
    LEVER_MM,
    candidate_names,
    centre_jacobian,
    column_scale,
    observability,
    touch_rows,
)
from postproc.compensate.errormap import empty_map
from postproc.diagnostics import UserError

STEM_CLEARANCE = math.radians(40.0)  # smallest angle between a touch normal and the stem
DESCENT_CONE = math.radians(80.0)  # largest angle between the machine's +Z and the tool axis
U_LENGTH = 1e-3  # mm: the design aims at the same standard uncertainty for offsets ...
U_ANGLE = 5e-6  # rad: ... and tilts (per unit touch sigma)


@dataclass(frozen=True)
class ProbeSetup:
    """The sphere and probe (mm): nominal centre (workpiece frame), diameters, probe
    length (tool length of the stylus-ball centre; used with a tool-side rotary axis)."""

    sphere: np.ndarray
    sphere_diameter: float
    stylus_diameter: float
    probe_length: float
    up: np.ndarray  # (3,) stem -> centre
    touches: int = 5
    elevation: float = math.radians(20.0)
    clearance: float = 5.0
    overtravel: float = 2.0
    probe_feed: float = 100.0  # mm/min
    position_feed: float = 1000.0  # mm/min near the sphere

    @property
    def rho(self) -> float:
        """Distance of the ball centre from the sphere centre at contact (mm)."""
        return 0.5 * (self.sphere_diameter + self.stylus_diameter)


@dataclass(frozen=True)
class Plan:
    """A designed measurement: P positions of m touches.

    rotary (P, r) rad; normals (P, m, 3); joints (P, m, 3, k): per touch the point above
    the start at the clearance height, the start, and the end of the probing move;
    approach (P, k) joints 10 mm above the pole's start, which the design keeps inside the
    axis limits (the program's own approach point is the transition planner's,
    ``retract_distance`` above the first touch and clamped to the limits); names
    identified and unobservable (ErrorName lists), condition number."""

    machine: object
    probe: ProbeSetup
    rotary: np.ndarray
    normals: np.ndarray
    joints: np.ndarray
    approach: np.ndarray
    identified: list
    unobservable: list
    condition: float

    @property
    def touch_count(self) -> int:
        return int(self.normals.shape[0] * self.normals.shape[1])


def _touch_geometry(machine, probe: ProbeSetup, rotary: np.ndarray):
    """Normals (P, m, 3), joints (P, m, 3, k), approach (P, k) and a feasibility mask
    (P,) for rotary positions (P, r)."""
    P = rotary.shape[0]
    m = probe.touches
    k = machine.k
    q0 = np.zeros((P, k))
    q0[:, rotary_index(machine)] = rotary
    _, axis = tip_axis(machine, q0, probe.probe_length)
    rho = probe.rho
    height = rho + probe.clearance
    normals = np.array([touch_normals(axis[p], probe.up, m, probe.elevation)
                        for p in range(P)])
    c = probe.sphere
    start = c + height * normals  # (P, m, 3)
    end = c + (rho - probe.overtravel) * normals
    lift = height - np.einsum("pmi,pi->pm", start - c, axis)
    above = start + lift[..., None] * axis[:, None, :]
    approach_pt = c + (height + 10.0) * axis
    pts = np.stack([above, start, end], axis=2)  # (P, m, 3, 3)
    rot_rep = np.repeat(rotary, m * 3, axis=0)
    joints = joints_for_tip(machine, rot_rep, pts.reshape(-1, 3), probe.probe_length)
    joints = joints.reshape(P, m, 3, k)
    approach = joints_for_tip(machine, rotary, approach_pt, probe.probe_length)
    stem = -probe.up
    ok = np.all(normals @ stem <= math.cos(STEM_CLEARANCE) + 1e-12, axis=1)
    # the transitions descend along the machine's Z: it must come down from above the
    # sphere (within DESCENT_CONE of the tool axis), or the probe would pass below it
    z = machine.index("Z")
    descent = linear_jacobian(machine, q0, probe.probe_length)[:, :, list(
        linear_index(machine)).index(z)]
    descent /= np.linalg.norm(descent, axis=1, keepdims=True)
    ok &= np.einsum("pi,pi->p", descent, axis) >= math.cos(DESCENT_CONE)
    # the probe's axis must not meet the table around the stem (calibrate verify's
    # reference with its defaults), from any point of a touch
    from postproc.calibrate.verify import TABLE_RADIUS_RATIO, TABLE_RATIO, table_depths

    pts_rel = pts.reshape(P, -1, 3) - c
    k_rep = np.repeat(axis[:, None, :], pts_rel.shape[1], axis=1)
    below, meets = table_depths(pts_rel.reshape(-1, 3), k_rep.reshape(-1, 3), probe.up,
                                TABLE_RATIO * probe.sphere_diameter,
                                TABLE_RADIUS_RATIO * probe.sphere_diameter)
    ok &= np.all((below.reshape(P, -1) <= 0) & (meets.reshape(P, -1) <= 0), axis=1)
    limits = machine.limits_internal
    every = np.concatenate([joints.reshape(P, -1, k), approach[:, None, :]], axis=1)
    inside = np.all((every >= limits[:, 0] - 1e-9) & (every <= limits[:, 1] + 1e-9),
                    axis=(1, 2))
    return normals, joints, approach, ok & inside


def candidate_positions(machine) -> np.ndarray:
    """(C, r) rad: the default candidate grid (module docstring)."""
    levels = []
    for j in rotary_index(machine):
        ax = machine.axes[j]
        lo, hi = ax.limits if ax.limits is not None else (-180.0, 180.0)
        if ax.limits is None or ax.modulo or hi - lo >= 360.0 - 1e-9:
            levels.append(np.arange(0.0, 360.0, 30.0) if lo >= 0 else
                          np.arange(-150.0, 181.0, 30.0))
        else:
            grid = np.arange(-180.0, 181.0, 15.0)
            levels.append(grid[(grid >= lo) & (grid <= hi)])
    mesh = np.meshgrid(*levels, indexing="ij")
    return np.radians(np.stack([g.ravel() for g in mesh], axis=1))


def _information_rows(machine, probe: ProbeSetup, rotary: np.ndarray, normals,
                      s: int = 0, S: int = 1) -> np.ndarray:
    """(P, m, n + 4S) the touch rows (identify.touch_rows) of every candidate position
    of setup ``s``: d touch residual / d (errors, sphere centres, contact radii)."""
    names = candidate_names(machine)
    jac = centre_jacobian(machine, empty_map(machine), names, np.zeros(len(names)), rotary,
                          probe.sphere, probe.probe_length)
    P, m, _ = normals.shape
    return touch_rows(jac, normals, s, S).reshape(P, m, -1)


def _same_rotary(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a),) bool: rows of ``a`` (n, r) rad equal to ``b`` (r,) modulo a turn."""
    d = np.angle(np.exp(1j * (a - b)))
    return np.all(np.abs(d) < 1e-6, axis=1)


def design_setups(machine, probes: list, max_touches: int = 60,
                  exclude: list | None = None) -> list[np.ndarray]:
    """[(P_s, r) rad]: the default positions of every setup (``probes``: one
    ProbeSetup per program, each with its own sphere centre), chosen together (module
    docstring) from the candidates of all setups, the home position of each first,
    until ``max_touches`` are spent in all setups together (the choice may give one
    setup more positions than another; each needs at least two), then improved by
    exchanges (``_exchange``). ``exclude``: per setup, rotary positions (r,) rad not to
    use."""
    S = len(probes)
    pool, pool_setup, rows = [], [], []
    names = candidate_names(machine)
    n = len(names)
    for s, probe in enumerate(probes):
        cand = candidate_positions(machine)
        for bad in (exclude[s] if exclude else ()):
            cand = cand[~_same_rotary(cand, np.asarray(bad))]
        normals, _, _, feasible = _touch_geometry(machine, probe, cand)
        cand, normals = cand[feasible], normals[feasible]
        if cand.shape[0] < 2:
            raise UserError("no feasible rotary positions for this sphere: move it nearer"
                            " the rotary axes or inside the travel, or give --positions")
        pool.append(cand)
        pool_setup.append(np.full(cand.shape[0], s))
        rows.append(_information_rows(machine, probe, cand, normals, s, S))
    cand = np.vstack(pool)
    where = np.concatenate(pool_setup)
    rows_all = np.concatenate(rows)  # (C, m, n + 4S)
    obs = observability(rows_all.reshape(-1, rows_all.shape[2]), names, spheres=S,
                        radii=S)
    keep = [names.index(x) for x in obs.identified] + [n + i for i in range(4 * S)]
    scale = np.concatenate([column_scale(names)[:-3], np.ones(4 * S)])[keep]
    blocks = rows_all[:, :, keep] * scale
    info_each = np.einsum("pia,pib->pab", blocks, blocks)
    touches = probes[0].touches
    budget = max(2 * S, max_touches // touches)  # max_touches in all setups together
    home = np.all(np.abs(cand) < 1e-12, axis=1)
    chosen = [int(np.flatnonzero(home & (where == s))[0]) for s in range(S)
              if np.any(home & (where == s))]
    info = sum((info_each[i] for i in chosen), np.zeros((len(keep), len(keep))))
    ridge = 1e-9 * np.trace(info_each.sum(axis=0)) / len(keep) * np.eye(len(keep))
    # D-optimal until the information matrix has full rank, then the position that most
    # lowers the largest standard uncertainty relative to its target (U_LENGTH, U_ANGLE)
    target = np.array([U_ANGLE * LEVER_MM if x.angular else U_LENGTH
                       for x in obs.identified] + [np.inf] * 4 * S)

    def worst(m: np.ndarray) -> float:
        cov = np.linalg.inv(m)
        return float(np.max(np.sqrt(np.clip(np.diag(cov), 0, None)) / target))

    while len(chosen) < min(budget, cand.shape[0]):
        full = np.linalg.matrix_rank(info, tol=1e-9 * max(np.trace(info), 1e-30)) == len(keep)
        best, best_val = -1, np.inf
        for i in range(cand.shape[0]):
            if i in chosen:
                continue
            trial = info + info_each[i]
            val = worst(trial) if full else -np.linalg.slogdet(trial + ridge)[1]
            if val < best_val - 1e-12:
                best, best_val = i, val
        chosen.append(best)
        info = info + info_each[best]
    chosen = _exchange(info_each, chosen, set(np.flatnonzero(home).tolist()), worst,
                       where)
    out = []
    for s in range(S):
        mine = [i for i in chosen if where[i] == s]
        if len(mine) < 2:
            raise UserError(f"setup {s + 1} gets fewer than two rotary positions from the"
                            " touch budget: raise --max-touches")
        out.append(cand[sorted(mine, key=lambda i: tuple(np.round(cand[i], 9)))])
    return out


EXCHANGE_PASSES = 30  # rounds of the exchange that follows the greedy choice


def _exchange(info_each: np.ndarray, chosen: list[int], fixed: set[int], worst,
              group: np.ndarray | None = None, least: int = 2) -> list[int]:
    """Fedorov-style exchange after the greedy choice: swap a chosen position (not one of
    ``fixed``, the home positions) for a candidate while that lowers ``worst`` (the
    largest relative standard uncertainty), the best swap first. The greedy choice
    cannot undo an early step; the exchange can, for the same touch count. ``group``:
    the setup of each candidate; no swap leaves a setup with fewer than ``least``
    positions. Without full rank (too small a budget) nothing is exchanged."""
    chosen = list(chosen)
    info = info_each[chosen].sum(axis=0)
    d = info.shape[0]
    if np.linalg.matrix_rank(info) < d:
        return chosen
    group = np.zeros(info_each.shape[0], dtype=int) if group is None else group

    def worst_stack(stack: np.ndarray) -> np.ndarray:
        ok = np.linalg.matrix_rank(stack) == d
        out = np.full(stack.shape[0], np.inf)
        if np.any(ok):
            out[ok] = [worst(m) for m in stack[ok]]
        return out

    current = worst(info)
    free = np.array([i for i in range(info_each.shape[0]) if i not in chosen])
    for _ in range(EXCHANGE_PASSES):
        if free.size == 0:
            break
        best = (current * (1.0 - 1e-6), -1, -1)
        for a_pos, a in enumerate(chosen):
            if a in fixed:
                continue
            vals = worst_stack(info - info_each[a] + info_each[free])
            if sum(group[c] == group[a] for c in chosen) <= least:
                vals[group[free] != group[a]] = np.inf  # the setup keeps its count
            b = int(np.argmin(vals))
            if vals[b] < best[0]:
                best = (float(vals[b]), a_pos, b)
        if best[1] < 0:
            break
        a = chosen[best[1]]
        b = int(free[best[2]])
        info = info - info_each[a] + info_each[b]
        chosen[best[1]] = b
        free[best[2]] = a
        current = best[0]
    return chosen


def design_positions(machine, probe: ProbeSetup, max_touches: int = 60) -> np.ndarray:
    """(P, r) rad: the default D-optimal positions (module docstring)."""
    return design_setups(machine, [probe], max_touches)[0]


def _check_probe(probe: ProbeSetup) -> None:
    if probe.touches < 5:
        raise UserError("--touches: at least 5 per sphere position (4 unknowns, 1 check)")
    if (probe.rho + probe.clearance) * math.cos(probe.elevation) < probe.rho + 1.0:
        raise UserError("the clearance is too small for the touch elevation: the descent"
                        " to a touch's start would graze the sphere")


def _geometry_at(machine, probe: ProbeSetup, positions: np.ndarray):
    positions = np.atleast_2d(np.asarray(positions, dtype=float))
    normals, joints, approach, feasible = _touch_geometry(machine, probe, positions)
    if not np.all(feasible):
        bad = int(np.flatnonzero(~feasible)[0])
        deg = ", ".join(f"{machine.axes[j].letter}{math.degrees(v):g}"
                        for j, v in zip(rotary_index(machine), positions[bad], strict=True))
        raise UserError(f"rotary position {bad + 1} ({deg}) is not feasible: a touch would"
                        " come within 40 degrees of the sphere's stem, the probe's axis"
                        " would meet the table, or a move leaves the axis limits")
    return positions, normals, joints, approach


def make_plan(machine, probe: ProbeSetup, positions: np.ndarray | None = None,
              max_touches: int = 60) -> Plan:
    """The plan at ``positions`` (P, r) rad, or at the default design."""
    return make_plans(machine, [probe], None if positions is None else [positions],
                      max_touches)[0]


SAFE_REDESIGNS = 20  # rounds of the default design that drop positions found unsafe


def make_plans(machine, probes: list, positions: list | None = None,
               max_touches: int = 60, dialect: str | None = None) -> list[Plan]:
    """One plan per setup (``probes``; ``positions``: per setup (P_s, r) rad, or None for
    the joint default design), each carrying the identified and unobservable errors and
    the condition number of all setups together. With ``dialect`` the default design
    writes each setup's program in it and drops the positions whose moves its safety
    checks refuse (``program.unsafe_positions``: e.g. where a Heidenhain ``M140 MB MAX``
    retract on a head machine ends low, and the next rotary turn would swing the sphere
    into the probe), then designs again."""
    for probe in probes:
        _check_probe(probe)
    if positions is None:
        exclude: list[list] = [[] for _ in probes]
        for _ in range(SAFE_REDESIGNS):
            positions = design_setups(machine, probes, max_touches, exclude)
            if dialect is None:
                break
            plans = _plans(machine, probes, positions)
            from postproc.calibrate.program import unsafe_positions

            bad = [unsafe_positions(plan, dialect) for plan in plans]
            if not any(bad):
                return plans
            for s, rows in enumerate(bad):
                exclude[s] += [positions[s][i] for i in rows]
    return _plans(machine, probes, positions)


def _plans(machine, probes: list, positions: list) -> list[Plan]:
    S = len(probes)
    geo = [_geometry_at(machine, probe, pos) for probe, pos in zip(probes, positions,
                                                                     strict=True)]
    rows = [_information_rows(machine, probe, pos, normals, s, S).reshape(
        -1, len(candidate_names(machine)) + 4 * S)
        for s, (probe, (pos, normals, _, _)) in enumerate(zip(probes, geo, strict=True))]
    obs = observability(np.vstack(rows), candidate_names(machine), spheres=S, radii=S)
    return [Plan(machine, probe, pos, normals, joints, approach, obs.identified,
                 obs.unobservable, obs.condition)
            for probe, (pos, normals, joints, approach) in zip(probes, geo, strict=True)]


def default_probe(machine, sphere, sphere_diameter: float, stylus_diameter: float,
                  probe_length: float | None = None, up=None, **kw) -> ProbeSetup:
    length = machine.tool_length if probe_length is None else float(probe_length)
    u = table_up(machine) if up is None else np.asarray(up, dtype=float)
    return ProbeSetup(np.asarray(sphere, dtype=float), float(sphere_diameter),
                      float(stylus_diameter), length, u / np.linalg.norm(u), **kw)


__all__ = ["Plan", "ProbeSetup", "default_probe", "design_positions", "design_setups",
           "linear_index", "make_plan", "make_plans"]
