"""Error names per machine, the map file format, validation and interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc.compensate import (
    format_error_map,
    load_error_map,
    machine_error_names,
    parse_error_map,
    required_count,
    synthetic_map,
)
from postproc.compensate.synth import MAGNITUDES, measured_map
from postproc.diagnostics import Diagnostics, UserError
from postproc.machine import load_machine

FIVE_AXIS = ["hermle-c42", "dmu-65-monoblock", "grob-g550", "xyzac-trt", "xyzbc-trt",
             "paper-sim"]


@pytest.fixture(scope="module")
def trt():
    return load_machine("xyzac-trt")


# --- names -------------------------------------------------------------------------


@pytest.mark.parametrize("name, count", [
    ("hermle-c42", 41), ("xyzac-trt", 41), ("xyzbc-trt", 41), ("paper-sim", 41),
    ("dmu-65-monoblock", 43), ("grob-g550", 43), ("generic-3axis", 21)])
def test_error_counts(name, count):
    m = load_machine(name)
    assert required_count(m) == count
    names = [n.name for n in machine_error_names(m)]
    assert len(names) == len(set(names))
    rotary = sum(a.rotary for a in m.axes)
    assert len(names) == count + rotary  # + the optional zero-angle errors


def test_xyzac_names_are_the_papers_41(trt):
    names = {n.name for n in machine_error_names(trt) if not n.optional}
    component = {f"E{d}{a}" for a in "XYZAC" for d in "XYZABC"}
    location = {"C0Y", "A0Z", "B0Z", "Y0A", "Z0A", "B0A", "C0A", "X0C", "Y0C", "A0C", "B0C"}
    assert names == component | location
    assert {n.name for n in machine_error_names(trt) if n.optional} == {"A0A", "C0C"}


def test_bc_table_and_45_degree_head_names():
    bc = {n.name for n in machine_error_names(load_machine("xyzbc-trt")) if n.kind != "component"}
    assert {"X0B", "Z0B", "A0B", "C0B", "X0C", "Y0C", "A0C", "B0C"} <= bc
    head = load_machine("dmu-65-monoblock")
    names = {n.name: n for n in machine_error_names(head)}
    assert {"A0S", "B0S"} <= set(names)  # spindle squareness (tool-side rotary axis)
    # the oblique B's own basis vector is its direction; EXB, EZB perpendicular to it
    w = np.array(head.axis("B").direction)
    assert np.allclose(names["EBB"].vector, w)
    assert abs(np.dot(names["EXB"].vector, w)) < 1e-12
    assert abs(np.dot(names["EZB"].vector, w)) < 1e-12


# --- parsing and validation --------------------------------------------------------

GOOD = """# volmap v1  units: length=mm angle=rad  args: linear=mm rotary=deg
# sign: error = actual - nominal
C0Y, Y0A, X0C
2e-5, 0.012, -0.004
#
X, EXX, EYX
-100, 0.001, 0.0
0, 0.0, 0.002
100, -0.001, 0.0
#
C  ECC  EXC   # periodic
0    1e-5  0.001
90   0     0
180  -1e-5 -0.001
270  0     0
"""


def test_parse_good_map(trt):
    m = parse_error_map(GOOD, "good.csv", trt)
    assert m.constants == {"C0Y": 2e-5, "Y0A": 0.012, "X0C": -0.004}
    assert [t.axis for t in m.tables] == ["X", "C"]
    c = m.tables[1]
    assert c.periodic and np.allclose(c.positions, np.radians([0, 90, 180, 270]))
    # nodes reproduced; periodic wrap (360 + 90 = 90, -90 = 270)
    v = c.evaluate(np.radians([0.0, 90.0, 450.0, -90.0, 360.0]))
    assert np.allclose(v[:, 0], [1e-5, 0, 0, 0, 1e-5], atol=1e-15)
    assert np.allclose(v[:, 1], [0.001, 0, 0, 0, 0.001], atol=1e-15)


def test_units_and_sign_metadata(trt):
    text = ("# units: length=um angle=urad\n# sign: nominal - actual\n"
            "Y0A, B0A\n12, 30\n")
    m = parse_error_map(text, "u.csv", trt)
    assert m.constants["Y0A"] == pytest.approx(-0.012)
    assert m.constants["B0A"] == pytest.approx(-30e-6)


def test_iso_230_7_alias(trt):
    m = parse_error_map("EC0Y EB0Z\n1e-5 2e-5\n", "a.csv", trt)
    assert m.constants == {"C0Y": 1e-5, "B0Z": 2e-5}


def _error(text, machine):
    with pytest.raises(UserError) as info:
        parse_error_map(text, "bad.csv", machine)
    return info.value


@pytest.mark.parametrize("text, line, col, words", [
    ("C0Y, FOO\n1, 2\n", 1, 6, "unknown error name 'FOO'"),
    ("C0Y, X0B\n1, 2\n", 1, 6, "does not belong to machine 'xyzac-trt'"),
    ("X, EXX, EBB\n0, 1, 2\n", 1, 9, "does not belong"),
    ("C0Y, Y0A\n0, nan\n", 2, 4, "not a finite number"),
    ("X, EXX\n0, 1\n0, 2\n", 3, 1, "must increase strictly"),
    ("X, EXX\n0, 1\n10, 2\n5, 3\n", 4, 1, "must increase strictly"),
    ("X, EXX, EYX\n0, 1\n", 2, 5, "wrong number of columns: 2, the header has 3"),
    ("X, EXX\n0, 1, 7\n", 2, 7, "wrong number of columns: 3"),
    ("C0Y\n1\n2\n", 3, 1, "exactly one row of values"),
    ("X, EYY\n0, 1\n", 1, 4, "error of axis Y"),
    ("X, C0Y\n0, 1\n", 1, 4, "constant error"),
    ("EXX\n1\n", 1, 1, "component error"),
    ("U, EXU\n0, 1\n", 1, 1, "not an axis of machine"),
    ("C0Y\n0\n#\nC0Y\n0\n", 4, 1, "given twice (first on line 1)"),
    # issue 9: '1_0' is not 10; a 1000 mm or 1 rad error is a unit mistake; no errors at all
    ("X, EXX\n0, 1_0\n", 2, 4, "is not a decimal number"),
    ("X, EXX\n0, 1000\n", 2, 4, "beyond the largest error a map may state (10 mm)"),
    ("C0Y\n1e15\n", 2, 1, "beyond the largest error a map may state (0.1 rad)"),
    ("X, EXX\n1e9, 0\n", 2, 1, "position 1e9 is beyond"),
    ("", 1, 1, "states no errors"),
    ("# just a comment\n#\n", 1, 1, "states no errors"),
    ("X, EXX\n0, abc\n", 2, 4, "is not a decimal number"),
    ("X, EXX, DIR\n0, 1, +\n", 1, 9, "DIR column"),
    ("# units: length=furlong\nC0Y\n1\n", 1, 17, "unknown length unit"),
])
def test_malformed_maps_name_file_row_column(trt, text, line, col, words):
    err = _error(text, trt)
    assert err.where.file == "bad.csv"
    assert (err.where.line, err.where.col) == (line, col), err.format()
    assert words in err.message
    assert err.format().startswith(f"bad.csv:{line}:{col}: error: ")


def test_missing_file(trt, tmp_path):
    with pytest.raises(UserError) as info:
        load_error_map(tmp_path / "none.csv", trt)
    assert "not found" in info.value.message


# --- interpolation ---------------------------------------------------------------


def test_pchip_and_linear(trt):
    text = "X, EXX\n0, 0\n10, 1\n20, 1\n30, 0\n"
    pchip = parse_error_map(text, "p.csv", trt).tables[0]
    lin = parse_error_map(text, "l.csv", trt, method="linear").tables[0]
    x = np.array([5.0, 15.0, 25.0])
    assert np.allclose(lin.evaluate(x)[:, 0], [0.5, 1.0, 0.5])
    vp = pchip.evaluate(x)[:, 0]
    assert vp[1] == pytest.approx(1.0)  # PCHIP keeps the flat piece flat (monotone)
    assert 0.5 < vp[0] < 1.0 and 0.5 < vp[2] < 1.0
    # derivatives: the degree-3 Taylor expansion reproduces the piece
    v, d1, d2, d3 = pchip.evaluate(np.array([3.0]), derivative=True)
    h = 1.7
    taylor = v + h * (d1 + h * (d2 / 2 + h * d3 / 6))
    assert taylor[0, 0] == pytest.approx(pchip.evaluate(np.array([3.0 + h]))[0, 0], abs=1e-15)


def test_clamped_outside_range_warns_once(trt):
    m = parse_error_map("X, EXX\n-10, 1\n10, 2\n", "c.csv", trt)
    t = m.tables[0]
    v = t.evaluate(np.array([-50.0, 0.0, 50.0, 60.0]))[:, 0]
    assert np.allclose(v, [1.0, 1.5, 2.0, 2.0])
    q = np.zeros((5, trt.k))
    q[:, trt.letters.index("X")] = [-50.0, 0.0, 50.0, 60.0, 10.0]
    outside = m.clamped_poses(tuple(trt.letters), q)
    assert outside[:, 0].tolist() == [True, False, True, True, False]  # the ends are in
    diag = Diagnostics(quiet=True)
    m.warn_clamped(diag, outside.sum(axis=0))
    m.warn_clamped(diag, outside.sum(axis=0))
    assert len(diag.warnings) == 1
    assert diag.warnings[0] == ("c.csv:1:1: warning: 3 corrected pose(s) put the X axis "
                                "outside the measured range [-10, 10] mm of its table; the "
                                "values at the ends are used (clamped)")
    assert t.clamped == 0


@settings(max_examples=40, deadline=None)
@given(st.floats(-1e4, 1e4))
def test_periodic_table_is_periodic(angle_deg):
    m = load_machine("xyzac-trt")
    t = synthetic_map(m, seed=2).tables[4]  # C
    assert t.axis == "C" and t.periodic
    a = np.radians(np.array([angle_deg, angle_deg + 360.0, angle_deg - 720.0]))
    v = t.evaluate(a)
    assert np.allclose(v[0], v[1], atol=1e-15) and np.allclose(v[0], v[2], atol=1e-15)


def test_periodic_table_is_continuous_across_the_turn():
    m = load_machine("xyzac-trt")
    t = synthetic_map(m, seed=2).tables[4]
    eps = 1e-9
    v = t.evaluate(np.array([2 * math.pi - eps, eps]))
    assert np.allclose(v[0], v[1], atol=1e-12)


# --- synthetic maps --------------------------------------------------------------


@pytest.mark.parametrize("name", FIVE_AXIS + ["generic-3axis"])
def test_synthetic_map_round_trips_through_the_file(name):
    m = load_machine(name)
    emap = synthetic_map(m, seed=5)
    text = format_error_map(emap, m)
    back = parse_error_map(text, "s.csv", m)
    assert set(back.given()) == {n.name for n in machine_error_names(m) if not n.optional}
    for name_, v in emap.constants.items():
        assert back.constants[name_] == pytest.approx(v, rel=1e-6)
    for a, b in zip(emap.tables, back.tables, strict=True):
        assert np.allclose(a.values, b.values, rtol=1e-6, atol=1e-15)
        assert np.allclose(a.positions, b.positions, atol=1e-8)
    assert format_error_map(synthetic_map(m, seed=5), m) == text  # deterministic
    assert format_error_map(synthetic_map(m, seed=6), m) != text


def test_synthetic_magnitudes_follow_the_reference(trt):
    for grade, which in (("raw", 0), ("residual", 1)):
        emap = synthetic_map(trt, seed=3, grade=grade)
        lo, hi = MAGNITUDES["rotary_offset"][which]
        for name in ("Y0A", "Z0A", "X0C", "Y0C"):
            assert lo <= abs(emap.constants[name]) <= hi
        lo, hi = MAGNITUDES["squareness"][which]
        for name in ("C0Y", "A0Z", "B0Z"):
            assert lo <= abs(emap.constants[name]) <= hi
    raw = synthetic_map(trt, seed=3, grade="raw")
    res = synthetic_map(trt, seed=3, grade="residual")
    assert np.ptp(raw.tables[0].values[:, 0]) > np.ptp(res.tables[0].values[:, 0])


def test_measured_map_is_truth_plus_small_noise(trt):
    truth = synthetic_map(trt, seed=3)
    meas = measured_map(truth, seed=9)
    by = truth.by_name()
    for k, v in truth.constants.items():
        limit = 10e-6 if by[k].angular else 5e-3  # 5 sigma: 10 urad / 5 um
        assert 0 < abs(meas.constants[k] - v) < limit
    d = np.abs(meas.tables[0].values - truth.tables[0].values)
    assert 0 < d.max() < 0.01


@pytest.mark.parametrize("name", ["xyzac-trt", "hermle-c42", "dmu-65-monoblock"])
def test_measured_map_noise_of_rotary_angular_errors(name):
    """A rotary axis's own angular error (indexing, ECC of a C axis) gets the indexing
    noise, 1 arcsec = 4.85 urad; its tilt error motions (EAC, EBC) get 2 urad, as
    NOISE and docs/error-map.md say. Measured as the spread of meas - truth over many
    seeds and positions (tolerance 10% of sigma)."""
    from postproc.compensate.names import own_slot
    from postproc.compensate.synth import NOISE

    m = load_machine(name)
    truth = synthetic_map(m, seed=0)
    for j, axis in enumerate(m.axes):
        if not axis.rotary:
            continue
        d = np.stack([measured_map(truth, seed=s).tables[j].values - truth.tables[j].values
                      for s in range(40)])  # (seeds, m, 6)
        own = own_slot(axis.letter, np.array(axis.direction), True)
        for slot in range(3, 6):
            sigma = float(np.std(d[:, :, slot]))
            want = NOISE["rotary_indexing"] if slot - 3 == own else NOISE["rotary_angular"]
            assert abs(sigma - want) < 0.1 * want, (axis.letter, slot, sigma, want)
