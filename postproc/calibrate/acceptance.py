"""The simulated acceptance of issue 12, as functions (tests) and as a figures table:

    python -m postproc.calibrate.acceptance [--seed N] [MACHINE ...]

For each bundled 5-axis machine: a hidden true machine (``errors synth`` raw map, with
and without its component tables; "raw+tables" fits with the tables as a laser/ballbar
measures them as the base map), a sphere 100 mm off the table's axis and 60 mm above
it, a probe with 1 um (1 sigma) repeatability and a stylus 6 um larger than nominal. The
planned program is written in the machine's dialect, read back and run on the true
machine (simulate.py), the control's result file is written in its real format, read
back and fitted; the identified map compensates the cone-frustum and impeller samples
and the true machine's tool-tip error is compared before and after.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from postproc.calibrate.design import default_probe, make_plans
from postproc.calibrate.geometry import table_up
from postproc.calibrate.identify import Identification, identify
from postproc.calibrate.program import probing_program
from postproc.calibrate.results import format_results, parse_results
from postproc.calibrate.simulate import TrueSetup, run_program
from postproc.compensate.errormap import ErrorMap
from postproc.compensate.synth import synthetic_map
from postproc.resources import samples_dir as bundled_samples

FIVE_AXIS = ("dmu-65-monoblock", "grob-g550", "hermle-c42", "paper-sim", "xyzac-trt",
             "xyzbc-trt")
SAMPLES = ("cone-frustum-5axis.cls", "impeller-5axis.cls")
SPHERE_DIAMETER = 25.0
STYLUS_DIAMETER = 3.0
STYLUS_ERROR = 0.006  # mm, true minus nominal stylus diameter
SPHERE_OFFSET = np.array([0.03, -0.02, 0.04])  # mm, true minus nominal sphere centre
# The setups (programs, result files) of each machine: (raise of the sphere along its up
# direction, mm; extra probe length, mm). One sphere position and probe length cannot
# separate the spindle squareness (A0S, B0S) from the head's offsets, nor grob-g550's XY
# squareness C0Y from the A head's tilt C0A: a second, 150 mm longer probe separates the
# first, the sphere raised by 150 mm the second (docs/calibration.md). The design spends
# MAX_TOUCHES in all setups together (the budget).
SETUPS = {"dmu-65-monoblock": ((0.0, 0.0), (0.0, 150.0)),
          "grob-g550": ((0.0, 0.0), (0.0, 150.0), (150.0, 0.0))}
ONE_SETUP = ((0.0, 0.0),)
MAX_TOUCHES = 60


def sphere_site(machine) -> np.ndarray:
    """(3,) workpiece frame: 100 mm from the innermost table axis, 60 mm up along it."""
    gw = machine.workpiece_home()
    rot = [c for c in machine.chain("workpiece") if machine.axis(c).rotary]
    ax = machine.axis(rot[-1])
    q = gw[:3, :3].T @ (np.array(ax.point, dtype=float) - gw[:3, 3])
    up = table_up(machine)
    e = np.eye(3)[int(np.argmin(np.abs(up)))]
    radial = e - up * float(e @ up)
    return q + 100.0 * radial / np.linalg.norm(radial) + 60.0 * up


def truth_map(machine, seed: int, components: bool) -> ErrorMap:
    full = synthetic_map(machine, seed=seed, grade="raw")
    if components:
        return full
    return ErrorMap(full.machine, full.source + " (location only)", full.names,
                    full.constants, (), full.method, dict(full.meta))


def absorbed_truth(ident: Identification, truth: ErrorMap) -> np.ndarray:
    """What the identified values should equal: each identified error's true value plus
    the share of every unobservable error it absorbs (the reported combinations)."""
    names = [n.name for n in ident.names]
    out = np.array([truth.constant(n) for n in names])
    for err, combo in ident.unobservable:
        for label, coef in combo:
            if label in names:
                out[names.index(label)] += coef * truth.constant(err.name)
    return out


@dataclass
class Outcome:
    machine: str
    components: bool
    touches: int
    condition: float
    worst_z: float  # max |identified - truth| / uncertainty
    worst_u_um: float
    worst_u_urad: float
    rms: dict  # sample -> (before um, after um)
    violations: list
    ident: Identification
    program: str  # the first setup's
    result: str
    programs: list | None = None  # every setup's
    setups: int = 1


def run_machine(name: str, seed: int = 0, components: bool = True,
                samples: bool = True, samples_dir: Path | None = None,
                base_tables: bool = False, setups=None, max_touches: int | None = None,
                repeatability: float = 1e-3) -> Outcome:
    """One simulated calibration. ``base_tables``: fit with the truth's component tables
    as measured by a laser / ballbar (``measured_map``: plus instrument noise) as the
    base map, the route to a full map. ``setups``: ((raise mm, extra probe length mm),
    ...), default ``SETUPS`` of the machine (else one). ``repeatability``: the probe's
    (1 sigma, mm; 0 gives what the design sees without noise)."""
    from postproc.calibrate.geometry import table_up
    from postproc.machine import load_machine

    machine = load_machine(name)
    dialect = machine.controller.dialect
    setups = SETUPS.get(name, ONE_SETUP) if setups is None else setups
    up = table_up(machine)
    probes = [default_probe(machine, sphere_site(machine) + rise * up, SPHERE_DIAMETER,
                            STYLUS_DIAMETER, probe_length=machine.tool_length + extra)
              for rise, extra in setups]
    plans = make_plans(machine, probes, max_touches=max_touches or MAX_TOUCHES,
                       dialect=dialect)
    truth = truth_map(machine, seed, components)
    texts, results, touches, violations = [], [], [], []
    for s, (plan, probe) in enumerate(zip(plans, probes, strict=True)):
        text = probing_program(plan, dialect).text
        setup = TrueSetup(truth, probe.sphere + SPHERE_OFFSET,
                          probe.rho + STYLUS_ERROR / 2.0, repeatability, seed + 1000 * s)
        run = run_program(machine, text, dialect, setup, probe.probe_length)
        result = format_results(dialect, machine, run.touches, run.rotary_words)
        texts.append(text)
        results.append(result)
        violations += run.violations
        touches.append(parse_results(result, f"<{dialect} result {s + 1}>", machine))
    base = None
    if base_tables:
        from postproc.compensate.synth import measured_map

        meas = measured_map(truth, seed=seed + 5)
        base = ErrorMap(truth.machine, "<measured tables>", truth.names, {}, meas.tables,
                        truth.method, {})
    ident = identify(machine, touches, probe_length=[p.probe_length for p in probes],
                     base=base, repeatability=max(repeatability, 1e-4))
    expect = absorbed_truth(ident, truth)
    z = np.abs(ident.values - expect) / ident.uncertainty
    ang = np.array([n.angular for n in ident.names])
    rms = {}
    if samples:
        folder = samples_dir or bundled_samples()
        for s in SAMPLES:
            rms[s] = compensation_rms(machine, truth, ident.error_map, folder / s)
    return Outcome(name, components, sum(p.touch_count for p in plans), ident.condition,
                   float(z.max()), float(ident.uncertainty[~ang].max() * 1e3),
                   float(ident.uncertainty[ang].max() * 1e6), rms, violations, ident,
                   texts[0], results[0], texts, len(plans))


def sample_joints(machine, cl_path: Path):
    """(toolpath, JointPath) of a sample on the nominal machine."""
    from postproc.diagnostics import Diagnostics
    from postproc.kinematics import solve_joints
    from postproc.parse import read_toolpath

    diag = Diagnostics(quiet=True)
    toolpath = read_toolpath(cl_path, diag=diag)
    return toolpath, solve_joints(machine, toolpath, diag=diag)


def compensation_rms(machine, truth: ErrorMap, identified: ErrorMap, cl_path: Path
                     ) -> tuple[float, float, float, float]:
    """RMS tool-tip error (um) of the true machine on the sample's poses: with the
    nominal joints and with the joints compensated against the identified map; then
    both again after the best constant translation (what setting the part's work offset
    by probing the part removes): (before, after, before datum set, after datum set)."""
    from postproc.compensate.compensate import compensate_joints
    from postproc.compensate.model import actual_tool_pose

    toolpath, joints = sample_joints(machine, cl_path)
    target = np.asarray(toolpath.positions, float)
    p0, _ = actual_tool_pose(machine, truth, joints.joints, joints.tool_length)
    comp, _ = compensate_joints(machine, identified, toolpath, joints)
    p1, _ = actual_tool_pose(machine, truth, comp.joints, joints.tool_length)
    e0, e1 = (p0 - target) * 1e3, (p1 - target) * 1e3

    def rms(e):
        return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))

    return rms(e0), rms(e1), rms(e0 - e0.mean(axis=0)), rms(e1 - e1.mean(axis=0))


def oracle_reduction(machine, truth: ErrorMap, cl_path: Path) -> tuple[float, float]:
    """RMS reduction (fraction) on the sample with the best location-only map for it
    (oracle.py): as measured (the oracle fitted as measured) and with the work offset set
    (the oracle fitted with a free translation); both checked by compensating."""
    from postproc.calibrate.oracle import oracle_map

    _, joints = sample_joints(machine, cl_path)
    out = []
    for datum in (False, True):
        omap = oracle_map(machine, truth, [joints.joints], [joints.tool_length], datum)
        b, a, bd, ad = compensation_rms(machine, truth, omap, cl_path)
        out.append(1.0 - (ad / bd if datum else a / b))
    return out[0], out[1]


def location_only(emap: ErrorMap) -> ErrorMap:
    return ErrorMap(emap.machine, emap.source, emap.names, dict(emap.constants), (),
                    emap.method, dict(emap.meta))


def main(argv: list[str] | None = None) -> None:
    from postproc.machine import load_machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("machines", nargs="*", default=list(FIVE_AXIS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--one-setup", action="store_true",
                    help="one sphere position and probe length on every machine")
    ap.add_argument("--max-touches", type=int, default=MAX_TOUCHES,
                    help="touch budget of each machine's design, all setups together")
    ap.add_argument("--loc-only", action="store_true",
                    help="only the location-only truth (no raw rows)")
    args = ap.parse_args(argv)
    head = (f"{'machine':17s} {'truth':10s} {'touches':>7s} {'cond':>6s} {'max|z|':>7s}"
            f" {'u max um':>8s} {'u max urad':>10s}  RMS tool-tip error before -> after"
            " compensation, um (reduction)")
    print(head)
    for name in args.machines:
        truths = ((False, False),) if args.loc_only else (
            (False, False), (True, False), (True, True))
        for comp, base in truths:
            o = run_machine(name, args.seed, comp, base_tables=base,
                            setups=ONE_SETUP if args.one_setup else None,
                            max_touches=args.max_touches)
            parts = []
            for s, (b, a, bd, ad) in o.rms.items():
                text = (f"{s.split('-')[0]} {b:.1f} -> {a:.2f} ({100 * (1 - a / b):.1f}%;"
                        f" datum set {bd:.1f} -> {ad:.2f}, {100 * (1 - ad / bd):.1f}%)")
                if comp and not base:  # the best a location-only map can do
                    folder = bundled_samples()
                    m = load_machine(name)
                    truth = truth_map(m, args.seed, True)
                    _, c, _, cd = compensation_rms(m, truth, location_only(truth), folder / s)
                    oa, od = oracle_reduction(m, truth, folder / s)
                    text += (f" [oracle: {100 * oa:.1f}%, datum set {100 * od:.1f}%;"
                             f" true constants: {100 * (1 - c / b):.1f}%, datum set"
                             f" {100 * (1 - cd / bd):.1f}%]")
                parts.append(text)
            label = "raw+tables" if base else "raw" if comp else "loc-only"
            label += f"/{o.setups}" if o.setups > 1 else ""
            print(f"{name:17s} {label:10s} {o.touches:7d}"
                  f" {o.condition:6.1f} {o.worst_z:7.2f} {o.worst_u_um:8.2f}"
                  f" {o.worst_u_urad:10.2f}  {'; '.join(parts)}"
                  + (f"  UNSAFE {o.violations[:2]}" if o.violations else ""))
    print("(label/S: S setups, see SETUPS)")
    print(f"(seed {args.seed}; sphere D{SPHERE_DIAMETER:g}, stylus D{STYLUS_DIAMETER:g}"
          f" (+{STYLUS_ERROR * 1e3:g} um), repeatability 1 um; z against the identified"
          " combination of each error, see docs/calibration.md)")


if __name__ == "__main__":
    main()
