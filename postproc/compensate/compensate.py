"""``compensate_joints``: correct every pose of a JointPath for the machine's errors."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from postproc.compensate.errormap import ErrorMap
from postproc.compensate.hold import blend_holds
from postproc.compensate.model import ErroneousMachine
from postproc.compensate.newton import newton_fast
from postproc.compensate.population import PopulationSettings, genetic, particle_swarm
from postproc.compensate.problem import make_problem
from postproc.diagnostics import Diagnostics, Location, UserError

OPTIMIZERS = ("newton", "qhga", "ga", "pso")
CHUNK = {"newton": 8192, "qhga": 256, "ga": 256, "pso": 256}


@dataclass(frozen=True)
class CompensationReport:
    """Modelled errors of the erroneous machine before and after compensation.

    Tip errors in micrometres, orientation errors (angle between the modelled and the CL
    tool axis) in microradians, over all ``poses``."""

    optimizer: str
    poses: int
    before_max_um: float
    before_rms_um: float
    after_max_um: float
    after_rms_um: float
    before_orient_max_urad: float
    before_orient_rms_urad: float
    after_orient_max_urad: float
    after_orient_rms_urad: float
    held: int  # poses with a rotary axis held (singular cone): orientation not exact
    evaluations_per_pose: float  # forward-kinematics evaluations per pose
    seconds: float

    def as_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        return (f"compensation ({self.optimizer}, {self.poses} poses): modelled tool-tip"
                f" error max {self.before_max_um:.3f} -> {self.after_max_um:.3g} um,"
                f" RMS {self.before_rms_um:.3f} -> {self.after_rms_um:.3g} um;"
                f" orientation max {self.before_orient_max_urad:.3f} ->"
                f" {self.after_orient_max_urad:.3g} urad, RMS"
                f" {self.before_orient_rms_urad:.3f} -> {self.after_orient_rms_urad:.3g} urad"
                + (f"; {self.held} singular poses keep a rotary axis (orientation"
                   " corrected as far as the other axis can)" if self.held else ""))


def pose_errors(residual: np.ndarray, ell: float) -> tuple[np.ndarray, np.ndarray]:
    """Tip error (N,) um and orientation error (N,) urad of residuals (N, 6)."""
    rp, rk = residual[:, :3], residual[:, 3:]
    tip = np.sqrt(np.einsum("ij,ij->i", rp, rp)) * 1e3
    chord = np.sqrt(np.einsum("ij,ij->i", rk, rk)) / ell
    angle = 2.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0))
    return tip, angle * 1e6


def residual_errors(machine, error_map: ErrorMap, toolpath, joints: np.ndarray,
                    tool_length: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tip error (N,) um and tool-axis error (N,) urad of the erroneous machine at
    ``joints`` (N, k) against the CL poses of ``toolpath`` (axes normalised first)."""
    from postproc.compensate.model import actual_tool_pose

    pa, ka = actual_tool_pose(machine, error_map, joints, tool_length)
    k = np.asarray(toolpath.axes, float)
    k = k / np.linalg.norm(k, axis=1, keepdims=True)
    tip = np.linalg.norm(pa - np.asarray(toolpath.positions, float), axis=1) * 1e3
    return tip, np.linalg.norm(ka - k, axis=1) * 1e6


def _stats(x: np.ndarray) -> tuple[float, float]:
    if x.size == 0:
        return 0.0, 0.0
    return float(x.max()), float(math.sqrt(np.mean(x * x)))


