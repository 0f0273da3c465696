"""Closed-form inverse kinematics on the twists, vectorized over poses.

For a CL pose (tip p, unit tool axis k, workpiece frame) the rotary angles follow from
the orientation alone: with ``w1, w2`` the rotary axes in the order of the product of
eqn (4) and ``t`` the tool axis at home (base frame), solve

    exp(w1 theta1) exp(w2 theta2) t = k_b          (k_b = R_bw(0) k)

as Paden-Kahan subproblem 2 (two rotations; any directions, orthogonal or not; 0, 1 or 2
solutions) or subproblem 1 (one rotation). With the angles known the tip position is
affine in the linear joints, so they come from one 3x3 solve (Cramer's rule).

Every dot product with a pose-dependent vector is taken against constant vectors, so the
whole solve is a few dozen element-wise array operations (no per-pose loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.kinematics import soa
from postproc.machine.model import Machine

SINGULAR_FLOOR = 1e-9  # |w1 x k| below this is singular even with a zero cone


@dataclass(frozen=True)
class RotaryGeometry:
    """Constants of a machine's orientation problem (base frame)."""

    rotary: tuple[int, ...]  # output indices of the rotary axes, in product order
    t: np.ndarray  # (3,) tool axis with all joints at zero
    R_bw0: np.ndarray  # (3, 3) rotation of g_bw(0)
    w: tuple[np.ndarray, ...]  # rotary directions, product order

    @property
    def r(self) -> int:
        return len(self.rotary)


def rotary_geometry(machine: Machine) -> RotaryGeometry:
    rotary = tuple(i for i in machine.product_order if machine.axes[i].rotary)
    return RotaryGeometry(
        rotary=rotary,
        t=np.array(machine.tool.axis, dtype=float),
        R_bw0=machine.workpiece_home()[:3, :3],
        w=tuple(np.array(machine.axes[i].direction, dtype=float) for i in rotary),
    )


@dataclass(frozen=True)
class RotarySolutions:
    """Rotary angles of every branch.

    theta:    (B, N, r) rad in (-pi, pi], rotary axes in product order; B = 2 with two
              rotary axes, 1 with one, 0 with none. Near the singular direction the first
              angle is ill-conditioned (exactly there: 0).
    singular: (N,) bool, tool axis within the singular cone of w1 (two rotary axes)
    miss:     (N,) rad, how far the tool axis is from the nearest reachable orientation
              (0 for reachable poses; an estimate where it is not reachable)
    """

    theta: np.ndarray
    singular: np.ndarray
    miss: np.ndarray

    def copy(self) -> RotarySolutions:
        """A copy whose ``theta`` the caller may modify (``solve_joints`` does)."""
        return RotarySolutions(self.theta.copy(), self.singular.copy(), self.miss.copy())

    def placed(self, size: int, where: np.ndarray, other: RotarySolutions,
               other_where: np.ndarray) -> RotarySolutions:
        """Solutions (B, size, r) of ``size`` poses: these rows at indices ``where``, the
        rows of ``other`` at ``other_where`` (every pose solved on its own, so solutions
        of a path with poses inserted are its old rows and the new ones')."""
        b, _, r = self.theta.shape
        theta = np.empty((b, size, r))
        singular = np.empty(size, dtype=bool)
        miss = np.empty(size)
        theta[:, where], singular[where], miss[where] = self.theta, self.singular, self.miss
        theta[:, other_where] = other.theta
        singular[other_where], miss[other_where] = other.singular, other.miss
        return RotarySolutions(theta, singular, miss)


