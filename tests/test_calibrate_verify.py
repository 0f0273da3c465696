"""``postproc calibrate verify``: the probing programs of every dialect simulated block by
block by the control model of ``postproc verify`` (postproc/emit/simulate*.py) and judged
against the sphere (postproc/calibrate/verify.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from postproc.calibrate.acceptance import FIVE_AXIS, ONE_SETUP, SETUPS, sphere_site
from postproc.calibrate.design import default_probe, make_plan, make_plans
from postproc.calibrate.geometry import joints_for_tip, table_up
from postproc.calibrate.program import DIALECTS, format_program, plan_moves, probing_program
from postproc.calibrate.verify import (
    DEPTH_TOL,
    dialect_machine,
    reference,
    verify_probing,
)
from postproc.diagnostics import UserError
from postproc.emit.simulate import CONTROL, PROBE, simulate_program, tip_pose
from postproc.machine import load_machine

from helpers import calibration_truth, run_cli

SPHERE_D, STYLUS_D = 25.0, 3.0


@pytest.mark.parametrize("dialect", DIALECTS)
@pytest.mark.parametrize("name", FIVE_AXIS)
def test_every_dialect_passes_the_block_simulation(name, dialect):
    """The default design of every bundled 5-axis machine, in every setup the acceptance
    uses (acceptance.SETUPS: the head machines in two or three), written in every dialect:
    every probing move is seen (one per touch), touches the sphere along its normal, and
    no move comes near the sphere, under it or its stem, or into the table."""
    m = load_machine(name)
    setups = SETUPS.get(name, ONE_SETUP)
    probes = [default_probe(m, sphere_site(m) + rise * table_up(m), SPHERE_D, STYLUS_D,
                            probe_length=m.tool_length + extra) for rise, extra in setups]
    plans = make_plans(m, probes, dialect=dialect)
    for plan, probe in zip(plans, probes, strict=True):
        prog = probing_program(plan, dialect)
        assert prog.violations == []
        ref = reference(m, probe.sphere, SPHERE_D, STYLUS_D)
        safety = verify_probing(m, prog.text, ref, probe.probe_length, dialect)
        assert safety.findings == []
        assert safety.probes == plan.touch_count
        assert safety.samples > 1000


@pytest.mark.parametrize("dialect", DIALECTS)
def test_probing_moves_in_the_control_model(dialect):
    """The control model marks each probing block as a PROBE move ending at its programmed
    end (Heidenhain: start + DIST along IX IY IZ, then back by MB to the start), and the
    result-output lines (WRITE, DPRNT, FN 16) move nothing."""
    m = load_machine("xyzac-trt")
    probe = default_probe(m, sphere_site(m), SPHERE_D, STYLUS_D)
    plan = make_plan(m, probe, np.radians([[0.0, 0.0], [-45.0, 90.0]]))
    text, _ = format_program(plan, plan_moves(plan), dialect)
    sim = simulate_program(text, dialect_machine(m, dialect),
                           default_length=probe.probe_length)
    idx = np.flatnonzero(sim.kind == PROBE)
    assert idx.size == plan.touch_count
    ends = plan.joints.reshape(-1, 3, m.k)[:, 2]
    tips, _ = tip_pose(m, sim.q[idx], probe.probe_length)
    want, _ = tip_pose(m, ends, probe.probe_length)
    assert np.abs(tips - want).max() < 2e-3  # mm: the words' rounding (3-4 decimals)
    if dialect == "heidenhain":
        assert np.all(sim.kind[idx + 1] == CONTROL)
        assert np.abs(sim.q[idx + 1] - sim.q[idx - 1]).max() < 1e-9
    lines = text.splitlines()
    moving = {int(n) for n in sim.line[1:]}
    for i, raw in enumerate(lines, start=1):
        if raw.lstrip("N0123456789 ").startswith(("WRITE", "DPRNT", "FN ", "#")):
            assert i not in moving, raw


def _xyzac(dialect="linuxcnc"):
    m = load_machine("xyzac-trt")
    probe = default_probe(m, sphere_site(m), SPHERE_D, STYLUS_D)
    plan = make_plan(m, probe, np.radians([[0.0, 0.0], [-45.0, 90.0]]))
    text, _ = format_program(plan, plan_moves(plan), dialect)
    return m, probe, plan, text, reference(m, probe.sphere, SPHERE_D, STYLUS_D)


def _words(m, q, heidenhain=False):
    out = []
    for c, v, r in zip(m.letters, q, m.rotary_mask, strict=True):
        v = np.degrees(v) if r else v
        out.append(f"{c}{v:+.3f}" if heidenhain else f"{c}{v:.3f}")
    return " ".join(out)


def _first_line(text, pattern):
    return next(i for i, ln in enumerate(text.splitlines()) if re.search(pattern, ln))


@pytest.mark.parametrize("dialect", ["linuxcnc", "heidenhain"])
def test_a_transition_through_the_sphere_is_flagged(dialect):
    """After the first touch (the pole; the probe back at its start, rho + 5 mm above the
    centre) a rapid straight through the sphere centre to the opposite side: flagged on
    its line, the ball reaching the centre (rho inside the contact distance); the move
    after it, back from below, runs through the sphere again. The plan's own check
    refuses the program too."""
    from postproc.calibrate.program import unsafe_lines

    m, probe, plan, text, ref = _xyzac(dialect)
    q = plan.joints[0, 0, 1]  # the pole's start
    c = probe.sphere
    start, _ = tip_pose(m, q[None], probe.probe_length)
    across = joints_for_tip(m, q[None, [3, 4]], 2 * c - start, probe.probe_length)[0]
    lines = text.splitlines()
    at = _first_line(text, r"G38\.2|TCH PROBE 4\.3")
    back = next(i for i in range(at + 1, len(lines)) if re.search(r"\bG0\b|FMAX", lines[i]))
    if dialect == "heidenhain":
        bad = f"L {_words(m, across, True)} R0 FMAX"
    else:
        bad = f"G0 {_words(m, across)}"
    lines.insert(back + 1, bad)
    bad_text = "\n".join(lines) + "\n"
    safety = verify_probing(m, bad_text, ref, probe.probe_length, dialect)
    assert not safety.ok
    inside = [f for f in safety.findings if "inside the sphere's contact" in f.what]
    assert [f.line for f in inside][:2] == [back + 2, back + 3]
    assert inside[0].depth == pytest.approx(ref.rho, abs=0.3)  # sampled <= 0.5 mm apart
    assert any(line == back + 2 for line, _ in unsafe_lines(plan, bad_text, dialect))


def test_a_low_safe_position_is_flagged():
    """xyzac-trt with home_z = 0 (mid-travel): the rotary turns there swing the sphere
    into the probe. calibrate plan refuses it (test_calibrate); the block simulation
    flags the transitions there."""
    base = load_machine("xyzac-trt")
    m = base.model_copy(update={"motion": base.motion.model_copy(update={"home_z": 0.0})})
    probe = default_probe(m, sphere_site(m), SPHERE_D, STYLUS_D)
    plan = make_plan(m, probe, np.radians([[0.0, 0.0], [45.0, 90.0]]))
    text, _ = format_program(plan, plan_moves(plan), "linuxcnc")
    safety = verify_probing(m, text, reference(m, probe.sphere, SPHERE_D, STYLUS_D),
                            probe.probe_length, "linuxcnc")
    assert not safety.ok
    lines = text.splitlines()
    flagged = {lines[f.line - 1] for f in safety.findings}
    # the transitions at that height: the X Y rapid after the turn to A45 C90, its
    # descent, the turn home at the end; no touch
    assert {"N410 G0 X12.0000 Y3.2218", "N700 G0 A0.0000 C0.0000"} <= flagged, flagged
    assert all(re.search(r"\bG0\b|G43", ln) for ln in flagged), flagged


def _replace_probe(text, dialect, index, new):
    lines = text.splitlines()
    pat = r"G38\.2" if dialect == "linuxcnc" else r"\bG31\b"
    hits = [i for i, ln in enumerate(lines) if re.search(pat, ln)]
    lines[hits[index]] = new
    return "\n".join(lines) + "\n", hits[index] + 1


@pytest.mark.parametrize("dialect", ["linuxcnc", "fanuc"])
def test_probing_moves_off_the_normal_too_deep_or_missing_are_flagged(dialect):
    m, probe, plan, text, ref = _xyzac(dialect)
    word = "G38.2" if dialect == "linuxcnc" else "G31"
    start, end = plan.joints[0, 1, 1], plan.joints[0, 1, 2]
    # 1. its end 1.5 mm sideways: it still touches, but off the normal
    side = end.copy()
    side[0] += 1.5
    bad, line = _replace_probe(text, dialect, 1, f"{word} {_words(m, side)} F100")
    found = verify_probing(m, bad, ref, probe.probe_length, dialect).findings
    assert [f.line for f in found] == [line] and "off the sphere normal" in found[0].what
    # 2. along the normal, 5 mm deeper than planned (7 mm inside: overtravel 3 mm)
    deep = start + (end - start) * (7.0 + 5.0) / 7.0
    bad, line = _replace_probe(text, dialect, 1, f"{word} {_words(m, deep)} F100")
    found = verify_probing(m, bad, ref, probe.probe_length, dialect).findings
    assert [f.line for f in found] == [line] and "overtravel" in found[0].what
    assert found[0].depth == pytest.approx(7.0, abs=2e-3)
    # 3. the sphere 20 mm away from where the program expects it: nothing is touched
    far = reference(m, probe.sphere + np.array([0.0, 0.0, -20.0]), SPHERE_D, STYLUS_D)
    found = verify_probing(m, text, far, probe.probe_length, dialect).findings
    assert sum("never reaches" in f.what for f in found) == plan.touch_count


def test_a_move_under_the_stem_and_into_the_table_is_flagged():
    """A feed to a point beside the stem, below the sphere: the probe's axis passes
    through the sphere and the stem above it; deeper, the ball is in the table."""
    m, probe, plan, text, ref = _xyzac()
    rot = plan.joints[0, 0, 0][[3, 4]]
    for offset, what in ((np.array([0.0, 0.0, -30.0]), "passes under the s"),
                         (np.array([0.0, 0.0, -60.0]), "below the table")):
        q = joints_for_tip(m, rot[None], probe.sphere + offset, probe.probe_length)[0]
        lines = text.splitlines()
        at = _first_line(text, r"G38\.2") + 2
        lines.insert(at, f"G1 {_words(m, q)} F1000")
        found = verify_probing(m, "\n".join(lines) + "\n", ref, probe.probe_length,
                               "linuxcnc").findings
        assert any(what in f.what and f.line == at + 1 for f in found), found
        assert all(f.depth > DEPTH_TOL or "probing" in f.what for f in found)


def test_other_touch_probe_cycles_are_refused():
    m, probe, plan, text, ref = _xyzac("heidenhain")
    bad = text.replace("TCH PROBE 4.0 MEASURING IN 3-D", "TCH PROBE 0.0 REFERENCE PLANE", 1)
    with pytest.raises(UserError, match="touch probe cycle is not modelled"):
        verify_probing(m, bad, ref, probe.probe_length, "heidenhain")


def test_cli_verify(tmp_path):
    out = tmp_path / "probe.ngc"
    common = ["--machine", "xyzac-trt", "--sphere", "112,-7,-35", "--sphere-diameter", "25",
              "--stylus-diameter", "3"]
    r = run_cli("calibrate", "plan", *common, "-o", str(out))
    assert r.returncode == 0, r.stderr
    r = run_cli("calibrate", "verify", str(out), *common)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "unsafe moves: 0" in r.stdout and "result: OK" in r.stdout
    assert re.search(r"60 probing moves", r.stdout)
    # the same program judged against a sphere 30 mm higher: its transitions and probing
    # moves run through it
    r = run_cli("calibrate", "verify", str(out), *common[:2], "--sphere", "112,-7,-5",
                *common[4:])
    assert r.returncode == 1 and "result: FAIL" in r.stdout, r.stdout
    assert re.search(r"line \d+ \(\w[\w ]*\): ", r.stdout)
    r = run_cli("calibrate", "verify", str(out), *common, "--table", "10")
    assert r.returncode == 2 and "--table" in r.stderr


def test_cli_two_probe_lengths_plan_verify_simulate_fit(tmp_path):
    """dmu-65-monoblock (Sinumerik) in two setups, as a user runs it: plan writes one
    program per probe length (the second probe is tool 2 and writes its own result
    file), both pass calibrate verify, each is simulated with its own stylus, and fit on
    both result files identifies the spindle squareness that one probe length cannot
    separate."""
    from postproc.calibrate.acceptance import truth_map

    m = load_machine("dmu-65-monoblock")
    site, sphere, truth = calibration_truth(m, tmp_path, 5, False)
    common = ["--machine", "dmu-65-monoblock"]
    ball = ["--sphere-diameter", "25", "--stylus-diameter", "3"]
    r = run_cli("calibrate", "plan", *common, "--sphere", sphere, *ball, "--probe-length",
                "150", "--probe-length", "300", "-o", str(tmp_path / "probe.mpf"))
    assert r.returncode == 0, r.stderr
    assert "in 2 setups" in r.stderr and "not separable: A0S" not in r.stderr
    assert re.search(r"identifiable: .*\bA0S\b.*\bB0S\b", r.stderr), r.stderr
    for prog, length, tool, rfile in (("probe.mpf", "150", 1, "calib_result.txt"),
                                      ("probe-2.mpf", "300", 2, "calib_result-2.txt")):
        text = (tmp_path / prog).read_text()
        assert re.search(rf"^N\d+ T{tool} D0$", text, re.M) and f'"{rfile}"' in text
        stem = prog.split(".")[0].upper().replace("-", "_")
        r = run_cli("calibrate", "verify", str(tmp_path / prog), *common, "--sphere", sphere,
                    *ball, "--probe-length", length)
        assert r.returncode == 0 and "result: OK" in r.stdout, r.stdout
        r = run_cli("calibrate", "simulate", str(tmp_path / prog), *common, "--truth",
                    str(truth), "--sphere", sphere, *ball, "--probe-length", length,
                    "-o", str(tmp_path / f"{stem}.txt"))
        assert r.returncode == 0, r.stderr
    r = run_cli("calibrate", "fit", str(tmp_path / "PROBE.txt"), str(tmp_path / "PROBE_2.txt"),
                *common, "--probe-length", "150", "--probe-length", "300", "-o",
                str(tmp_path / "map.csv"))
    assert r.returncode == 0, r.stderr
    assert "sphere centre (setup 2)" in r.stderr and "not separable: A0S" not in r.stderr
    values = {ln.split()[0]: ln.split() for ln in r.stderr.splitlines()
              if re.match(r"\s+[A-Z]0[A-Z]\s", ln)}
    truth_map5 = truth_map(m, 5, False)
    for name in ("A0S", "B0S"):
        got, unc = float(values[name][1]), float(values[name][4])
        assert abs(got - truth_map5.constant(name) * 1e6) <= 4.0 * unc, (name, got, unc)
    r = run_cli("calibrate", "fit", str(tmp_path / "PROBE.txt"), str(tmp_path / "PROBE_2.txt"),
                *common, "--probe-length", "150", "--probe-length", "300",
                "--probe-length", "200")
    assert r.returncode == 2 and "one --probe-length per result file" in r.stderr
