"""The erroneous machine's FK (semantics of every kind of error, an independent 4x4 matrix
reference) and per-pose compensation (exact model, model mismatch, LinuxCNC check)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from postproc.compensate import (
    ErroneousMachine,
    actual_tool_pose,
    compensate_joints,
    empty_map,
    parse_error_map,
    residual_errors,
    synthetic_map,
)
from postproc.compensate.errormap import ComponentTable, ErrorMap
from postproc.compensate.hold import RELEASE_FULL_DEG
from postproc.compensate.synth import measured_map
from postproc.diagnostics import Diagnostics, UserError
from postproc.kinematics import JointPath, solve_joints, tip_jacobian, tool_pose
from postproc.machine import load_machine
from postproc.parse.records import MoveKind, Toolpath

FIVE_AXIS = ["hermle-c42", "dmu-65-monoblock", "grob-g550", "xyzac-trt", "xyzbc-trt",
             "paper-sim"]


# --- paths ---------------------------------------------------------------------------


def make_toolpath(positions: np.ndarray, axes: np.ndarray, source: str = "<test>") -> Toolpath:
    n = positions.shape[0]
    return Toolpath(source=source, positions=np.asarray(positions, float),
                    axes=np.asarray(axes, float), feeds=np.full(n, 1000.0),
                    kinds=np.full(n, int(MoveKind.FEED), np.uint8),
                    lines=np.arange(1, n + 1, dtype=np.int32))


def cone_frustum(points: int = 360, center=(0.0, 0.0, 0.0)) -> Toolpath:
    """NAS 979-like cone frustum flank pass: half-angle 15 deg, base radius 40 mm, cone
    axis inclined 10 deg about +X, D10 tool along the generatrix, tip 2 mm up it."""
    half, tilt, r0, tool_r, up = math.radians(15), math.radians(10), 40.0, 5.0, 2.0
    t = np.linspace(0, 2 * math.pi, points, endpoint=False)
    radial = np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    gen = np.column_stack([-math.sin(half) * np.cos(t), -math.sin(half) * np.sin(t),
                           np.full_like(t, math.cos(half))])  # up the cone surface
    normal = np.column_stack([math.cos(half) * np.cos(t), math.cos(half) * np.sin(t),
                              np.full_like(t, math.sin(half))])
    base = r0 * radial
    pos = base + up * gen + tool_r * normal
    R = Rotation.from_rotvec([tilt, 0, 0]).as_matrix()
    return make_toolpath(pos @ R.T + np.array(center), gen @ R.T, "<cone frustum>")


def joint_path(machine, q: np.ndarray) -> JointPath:
    """The nominal solution of random joints' poses is those joints."""
    n = q.shape[0]
    return JointPath(q, machine.letters, tuple(machine.rotary_mask.tolist()),
                     np.zeros(n, bool), np.zeros(n, bool), machine.tool_length)


