"""Issue 12 acceptance: a simulated measurement on every bundled 5-axis machine.

The planned program is written in the machine's own dialect, read back, run on a hidden
true machine (probe 1 um repeatability, stylus 6 um oversize), the control's result file
is written in its real format, read back and fitted (postproc/calibrate/acceptance.py).
``python -m postproc.calibrate.acceptance`` prints the same figures as a table.
"""

from __future__ import annotations

import pytest

from postproc.calibrate.acceptance import FIVE_AXIS, run_machine

from rs274_support import RS274, run_rs274

HEAD = {"dmu-65-monoblock", "grob-g550"}


@pytest.fixture(scope="module", params=FIVE_AXIS)
def location_only(request):
    return run_machine(request.param, seed=0, components=False)


def test_location_errors_identified_within_three_sigma(location_only):
    o = location_only
    assert o.touches <= 60 * o.setups  # the design's budget per setup
    assert o.setups == (3 if o.machine == "grob-g550" else 2 if o.machine in HEAD else 1)
    assert o.violations == [], o.violations
    assert o.worst_z <= 3.0
    assert o.worst_u_um <= 2.0
    assert o.worst_u_urad <= 10.0


def test_compensation_with_the_identified_map(location_only):
    """>= 95% less RMS tool-tip error on the true machine. The head machines are measured
    in several setups (acceptance.SETUPS): a second probe length separates the spindle
    squareness from the head's offsets, on grob-g550 the sphere raised by 150 mm the XY
    squareness C0Y from the A head's tilt C0A. What the probe's noise leaves there is
    mostly a constant part offset (the offsets' sigma is 1-1.6 um): >= 90% as measured,
    >= 95% after setting the work offset (docs/calibration.md)."""
    o = location_only
    for sample, (before, after, before_d, after_d) in o.rms.items():
        if o.machine in HEAD:
            assert after <= 0.10 * before, (sample, before, after)
            assert after_d <= 0.05 * before_d, (sample, before_d, after_d)
        else:
            assert after <= 0.05 * before, (sample, before, after)


@pytest.mark.parametrize("name,setups,separated", [
    ("dmu-65-monoblock", ((0.0, 0.0), (0.0, 150.0)), {"A0S", "B0S"}),
    ("grob-g550", ((0.0, 0.0), (0.0, 150.0), (150.0, 0.0)), {"A0S", "B0S", "C0Y"}),
])
def test_head_machine_setups_separate_what_one_sphere_cannot(name, setups, separated):
    """One sphere position and probe length: the spindle squareness (and on grob-g550 the
    XY squareness C0Y) are not separable. With the setups of acceptance.SETUPS they are
    identified, and only the zero-angle errors of the axes stay combined."""
    from postproc.calibrate.acceptance import ONE_SETUP, SETUPS, sphere_site
    from postproc.calibrate.design import default_probe, make_plans
    from postproc.calibrate.geometry import table_up
    from postproc.machine import load_machine

    assert SETUPS[name] == setups
    m = load_machine(name)
    results = {}
    for label, which in (("one", ONE_SETUP), ("several", setups)):
        probes = [default_probe(m, sphere_site(m) + rise * table_up(m), 25.0, 3.0,
                                probe_length=m.tool_length + extra) for rise, extra in which]
        plans = make_plans(m, probes)
        assert sum(p.touch_count for p in plans) == 60 * len(which)
        results[label] = plans[0]
    one = {n.name for n, _ in results["one"].unobservable}
    several = {n.name for n, _ in results["several"].unobservable}
    assert separated <= one
    assert not separated & several
    assert separated <= {n.name for n in results["several"].identified}
    assert all(n[0] == n[2] for n in several), several  # A0A, B0B, C0C: zero angles
    assert results["several"].condition < 200.0


@pytest.mark.skipif(RS274 is None, reason="LinuxCNC rs274 not installed")
@pytest.mark.parametrize("name", ["xyzac-trt", "xyzbc-trt"])
def test_rs274_accepts_the_linuxcnc_probing_program(tmp_path, name):
    o = run_machine(name, seed=1, components=False, samples=False)
    code, canon, err = run_rs274(o.program, tmp_path)
    assert code == 0, err
    assert canon.count("STRAIGHT_PROBE") == o.touches
    assert 'COMMENT("PROBEOPEN calib_result.txt")' in canon


def test_raw_machine_with_component_errors_is_flagged():
    """With raw-grade component errors that no base map describes, the location model
    cannot explain the touches: the fit says so instead of passing silently."""
    o = run_machine("xyzac-trt", seed=0, components=True, samples=False)
    assert o.ident.sigma_touch > 2e-3
    assert any("base-map" in n for n in o.ident.notes)


def test_raw_machine_with_measured_component_tables():
    """The route to a full map: the component tables from a laser / ballbar (truth plus
    instrument noise) as --base-map, the location errors from the probe: within 3 sigma,
    and >= 80% less RMS tool-tip error on the true machine, measured as it is."""
    o = run_machine("hermle-c42", seed=0, components=True, base_tables=True)
    assert o.worst_z <= 3.0
    for sample, (before, after, _, _) in o.rms.items():
        assert after <= 0.2 * before, (sample, before, after)
