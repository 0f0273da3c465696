"""Solving a refined path again by solving only the poses linearisation put in.

``linearize`` inserts a few poses into a long path per round and used to solve the whole
path again each time (``solve_joints``: the branch choice looks at every run), so a round
cost as much as the first solve however few poses it added. Where the whole solve
provably leaves every old pose as it was and gives each inserted pose the branch of its
move and the whole turns nearest to the pose before it, :func:`inserted_joints` computes
just that; anywhere else it returns None and the caller solves the whole path.

The whole solve (``kinematics/choice.py``) decides per *run*: its branch, its first
value and, where a limit binds, a cut or a reconfiguration. Poses put inside a move
change nothing of that when

- the move's two poses are in the same run and branch, neither singular nor a run start
  (no singular stretch to bridge, no crossing of the branches there);
- no inserted pose is singular, unreachable or a crossing with its neighbours (the rule
  of ``_run_starts``), so no run starts inside the move;
- every inserted value is inside the rotary limits by LIMIT_MARGIN, and inside the
  linear ones (the run's range then stays inside them, and the limit decisions of its
  run are the same);
- the path had no reconfiguration (a cut run depends on every value of the run).

A rotary axis reduced modulo a turn keeps its whole turns in ``meta["unwrapped"]``
(``solve_joints``): the inserted values are unwrapped from those, and reduced as the
whole solve reduces them.

Then every old pose keeps its value (each is its raw solution plus the same whole turns)
and an inserted pose is its raw solution plus the turns nearest to the unwrapped value
before it, which is what the unwrapping of the whole solve gives. ``tests/
test_linearize.py`` checks that the result equals the whole solve bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from postproc.kinematics.choice import TWO_PI, _axis_sum, wrap
from postproc.kinematics.inverse import linear_joints, rotary_geometry
from postproc.kinematics.records import JointPath
from postproc.kinematics.solve import _rules

MAX_STEP = math.pi / 2  # rad: larger steps between neighbours leave the turns in doubt
# rad: a value this close to a rotary limit could be judged either side of it by the
# whole solve's unwrapping (cumulative sums from another start): solve it all then
LIMIT_MARGIN = 1e-9


def _crossed(raw: np.ndarray, prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
    """(M,) bool: ``_run_starts``'s crossing rule for the pose pairs (prev, cur) of the
    rotary solutions ``raw`` (B=2, r, N): a branch is closer to the other's previous
    pose than to its own."""
    d_same = _axis_sum(np.abs(wrap(raw[:, :, cur] - raw[:, :, prev])))  # (2, M)
    gap = _axis_sum(np.abs(wrap(raw[0][:, cur] - raw[1][:, cur])))
    maybe = gap < 2.0 * np.maximum(d_same[0], d_same[1]) + 1e-15
    d_cross0 = np.abs(wrap(raw[1][:, cur] - raw[0][:, prev])).sum(axis=0)
    d_cross1 = np.abs(wrap(raw[0][:, cur] - raw[1][:, prev])).sum(axis=0)
    return maybe & ((d_cross0 < d_same[0]) | (d_cross1 < d_same[1]))


def inserted_joints(machine, toolpath, joints: JointPath, new_index: np.ndarray,
                    solutions) -> JointPath | None:
    """``solve_joints`` of ``toolpath`` (a path ``subdivide`` refined from the path that
    ``joints`` (N, k) solves; ``new_index`` (N,) where each old pose went; ``solutions``
    the refined path's rotary solutions, theta (B, M, r)), solving only the inserted
    poses; None where the whole solve must run (module docstring)."""
    geo = rotary_geometry(machine)
    branch = joints.meta.get("branch")
    if not geo.r or branch is None or joints.reconfigure.any():
        return None
    modulo = [machine.axes[j].modulo for j in geo.rotary]
    unwrapped = joints.meta.get("unwrapped")
    if any(modulo) and unwrapped is None:
        return None
    m_total = len(toolpath)
    n_branch = solutions.theta.shape[0]
    inserted = np.ones(m_total, dtype=bool)
    inserted[new_index] = False
    ins = np.flatnonzero(inserted)
    if ins.size == 0:
        return None
    # the old move each inserted pose is in: it ends at old pose ``end``
    end = np.searchsorted(new_index, ins)
    if end[0] == 0:
        return None
    old_sing = joints.singular
    if (old_sing[end].any() or old_sing[end - 1].any()
            or np.any(branch[end] != branch[end - 1])):
        return None
    if solutions.singular[ins].any():
        return None
    if solutions.miss[ins].max() > math.radians(machine.motion.axis_tol_deg):
        return None
    raw = np.ascontiguousarray(solutions.theta.transpose(0, 2, 1))  # (B, r, M)
    prev = ins - 1  # the refined pose before each inserted one
    owners = np.unique(end)
    if n_branch == 2:
        # no crossing into or out of an inserted pose, and none at the old move's end
        after_last = new_index[owners]
        if (_crossed(raw, prev, ins).any()
                or _crossed(raw, after_last - 1, after_last).any()
                or _crossed(raw, new_index[owners - 1], after_last).any()):
            return None
    b = branch[end]
    chosen = np.where(b[None, :] == 1, raw[1][:, ins], raw[0][:, ins]) if n_branch == 2 \
        else raw[0][:, ins]  # (r, P)
    rot = list(geo.rotary)
    q_rot = unwrapped if unwrapped is not None else joints.joints[:, rot]  # (N, r) unwrapped
    # unwrapped values: from the old pose before the move, by the wrapped steps
    before_raw = np.where(b[None, :] == 1, raw[1][:, prev], raw[0][:, prev]) \
        if n_branch == 2 else raw[0][:, prev]
    step = wrap(chosen - before_raw)  # (r, P) each inserted pose from its predecessor
    if np.abs(step).max() > MAX_STEP:
        return None
    first = np.ones(ins.size, dtype=bool)
    first[1:] = end[1:] != end[:-1]
    start_value = q_rot[end - 1].T  # (r, P) the old pose before each move
    cum = np.cumsum(step, axis=1)
    group_start = np.maximum.accumulate(np.where(first, np.arange(ins.size), 0))
    base = cum[:, group_start] - step[:, group_start]
    approx = start_value + (cum - base)
    values = chosen + TWO_PI * np.rint((approx - chosen) * (1.0 / TWO_PI))
    # the move's old end pose must follow from the last inserted one by the same rule
    last = np.flatnonzero(np.append(first[1:], True))
    end_raw = q_rot[end[last]].T
    end_step = wrap(end_raw - values[:, last])
    if np.abs(end_step).max() > MAX_STEP or not np.allclose(
            values[:, last] + end_step, end_raw, rtol=0.0, atol=1e-9):
        return None
    if _near_limits(machine, geo, values):
        return None
    q_new = np.zeros((ins.size, machine.k))
    for j, idx in enumerate(rot):
        q_new[:, idx] = values[j]
    q_new = linear_joints(machine, np.asarray(toolpath.positions)[ins], q_new,
                          joints.tool_length, in_place=True)
    lim = machine.limits_internal
    for j, ax in enumerate(machine.axes):
        if not ax.rotary and ax.limits is not None and (
                q_new[:, j].min() < lim[j, 0] - 1e-9 or q_new[:, j].max() > lim[j, 1] + 1e-9):
            return None
    for j, idx in enumerate(rot):  # as solve_joints reduces them
        if modulo[j]:
            ax = machine.axes[idx]
            lo = ax.limits_internal[0] if ax.limits is not None else 0.0
            q_new[:, idx] = lo + np.mod(q_new[:, idx] - lo, TWO_PI)
    return _placed(joints, m_total, new_index, ins, q_new, b, values.T)


def _near_limits(machine, geo, values: np.ndarray) -> bool:
    """Whether any rotary value (r, P), rad, unwrapped, is outside or within LIMIT_MARGIN
    of its axis limits."""
    for j, rule in enumerate(_rules(machine, geo.rotary)):
        if values[j].size and (values[j].min() < rule.lo + LIMIT_MARGIN
                               or values[j].max() > rule.hi - LIMIT_MARGIN):
            return True
    return False


def _placed(joints: JointPath, size: int, new_index: np.ndarray, ins: np.ndarray,
            q_new: np.ndarray, branch_new: np.ndarray, unwrapped_new: np.ndarray
            ) -> JointPath:
    """The JointPath of ``size`` poses: the old poses of ``joints`` at ``new_index``, the
    inserted ones (``q_new``, not singular, no reconfiguration; rotary values before a
    modulo reduction ``unwrapped_new`` (P, r)) at ``ins``."""
    q = np.empty((size, joints.joints.shape[1]))
    q[new_index], q[ins] = joints.joints, q_new
    singular = np.zeros(size, dtype=bool)
    singular[new_index] = joints.singular
    reconfigure = np.zeros(size, dtype=bool)
    reconfigure[new_index] = joints.reconfigure
    branch = np.empty(size, dtype=joints.meta["branch"].dtype)
    branch[new_index], branch[ins] = joints.meta["branch"], branch_new
    meta = {key: value for key, value in joints.meta.items() if key != "solved_rows"}
    meta["branch"] = branch
    if "unwrapped" in meta:
        unwrapped = np.empty((size, unwrapped_new.shape[1]))
        unwrapped[new_index], unwrapped[ins] = meta["unwrapped"], unwrapped_new
        meta["unwrapped"] = unwrapped
    return JointPath(q, joints.letters, joints.rotary, singular, reconfigure,
                     joints.tool_length, meta)


# --- stretches solved again: moves next to a singular stretch ---------------------------

MARGIN = 2  # old poses beyond a stretch that must come out as before
MAX_STRETCHES = 256  # more stretches than this: the whole solve is quicker


def _stretches(singular: np.ndarray, owners: np.ndarray) -> list[tuple[int, int]] | None:
    """Old-pose stretches [a, b] (inclusive) to solve again around the moves ending at
    ``owners``: from a non-singular pose a after a non-singular one (a - 1 is the pose
    the stretch unwraps from), over any singular stretch next to the move, to MARGIN
    non-singular poses past it (or the path's end); overlapping stretches merged. None
    when a stretch would reach the path's start (the start rule of the whole path then
    looks at runs the stretch does not hold)."""
    n = singular.size
    out: list[list[int]] = []
    for i in owners.tolist():
        a = i - 2
        while a >= 1 and (singular[a] or singular[a - 1]):
            a -= 1
        if a < 1:
            return None
        b = i + 1
        while b < n and singular[min(b, n - 1)] | singular[b - 1]:
            b += 1
        b = min(b + MARGIN, n - 1)
        if out and a <= out[-1][1] + 1:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def stretch_joints(machine, toolpath, joints: JointPath, new_index: np.ndarray,
                   solutions) -> tuple[JointPath, np.ndarray] | None:
    """``solve_joints`` of the refined ``toolpath`` (as :func:`inserted_joints`) by
    solving again only stretches around the moves that got poses, each unwrapped from the
    old pose before it (``solve_joints(prev=...)``), and keeping every other old pose.

    The whole solve's choice inside a stretch depends on the path before it only through
    the angles of the pose before (least motion, nearest turns) and after it only through
    the limits of the run it ends in. So where a stretch's first old pose and its last
    MARGIN old poses come out bit for bit as before (the same branch and turns there) and
    it has no reconfiguration, the whole solve gives its values and leaves the rest of the
    path as it was. Returns the JointPath and, per old pose (N,), whether its joints
    changed (``linearize.changed_poses``, looked at inside the stretches only). Anywhere
    else: None."""
    from postproc.diagnostics import UserError
    from postproc.kinematics.linearize import changed_poses
    from postproc.kinematics.solve import solve_joints

    geo = rotary_geometry(machine)
    if not geo.r or joints.reconfigure.any() or "branch" not in joints.meta:
        return None
    modulo = any(machine.axes[j].modulo for j in geo.rotary)
    unwrapped = joints.meta.get("unwrapped")
    if modulo and unwrapped is None:
        return None
    m_total = len(toolpath)
    inserted = np.ones(m_total, dtype=bool)
    inserted[new_index] = False
    ins = np.flatnonzero(inserted)
    if ins.size == 0:
        return None
    owners = np.unique(np.searchsorted(new_index, ins))
    stretches = _stretches(joints.singular, owners)
    if stretches is None or len(stretches) > MAX_STRETCHES:
        return None
    rot = list(geo.rotary)
    q_rot = unwrapped if unwrapped is not None else joints.joints[:, rot]
    q = np.empty((m_total, joints.joints.shape[1]))
    q[new_index] = joints.joints
    singular = np.zeros(m_total, dtype=bool)
    singular[new_index] = joints.singular
    reconfigure = np.zeros(m_total, dtype=bool)
    branch = np.empty(m_total, dtype=joints.meta["branch"].dtype)
    branch[new_index] = joints.meta["branch"]
    cont = None
    if unwrapped is not None:
        cont = np.empty((m_total, len(rot)))
        cont[new_index] = unwrapped
    for a, b in stretches:
        lo, hi = int(new_index[a]), int(new_index[b]) + 1
        part = _sub_path(toolpath, lo, hi)
        sol = _sub_solutions(solutions, lo, hi)
        try:
            got = solve_joints(machine, part, tool_length=joints.tool_length,
                               solutions=sol, prev=q_rot[a - 1])
        except UserError:
            return None  # the whole solve reports it where it is
        if got.reconfigure.any():
            return None
        rotary = got.meta["unwrapped"] if unwrapped is not None else got.joints[:, rot]
        if _near_limits(machine, geo, rotary.T):
            return None
        ends = [a, *range(max(a, b - MARGIN + 1), b + 1)] if b < len(joints) - 1 else [a]
        for e in ends:
            if not np.array_equal(got.joints[int(new_index[e]) - lo], joints.joints[e]):
                return None
        q[lo:hi] = got.joints
        singular[lo:hi] = got.singular
        branch[lo:hi] = got.meta["branch"]
        if cont is not None:
            cont[lo:hi] = got.meta["unwrapped"]
    done = np.zeros(m_total, dtype=bool)
    moved = np.zeros(len(joints), dtype=bool)
    for a, b in stretches:
        done[int(new_index[a]):int(new_index[b]) + 1] = True
        moved[a:b + 1] = changed_poses(machine, joints.joints[a:b + 1], q[new_index[a:b + 1]])
    if not done[ins].all():
        return None
    meta = {key: value for key, value in joints.meta.items() if key != "solved_rows"}
    meta.update(branch=branch, singular_count=int(singular.sum()))
    if cont is not None:
        meta["unwrapped"] = cont
    return JointPath(q, joints.letters, joints.rotary, singular, reconfigure,
                     joints.tool_length, meta), moved


def _sub_path(toolpath, lo: int, hi: int):
    """Poses lo..hi-1 of ``toolpath`` as a toolpath (no events or arcs: the solve needs
    positions and axes only)."""
    import dataclasses

    return dataclasses.replace(
        toolpath, positions=toolpath.positions[lo:hi], axes=toolpath.axes[lo:hi],
        feeds=toolpath.feeds[lo:hi], kinds=toolpath.kinds[lo:hi],
        lines=toolpath.lines[lo:hi], events=(), arcs=())


def _sub_solutions(solutions, lo: int, hi: int):
    """Rows lo..hi-1 of ``solutions`` (a copy: the solve sets singular second angles)."""
    from postproc.kinematics.inverse import RotarySolutions

    return RotarySolutions(solutions.theta[:, lo:hi].copy(), solutions.singular[lo:hi].copy(),
                           solutions.miss[lo:hi].copy())