def unit_rows(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.sqrt(np.einsum("ij,ij->i", v, v))[:, None]


def rotary_solutions(
    machine: Machine, axes: np.ndarray, geometry: RotaryGeometry | None = None
) -> RotarySolutions:
    """All rotary solutions for tool axes (N, 3) in the workpiece frame."""
    geo = geometry or rotary_geometry(machine)
    k = unit_rows(axes)
    n = k.shape[0]
    t = geo.t
    Rw = geo.R_bw0  # k_b . v = k . (Rw^T v)

    def kdot(v: np.ndarray) -> np.ndarray:
        return k @ (Rw.T @ v)

    if geo.r == 0:
        cos_miss = np.clip(kdot(t), -1.0, 1.0)
        return RotarySolutions(
            np.zeros((0, n, 0)), np.zeros(n, bool), np.arccos(cos_miss)
        )
    if geo.r == 1:
        (w1,) = geo.w
        a = kdot(w1)
        b = float(w1 @ t)
        theta = np.arctan2(kdot(np.cross(w1, t)), kdot(t) - a * b)
        miss = np.abs(np.arccos(np.clip(a, -1, 1)) - np.arccos(np.clip(b, -1, 1)))
        return RotarySolutions(theta[None, :, None], np.zeros(n, bool), miss)

    w1, w2 = geo.w
    mu = float(w1 @ w2)
    nvec = np.cross(w1, w2)
    s2 = 1.0 - mu * mu  # |w1 x w2|^2
    b = float(w2 @ t)
    a = kdot(w1)
    kw2 = kdot(w2)
    kn = kdot(nvec)
    kwn = kdot(np.cross(w1, nvec))
    alpha = (a - mu * b) / s2
    beta = (b - mu * a) / s2
    gamma2 = (1.0 - alpha * alpha - beta * beta - 2.0 * alpha * beta * mu) / s2
    gamma = np.sqrt(np.maximum(gamma2, 0.0))
    # c = alpha w1 + beta w2 +- gamma n, the axis after the second rotation
    w2xt = np.cross(w2, t)
    c_w2xt_a = float(w1 @ w2xt)  # (w2 . (w2 x t) = 0)
    c_w2xt_n = float(nvec @ w2xt)
    t_w1, t_n = float(w1 @ t), float(nvec @ t)
    out = np.empty((2, 2, n))  # (B, r, N) while filling, returned as (B, N, r)
    sin_cone = max(np.sin(np.radians(machine.singular_cone_deg)), SINGULAR_FLOOR)
    aa = a * a
    singular = (1.0 - aa) <= sin_cone * sin_cone
    # the parts without gamma are shared by both branches (g = +-gamma)
    y2_0, y2_g = alpha * c_w2xt_a, gamma * c_w2xt_n  # theta2: t to c about w2
    x2_0, x2_g = alpha * t_w1 + beta * b, gamma * t_n
    y1_0, y1_g = beta * kn, gamma * kwn  # theta1: c to k_b about w1, w1 x c = beta n + g w1xn
    x1_0, x1_g = alpha * a + beta * kw2, gamma * kn
    bb = b * b
    tmp_y, tmp_x = np.empty(n), np.empty(n)
    for branch, combine in enumerate((np.add, np.subtract)):
        combine(y2_0, y2_g, out=tmp_y)
        combine(x2_0, x2_g, out=tmp_x)
        tmp_x -= bb
        np.arctan2(tmp_y, tmp_x, out=out[branch, 1])
        combine(y1_0, y1_g, out=tmp_y)
        combine(x1_0, x1_g, out=tmp_x)
        tmp_x -= aa
        np.arctan2(tmp_y, tmp_x, out=out[branch, 0])
    theta = out.transpose(0, 2, 1)
    miss = np.zeros(n)
    bad = gamma2 < -1e-12
    if np.any(bad):
        miss[bad] = _miss_two(geo, k[bad], theta[0, bad])
    return RotarySolutions(theta, singular, miss)


def _miss_two(geo: RotaryGeometry, k: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Angle between the requested axes k (M, 3) and what the (clamped) solution reaches."""
    from postproc.kinematics.forward import rotate_about

    w1, w2 = geo.w
    x = np.broadcast_to(geo.t, k.shape).copy()
    th1 = np.nan_to_num(theta[:, 0])
    x = rotate_about(w2, x, np.cos(theta[:, 1])[:, None], np.sin(theta[:, 1])[:, None])
    x = rotate_about(w1, x, np.cos(th1)[:, None], np.sin(th1)[:, None])
    kb = k @ geo.R_bw0.T
    return np.arccos(np.clip(np.einsum("ij,ij->i", x, kb) / np.linalg.norm(x, axis=1), -1, 1))


def best_second_angle(
    machine: Machine, axes: np.ndarray, theta1: np.ndarray, geometry: RotaryGeometry | None = None
) -> np.ndarray:
    """With theta1 held (N,), the theta2 (N,) that brings the tool axis closest to ``axes``
    (N, 3): subproblem 1 taking t toward exp(-w1 theta1) k_b about w2."""
    from postproc.kinematics.forward import rotate_about

    geo = geometry or rotary_geometry(machine)
    w1, w2 = geo.w
    kb = unit_rows(axes) @ geo.R_bw0.T
    c = rotate_about(w1, kb, np.cos(theta1)[:, None], -np.sin(theta1)[:, None])
    t = geo.t
    return np.arctan2(c @ np.cross(w2, t), c @ t - (w2 @ t) * (c @ w2))


def linear_joints(
    machine: Machine,
    positions: np.ndarray,
    joints: np.ndarray,
    tool_length: float | None = None,
    *,
    in_place: bool = False,
) -> np.ndarray:
    """Fill the linear axes of ``joints`` (N, k) (rotary columns set, rad) so that the tip
    reaches ``positions`` (N, 3) mm in the workpiece frame. Returns a new (N, k) array
    (``in_place``: ``joints`` itself, filled).

    With the rotary angles known the tip is affine in the linear values. When the linear
    axes are adjacent in the product of eqn (4) (every bundled profile), the rigid motions
    before them are undone on the target and the ones after them applied to the tip, which
    leaves one constant 3x3 system; otherwise the general solve by Cramer's rule runs.
    Structure of arrays with constant folding (``soa``).
    """
    positions = np.asarray(positions, dtype=float)
    order = list(machine.product_order)
    linear_at = [n for n, j in enumerate(order) if not machine.axes[j].rotary]
    gw = machine.workpiece_home()
    if np.array_equal(gw, np.eye(4)):
        target = positions.T
    else:
        target = (positions @ gw[:3, :3].T + gw[:3, 3]).T
    target = np.ascontiguousarray(target)
    out = joints if in_place else np.array(joints, dtype=float, copy=True)
    if linear_at != list(range(linear_at[0], linear_at[0] + 3)):
        return _linear_joints_general(machine, target, joints, out, tool_length)
    first = linear_at[0]
    before, block, after = order[:first], order[first:first + 3], order[first + 3:]
    # undo the rigid motions before the block on the target: x -> q + R^T (x - q)
    x: soa.Vec = (target[0], target[1], target[2])
    for j in before:
        ax = machine.axes[j]
        q = soa.vec(ax.point)
        theta = joints[:, j]
        R = soa.rotation(np.array(ax.direction), np.cos(theta), -np.sin(theta))
        x = soa.vadd(q, soa.rotate(R, soa.vsub(x, q)))
    # the tip carried through the motions after the block
    tip: soa.Vec = soa.vec(machine.tool_home(tool_length)[:3, 3])
    for j in reversed(after):
        ax = machine.axes[j]
        q = soa.vec(ax.point)
        theta = joints[:, j]
        R = soa.rotation(np.array(ax.direction), np.cos(theta), np.sin(theta))
        tip = soa.vadd(q, soa.rotate(R, soa.vsub(tip, q)))
    rhs = soa.vsub(x, tip)
    V = np.column_stack([machine.axes[j].direction for j in block])
    Vinv = np.linalg.inv(V)
    Vinv[np.abs(Vinv) < 1e-15] = 0.0
    for row, j in enumerate(block):
        coeffs = [float(c) for c in Vinv[row]]
        value = soa.dot((coeffs[0], coeffs[1], coeffs[2]), rhs)
        out[:, j] = value
    return out


def _linear_joints_general(
    machine: Machine, target: np.ndarray, joints: np.ndarray, out: np.ndarray,
    tool_length: float | None,
) -> np.ndarray:
    """Right to left through eqn (4): the tip point and the linear directions are carried
    through the rotations, then Cramer's rule per pose. target: (3, N) base frame."""
    point: soa.Vec = soa.vec(machine.tool_home(tool_length)[:3, 3])
    columns: list[tuple[int, soa.Vec]] = []
    for j in reversed(machine.product_order):
        ax = machine.axes[j]
        if ax.rotary:
            q = soa.vec(ax.point)
            theta = joints[:, j]
            R = soa.rotation(np.array(ax.direction), np.cos(theta), np.sin(theta))
            point = soa.vadd(q, soa.rotate(R, soa.vsub(point, q)))
            columns = [(i, soa.rotate(R, v)) for i, v in columns]
        else:
            columns.append((j, soa.vec(ax.direction)))
    rhs = soa.vsub((target[0], target[1], target[2]), point)
    (i1, c1), (i2, c2), (i3, c3) = columns
    c23 = soa.cross(c2, c3)
    inv = 1.0 / soa.dot(c1, c23)  # type: ignore[operator]
    out[:, i1] = soa.mul(soa.dot(rhs, c23), inv)
    out[:, i2] = soa.mul(soa.dot(c1, soa.cross(rhs, c3)), inv)
    out[:, i3] = soa.mul(soa.dot(c1, soa.cross(c2, rhs)), inv)
    return out


def inverse_kinematics(
    machine: Machine,
    positions: np.ndarray,
    axes: np.ndarray,
    tool_length: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every IK branch for poses (N, 3) tip mm + (N, 3) axis, workpiece frame.

    Returns ``(joints (B, N, k), singular (N,), miss (N,) rad)``; B = 2 for two rotary
    axes (branch 0: the +gamma solution of subproblem 2), otherwise 1. Rotary values in
    (-pi, pi]; exactly at the singular direction the first rotary angle is 0 (any value
    works there); inside the singular cone the exact (ill-conditioned) solution is kept.
    """
    positions = np.atleast_2d(np.asarray(positions, dtype=float))
    geo = rotary_geometry(machine)
    sol = rotary_solutions(machine, axes, geo)
    n = positions.shape[0]
    branches = max(sol.theta.shape[0], 1)
    out = np.zeros((branches, n, machine.k))
    for b in range(branches):
        joints = np.zeros((n, machine.k))
        for j, idx in enumerate(geo.rotary):
            joints[:, idx] = np.nan_to_num(sol.theta[b, :, j])
        out[b] = linear_joints(machine, positions, joints, tool_length)
    return out, sol.singular, sol.miss
