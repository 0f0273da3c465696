"""``solve_joints``: joint values for a whole toolpath (IK, solution choice, limits)."""

from __future__ import annotations

import math

import numpy as np

from postproc.diagnostics import Diagnostics, Location, UserError
from postproc.kinematics.choice import AxisRule, LimitViolation, choose
from postproc.kinematics.inverse import (
    RotarySolutions,
    best_second_angle,
    linear_joints,
    rotary_geometry,
    rotary_solutions,
)
from postproc.kinematics.records import JointPath
from postproc.machine.model import Machine

TWO_PI = 2.0 * math.pi


def _rules(machine: Machine, rotary: tuple[int, ...]) -> list[AxisRule]:
    rules = []
    for idx in rotary:
        ax = machine.axes[idx]
        lo, hi = ax.limits_internal
        if ax.modulo:  # the controller reduces it: any continuous value is fine
            lo, hi = -math.inf, math.inf
        prefer = {"positive": 1, "negative": -1, None: 0}[ax.prefer]
        rules.append(AxisRule(lo, hi, ax.home_internal, prefer))
    return rules


def _fmt(value: float, rotary: bool) -> str:
    return f"{math.degrees(value):.4f} deg" if rotary else f"{value:.4f} mm"


def _where(toolpath, i: int) -> Location:
    lines = getattr(toolpath, "lines", None)
    line = int(lines[i]) if lines is not None and len(lines) > i else 0
    return Location(str(getattr(toolpath, "source", "<toolpath>")), line)


def _first_pose_out_of_limits(theta: np.ndarray, singular: np.ndarray,
                              rules: list[AxisRule]) -> None:
    """Raise LimitViolation for the first pose that no branch reaches inside the rotary
    limits, whatever the path around it (theta: (B, N, r) rad; a singular pose's first
    angle is free). The path choice finds the same poses, but not always the first."""
    ok = np.ones(theta.shape[:2], dtype=bool)
    failing = []
    for j, rule in enumerate(rules):
        if not (math.isfinite(rule.lo) and math.isfinite(rule.hi)):
            failing.append(np.zeros(theta.shape[:2], dtype=bool))
            continue
        t = theta[:, :, j]
        lowest = t + TWO_PI * np.ceil((rule.lo - t) / TWO_PI - 1e-12)  # first turn >= lo
        fits = lowest <= rule.hi + 1e-12
        if j == 0:
            fits |= singular[None, :]
        failing.append(~fits)
        ok &= fits
    bad = ~ok.any(axis=0)
    if bad.any():
        i = int(np.argmax(bad))
        j = next(j for j, f in enumerate(failing) if f[0, i])
        raise LimitViolation(i, j, float(theta[0, i, j]), rules[j].lo, rules[j].hi)


def warn_one_tool_length(machine: Machine, toolpath, length: float, diag: Diagnostics) -> None:
    """A tool-side rotary axis puts the tool length into the joint values, and one
    program uses one length: say so (once) when the CL file changes tools."""
    if not machine.has_tool_rotary or machine.controller.output_mode == "tcp":
        return
    from postproc.parse.records import ToolChange

    tools = sorted({e.tool for e in getattr(toolpath, "events", ()) if isinstance(e, ToolChange)})
    if len(tools) > 1:
        diag.warn_once(
            "one-tool-length",
            f"{len(tools)} tools (T{', T'.join(map(str, tools))}) on {machine.name}, whose "
            f"tool-side rotary axis puts the tool length into the axis values: every tool "
            f"is taken as {length:g} mm long; post each tool separately with --tool-length, "
            f"or use a profile with output_mode = \"tcp\"",
            _where(toolpath, 0),
        )


