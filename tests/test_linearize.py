"""Linearisation: joint interpolation of the refined path stays on the CL segments."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from postproc.diagnostics import Diagnostics, UserError
from postproc.kinematics import linearize, solve_joints, tool_pose
from postproc.kinematics.linearize import great_circle_angle, segment_distance, slerp
from postproc.machine import list_machines, load_machine
from postproc.parse import parse_text

COARSE_5AXIS = """UNITS/MM
FEDRAT/1000,MMPM
GOTO/0,0,0,0,0,1
GOTO/40,10,5,{a},{b},{c}
GOTO/60,-20,5,{d},{e},{f}
RAPID
GOTO/60,-20,60
FINI
"""


def coarse_path():
    k1 = np.array([np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))])
    k2 = np.array([0.2, -0.4, 0.8])
    k2 /= np.linalg.norm(k2)
    values = [f"{v:.15f}" for v in (*k1, *k2)]
    text = COARSE_5AXIS.format(**dict(zip("abcdef", values, strict=True)))
    return parse_text(text, "coarse.cls", diag=Diagnostics(quiet=True))


def dense_deviation(machine, toolpath, joints, samples=33):
    """Worst tip (mm) and axis (rad) deviation over many interior fractions of every
    feed move, measured independently of the algorithm's own sample points."""
    s = np.linspace(0.0, 1.0, samples)[1:-1]
    q = joints.joints
    step = np.diff(q, axis=0)
    modulo = np.array([a.rotary and a.modulo for a in machine.axes])
    step[:, modulo] = (step[:, modulo] + np.pi) % (2 * np.pi) - np.pi
    feed = np.flatnonzero(np.isfinite(toolpath.feeds[1:])) + 1
    qs = q[feed - 1][:, None, :] + s[None, :, None] * step[feed - 1][:, None, :]
    pos, ax = tool_pose(machine, qs.reshape(-1, q.shape[1]), joints.tool_length)
    pos = pos.reshape(len(feed), s.size, 3)
    ax = ax.reshape(len(feed), s.size, 3)
    p, k = toolpath.positions, toolpath.axes
    tip = segment_distance(pos, p[feed - 1], p[feed]).max()
    ang = great_circle_angle(ax, k[feed - 1], k[feed]).max()
    return tip, ang


@pytest.mark.parametrize("name", ["hermle-c42", "dmu-65-monoblock", "xyzac-trt", "grob-g550"])
def test_linearize_brings_joint_interpolation_within_tolerance(name):
    machine = load_machine(name)
    path = coarse_path()
    diag = Diagnostics(quiet=True)
    joints = solve_joints(machine, path, diag=diag)
    before_tip, _ = dense_deviation(machine, path, joints)
    assert before_tip > 10 * machine.motion.linearize_tol_mm  # the coarse path needs it
    refined, rjoints = linearize(machine, path, joints, diag=diag)
    assert len(refined) > len(path)
    assert any("linearisation added" in m for m in diag.messages)
    tip, ang = dense_deviation(machine, refined, rjoints)
    assert tip <= 1.2 * machine.motion.linearize_tol_mm
    assert np.degrees(ang) <= 1.2 * machine.motion.linearize_tol_deg
    # The original poses are kept exactly, in order, and the joints reproduce every pose.
    for p in path.positions:
        assert np.min(np.linalg.norm(refined.positions - p, axis=1)) == 0.0
    pos, ax = tool_pose(machine, rjoints.joints, rjoints.tool_length)
    np.testing.assert_allclose(pos, refined.positions, atol=1e-9)
    np.testing.assert_allclose(ax, refined.axes, atol=1e-12)
    # Inserted poses lie on the CL segments; feeds and lines follow the move they split.
    assert np.all(np.isfinite(refined.feeds[1:-1]))
    assert set(refined.lines.tolist()) == set(path.lines.tolist())


def test_linearize_leaves_3axis_and_rapids_alone():
    machine = load_machine("hermle-c42")
    path = coarse_path()
    diag = Diagnostics(quiet=True)
    joints = solve_joints(machine, path, diag=diag)
    refined, _ = linearize(machine, path, joints, diag=diag)
    # the final RAPID keeps the axis: one move, not split
    assert refined.kinds[-1] == path.kinds[-1]
    assert np.array_equal(refined.positions[-2:], path.positions[-2:])
    generic = load_machine("generic-3axis")
    flat = parse_text("GOTO/0,0,0\nGOTO/10,0,0\nGOTO/10,10,-1\n", "flat.cls", diag=diag)
    j3 = solve_joints(generic, flat, diag=diag)
    same, _ = linearize(generic, flat, j3, diag=diag)
    assert same is flat