def random_reachable_joints(machine, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lim = machine.limits_internal.copy()
    rot = machine.rotary_mask
    lim[rot & ~np.isfinite(lim[:, 0]), 0] = -math.pi
    lim[rot & ~np.isfinite(lim[:, 1]), 1] = math.pi
    lo, hi = lim[:, 0], lim[:, 1]
    q = lo + (hi - lo) * (0.05 + 0.9 * rng.random((n, machine.k)))
    return q


# --- an independent reference: 4x4 matrices and expm of the twists ---------------------

E = np.eye(3)


def hat6(v, w):
    m = np.zeros((4, 4))
    m[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    m[:3, 3] = v
    return m


def motion(r, eps, delta):
    """x -> r + Rot(eps)(x - r) + delta as a 4x4 matrix."""
    g = np.eye(4)
    R = Rotation.from_rotvec(eps).as_matrix()
    g[:3, :3] = R
    g[:3, 3] = r - R @ r + delta
    return g


def reference_pose(machine, emap: ErrorMap, q: np.ndarray, tool_length=None):
    """FK of the erroneous machine written from docs/error-map.md, for machines whose
    axes lie along machine directions: matrices, scipy expm, per pose."""
    const = emap.constants
    tips, axes = [], []
    for row in q:
        g = np.linalg.inv(machine.workpiece_home())
        for j in machine.product_order:
            a = machine.axes[j]
            L = a.letter
            w = np.array(a.direction)
            own = int(np.argmax(np.abs(w)))
            tilt = sum(const.get(f"{'ABC'[i]}0{L}", 0.0) * E[i] for i in range(3)
                       if not (a.rotary and i == own))
            shift = sum(const.get(f"{'XYZ'[i]}0{L}", 0.0) * E[i] for i in range(3))
            w2 = Rotation.from_rotvec(tilt).apply(w) if np.any(tilt) else w
            theta = row[j]
            if a.rotary:
                p = np.array(a.point) + shift
                th = theta + const.get(f"{'ABC'[own]}0{L}", 0.0)
                F = expm(hat6(np.cross(p, w2), w2) * th)
            else:
                F = expm(hat6(w2, np.zeros(3)) * theta)
            basis = np.eye(3)
            basis[own] = w
            comp = emap.component_twists(L, np.array([theta]))
            if comp is None:
                Ej = np.eye(4)
            else:
                c = comp[0]
                delta, eps = c[:3] @ basis, c[3:] @ basis
                if a.rotary:
                    r = np.array(a.point) + shift
                elif a.chain == "tool":
                    r = theta * w2
                else:
                    r = -theta * w2
                Ej = motion(r, eps, delta)
            g = g @ (Ej @ F if a.chain == "tool" else F @ Ej)
        home = machine.tool_home(tool_length)
        spin = sum(const.get(f"{'ABC'[i]}0S", 0.0) * E[i] for i in range(3))
        if np.any(spin):
            home = motion(np.array(machine.tool.gauge_point), spin, np.zeros(3)) @ home
        g = g @ home
        tips.append(g[:3, 3])
        axes.append(g[:3, 2])
    return np.array(tips), np.array(axes)


@pytest.mark.parametrize("name", ["xyzac-trt", "xyzbc-trt", "hermle-c42", "paper-sim",
                                  "grob-g550"])
def test_erroneous_fk_matches_matrix_reference(name):
    m = load_machine(name)
    emap = synthetic_map(m, seed=4)
    q = random_reachable_joints(m, 25, seed=1)
    p, k = actual_tool_pose(m, emap, q)
    pr, kr = reference_pose(m, emap, q)
    assert np.max(np.abs(p - pr)) < 1e-9
    assert np.max(np.abs(k - kr)) < 1e-12


@pytest.mark.parametrize("name", FIVE_AXIS + ["generic-3axis"])
def test_zero_map_is_the_nominal_machine(name):
    m = load_machine(name)
    q = random_reachable_joints(m, 200, seed=2)
    p, k = actual_tool_pose(m, empty_map(m), q)
    pn, kn = tool_pose(m, q)
    assert np.max(np.abs(p - pn)) < 1e-11 and np.max(np.abs(k - kn)) < 1e-15


# --- semantics: each kind of error against a modified nominal machine ----------------


def constant_table(machine, letter: str, name: str, value: float) -> ErrorMap:
    a = machine.axis(letter)
    lo, hi = (-2000.0, 2000.0) if not a.rotary else (-4 * math.pi, 4 * math.pi)
    periodic = a.rotary and a.limits is None
    pos = np.array([0.0, 2 * math.pi - 0.1]) if periodic else np.array([lo, hi])
    table = ComponentTable(letter, a.rotary, (name,), pos, np.array([[value], [value]]),
                           periodic, "pchip")
    from postproc.compensate import machine_error_names
    return ErrorMap(machine.name, "<test>", machine_error_names(machine), {}, (table,))


@pytest.mark.parametrize("name", FIVE_AXIS)
def test_own_component_error_is_a_joint_error(name):
    """EXX(x) = actual - commanded X (and EAA, ECC, EBB for rotary axes), for tool- and
    workpiece-side axes alike: the erroneous machine at q is the nominal one at q + e."""
    m = load_machine(name)
    q = random_reachable_joints(m, 50, seed=3)
    for j, a in enumerate(m.axes):
        own = int(np.argmax(np.abs(a.direction)))
        if a.rotary and name == "dmu-65-monoblock" and a.letter == "B":
            own = 1
        ch = ("ABC" if a.rotary else "XYZ")[own]
        value = 1e-4 if a.rotary else 0.01
        emap = constant_table(m, a.letter, f"E{ch}{a.letter}", value)
        p, k = actual_tool_pose(m, emap, q)
        shifted = q.copy()
        shifted[:, j] += value
        pn, kn = tool_pose(m, shifted)
        assert np.max(np.abs(p - pn)) < 1e-10, a.letter
        assert np.max(np.abs(k - kn)) < 1e-13, a.letter


def _with_axis(machine, letter, **update):
    axes = tuple(a.model_copy(update=update) if a.letter == letter else a for a in machine.axes)
    return machine.model_copy(update={"axes": axes})


def test_location_errors_move_the_axis_lines():
    m = load_machine("xyzac-trt")
    q = random_reachable_joints(m, 100, seed=4)
    names = [n.name for n in empty_map(m).names]

    def emap(**values):
        return ErrorMap(m.name, "<t>", empty_map(m).names, values, ())

    c, a = m.axis("C"), m.axis("A")
    # offsets
    for err, letter, delta in (("X0C", "C", (0.03, 0, 0)), ("Y0C", "C", (0, -0.02, 0)),
                               ("Y0A", "A", (0, 0.04, 0)), ("Z0A", "A", (0, 0, -0.05))):
        assert err in names
        ax = c if letter == "C" else a
        shifted = _with_axis(m, letter, point=tuple(np.array(ax.point) + delta))
        p, k = actual_tool_pose(m, emap(**{err: sum(delta)}), q)
        pn, kn = tool_pose(shifted, q)
        assert np.max(np.abs(p - pn)) < 1e-10 and np.max(np.abs(k - kn)) < 1e-13
    # tilts: the line's direction rotated about the named machine direction
    for err, letter, vec in (("A0C", "C", (1, 0, 0)), ("B0C", "C", (0, 1, 0)),
                             ("B0A", "A", (0, 1, 0)), ("C0A", "A", (0, 0, 1))):
        ax = c if letter == "C" else a
        eps = 80e-6
        w = Rotation.from_rotvec(eps * np.array(vec, float)).apply(ax.direction)
        tilted = _with_axis(m, letter, direction=tuple(w))
        p, k = actual_tool_pose(m, emap(**{err: eps}), q)
        pn, kn = tool_pose(tilted, q)
        assert np.max(np.abs(p - pn)) < 1e-10 and np.max(np.abs(k - kn)) < 1e-13
    # squareness: Y tilted about Z, Z about X and Y
    for err, letter, vec in (("C0Y", "Y", (0, 0, 1)), ("A0Z", "Z", (1, 0, 0)),
                             ("B0Z", "Z", (0, 1, 0))):
        eps = 50e-6
        w = Rotation.from_rotvec(eps * np.array(vec, float)).apply(m.axis(letter).direction)
        p, k = actual_tool_pose(m, emap(**{err: eps}), q)
        pn, kn = tool_pose(_with_axis(m, letter, direction=tuple(w)), q)
        assert np.max(np.abs(p - pn)) < 1e-10 and np.max(np.abs(k - kn)) < 1e-13
    # zero-angle error = an offset of the commanded angle
    p, k = actual_tool_pose(m, emap(C0C=2e-4), q)
    shifted = q.copy()
    shifted[:, 4] += 2e-4
    pn, kn = tool_pose(m, shifted)
    assert np.max(np.abs(p - pn)) < 1e-10


def test_spindle_squareness_tilts_the_tool_about_the_gauge_point():
    m = load_machine("dmu-65-monoblock")
    q = random_reachable_joints(m, 100, seed=5)
    eps = 60e-6
    emap = ErrorMap(m.name, "<t>", empty_map(m).names, {"A0S": eps}, ())
    tilted_axis = Rotation.from_rotvec([eps, 0, 0]).apply(m.tool.axis)
    tilted = m.model_copy(update={"tool": m.tool.model_copy(update={"axis": tuple(tilted_axis)})})
    p, k = actual_tool_pose(m, emap, q)
    pn, kn = tool_pose(tilted, q)
    assert np.max(np.abs(p - pn)) < 1e-10 and np.max(np.abs(k - kn)) < 1e-13


def test_angular_error_of_a_linear_axis_acts_about_its_moving_zero_point():
    """EAX on the tool-side X of xyzac-trt: the tool tip (at the machine-zero point of
    the X carriage plus Y, Z) is rotated about the carriage's zero point, which is at
    (x, 0, 0) in the base frame; at A = C = 0 the workpiece frame is the base frame."""
    m = load_machine("xyzac-trt")
    eps = 50e-6
    emap = constant_table(m, "X", "EAX", eps)
    q = np.array([[100.0, 30.0, -40.0, 0.0, 0.0]])
    p, k = actual_tool_pose(m, emap, q)
    carriage = np.array([100.0, 0.0, 0.0])
    tip = np.array([100.0, 30.0, -40.0])
    want = carriage + Rotation.from_rotvec([eps, 0, 0]).apply(tip - carriage)
    assert np.allclose(p[0], want, atol=1e-12)
    assert np.allclose(k[0], Rotation.from_rotvec([eps, 0, 0]).apply([0, 0, 1]), atol=1e-15)


# --- compensation: exact model -------------------------------------------------------


@pytest.mark.parametrize("name", FIVE_AXIS)
def test_newton_exact_model_random_poses(name):
    m = load_machine(name)
    q = random_reachable_joints(m, 400, seed=6)
    p, k = tool_pose(m, q)
    path = make_toolpath(p, k)
    jp = joint_path(m, q)
    emap = synthetic_map(m, seed=7, grade="raw")
    diag = Diagnostics(quiet=True)
    out, report = compensate_joints(m, emap, path, jp, diag=diag)
    pa, ka = actual_tool_pose(m, emap, out.joints, jp.tool_length)
    held = out.meta["compensation_held"]
    free = ~held
    assert held.sum() == report.held < 0.03 * len(q)  # only poses within 1 deg of singular
    tip = np.linalg.norm(pa - p, axis=1) * 1e3
    ang = np.linalg.norm(ka - k, axis=1) * 1e6
    assert report.before_max_um > 10.0  # a raw map is tens of micrometres
    assert np.max(tip) < 1e-3  # um, every pose (position is exact even when held)
    assert np.max(ang[free]) < 1e-3  # urad, every pose outside the singular cone
    assert report.after_max_um == pytest.approx(np.max(tip), abs=1e-6)
    assert "modelled tool-tip error" in diag.messages[0]
    assert out.meta["compensation"]["optimizer"] == "newton"
    assert out.letters == jp.letters and np.array_equal(out.singular, jp.singular)


def test_newton_exact_model_cone_frustum_every_machine():
    for name in FIVE_AXIS:
        m = load_machine(name)
        path = cone_frustum()
        jp = solve_joints(m, path, diag=Diagnostics(quiet=True))
        emap = synthetic_map(m, seed=11, grade="raw")
        out, report = compensate_joints(m, emap, path, jp, diag=Diagnostics(quiet=True))
        assert report.after_max_um < 1e-3, name
        assert report.after_orient_max_urad < 1e-3, name
        assert report.held == 0
        # the correction is of the size of the errors (same branch, no turn)
        d = np.abs(out.joints - jp.joints)
        assert np.max(d[:, ~m.rotary_mask]) < 1.0 and np.max(d[:, m.rotary_mask]) < 0.01


def test_singular_pose_holds_the_rotary_axis():
    m = load_machine("xyzac-trt")
    path = make_toolpath(np.array([[10.0, 5.0, 0.0], [12.0, 5.0, 0.0]]),
                         np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]))
    jp = solve_joints(m, path, diag=Diagnostics(quiet=True))
    emap = synthetic_map(m, seed=7)
    out, report = compensate_joints(m, emap, path, jp, diag=Diagnostics(quiet=True))
    assert report.held == 2
    assert np.array_equal(out.joints[:, 4], jp.joints[:, 4])  # C held
    assert report.after_max_um < 1e-3  # position still exact
    assert report.after_orient_max_urad < report.before_orient_max_urad


