"""Issue 8, finding 10: no jump at the edge of the compensation hold cone.

On the impeller (hermle-c42, raw synthetic maps) the solver held C on every pose within
1 degree of the vertical, so the C correction jumped from 0 to 0.434 deg between a held
and a free pose (seed 3: one feed step turned C by 0.70 deg against a nominal 0.27 deg),
and the held cutting poses kept 50-272 urad of orientation error although releasing them
needed only 1-2 deg of C. Measured here, independently of the implementation's own
checks, by a dense sampling (31 fractions) of the joint interpolation of every feed
move on the erroneous machine:

- departure of a move: the largest distance of its tool tip from the CL segment and the
  largest angle of its tool axis from the CL great circle;
- every move between two poses at least 0.3 deg off the vertical (where releasing needs
  at most a few degrees of C) departs by no more than the linearisation tolerance;
- every other feed move departs by no more than that tolerance, or than the error its
  held end keeps plus the nominal move's own departure;
- the orientation error left on the poses that stay held, and the swing their release
  would need (at least RELEASE_FULL_DEG: held only where it is really large).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from postproc.compensate import actual_tool_pose, compensate_joints, load_error_map
from postproc.compensate.compensate import residual_errors
from postproc.compensate.hold import RELEASE_FULL_DEG
from postproc.diagnostics import Diagnostics
from postproc.kinematics import linearize, solve_joints, tool_pose
from postproc.kinematics.linearize import great_circle_angle, joint_steps, segment_distance
from postproc.machine import load_machine
from postproc.parse import read_toolpath
from postproc.parse.records import MoveKind

from helpers import SAMPLES, run_cli

DENSE = np.linspace(0.0, 1.0, 33)[1:-1]
CL = SAMPLES / "impeller-5axis.cls"


def departure(machine, pose, toolpath, q):
    """(N-1,) tip (mm) and axis (rad) departure of every move, 31 interior fractions."""
    steps = joint_steps(machine, q)
    qs = q[:-1, None, :] + DENSE[None, :, None] * steps[:, None, :]
    p, a = pose(qs.reshape(-1, q.shape[1]))
    p = p.reshape(-1, DENSE.size, 3)
    a = a.reshape(-1, DENSE.size, 3)
    k = toolpath.axes / np.linalg.norm(toolpath.axes, axis=1, keepdims=True)
    tip = segment_distance(p, toolpath.positions[:-1], toolpath.positions[1:]).max(axis=1)
    ang = great_circle_angle(a, k[:-1], k[1:]).max(axis=1)
    return tip, ang


def nominal(tmp_path: Path, seed: int):
    """hermle-c42, a raw synthetic map of ``seed``, and the impeller solved and
    linearised on the nominal machine."""
    emap_file = tmp_path / f"raw{seed}.csv"
    res = run_cli("errors", "synth", "--machine", "hermle-c42", "--seed", str(seed),
                  "--grade", "raw", "-o", str(emap_file))
    assert res.returncode == 0, res.stderr
    machine = load_machine("hermle-c42")
    diag = Diagnostics(quiet=True)
    toolpath = read_toolpath(CL, diag=diag)
    joints = solve_joints(machine, toolpath, diag=diag)
    toolpath, joints = linearize(machine, toolpath, joints, diag=diag)
    return machine, load_error_map(emap_file, machine), toolpath, joints


def compensated(tmp_path: Path, seed: int):
    machine, emap, toolpath, joints = nominal(tmp_path, seed)
    out, report = compensate_joints(machine, emap, toolpath, joints,
                                    diag=Diagnostics(quiet=True))
    return machine, emap, toolpath, joints, out, report


@pytest.mark.parametrize("seed", [3, 6])
def test_no_feed_move_departs_more_than_the_linearisation_tolerance(tmp_path, seed):
    machine, emap, toolpath, joints, out, _ = compensated(tmp_path, seed)
    length = joints.tool_length
    tol_mm = machine.motion.linearize_tol_mm
    tol_rad = math.radians(machine.motion.linearize_tol_deg)
    tip, ang = departure(machine, lambda q: actual_tool_pose(machine, emap, q, length),
                         toolpath, out.joints)
    nom_tip, nom_ang = departure(machine, lambda q: tool_pose(machine, q, length),
                                 toolpath, joints.joints)
    kinds = toolpath.kinds[1:]
    feed = (kinds == MoveKind.FEED) | (kinds == MoveKind.ARC)
    k = toolpath.axes / np.linalg.norm(toolpath.axes, axis=1, keepdims=True)
    off_vertical = np.degrees(np.arccos(np.clip(k[:, 2], -1, 1))) >= 0.3
    cutting = feed & off_vertical[:-1] & off_vertical[1:]
    assert cutting.sum() > 150
    # The seed-6 map left 268 urad on the cutting move from the 0.39 to the 0.78 deg pose.
    assert tip[cutting].max() <= 1.05 * tol_mm, tip[cutting].max()
    assert ang[cutting].max() <= 1.05 * tol_rad, ang[cutting].max() * 1e6
    end_tip, end_ang = residual_errors(machine, emap, toolpath, out.joints, length)
    own_tip = np.maximum(end_tip[:-1], end_tip[1:]) * 1e-3 + nom_tip
    own_ang = np.maximum(end_ang[:-1], end_ang[1:]) * 1e-6 + nom_ang
    assert np.all(tip[feed] <= 1.05 * np.maximum(tol_mm, own_tip[feed]))
    assert np.all(ang[feed] <= 1.05 * np.maximum(tol_rad, own_ang[feed]))


def test_cutting_poses_near_the_vertical_are_released(tmp_path):
    """Seed 3: the poses at 0.39 and 0.78 deg of tilt kept 114 urad; releasing them needs
    0.65-1.3 deg of C. Only the vertical poses (approach, plunge, retract) stay held."""
    machine, emap, toolpath, joints, out, report = compensated(tmp_path, 3)
    _, ori = residual_errors(machine, emap, toolpath, out.joints, joints.tool_length)
    k = toolpath.axes / np.linalg.norm(toolpath.axes, axis=1, keepdims=True)
    tilt = np.degrees(np.arccos(np.clip(k[:, 2], -1, 1)))
    assert ori[tilt >= 0.3].max() < 1e-3  # urad: exact
    held = out.meta["compensation_held"]
    assert held.sum() == report.held == 5
    assert np.all(tilt[held] < 1e-6)
    blend = out.meta["compensation_blend"]
    assert blend["held_min_swing_deg"] >= RELEASE_FULL_DEG
    assert blend["released"] == 4
    assert ori[held].max() < 160.0  # the machine's tilt at the vertical, reported


def test_verify_errors_passes_on_the_released_program(tmp_path):
    emap = tmp_path / "raw3.csv"
    assert run_cli("errors", "synth", "--machine", "hermle-c42", "--seed", "3", "--grade",
                   "raw", "-o", str(emap)).returncode == 0
    program = tmp_path / "imp.h"
    res = run_cli("run", str(CL), "-m", "hermle-c42", "--errors", str(emap), "-o",
                  str(program))
    assert res.returncode == 0, res.stderr
    assert "singular cone: of 9 poses near the singular direction 4 released" in res.stderr
    res = run_cli("verify", str(program), "-m", "hermle-c42", "--cl", str(CL), "--errors",
                  str(emap))
    assert res.returncode == 0, res.stdout + res.stderr


def test_a_pose_share_does_not_depend_on_a_far_move(tmp_path, monkeypatch):
    """A small share (below MIN_SHARE from the start) stays what it is whether or not a
    move elsewhere on the path departs: windowed runs compensate part of the path at a
    time and must get the whole run's joints. (The halving rounds zeroed every small
    share once any move of the path departed.)"""
    import postproc.compensate.compensate as comp
    import postproc.compensate.hold as hold

    machine, emap, toolpath, joints = nominal(tmp_path, 3)
    diag = Diagnostics(quiet=True)
    real_share, real_departing, real_blend = hold.smooth_share, hold._departing, \
        comp.blend_holds
    first: list[int] = []  # the first pose the solver held
    forced: list[int] = []  # how many moves were made to depart (in the first round)

    def small_first_share(swing):
        share = real_share(swing)
        share[0] = hold.MIN_SHARE / 2
        return share

    def far_departs(machine, model, toolpath, q, after, moves, *rest):
        bad = real_departing(machine, model, toolpath, q, after, moves, *rest)
        if force and not forced:  # every move well past the first held pose departs
            far = moves > first[0] + 20
            bad |= far
            forced.append(int(far.sum()))
        return bad

    def blend(machine, model, toolpath, q0, q_held, after_held, held, *rest):
        first[:] = [int(np.flatnonzero(held)[0])]
        return real_blend(machine, model, toolpath, q0, q_held, after_held, held, *rest)

    monkeypatch.setattr(hold, "smooth_share", small_first_share)
    monkeypatch.setattr(hold, "_departing", far_departs)
    monkeypatch.setattr(comp, "blend_holds", blend)
    force = False
    alone = compensate_joints(machine, emap, toolpath, joints, diag=diag)[0]
    force = True
    with_far = compensate_joints(machine, emap, toolpath, joints, diag=diag)[0]
    assert forced and forced[0] > 0  # moves far from the pose departed
    assert np.array_equal(with_far.joints[first[0]], alone.joints[first[0]])