def test_slerp_and_distances():
    k0 = np.array([[0.0, 0.0, 1.0]])
    k1 = np.array([[1.0, 0.0, 0.0]])
    mid = slerp(k0, k1, np.array([0.5]))
    np.testing.assert_allclose(mid, [[np.sqrt(0.5), 0.0, np.sqrt(0.5)]], atol=1e-15)
    pts = np.array([[[0.5, 1.0, 0.0], [2.0, 0.0, 0.0]]])
    d = segment_distance(pts, np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(d, [[1.0, 1.0]])
    off = np.array([[[0.0, np.sin(0.1), np.cos(0.1)]]])
    np.testing.assert_allclose(great_circle_angle(off, k0, k1), [[0.1]], atol=1e-12)


@pytest.mark.parametrize("name", ["hermle-c42", "dmu-65-monoblock"])
def test_linearize_reuses_the_first_solve_exactly(name):
    """Linearisation starts from the rotary solutions ``solve_joints`` kept (their
    singular poses' second angle is the one that solve set): the refined path is bit for
    bit the one it gets by solving every pose again. The path starts on the singular
    direction (0, 0, 1), so kept singular rows are exercised."""
    machine = load_machine(name)
    path = coarse_path()
    diag = Diagnostics(quiet=True)
    joints = solve_joints(machine, path, diag=diag)
    assert joints.singular.any() and "solved_rows" in joints.meta
    kept = linearize(machine, path, joints, diag=diag)
    joints.meta.pop("solved_rows")
    again = linearize(machine, path, joints, diag=diag)
    assert len(kept[0]) == len(again[0]) > len(path)
    assert np.array_equal(kept[0].positions, again[0].positions)
    assert np.array_equal(kept[1].joints, again[1].joints)
    assert np.array_equal(kept[1].reconfigure, again[1].reconfigure)


def _random_walk_cl(seed: int, rough: bool) -> str:
    """A 5-axis CL text of 60 feed moves: tool axes that swing by up to ~25 deg per move
    (linearisation must split) and a rapid in between; ``rough`` paths also pass close to
    the vertical (singular on table machines) at times and turn faster."""
    rng = np.random.default_rng(seed)
    lines = ["UNITS/MM", "FEDRAT/1500,MMPM"]
    tilt, turn = 0.3, 0.0
    for i in range(60):
        tilt = float(np.clip(tilt + rng.normal(0, 0.25 if rough else 0.05),
                             0.0 if rough else 0.15, 0.7))
        if rough and rng.random() < 0.1:
            tilt = float(rng.uniform(0.0, 0.02))  # near the singular direction
        turn += float(rng.normal(0, 0.5 if rough else 0.15))
        k = (np.sin(tilt) * np.cos(turn), np.sin(tilt) * np.sin(turn), np.cos(tilt))
        p = rng.uniform(-60, 60, 2)
        if i == 30:
            lines.append("RAPID")
        lines.append(f"GOTO/{p[0]:.4f},{p[1]:.4f},{rng.uniform(-20, 20):.4f},"
                     f"{k[0]:.9f},{k[1]:.9f},{k[2]:.9f}")
    return "\n".join([*lines, "FINI", ""])


@pytest.mark.parametrize("name", list_machines())
def test_linearisation_rounds_solving_only_inserted_poses_equal_whole_solves(name, monkeypatch):
    """Rounds that solve only the poses they put in, or only the stretches around them
    (``kinematics/resolve.py``), give the whole path's solve bit for bit, on random
    swinging paths on every bundled machine; both ways are taken on some rounds, and the
    whole solve where neither can be exact."""
    lin = importlib.import_module("postproc.kinematics.linearize")
    machine = load_machine(name)
    taken = {"inserted": 0, "stretches": 0}

    def counted(fn, key):
        def call(*args):
            got = fn(*args)
            taken[key] += got is not None
            return got
        return call

    monkeypatch.setattr(lin, "inserted_joints", counted(lin.inserted_joints, "inserted"))
    monkeypatch.setattr(lin, "stretch_joints", counted(lin.stretch_joints, "stretches"))
    compared = 0
    for seed in range(24):
        diag = Diagnostics(quiet=True)
        path = parse_text(_random_walk_cl(seed, rough=seed % 2 == 1), "walk.cls", diag=diag)
        try:
            joints = solve_joints(machine, path, diag=diag)
        except UserError:
            continue  # out of this machine's reach
        monkeypatch.setattr(lin, "SOLVE_INSERTED_ONLY", True)
        fast = linearize(machine, path, joints, diag=diag)
        monkeypatch.setattr(lin, "SOLVE_INSERTED_ONLY", False)
        joints.meta.pop("solved_rows", None)
        whole = linearize(machine, path, joints, diag=diag)
        assert len(fast[0]) == len(whole[0])
        assert np.array_equal(fast[0].positions, whole[0].positions)
        assert np.array_equal(fast[1].joints, whole[1].joints)
        assert np.array_equal(fast[1].singular, whole[1].singular)
        assert np.array_equal(fast[1].reconfigure, whole[1].reconfigure)
        compared += 1
    if machine.controller.output_mode != "tcp" and any(a.rotary for a in machine.axes):
        assert compared and taken["inserted"]
        # table machines pass the singular direction (tool axis along the table's
        # first axis): their rough paths' rounds go through the stretches
        if name in ("hermle-c42", "paper-sim", "xyzac-trt", "xyzbc-trt", "dmu-65-monoblock"):
            assert taken["stretches"]


def test_spliced_puts_rows_in_as_a_gather_would():
    """The block splice of refined arrays equals the gather it replaces, on any axis."""
    from postproc.kinematics.linearize import spliced

    rng = np.random.default_rng(3)
    old = rng.normal(size=(2, 40, 3))
    before = np.array([0, 5, 6, 39])
    counts = np.array([2, 1, 3, 1])
    rows = rng.normal(size=(2, int(counts.sum()), 3))
    got = spliced(old, before, counts, rows, axis=1)
    pieces = np.ones(40, dtype=np.int64)
    pieces[before] += counts
    new_index = np.cumsum(pieces) - 1
    expected = np.empty((2, 40 + int(counts.sum()), 3))
    expected[:, new_index] = old
    inserted = np.ones(expected.shape[1], dtype=bool)
    inserted[new_index] = False
    expected[:, inserted] = rows
    assert np.array_equal(got, expected)
    assert np.array_equal(spliced(old[0], before, counts, rows[0]), expected[0])
