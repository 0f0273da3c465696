"""calibrate: sphere fits, identification math, result files, programs, command line."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc.calibrate.acceptance import absorbed_truth, sphere_site, truth_map
from postproc.calibrate.design import default_probe, make_plan, make_plans
from postproc.calibrate.geometry import rotary_index
from postproc.calibrate.identify import Touches, fit_sphere, group_positions, identify
from postproc.calibrate.program import (
    PROGRAM_NUMBER,
    format_program,
    plan_moves,
    probing_program,
)
from postproc.calibrate.readprobe import read_probe_program
from postproc.calibrate.results import format_csv, format_results, parse_results
from postproc.calibrate.simulate import TrueSetup, contact_joints, run_program
from postproc.diagnostics import UserError
from postproc.machine import load_machine

from helpers import REPO, calibration_truth, run_cli
from rs274_support import RS274, run_rs274

POSITIONS = np.radians([[0.0, 0.0], [30.0, 90.0]])


@settings(max_examples=30, deadline=None)
@given(st.floats(-200, 200), st.floats(-200, 200), st.floats(-200, 200),
       st.floats(2.0, 40.0), st.integers(0, 10_000))
def test_fit_sphere_recovers_centre_and_radius(x, y, z, r, seed):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(7, 3))
    n[:, 2] = np.abs(n[:, 2]) + 0.2  # a hemisphere, as the probe sees it
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = np.array([x, y, z])
    got_c, got_r, res, cov = fit_sphere(c + r * n)
    assert np.allclose(got_c, c, atol=1e-9 * max(1.0, r))
    assert got_r == pytest.approx(r, abs=1e-9 * max(1.0, r))
    assert np.max(np.abs(res)) < 1e-9 * max(1.0, r)
    assert cov.shape == (4, 4)


def _plan(name, positions=None):
    m = load_machine(name)
    probe = default_probe(m, sphere_site(m), 25.0, 3.0)
    return m, make_plan(m, probe, positions)


def test_exact_data_identify_the_location_errors_exactly():
    """No probe noise and a location-only truth: the fit returns the true errors (their
    identifiable combinations) to 1e-4 um / urad and a true sphere centre."""
    m, plan = _plan("xyzac-trt")
    truth = truth_map(m, 4, components=False)
    setup = TrueSetup(truth, plan.probe.sphere + [0.02, 0.01, -0.03], plan.probe.rho + 0.003,
                      repeatability=0.0)
    J = plan.joints.reshape(-1, 3, m.k)
    q = contact_joints(m, setup, J[:, 1], J[:, 2], plan.probe.probe_length)
    touches = Touches(q, group_positions(q, rotary_index(m)), np.arange(1, len(q) + 1))
    ident = identify(m, touches)
    expect = absorbed_truth(ident, truth)
    scale = np.array([1e6 if n.angular else 1e3 for n in ident.names])
    assert np.max(np.abs(ident.values - expect) * scale) < 1e-4
    assert np.allclose(ident.centre, setup.sphere, atol=1e-5)
    assert ident.radii == pytest.approx([plan.probe.rho + 0.003], abs=1e-7)
    assert np.max(np.abs(ident.touch_residuals)) < 1e-6
    assert [n.name for n in ident.names] == [n.name for n in plan.identified]


def test_unobservable_errors_are_named_with_their_combination():
    m, plan = _plan("xyzac-trt")
    unobs = {err.name: dict(combo) for err, combo in plan.unobservable}
    assert set(unobs) == {"A0A", "C0C"}
    # a zero-angle error of the tilting axis turns the C line: it is seen as A0C
    assert unobs["A0A"]["A0C"] == pytest.approx(1.0, abs=1e-6)
    # a zero-angle error of the last table axis only moves the unknown sphere
    assert set(unobs["C0C"]) <= {"sphere X", "sphere Y", "sphere Z"}
    assert plan.condition < 50.0
    assert plan.touch_count <= 60


def test_head_machine_spindle_squareness_is_seen_as_head_offsets():
    m, plan = _plan("dmu-65-monoblock")
    unobs = {err.name: dict(combo) for err, combo in plan.unobservable}
    # one probe length: a spindle tilt is a tip offset of probe length x tilt
    assert unobs["A0S"]["Z0B"] == pytest.approx(-m.tool_length, rel=1e-6)
    assert unobs["B0S"]["X0B"] == pytest.approx(m.tool_length, rel=1e-6)


RESULTS = {
    "linuxcnc": "12.000000 -3.500000 7.250000 30.000000 0.000000 90.000000 0 0 0\n",
    "fanuc": "T   1 X   12.0000 Y   -3.5000 Z    7.2500 A   30.0000 C   90.0000\n",
    "sinumerik": "T1 X12 Y-3.5 Z7.25 A30.000 C90.000\n",
    "heidenhain": "T1 A+30.000 C+90.000 X  +12.0000 Y   -3.5000 Z   +7.2500\n",
    "csv": "# touches\nposition, touch, X, Y, Z, A, C\n1, 1, 12, -3.5, 7.25, 30, 90\n",
}


@pytest.mark.parametrize("fmt", sorted(RESULTS))
def test_result_files_of_every_control_read_the_same(fmt):
    m = load_machine("xyzac-trt")
    t = parse_results(RESULTS[fmt], "r.txt", m)
    assert np.allclose(t.joints, [[12.0, -3.5, 7.25, math.radians(30), math.radians(90)]])


def test_written_result_files_read_back():
    m = load_machine("xyzac-trt")
    rng = np.random.default_rng(1)
    q = np.column_stack([rng.uniform(-100, 100, (6, 3)), np.radians([[10, 20]] * 3 +
                                                                    [[-30, 45]] * 3)])
    words = [f"A{math.degrees(a):.3f} C{math.degrees(c):.3f}" for a, c in q[:, 3:]]
    hh = [f"A{math.degrees(a):+.3f} C{math.degrees(c):+.3f}" for a, c in q[:, 3:]]
    for dialect, w, tol in (("linuxcnc", words, 1e-6), ("fanuc", words, 1e-4),
                            ("sinumerik", words, 1e-6), ("heidenhain", hh, 1e-4)):
        t = parse_results(format_results(dialect, m, q, w), "r", m)
        assert np.allclose(t.joints, q, atol=tol), dialect
        assert list(t.position) == [0, 0, 0, 1, 1, 1]
    t = parse_results(format_csv(m, q, np.array([0, 0, 0, 1, 1, 1])), "r.csv", m)
    assert np.allclose(t.joints, q, atol=1e-6)


@pytest.mark.parametrize("text,msg", [
    ("1 2 3 4 5 6 7 8\n", "has 9 numbers"),
    ("T1 X1 Y2 Z3 A4\n", "no value of axis C"),
    ("X, Y, Z, A\n1, 2, 3, 4\n", "no column C"),
    ("X, Y, Z, A, C\n1, 2, x3, 4, 5\n", "'x3' is not a number"),
    ("", "no touches"),
])
def test_bad_result_files_name_the_line(text, msg):
    m = load_machine("xyzac-trt")
    with pytest.raises(UserError) as err:
        parse_results(text, "r.txt", m)
    assert msg in err.value.format()
    assert err.value.format().startswith("r.txt")


def test_too_few_touches_per_position_is_an_error():
    m = load_machine("xyzac-trt")
    text = "".join(f"{i} {i % 2} {i % 3} 0 0 0 0 0 0\n" for i in range(4))
    with pytest.raises(UserError, match="needs at least 5"):
        identify(m, parse_results(text, "r.txt", m))


@pytest.mark.parametrize("name", ["xyzac-trt", "hermle-c42", "dmu-65-monoblock",
                                  "paper-sim"])
def test_program_reads_back_to_the_planned_touches(name):
    """Each dialect's program, read back, probes from the planned start to the planned
    end of every touch (to the program's number resolution)."""
    m, plan = _plan(name, POSITIONS if name != "dmu-65-monoblock" else
                    np.radians([[0.0, 0.0], [45.0, 90.0]]))
    text, fmt = format_program(plan, plan_moves(plan), m.controller.dialect)
    prog = read_probe_program(text, m, m.controller.dialect)
    idx = np.flatnonzero(prog.probing)
    J = plan.joints.reshape(-1, 3, m.k)
    assert len(idx) == plan.touch_count
    assert np.allclose(prog.joints[idx], J[:, 2], atol=2e-3)
    assert np.allclose(prog.joints[idx - 1], J[:, 1], atol=2e-3)
    assert (fmt is not None) == (m.controller.dialect == "heidenhain")
    if fmt is not None:
        assert fmt.count("LF") == 3 * plan.touch_count


def test_simulated_run_is_safe_and_deterministic():
    m, plan = _plan("xyzac-trt", POSITIONS)
    text = probing_program(plan).text
    setup = TrueSetup(truth_map(m, 2, True), plan.probe.sphere, plan.probe.rho, seed=3)
    a = run_program(m, text, "linuxcnc", setup, 0.0)
    b = run_program(m, text, "linuxcnc", setup, 0.0)
    assert a.violations == []
    assert np.array_equal(a.touches, b.touches)


def test_safety_check_catches_a_move_through_the_sphere():
    m, plan = _plan("xyzac-trt", POSITIONS)
    lines = probing_program(plan).text.splitlines()
    # send the probe straight through the sphere between the first two touches
    c = plan.probe.sphere
    i = next(k for k, line in enumerate(lines) if "G38.2" in line) + 1
    from postproc.calibrate.geometry import joints_for_tip

    q = joints_for_tip(m, plan.rotary[:1], c[None] - [0, 0, 20.0], 0.0)[0]
    lines.insert(i + 1, f"G1 X{q[0]:.4f} Y{q[1]:.4f} Z{q[2]:.4f} F1000")
    setup = TrueSetup(truth_map(m, 2, False), c, plan.probe.rho)
    run = run_program(m, "\n".join(lines) + "\n", "linuxcnc", setup, 0.0)
    assert run.violations and "inside the sphere" in run.violations[0][1]


def test_cli_plan_simulate_fit_check(tmp_path):
    """The whole loop as a user runs it: plan, (simulate), fit, check with an
    independent design, on a location-only truth."""
    m = load_machine("xyzbc-trt")
    site, sphere, truth = calibration_truth(m, tmp_path, 5, False)
    common = ["--machine", "xyzbc-trt"]
    r = run_cli("calibrate", "plan", *common, "--sphere", sphere, "--sphere-diameter", "25",
                "--stylus-diameter", "3", "-o", str(tmp_path / "probe.ngc"))
    assert r.returncode == 0, r.stderr
    assert "condition number" in r.stderr and "not separable: C0C" in r.stderr
    true_sphere = ",".join(f"{v:g}" for v in site + [0.02, -0.01, 0.03])
    r = run_cli("calibrate", "simulate", str(tmp_path / "probe.ngc"), *common, "--truth",
                str(truth), "--sphere", true_sphere, "--sphere-diameter", "25",
                "--stylus-diameter", "3.004", "-o", str(tmp_path / "result.txt"))
    assert r.returncode == 0, r.stderr
    r = run_cli("calibrate", "fit", str(tmp_path / "result.txt"), *common, "-o",
                str(tmp_path / "map.csv"))
    assert r.returncode == 0, r.stderr
    assert "standard uncertainty" in r.stderr and "touch  60" in r.stderr
    r = run_cli("calibrate", "plan", *common, "--sphere", sphere, "--sphere-diameter", "25",
                "--stylus-diameter", "3", "--positions", "0,30;45,150;-45,270;20,200;-20,80",
                "-o", str(tmp_path / "check.ngc"))
    assert r.returncode == 0, r.stderr
    r = run_cli("calibrate", "simulate", str(tmp_path / "check.ngc"), *common, "--truth",
                str(truth), "--sphere", true_sphere, "--sphere-diameter", "25",
                "--stylus-diameter", "3.004", "--seed", "9", "-o", str(tmp_path / "c.txt"))
    assert r.returncode == 0, r.stderr
    r = run_cli("calibrate", "check", str(tmp_path / "c.txt"), *common, "--errors",
                str(tmp_path / "map.csv"))
    assert r.returncode == 0, r.stderr
    last = r.stdout.strip().splitlines()[-1]
    with_map, nominal = (float(last.split("RMS ")[1].split()[0]),
                         float(last.split("RMS ")[2].split()[0]))
    assert with_map < 3.0 < nominal


def test_cli_fit_refuses_a_map_the_model_cannot_explain(tmp_path):
    """A machine with component errors that no --base-map describes: the touches scatter
    several times the probe's repeatability about the location model, so the identified
    values are biased (compensating with them can make parts worse). The fit prints its
    report and writes no map, unless --accept-mismatch."""
    m = load_machine("xyzac-trt")
    site, sphere, truth = calibration_truth(m, tmp_path, 0, True)  # raw, with components
    common = ["--machine", "xyzac-trt"]
    r = run_cli("calibrate", "plan", *common, "--sphere", sphere, "--sphere-diameter", "25",
                "--stylus-diameter", "3", "-o", str(tmp_path / "probe.ngc"))
    assert r.returncode == 0, r.stderr
    r = run_cli("calibrate", "simulate", str(tmp_path / "probe.ngc"), *common, "--truth",
                str(truth), "--sphere", sphere, "--sphere-diameter", "25",
                "--stylus-diameter", "3", "-o", str(tmp_path / "result.txt"))
    assert r.returncode == 0, r.stderr
    out = tmp_path / "map.csv"
    r = run_cli("calibrate", "fit", str(tmp_path / "result.txt"), *common, "-o", str(out))
    assert r.returncode == 2, r.stderr
    assert "standard uncertainty" in r.stderr  # the report, for the user to judge
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{tmp_path / 'result.txt'}: error: the touches scatter ")
    assert "times the probe's repeatability (1 um)" in last
    assert last.endswith("no map written (--accept-mismatch writes it anyway)")
    assert "Traceback" not in r.stderr and not out.exists()
    r = run_cli("calibrate", "fit", str(tmp_path / "result.txt"), *common, "-o", str(out),
                "--accept-mismatch")
    assert r.returncode == 0, r.stderr
    assert out.exists() and "base-map" in r.stderr  # written, with the fit's warning


@pytest.mark.parametrize("args,msg", [
    (["--sphere", "1,2"], "three finite numbers"),
    (["--sphere", "112,-7,-35", "--positions", "0,0"], "at least two"),
    (["--sphere", "112,-7,-35", "--touches", "4"], "at least 5"),
    (["--sphere", "5000,0,0"], "no feasible rotary positions"),
])
def test_cli_plan_bad_input_exits_2(tmp_path, args, msg):
    out = tmp_path / "p.ngc"
    r = run_cli("calibrate", "plan", "--machine", "xyzac-trt", "--sphere-diameter", "25",
                "--stylus-diameter", "3", *args, "-o", str(out))
    assert r.returncode == 2
    assert msg in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_cli_fit_bad_file_exits_2(tmp_path):
    bad = tmp_path / "r.txt"
    bad.write_text("T1 X1 Y2\n")
    r = run_cli("calibrate", "fit", str(bad), "--machine", "xyzac-trt")
    assert r.returncode == 2
    assert f"{bad}:1:" in r.stderr and "no value of axis Z" in r.stderr


GOLDEN = {"xyzac-trt": "probe.ngc", "paper-sim": "probe.nc", "dmu-65-monoblock": "probe.mpf",
          "hermle-c42": "probe.h"}


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_probing_program_golden(name, request):
    """Whole probing programs (two positions) of every dialect, against reviewed files
    in tests/data/calibrate/golden/ (``pytest --update-golden`` rewrites them)."""
    m, plan = _plan(name, np.radians([[0.0, 0.0], [45.0, 90.0]]))
    prog = probing_program(plan, name="PROBE")
    assert prog.violations == []
    text, fmt = prog.text, prog.format_file
    folder = REPO / "tests" / "data" / "calibrate" / "golden" / name
    files = {GOLDEN[name]: text} | ({"PROBE.A": fmt} if fmt is not None else {})
    for fname, got in files.items():
        path = folder / fname
        if request.config.getoption("--update-golden"):
            folder.mkdir(parents=True, exist_ok=True)
            path.write_text(got)
        assert path.is_file(), f"{path} missing: run pytest --update-golden and review it"
        want = path.read_text()
        if got != want:
            import difflib

            diff = "".join(difflib.unified_diff(want.splitlines(True), got.splitlines(True),
                                                str(path), "generated"))
            pytest.fail(diff[:4000])


def test_plan_checks_its_own_program_before_writing():
    """The program's own check runs the text read back on the nominal machine: a rapid
    straight across the sphere from one touch start to the opposite one is found on its
    line."""
    from postproc.calibrate.program import unsafe_lines

    m, plan = _plan("xyzac-trt", POSITIONS)
    prog = probing_program(plan)
    assert unsafe_lines(plan, prog.text, "linuxcnc") == []
    lines = prog.text.splitlines()
    probes = [k for k, line in enumerate(lines) if "G38.2" in line]
    q = plan.joints[0, 3, 1]  # the start of touch 4, opposite touch 2
    lines.insert(probes[1] + 2, f"G0 X{q[0]:.4f} Y{q[1]:.4f} Z{q[2]:.4f}")
    found = unsafe_lines(plan, "\n".join(lines) + "\n", "linuxcnc")
    assert found and found[0][0] == probes[1] + 3 and "inside the sphere" in found[0][1]


def _variant(name, controller=None, **motion):
    """A bundled profile with ``[motion]`` (and ``[controller]``) fields replaced."""
    m = load_machine(name)
    update = {"motion": m.motion.model_copy(update=motion)}
    if controller:
        update["controller"] = m.controller.model_copy(update=controller)
    return m.model_copy(update=update)


def _body(line: str) -> str:
    """A block without its block number and comment."""
    line = re.sub(r"^\s*N?\d+\s+", "", line.strip())
    return re.sub(r"\([^)]*\)|;.*$", "", line).strip()


MACHINE_RETRACT = re.compile(r"\bG53\b|\bG28\b|\bSUPA\b|\bM140 MB MAX\b|\bM91\b")

VARIANTS = [("xyzac-trt", None, {}), ("paper-sim", None, {}), ("dmu-65-monoblock", None, {}),
            ("hermle-c42", None, {}), ("hermle-c42", None, {"machine_retract": "m91"}),
            ("xyzbc-trt", None, {"machine_retract": "g28"}),
            ("paper-sim", None, {"home_z": 500.0, "home_rotaries": False}),
            ("hermle-c42", {"dialect": "sinumerik"}, {}),
            ("hermle-c42", {"dialect": "fanuc"}, {"home_z": 400.0})]


@pytest.mark.parametrize("name,controller,motion", VARIANTS)
def test_probing_program_transitions_are_the_emitters(name, controller, motion):
    """The probing program as ``postproc run`` writes a program (issue 12): the profile's
    header, the safe start, the machine-coordinate retract of ``[motion] machine_retract``
    before the tool call, between positions and at the end; per position the rotary axes
    alone, then X Y, then Z with the length applied (G43 Z.. H1; Sinumerik D1 again after
    a SUPA .. D0) and cancelled only at the safe position; the rotary axes home at the end
    (``home_rotaries``). The program is safe and reads back to the planned touches."""
    from postproc.calibrate.program import probe_setup
    from postproc.emit.program import program_frame
    from postproc.emit.transitions import machine_retract_kind, start_lines

    m = _variant(name, controller, **motion)
    plan = make_plan(m, default_probe(m, sphere_site(m), 25.0, 3.0),
                     np.radians([[0.0, 0.0], [45.0, 90.0]]))
    prog = probing_program(plan)
    assert prog.violations == []
    setup = probe_setup(m)
    dialect = setup.dialect.name
    lines = [_body(ln) for ln in prog.text.splitlines()]
    header = [_body(ln) for ln in program_frame(setup, "CALIB", PROGRAM_NUMBER)[0]]
    if dialect == "sinumerik":
        header.insert(1, "DEF INT _CALERR")
    start = header + [_body(ln) for ln in start_lines(setup)]
    assert lines[:len(start)] == start
    kind = machine_retract_kind(setup, m)
    retracts = [i for i, b in enumerate(lines) if MACHINE_RETRACT.search(b)]
    assert {"g53": "G53", "g28": "G28", "supa": "SUPA", "m91": "M91", "m140": "M140"}[kind] \
        in lines[retracts[0]]
    assert len(retracts) == 3  # before the tool call, between the positions, at the end
    tool_call = next(i for i, b in enumerate(lines) if re.search(r"\bM6\b|TOOL CALL 1", b))
    assert retracts[0] < tool_call
    rot = "".join(c for c, r in zip(m.letters, m.rotary_mask, strict=True) if r)
    axis_lines = [i for i, b in enumerate(lines)
                  if re.search(rf"\b[XYZ{rot}](=\w+\()?[+-]?[\d.]", b)
                  and not b.startswith(("WRITE", "DPRNT"))]
    for r in retracts[:2]:
        after = [i for i in axis_lines if i > r][:3]
        words = [set(re.findall(rf"\b([XYZ{rot}])(?:=\w+\()?[+-]?[\d.]", lines[i]))
                 for i in after]
        assert words[0] <= set(rot) and words[1] == {"X", "Y"} and words[2] == {"Z"}
        z = lines[after[2]]
        if setup.tool_length_offset and dialect in ("fanuc", "linuxcnc"):
            assert z.startswith("G43 Z") and z.endswith(" H1")
        if setup.tool_length_offset and dialect == "sinumerik":
            assert z.endswith(" D1") == (r == retracts[1])
    for i, b in enumerate(lines):  # the length cancelled only at the safe position
        if "G49" in b and i > len(header) + 1:
            assert MACHINE_RETRACT.search(b) or MACHINE_RETRACT.search(lines[i - 1]) or \
                MACHINE_RETRACT.search(lines[i - 2]), b
    last = [i for i in axis_lines if i > retracts[-1]]
    if m.motion.home_rotaries:
        assert len(last) == 1 and set(re.findall(r"[+-]?\d+\.\d+", lines[last[0]])) <= {
            "0.000", "0.0000", "+0.000"}
    else:
        assert last == []
    read = read_probe_program(prog.text, m, dialect)
    idx = np.flatnonzero(read.probing)
    assert np.allclose(read.joints[idx], plan.joints.reshape(-1, 3, m.k)[:, 2], atol=2e-3)


def test_probing_program_safe_position_is_the_profiles():
    """The transitions go to the profile's machine-coordinate safe position: by default the
    top of the Z travel (xyzac-trt: G53 Z1000), else ``home_z``; where the rotary turns
    there would not clear the sphere (xyzac-trt's machine Z 0 is mid-travel, and so is
    the home G28 goes to) the plan is refused on the unsafe line."""
    P = np.radians([[0.0, 0.0], [45.0, 90.0]])
    for motion, retract, safe in (({}, "G53 G0 Z1000.0000", True),
                                  ({"home_z": 500.0}, "G53 G0 Z500.0000", True),
                                  ({"home_z": 0.0}, "G53 G0 Z0.0000", False),
                                  ({"machine_retract": "g28"}, "G91 G28 Z0", False)):
        m = _variant("xyzac-trt", **motion)
        plan = make_plan(m, default_probe(m, sphere_site(m), 25.0, 3.0), P)
        prog = probing_program(plan)
        assert prog.text.count(retract) == 3, motion
        assert (prog.violations == []) == safe, (motion, prog.violations[:1])
        if not safe:
            line = prog.text.splitlines()[prog.violations[0][0] - 1]
            assert "G0" in line, line  # a transition's rapid


def test_cli_plan_refuses_an_unsafe_safe_position(tmp_path):
    """xyzac-trt retracting with G28 (its home is mid-travel): given positions whose
    transitions do not clear the sphere are refused; the default design drops such
    positions and designs again (design.make_plans), so it writes a safe program."""
    toml = (REPO / "machines" / "xyzac-trt.toml").read_text().replace(
        "[motion]\n", '[motion]\nmachine_retract = "g28"\n')
    (tmp_path / "m.toml").write_text(toml)
    out = tmp_path / "p.ngc"
    common = ["calibrate", "plan", "--machine", str(tmp_path / "m.toml"), "--sphere",
              "112,-7,-35", "--sphere-diameter", "25", "--stylus-diameter", "3", "-o",
              str(out)]
    r = run_cli(*common, "--positions", "0,0;45,90")
    assert r.returncode == 2 and "not safe: line" in r.stderr and "home_z" in r.stderr
    assert not out.exists()
    r = run_cli(*common)
    assert r.returncode == 0, r.stderr
    assert "G91 G28 Z0" in out.read_text() and "= 60 touches" in r.stderr
    r = run_cli("calibrate", "verify", str(out), *common[2:10])
    assert r.returncode == 0 and "result: OK" in r.stdout, r.stdout


@pytest.mark.skipif(RS274 is None, reason="LinuxCNC rs274 not installed")
@pytest.mark.parametrize("name,motion", [("xyzac-trt", {}), ("xyzbc-trt", {}),
                                         ("xyzbc-trt", {"machine_retract": "g28"})])
def test_rs274_accepts_the_probing_program(tmp_path, name, motion):
    """LinuxCNC's interpreter runs the whole probing program of the default design: the
    planner's transitions, one STRAIGHT_PROBE per touch, the probe log opened."""
    m = _variant(name, **motion)
    # the default design as plan makes it: positions the dialect's transitions make
    # unsafe are dropped and the design is made again (design.make_plans)
    plan = make_plans(m, [default_probe(m, sphere_site(m), 25.0, 3.0)],
                      dialect=m.controller.dialect)[0]
    prog = probing_program(plan)
    assert prog.violations == []
    code, canon, err = run_rs274(prog.text, tmp_path)
    assert code == 0, err
    assert canon.count("STRAIGHT_PROBE") == plan.touch_count
    assert 'COMMENT("PROBEOPEN calib_result.txt")' in canon
    assert canon.count("USE_TOOL_LENGTH_OFFSET") >= 2 * plan.rotary.shape[0]


def test_cli_plan_positions_and_check_per_setup(tmp_path):
    """Two setups (two probe lengths on dmu-65-monoblock) with --positions per setup: a
    program each; check takes both result files, a sphere centre each. With the true map
    the predicted centres agree with the measured ones to the probe noise; the nominal
    machine is off by the location errors."""
    m = load_machine("dmu-65-monoblock")
    site, sphere, truth = calibration_truth(m, tmp_path, 2, False)
    common = ["--machine", "dmu-65-monoblock"]
    geometry = ["--sphere-diameter", "25", "--stylus-diameter", "3"]
    r = run_cli("calibrate", "plan", *common, "--sphere", sphere, *geometry,
                "--probe-length", "150", "--probe-length", "300",
                "--positions", "0,0;45,90;45,-90", "--positions", "0,0;30,180",
                "-o", str(tmp_path / "check.mpf"))
    assert r.returncode == 0, r.stderr
    for name, positions in (("check.mpf", 3), ("check-2.mpf", 2)):
        assert (tmp_path / name).read_text().count("MEAS=1") == 5 * positions
    files = []
    for s, (name, length) in enumerate((("check.mpf", "150"), ("check-2.mpf", "300"))):
        out = tmp_path / f"r{s}.txt"
        r = run_cli("calibrate", "simulate", str(tmp_path / name), *common, "--truth",
                    str(truth), "--sphere", sphere, *geometry, "--probe-length", length,
                    "--seed", str(s), "-o", str(out))
        assert r.returncode == 0, r.stderr
        files.append(str(out))
    r = run_cli("calibrate", "check", *files, *common, "--errors", str(truth),
                "--probe-length", "150", "--probe-length", "300")
    assert r.returncode == 0, r.stderr
    assert "setup 1 (r0.txt): 3 positions" in r.stdout
    assert "setup 2 (r1.txt): 2 positions" in r.stdout
    assert re.search(r"^\s+2\.2\s+B30\.000 C180\.000", r.stdout, re.M)  # setup 2, 2nd
    last = r.stdout.strip().splitlines()[-1]
    with_map, nominal = (float(last.split("RMS ")[1].split()[0]),
                         float(last.split("RMS ")[2].split()[0]))
    assert with_map < 2.0 and nominal > 10.0, last
    r = run_cli("calibrate", "plan", *common, "--sphere", sphere, *geometry,
                "--probe-length", "150", "--probe-length", "300",
                "--positions", "0,0;45,90", "-o", str(tmp_path / "x.mpf"))
    assert r.returncode == 2 and "1 --positions for 2 setups" in r.stderr
    assert "Traceback" not in r.stderr


def test_design_exchange_lowers_the_worst_uncertainty():
    """The exchange after the greedy choice (design._exchange) keeps the fixed (home)
    positions and the count, and never raises the objective; on random information
    blocks it lowers it."""
    from postproc.calibrate.design import _exchange

    rng = np.random.default_rng(3)
    rows = rng.normal(size=(40, 5, 6))
    info_each = np.einsum("pia,pib->pab", rows, rows)

    def worst(m):
        return float(np.max(np.sqrt(np.diag(np.linalg.inv(m)))))

    chosen = [0, 1, 2, 3]
    before = worst(info_each[chosen].sum(axis=0))
    out = _exchange(info_each, chosen, {0}, worst)
    after = worst(info_each[out].sum(axis=0))
    assert out[0] == 0 and len(set(out)) == len(chosen)
    assert after < before
    again = _exchange(info_each, out, {0}, worst)
    assert worst(info_each[again].sum(axis=0)) == pytest.approx(after)


def test_fit_two_setups_with_their_own_contact_radius():
    """Two setups (two probe lengths on dmu-65-monoblock, the second stylus 20 um
    larger), exact touches: each setup's contact radius and sphere centre come back, and
    the errors to 1e-3 um / urad."""
    m = load_machine("dmu-65-monoblock")
    truth = truth_map(m, 3, components=False)
    sets, lengths, rhos = [], [], []
    for extra, stylus in ((0.0, 3.0), (150.0, 3.04)):
        probe = default_probe(m, sphere_site(m), 25.0, stylus,
                              probe_length=m.tool_length + extra)
        plan = make_plan(m, probe, np.radians([[-30.0, -120.0], [-30.0, 180.0], [0.0, 0.0],
                                               [45.0, -150.0], [45.0, -90.0],
                                               [120.0, -120.0], [120.0, -30.0]]))
        setup = TrueSetup(truth, probe.sphere + [0.01, 0.02, -0.01], probe.rho,
                          repeatability=0.0)
        J = plan.joints.reshape(-1, 3, m.k)
        q = contact_joints(m, setup, J[:, 1], J[:, 2], probe.probe_length)
        sets.append(Touches(q, group_positions(q, rotary_index(m)), np.arange(len(q))))
        lengths.append(probe.probe_length)
        rhos.append(probe.rho)
    ident = identify(m, sets, probe_length=lengths)
    assert ident.radii == pytest.approx(rhos, abs=1e-7)
    assert np.allclose(ident.centres, sphere_site(m) + [0.01, 0.02, -0.01], atol=1e-5)
    expect = absorbed_truth(ident, truth)
    scale = np.array([1e6 if n.angular else 1e3 for n in ident.names])
    assert np.max(np.abs(ident.values - expect) * scale) < 1e-3
    assert {"A0S", "B0S"} <= {n.name for n in ident.names}


def test_design_exchange_keeps_two_positions_per_setup():
    """A setup with two positions loses none to another setup's candidates, however much
    better they are; a rank-deficient choice is left as it is."""
    from postproc.calibrate.design import _exchange

    rng = np.random.default_rng(5)
    rows = rng.normal(size=(30, 5, 4))
    rows[20:] *= 10.0  # setup 1's candidates are far better
    info_each = np.einsum("pia,pib->pab", rows, rows)
    group = np.array([0] * 20 + [1] * 10)

    def worst(m):
        return float(np.max(np.sqrt(np.diag(np.linalg.inv(m)))))

    out = _exchange(info_each, [0, 1, 20, 21], {0, 20}, worst, group)
    assert sorted(group[out]) == [0, 0, 1, 1]
    flat = np.zeros((3, 4, 4))
    flat[:, 0, 0] = 1.0
    assert _exchange(flat, [0, 1], set(), worst) == [0, 1]