def test_three_axis_position_only():
    m = load_machine("generic-3axis")
    q = random_reachable_joints(m, 100, seed=8)
    p, k = tool_pose(m, q)
    path = make_toolpath(p, k)
    jp = joint_path(m, q)
    emap = synthetic_map(m, seed=8)
    out, report = compensate_joints(m, emap, path, jp, diag=Diagnostics(quiet=True))
    assert report.before_max_um > 1.0 and report.after_max_um < 1e-3
    # a 3-axis machine cannot correct the tool-axis tilt its angular errors cause
    assert report.after_orient_max_urad == pytest.approx(report.before_orient_max_urad,
                                                          rel=1e-3)


# --- compensation: model mismatch ----------------------------------------------------


def mismatch_reductions(name: str, seeds=range(5)) -> np.ndarray:
    """(len(seeds), 2) reductions of the RMS and the max tool-tip error on the cone
    frustum: compensate with truth + measurement noise, evaluate on the truth."""
    m = load_machine(name)
    path = cone_frustum()
    jp = solve_joints(m, path, diag=Diagnostics(quiet=True))
    out = []
    for seed in seeds:
        truth = synthetic_map(m, seed=21 + seed, grade="raw")
        measured = measured_map(truth, seed=100 + seed)
        comp, _ = compensate_joints(m, measured, path, jp, diag=Diagnostics(quiet=True))
        p0, _ = actual_tool_pose(m, truth, jp.joints, jp.tool_length)
        p1, _ = actual_tool_pose(m, truth, comp.joints, jp.tool_length)
        e0 = np.linalg.norm(p0 - path.positions, axis=1)
        e1 = np.linalg.norm(p1 - path.positions, axis=1)
        out.append((1 - math.sqrt(np.mean(e1**2) / np.mean(e0**2)), 1 - e1.max() / e0.max()))
    return np.array(out)