def solve_poses(model: ErroneousMachine, q0: np.ndarray, target_p: np.ndarray,
                target_k: np.ndarray, tool_length: float | None, *, optimizer: str = "newton",
                seed: int = 0, singular: np.ndarray | None = None,
                settings: PopulationSettings | None = None,
                hold_cone_deg: float | None = None):
    """Corrected joints (N, k), residual before (N, 6) and after (N, 6), evaluations per
    pose, held (N,) -- for arrays of poses, in chunks (vectorized inside a chunk).
    ``hold_cone_deg``: the cone of the solver's hold (None: problem.HOLD_CONE_DEG or the
    profile's singular cone; 0: hold only the ``singular`` poses)."""
    if optimizer not in OPTIMIZERS:
        raise UserError(f"unknown optimizer {optimizer!r}; use one of {', '.join(OPTIMIZERS)}")
    n = q0.shape[0]
    q = np.empty_like(q0)
    before = np.empty((n, 6))
    after = np.empty((n, 6))
    held = np.zeros(n, dtype=bool)
    evaluations = 0.0
    step = CHUNK[optimizer]
    for ci, start in enumerate(range(0, n, step)):
        sl = slice(start, min(n, start + step))
        sing = None if singular is None else singular[sl]
        if optimizer == "newton":
            q[sl], before[sl], after[sl], ev, held[sl] = newton_fast(
                model, q0[sl], target_p[sl], target_k[sl], tool_length, singular=sing,
                hold_cone_deg=hold_cone_deg)
            evaluations += ev * (sl.stop - sl.start)
            continue
        prob = make_problem(model, q0[sl], target_p[sl], target_k[sl], tool_length,
                            singular=sing, hold_cone_deg=hold_cone_deg)
        held[sl] = prob.hold.any(axis=1)
        r0 = prob.residual(prob.q0)
        chunk_seed = int(np.random.SeedSequence([seed, ci]).generate_state(1)[0])
        if optimizer == "pso":
            res = particle_swarm(prob, r0, seed=chunk_seed, settings=settings)
        else:
            res = genetic(prob, r0, quantum=optimizer == "qhga", seed=chunk_seed,
                          settings=settings)
        q[sl], before[sl], ev = res.q, r0, res.evaluations + 1
        after[sl] = prob.residual(q[sl], exact=True)
        evaluations += ev * (sl.stop - sl.start)
    return q, before, after, evaluations / max(n, 1), held