def solve_joints(
    machine: Machine,
    toolpath,
    *,
    diag: Diagnostics | None = None,
    tool_length: float | None = None,
    solutions: RotarySolutions | None = None,
    prev: np.ndarray | None = None,
) -> JointPath:
    """Joint values (mm, rad) for every pose of ``toolpath`` (positions (N, 3) mm and unit
    tool axes (N, 3), workpiece frame).

    Raises ``UserError`` at the CL line of the first pose the machine cannot reach: a tool
    axis it cannot orient to, or a pose no solution reaches inside the axis limits.
    ``prev`` (r,) rad: the unwrapped rotary angles before the first pose, when the path
    is a stretch of a longer one (``kinematics/resolve.py``).
    """
    length = machine.tool_length if tool_length is None else float(tool_length)
    if diag is not None:
        warn_one_tool_length(machine, toolpath, length, diag)
    positions = np.asarray(toolpath.positions, dtype=float).reshape(-1, 3)
    axes = np.asarray(toolpath.axes, dtype=float).reshape(-1, 3)
    n = positions.shape[0]
    geo = rotary_geometry(machine)
    joints = np.zeros((n, machine.k))
    singular = np.zeros(n, dtype=bool)
    reconfigure = np.zeros(n, dtype=bool)
    meta: dict = {"singular_count": 0, "reconfigure_count": 0, "runs": 0}
    if n == 0:
        return JointPath(joints, machine.letters, tuple(machine.rotary_mask.tolist()),
                         singular, reconfigure, length, meta)

    # ``solutions``: the rotary solutions of these tool axes, known already (linearisation
    # solves a path again with poses inserted); theta is modified below
    sol = rotary_solutions(machine, axes, geo) if solutions is None else solutions
    tol = math.radians(machine.motion.axis_tol_deg)
    unreachable = sol.miss > tol
    if np.any(unreachable):
        i = int(np.argmax(unreachable))
        names = "".join(machine.axes[j].letter for j in geo.rotary) or "none"
        raise UserError(
            f"tool axis ({axes[i, 0]:.6f}, {axes[i, 1]:.6f}, {axes[i, 2]:.6f}) cannot be"
            f" reached on {machine.name} (rotary axes: {names}); it is"
            f" {math.degrees(sol.miss[i]):.4f} deg from the nearest reachable orientation",
            _where(toolpath, i),
        )

    if geo.r:
        theta = sol.theta  # ours to modify; choose() ignores the first angle where singular
        rules = _rules(machine, geo.rotary)
        slack = 2.0 * max(math.radians(machine.singular_cone_deg), 1e-9)
        if geo.r == 2:
            singular = sol.singular.copy()
            if np.any(singular):
                second = best_second_angle(
                    machine, axes[singular], np.zeros(int(singular.sum())), geo
                )
                theta[:, singular, 1] = _onto_limits(second, rules[1], slack)
        try:
            _first_pose_out_of_limits(theta, singular, rules)
            choice = choose(theta, singular, rules, prev)
        except LimitViolation as err:
            ax = machine.axes[geo.rotary[err.axis]]
            lo, hi = ax.limits_internal
            raise UserError(
                f"no solution reaches this pose inside the limits: axis {ax.letter} would"
                f" need {_fmt(err.value, True)}, limits [{ax.limits[0]}, {ax.limits[1]}] deg"
                f" (tool axis {tuple(round(float(c), 6) for c in axes[err.index])})",
                _where(toolpath, err.index),
            ) from None
        values = choice.theta
        if geo.r == 2 and np.any(singular):
            held = values[singular, 0]
            best = best_second_angle(machine, axes[singular], held, geo)
            provisional = values[singular, 1]
            best = best + TWO_PI * np.round((provisional - best) / TWO_PI)
            values[singular, 1] = _onto_limits(best, rules[1], slack, turns=False)
        for j, idx in enumerate(geo.rotary):
            joints[:, idx] = values[:, j]
        reconfigure = choice.reconfigure
        meta.update(runs=choice.runs, branch=choice.branch)
        if solutions is None:
            # kept for linearisation, which solves the path again with poses put in (the
            # second angle of singular poses, set above, is set again by every solve)
            meta["solved_rows"] = sol

    joints = linear_joints(machine, positions, joints, length, in_place=True)
    _check_linear_limits(machine, joints, toolpath)
    if any(machine.axes[idx].modulo for idx in geo.rotary):
        # the whole turns a modulo axis leaves (linearisation's rounds start from them)
        meta["unwrapped"] = joints[:, list(geo.rotary)].copy()
    for idx in geo.rotary:
        ax = machine.axes[idx]
        if ax.modulo:
            lo = ax.limits_internal[0] if ax.limits is not None else 0.0
            joints[:, idx] = lo + np.mod(joints[:, idx] - lo, TWO_PI)
    meta["singular_count"] = int(singular.sum())
    meta["reconfigure_count"] = int(reconfigure.sum())
    if diag is not None and meta["singular_count"]:
        note_singular(machine, diag, meta["singular_count"], len(singular),
                      _where(toolpath, int(np.argmax(singular))))
    if diag is not None and meta["reconfigure_count"]:
        diag.warn(
            f"{meta['reconfigure_count']} rotary reconfiguration(s): the continuous solution"
            " would leave the axis limits; the tool retracts there",
            _where(toolpath, int(np.argmax(reconfigure))),
        )
    return JointPath(
        joints=joints,
        letters=machine.letters,
        rotary=tuple(bool(x) for x in machine.rotary_mask),
        singular=singular,
        reconfigure=reconfigure,
        tool_length=length,
        meta=meta,
    )