@pytest.mark.parametrize("name", FIVE_AXIS)
def test_model_mismatch_cone_frustum_reduces_errors_by_80_percent(name):
    """Median over 5 (truth, noise) seeds of the RMS and max reductions >= 80%; no
    single seed below 70% (the residual is the measurement noise, ~5-9 um)."""
    red = mismatch_reductions(name)
    assert np.median(red[:, 0]) >= 0.8 and np.median(red[:, 1]) >= 0.8, red
    assert red.min() >= 0.7, red


# --- independent check against LinuxCNC's xyzac-trt equations ------------------------


def lcnc_ac_forward(j, xr, yr, zr, dy, dz):
    """LinuxCNC trtfuncs.c xyzacKinematicsForward (tool-offset 0), written out here."""
    x, y, z, a, c = j.T
    px = (np.cos(c) * (x - xr) + np.sin(c) * np.cos(a) * (y - dy - yr)
          + np.sin(c) * np.sin(a) * (z - dz - zr) + np.sin(c) * dy + xr)
    py = (-np.sin(c) * (x - xr) + np.cos(c) * np.cos(a) * (y - dy - yr)
          + np.cos(c) * np.sin(a) * (z - dz - zr) + np.cos(c) * dy + yr)
    pz = -np.sin(a) * (y - dy - yr) + np.cos(a) * (z - dz - zr) + dz + zr
    k = np.column_stack([np.sin(c) * np.sin(a), np.cos(c) * np.sin(a), np.cos(a)])
    return np.column_stack([px, py, pz]), k