def _wrap_modulo(machine, q: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Keep modulo axes inside their range where the correction pushed them out."""
    for j, axis in enumerate(machine.axes):
        if axis.rotary and axis.modulo and axis.limits is not None:
            lo = math.radians(axis.limits[0])
            col = q[:, j]
            out = (col < lo) | (col >= lo + 2 * math.pi)
            if np.any(out):
                q[out, j] = lo + np.mod(col[out] - lo, 2 * math.pi)
    return q


def compensate_joints(machine, error_map: ErrorMap, toolpath, joints, *,
                      optimizer: str = "newton", seed: int = 0,
                      diag: Diagnostics | None = None, tool_length: float | None = None,
                      settings: PopulationSettings | None = None, tell_counts: bool = True):
    """Correct ``joints`` (a JointPath solved for ``toolpath`` on the nominal machine) so
    that the erroneous machine described by ``error_map`` reaches the CL poses of
    ``toolpath`` (its positions (N, 3) mm and axes (N, 3)).

    Returns ``(JointPath, CompensationReport)``; notes the report on ``diag``. Without
    ``tell_counts`` (a window of a longer path) the warnings that count poses (outside a
    table's range, past the limits) are left to the caller, who counts them over the poses
    it keeps (``meta["compensation_clamped"]``, ``meta["compensation_past_limits"]``)."""
    t0 = time.perf_counter()
    q0 = np.asarray(joints.joints, dtype=float)
    if q0.shape[0] != len(toolpath):
        raise ValueError(f"joints ({q0.shape[0]}) and toolpath ({len(toolpath)}) differ in length")
    length = joints.tool_length if tool_length is None else tool_length
    if optimizer in ("qhga", "ga", "pso") and q0.shape[0] > 20_000 and diag is not None:
        diag.note(f"{optimizer} on {q0.shape[0]} poses: a population method costs ~1,500 FK"
                  " evaluations per pose (a few hundred poses/s here); newton is exact and"
                  " ~1,000x faster")
    model = ErroneousMachine(machine, error_map)
    target_p = np.asarray(toolpath.positions, float)
    target_k = np.asarray(toolpath.axes, float)
    q, before, after, evals, held = solve_poses(
        model, q0, target_p, target_k, length, optimizer=optimizer, seed=seed,
        singular=joints.singular, settings=settings)
    extra = [0.0]

    def solve_again(start, rows, hold):
        qq, _, aa, ev, _ = solve_poses(
            model, start, target_p[rows], target_k[rows], length, optimizer=optimizer,
            seed=seed, singular=hold, settings=settings, hold_cone_deg=0.0)
        extra[0] += ev * rows.size
        return qq, aa

    q, after, held, blend = blend_holds(machine, model, toolpath, q0, q, after, held,
                                        length, solve_again)
    evals += extra[0] / max(q0.shape[0], 1)
    q = _wrap_modulo(machine, q, q0)
    clamped = error_map.clamped_poses(tuple(joints.letters), q)
    if tell_counts:
        error_map.warn_clamped(diag, clamped.sum(axis=0))
    stated = error_map.meta.get("machine", "").split()
    if diag is not None and stated and stated[0] != machine.name:
        diag.warn(f"this map was made for machine {stated[0]!r}, not {machine.name!r} (the "
                  f"axes match, so it is used as it is)", Location(error_map.source))
    from postproc.compensate.problem import ORIENTATION_ARM

    tb, ob = pose_errors(before, ORIENTATION_ARM)
    ta, oa = pose_errors(after, ORIENTATION_ARM)
    report = CompensationReport(
        optimizer, int(q.shape[0]), *_stats(tb), *_stats(ta), *_stats(ob), *_stats(oa),
        int(held.sum()), float(evals), time.perf_counter() - t0)
    limits = machine.limits_internal
    outside = (q < limits[:, 0] - 1e-12) | (q > limits[:, 1] + 1e-12)
    if diag is not None:
        diag.note(report.summary())
        if blend.candidates:
            diag.note(blend.summary())
        if tell_counts:
            warn_past_limits(machine, diag, outside)
    meta = dict(joints.meta)
    if not tell_counts:  # for the caller to count over its poses
        meta["compensation_clamped"] = clamped  # (N, T) bool: outside table t's range
        meta["compensation_past_limits"] = outside  # (N, k) bool: past the axis limits
    meta["compensation"] = report.as_dict()
    meta["compensation_held"] = held  # (N,) bool: orientation not exact (axis held)
    meta["compensation_blend"] = blend.as_dict()
    meta["compensation_blend_report"] = blend  # with its poses (hold.merged_blend)
    # per pose (N,): tip (um) and orientation (urad) errors before and after, for a run
    # that reports over part of the poses only (postproc/windowed.py)
    meta["compensation_errors"] = (tb, ta, ob, oa)
    return replace(joints, joints=q, meta=meta), report


def warn_past_limits(machine, diag: Diagnostics, outside: np.ndarray) -> None:
    """The warning of the poses compensation moved past the limits (``outside`` (N, k)
    bool, the axes past them: named, the first such axis)."""
    if np.any(outside):
        j = int(np.argmax(outside.any(axis=0)))
        diag.warn(f"compensation moved {int(outside.any(axis=1).sum())} pose(s) past the"
                  f" limits of axis {machine.axes[j].letter} (by the size of the errors)")


def kept_stats(meta: dict, lo: int, hi: int) -> tuple:
    """What :func:`merged_report` needs of a run's poses ``lo:hi`` (its joints' meta):
    the max, sum of squares and count of each of ``meta["compensation_errors"]``, and the
    held poses of ``meta["compensation_held"]``."""
    out = []
    for x in meta["compensation_errors"]:
        x = x[lo:hi]
        out.append((float(x.max()) if x.size else 0.0, float(np.dot(x, x)), int(x.size)))
    return tuple(out), int(meta["compensation_held"][lo:hi].sum())


def merged_report(parts: list[tuple[CompensationReport, tuple]]) -> CompensationReport | None:
    """One report over several runs' kept poses: ``(report, kept_stats(...))`` per run
    (max and RMS over the kept poses; evaluations per pose weighted by the poses each run
    solved; seconds summed)."""
    if not parts:
        return None
    stats = []
    for k in range(4):
        big = max(p[1][0][k][0] for p in parts)
        squares = sum(p[1][0][k][1] for p in parts)
        count = sum(p[1][0][k][2] for p in parts)
        stats += [big, math.sqrt(squares / count) if count else 0.0]
    solved = sum(r.poses for r, _ in parts)
    return CompensationReport(
        parts[0][0].optimizer, sum(p[1][0][0][2] for p in parts), *stats,
        sum(p[1][1] for p in parts),
        sum(r.evaluations_per_pose * r.poses for r, _ in parts) / max(solved, 1),
        sum(r.seconds for r, _ in parts))