def note_singular(machine: Machine, diag: Diagnostics, count: int, n: int,
                  where: Location) -> None:
    """The note of ``count`` of ``n`` poses inside the singular cone (``where``: the
    first), where the first rotary axis keeps its angle."""
    first = machine.axes[rotary_geometry(machine).rotary[0]].letter
    if count == n:
        diag.note(f"the tool axis stays along the {first} axis throughout (a 3-axis"
                  f" toolpath): {first} keeps its angle")
    else:
        diag.note(f"the tool axis passes within {machine.singular_cone_deg:g} deg of the"
                  f" {first} axis at {count} point(s): {first} keeps its angle there rather"
                  " than spin round", where)


def _onto_limits(values: np.ndarray, rule: AxisRule, slack: float, turns: bool = True
                 ) -> np.ndarray:
    """Inside the singular cone the held first axis leaves the second a little off the
    exact tilt; a value that misses the limits by at most ``slack`` (rad, twice the
    cone) goes onto the limit (the tool axis stays within the cone). ``turns``: values
    that some whole turn brings inside are left for the choice."""
    if not (math.isfinite(rule.lo) or math.isfinite(rule.hi)):
        return values
    out = values.copy()
    shifts = (-TWO_PI, 0.0, TWO_PI) if turns else (0.0,)
    inside = np.zeros(values.shape, dtype=bool)
    for sh in shifts:
        inside |= (values + sh >= rule.lo) & (values + sh <= rule.hi)
    for sh in shifts:
        v = values + sh
        low = ~inside & (v < rule.lo) & (v >= rule.lo - slack)
        high = ~inside & (v > rule.hi) & (v <= rule.hi + slack)
        out[low] = rule.lo - (sh if turns else 0.0)
        out[high] = rule.hi - (sh if turns else 0.0)
        inside |= low | high
    return out


def _check_linear_limits(machine: Machine, joints: np.ndarray, toolpath) -> None:
    lim = machine.limits_internal
    eps = 1e-9
    linear = [j for j, a in enumerate(machine.axes) if not a.rotary and a.limits is not None]
    if not linear:
        return
    lo, hi = lim[linear, 0] - eps, lim[linear, 1] + eps
    if all(joints[:, j].min() >= lo[n] and joints[:, j].max() <= hi[n]
           for n, j in enumerate(linear)):
        return
    sub = joints[:, linear]
    bad = (sub < lo) | (sub > hi)
    i, jj = map(int, np.argwhere(bad)[0])
    j = linear[jj]
    ax = machine.axes[j]
    raise UserError(
        f"axis {ax.letter} would need {_fmt(joints[i, j], False)}, outside its limits"
        f" [{ax.limits[0]}, {ax.limits[1]}] mm (the CL origin sits at the profile's"
        f" [workpiece] origin {list(machine.workpiece.origin)}; a part this far from it"
        " does not fit this machine)",
        _where(toolpath, i),
    )