def test_location_offsets_and_x_scale_equal_a_shifted_linuxcnc_machine():
    """X0C, Y0C, Y0A, Z0A and EXX(x) = s x on xyzac-trt are exactly LinuxCNC's xyzac-trt
    with x-rot-point + X0C, y-rot-point + Y0C, y-offset + Y0A - Y0C, z-offset + Z0A and
    a scaled X: LinuxCNC's equations with those parameters, fed the compensated joints
    (as emitted: rounded to 4 decimals, degrees for A and C), give back the CL poses."""
    m = load_machine("xyzac-trt")
    x0c, y0c, y0a, z0a, scale = 0.031, -0.022, 0.045, -0.038, 25e-6
    text = ("# offsets and a 25 ppm X scale\nX0C, Y0C, Y0A, Z0A\n"
            f"{x0c}, {y0c}, {y0a}, {z0a}\n#\nX, EXX\n"
            + "".join(f"{x}, {scale * x:.12e}\n" for x in (-1000, -500, 0, 500, 1000)))
    emap = parse_error_map(text, "lcnc.csv", m)
    path = cone_frustum(center=(30.0, -20.0, 10.0))
    jp = solve_joints(m, path, diag=Diagnostics(quiet=True))
    out, report = compensate_joints(m, emap, path, jp, diag=Diagnostics(quiet=True))
    xr, yr, zr, dy, dz = 12.0 + x0c, -7.0 + y0c, -95.0, 18.0 + y0a - y0c, -33.0 + z0a
    q = out.joints.copy()
    q[:, 0] *= 1.0 + scale  # the machine's X is 25 ppm long
    p, k = lcnc_ac_forward(q, xr, yr, zr, dy, dz)
    assert np.max(np.abs(p - path.positions)) < 1e-9
    assert np.max(np.linalg.norm(k - path.axes, axis=1)) < 1e-9
    # as emitted (4 decimals): within the output resolution times the lever arms
    r = out.joints.copy()
    r[:, :3] = np.round(r[:, :3], 4)
    r[:, 3:] = np.radians(np.round(np.degrees(r[:, 3:]), 4))
    r[:, 0] *= 1.0 + scale
    p, _ = lcnc_ac_forward(r, xr, yr, zr, dy, dz)
    arm = np.max(np.linalg.norm(path.positions - [xr, yr, zr], axis=1)) + 40.0
    bound = 0.5e-4 * math.sqrt(3) + math.radians(0.5e-4) * arm * 2
    assert np.max(np.linalg.norm(p - path.positions, axis=1)) < bound
    # and without compensation the shifted machine misses by tens of micrometres
    q0 = jp.joints.copy()
    q0[:, 0] *= 1.0 + scale
    p0, _ = lcnc_ac_forward(q0, xr, yr, zr, dy, dz)
    assert np.max(np.linalg.norm(p0 - path.positions, axis=1)) > 0.02
    assert report.before_max_um > 20.0


# --- the other optimizers (a handful of poses) ---------------------------------------


@pytest.fixture(scope="module")
def few_poses():
    m = load_machine("hermle-c42")
    path = cone_frustum(points=6)
    jp = solve_joints(m, path, diag=Diagnostics(quiet=True))
    return m, path, jp, synthetic_map(m, seed=3)


@pytest.mark.parametrize("optimizer", ["qhga", "ga", "pso"])
def test_population_optimizers_reduce_the_error(few_poses, optimizer):
    m, path, jp, emap = few_poses
    out, report = compensate_joints(m, emap, path, jp, optimizer=optimizer, seed=1,
                                    diag=Diagnostics(quiet=True))
    assert report.optimizer == optimizer
    assert report.after_rms_um < 0.05 * report.before_rms_um
    assert report.evaluations_per_pose > 1000
    if optimizer == "qhga":  # the Newton refinement makes it (nearly) exact
        assert report.after_max_um < 1e-2
    again, _ = compensate_joints(m, emap, path, jp, optimizer=optimizer, seed=1,
                                 diag=Diagnostics(quiet=True))
    assert np.array_equal(again.joints, out.joints)  # seeded: reproducible
    other, _ = compensate_joints(m, emap, path, jp, optimizer=optimizer, seed=2,
                                 diag=Diagnostics(quiet=True))
    assert not np.array_equal(other.joints, out.joints)


def test_unknown_optimizer_and_length_mismatch(few_poses):
    m, path, jp, emap = few_poses
    with pytest.raises(UserError, match="unknown optimizer"):
        compensate_joints(m, emap, path, jp, optimizer="simplex")
    short = make_toolpath(path.positions[:3], path.axes[:3])
    with pytest.raises(ValueError):
        compensate_joints(m, emap, short, jp)


def test_erroneous_machine_reuses_component_values():
    m = load_machine("grob-g550")
    emap = synthetic_map(m, seed=1)
    q = random_reachable_joints(m, 30, seed=9)
    model = ErroneousMachine(m, emap)
    comps = model.component_errors(q)
    assert np.array_equal(model.tool_pose(q, None, comps)[0], model.tool_pose(q)[0])


# --- the bundled samples (acceptance: exact model on every 5-axis machine) ------------

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


@pytest.mark.parametrize("sample", ["cone-frustum-5axis.cls", "impeller-5axis.cls"])
def test_exact_model_on_the_bundled_samples(sample):
    from postproc.kinematics import linearize
    from postproc.parse import read_toolpath

    for name in FIVE_AXIS:
        m = load_machine(name)
        diag = Diagnostics(quiet=True)
        path = read_toolpath(SAMPLES / sample, diag=diag)
        jp = solve_joints(m, path, diag=diag)
        path, jp = linearize(m, path, jp, diag=diag)
        emap = synthetic_map(m, seed=1, grade="raw")
        out, report = compensate_joints(m, emap, path, jp, diag=diag)
        tip, ang = residual_errors(m, emap, path, out.joints, jp.tool_length)
        held = out.meta["compensation_held"]
        assert tip.max() < 1e-3, (name, tip.max())
        assert ang[~held].max(initial=0.0) < 1e-3, (name, ang[~held].max())
        assert report.before_max_um > 10.0
        # held poses lie where a rotary axis is within 1 degree of the tool axis (its
        # column of d(axis)/d(joints), from the kinematics' own Jacobian, < sin 1 deg),
        # and only where releasing them needs a swing of RELEASE_FULL_DEG or more
        _, dk = tip_jacobian(m, jp.joints, jp.tool_length)
        weak = np.linalg.norm(dk[:, :, m.rotary_mask], axis=1).min(axis=1)
        cone = weak < math.sin(math.radians(1.0)) + 1e-12
        assert not np.any(held & ~cone), name
        blend = out.meta["compensation_blend"]
        assert blend["candidates"] == cone.sum(), name
        assert blend["held"] == 0 or blend["held_min_swing_deg"] >= RELEASE_FULL_DEG, name
        assert held.sum() < 0.05 * len(held)


def test_newton_is_exact_across_table_pieces_and_clamped_ends():
    """Corrections cross breakpoints of a fine table (every 5 um) and poses lie outside
    a short table (clamped): the cached cubic pieces are re-evaluated there, so the
    residual measured afresh is still exact."""
    m = load_machine("xyzac-trt")
    xs = np.arange(-30.0, 30.0 + 1e-9, 0.005)
    rows = "".join(f"{x:.3f}, {2e-3 * math.sin(x):.12e}, {5e-5 * math.cos(x):.12e}\n"
                   for x in xs)
    text = "X, EXX, EAX\n" + rows + "#\nY, EYY\n-5, 0.004\n5, -0.004\n#\nX0C, B0C\n0.02, 6e-5\n"
    emap = parse_error_map(text, "fine.csv", m)
    path = cone_frustum(points=90)
    jp = solve_joints(m, path, diag=Diagnostics(quiet=True))
    diag = Diagnostics(quiet=True)
    out, report = compensate_joints(m, emap, path, jp, diag=diag)
    pa, ka = actual_tool_pose(m, emap, out.joints, jp.tool_length)
    assert np.max(np.linalg.norm(pa - path.positions, axis=1)) < 1e-6
    assert np.max(np.linalg.norm(ka - path.axes / np.linalg.norm(path.axes, axis=1)[:, None],
                                 axis=1)) < 1e-9
    assert report.before_max_um > 5.0
    assert any("outside the measured range [-5, 5] mm of its table" in w for w in diag.warnings)
