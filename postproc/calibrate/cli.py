"""``postproc calibrate plan | fit | check | simulate | import``."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from postproc.cli_support import user_errors, write_output
from postproc.diagnostics import Location, UserError

calibrate_app = typer.Typer(
    help="Kinematic calibration with a touch probe and a sphere: plan the probing program,"
    " fit the location errors from the control's result file, check them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

Opt = typer.Option
MachineOpt = Annotated[str, Opt("--machine", "-m", help="bundled profile name or TOML path")]
OutputOpt = Annotated[Path | None, Opt("--output", "-o", help="write here (atomically)")]
ProbeLengthOpt = Annotated[float | None, Opt(
    help="probe length to the stylus-ball centre, mm (machines with a tool-side rotary"
    " axis); default: the profile's tool_length")]
FormatOpt = Annotated[str, Opt("--format", help="result file format: auto, linuxcnc,"
                               " tagged (Fanuc/Sinumerik/Heidenhain) or csv")]


def _vector(text: str, what: str) -> np.ndarray:
    try:
        values = [float(v) for v in text.replace(";", ",").split(",")]
    except ValueError:
        raise UserError(f"{what}: expected X,Y,Z numbers, got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise UserError(f"{what}: expected three finite numbers X,Y,Z, got {text!r}")
    return np.array(values)


def _positions(text: str, machine) -> np.ndarray:
    from postproc.calibrate.geometry import rotary_index

    r = len(rotary_index(machine))
    letters = "".join(machine.axes[j].letter for j in rotary_index(machine))
    rows = []
    for part in text.split(";"):
        if not part.strip():
            continue
        try:
            vals = [float(v) for v in part.split(",")]
        except ValueError:
            raise UserError(f"--positions: {part.strip()!r} is not a list of numbers") from None
        if len(vals) != r:
            raise UserError(f"--positions: each position gives {r} angles ({letters}, in"
                            f" degrees), {part.strip()!r} has {len(vals)}")
        rows.append(vals)
    if len(rows) < 2:
        raise UserError("--positions: give at least two rotary positions")
    return np.radians(np.array(rows))


def _print_design(plans, stream) -> None:
    plans = plans if isinstance(plans, list) else [plans]
    plan = plans[0]
    m = plan.machine
    from postproc.calibrate.geometry import rotary_index

    letters = [m.axes[j].letter for j in rotary_index(m)]
    total = sum(p.touch_count for p in plans)
    P = sum(p.rotary.shape[0] for p in plans)
    setups = "" if len(plans) == 1 else f" in {len(plans)} setups"
    print(f"design: {P} rotary positions x {plan.probe.touches} touches = {total}"
          f" touches{setups}; condition number {plan.condition:.1f}"
          " (scaled Jacobian, angles per 100 mm)", file=stream)
    for s, pl in enumerate(plans):
        if len(plans) > 1:
            c = pl.probe.sphere
            print(f" setup {s + 1}: sphere {c[0]:.3f} {c[1]:.3f} {c[2]:.3f}, probe length"
                  f" {pl.probe.probe_length:g}", file=stream)
        for p, row in enumerate(pl.rotary):
            print(f"  position {p + 1:2d}: " + " ".join(
                f"{c}{math.degrees(v):8.3f}" for c, v in zip(letters, row, strict=True)),
                file=stream)
    print("identifiable: " + " ".join(n.name for n in plan.identified), file=stream)
    for err, combo in plan.unobservable:
        print(f"not separable: {err.name} ({_combo(err, combo)})", file=stream)


def _unit(name_or_err) -> tuple[float, str]:
    angular = name_or_err.angular if hasattr(name_or_err, "angular") else False
    return (1e6, "urad") if angular else (1e3, "um")


def _combo(err, combo) -> str:
    if not combo:
        return "no effect on the sphere centres"
    terms = []
    for label, coef in combo:
        terms.append(f"{coef:+.4g}*{err.name} in {label}")
    return "the data see it as " + ", ".join(terms) + " (mm, rad)"


@calibrate_app.command("plan")
@user_errors
def plan_cmd(
    machine: MachineOpt,
    sphere: Annotated[list[str], Opt(help="sphere centre X,Y,Z (mm, workpiece frame);"
                                     " repeat for a setup per position (the sphere"
                                     " raised or moved between the programs)")],
    sphere_diameter: Annotated[float, Opt(help="sphere diameter, mm")],
    stylus_diameter: Annotated[float, Opt(help="stylus ball diameter, mm")],
    output: OutputOpt = None,
    positions: Annotated[list[str] | None, Opt(
        help="rotary positions 'a1,b1;a2,b2;...' in degrees (rotary axes in profile order);"
        " repeat for each setup; default: the design")] = None,
    touches: Annotated[int, Opt(help="touches per position (>= 5)")] = 5,
    max_touches: Annotated[int, Opt(help="touch budget of the default design, all"
                                    " setups together")] = 60,
    probe_length: Annotated[list[float] | None, Opt(
        help="probe length to the stylus-ball centre, mm (machines with a tool-side rotary"
        " axis); default: the profile's tool_length; repeat for a setup per probe"
        " length")] = None,
    up: Annotated[str | None, Opt(help="direction stem -> sphere centre X,Y,Z;"
                                  " default: along the table axis")] = None,
    tool: Annotated[int, Opt(help="tool number of the probe (the next numbers: the other"
                             " probe lengths)")] = 1,
    result_file: Annotated[str, Opt(help="name of the result file the control writes")]
    = "calib_result.txt",
    program_number: Annotated[int, Opt(help="Fanuc: the O number of the probing program"
                                       " (1-7999; 8000-9999 are protected ranges)")] = 7001,
) -> None:
    """Write the probing program (G-code of the machine's dialect) and print the design.
    Several --sphere / --probe-length values make several setups, designed together: one
    program each (-o NAME.ngc, NAME-2.ngc, ...), run one after the other with the sphere
    moved or the stylus changed in between, and fitted together (calibrate fit R1 R2 ...)."""
    from postproc.calibrate.design import default_probe, make_plans
    from postproc.calibrate.program import probing_program
    from postproc.machine import load_machine

    m = load_machine(machine)
    if sum(m.rotary_mask) < 1:
        raise UserError(f"machine {m.name!r} has no rotary axis: nothing to calibrate")
    if not (sphere_diameter > 0 and stylus_diameter > 0):
        raise UserError("--sphere-diameter and --stylus-diameter must be positive")
    spheres = [_vector(v, "--sphere") for v in sphere]
    lengths = list(probe_length) if probe_length else [m.tool_length]
    S = max(len(spheres), len(lengths))
    if len(spheres) not in (1, S) or len(lengths) not in (1, S):
        raise UserError(f"{len(spheres)} --sphere and {len(lengths)} --probe-length values:"
                        " give one of each per setup, or one for all")
    spheres = spheres * (S // len(spheres))
    lengths = lengths * (S // len(lengths))
    if positions is not None and len(positions) != S:
        raise UserError(f"{len(positions)} --positions for {S} setups: give one per setup"
                        " (per --sphere / --probe-length), in their order")
    if S > 1 and output is None:
        raise UserError("several setups: give -o; the programs are written as NAME,"
                        " NAME-2, ...")
    probes = [default_probe(m, c, sphere_diameter, stylus_diameter, length,
                            None if up is None else _vector(up, "--up"), touches=touches)
              for c, length in zip(spheres, lengths, strict=True)]
    pos = None if positions is None else [_positions(p, m) for p in positions]
    dialect = m.controller.dialect
    plans = make_plans(m, probes, pos, max_touches, dialect=dialect)
    if dialect == "fanuc" and not 1 <= program_number <= 8000 - S:
        raise UserError(f"--program-number {program_number}: use O1-O7999 (O8000-O9999 are"
                        " the edit-protected ranges; O9001-O9009 are M-code macros)")
    distinct = sorted(set(lengths), key=lengths.index)
    written = []
    for s, plan in enumerate(plans):
        suffix = "" if s == 0 else f"-{s + 1}"
        out = None if output is None else output.with_name(output.stem + suffix
                                                           + output.suffix)
        name = "CALIB" if out is None else out.stem.upper().replace("-", "_")[:24]
        rfile = Path(result_file)
        rname = rfile.stem + suffix + rfile.suffix
        prog = probing_program(plan, dialect, name=name, result_file=rname,
                               tool=tool + distinct.index(lengths[s]),
                               number=program_number + s)
        if prog.violations:
            line, what = prog.violations[0]
            where = "" if S == 1 else f" ({out.name})"
            raise UserError(f"the planned program{where} is not safe: line {line} {what};"
                            " move the sphere, give other --positions, or set [motion]"
                            " home_z (the machine-coordinate safe position) higher")
        if prog.format_file is not None:
            if out is None:
                raise UserError("Heidenhain: give -o; the F-PRINT format file (.A) is"
                                " written next to the program")
        written.append((prog, out, name))
    for prog, out, name in written:  # all checked before any file is written
        if prog.format_file is not None:
            write_output(prog.format_file, out.with_name(name + ".A"))
        write_output(prog.text, out)
    _print_design(plans, sys.stderr)


def _load_base(path: Path | None, m):
    if path is None:
        return None
    from postproc.compensate import load_error_map

    return load_error_map(path, m)


@calibrate_app.command("fit")
@user_errors
def fit_cmd(
    results: Annotated[list[Path], typer.Argument(help="result file(s) the control wrote"
                                                  " (or CSV): one per setup")],
    machine: MachineOpt,
    output: OutputOpt = None,
    base_map: Annotated[Path | None, Opt(help="error map whose component tables (and"
                                         " unidentified constants) are kept")] = None,
    fmt: FormatOpt = "auto",
    probe_length: Annotated[list[float] | None, Opt(
        help="probe length to the stylus-ball centre, mm (machines with a tool-side rotary"
        " axis); default: the profile's tool_length; one per result file, or one for"
        " all")] = None,
    repeatability: Annotated[float, Opt(help="probe repeatability, um (1 sigma): touches"
                                        " scattering much more are reported")] = 1.0,
    accept_mismatch: Annotated[bool, Opt(
        "--accept-mismatch", help="write the map even when the touches scatter far more"
        " than the probe's repeatability (errors the model does not describe)")] = False,
) -> None:
    """Fit the sphere centres and identify the location errors; write the error map
    (stdout or -o) and the report (stderr). Several result files (the setups of calibrate
    plan) are fitted together, each with its own sphere centre and probe length.

    When the touches scatter more than MODEL_MISMATCH times ``--repeatability`` about the
    fitted model, the machine has errors the location model does not describe (its
    component errors): the identified values are then biased, and compensating with them
    can make parts worse (docs/calibration.md). The report is printed and no map is
    written, unless ``--accept-mismatch``."""
    from postproc.calibrate.identify import MODEL_MISMATCH, identify
    from postproc.calibrate.results import read_results
    from postproc.compensate.mapfile import format_error_map
    from postproc.machine import load_machine

    m = load_machine(machine)
    sets = [read_results(r, m, fmt) for r in results]
    lengths = None if not probe_length else (
        probe_length[0] if len(probe_length) == 1 else list(probe_length))
    ident = identify(m, sets if len(sets) > 1 else sets[0], base=_load_base(base_map, m),
                     probe_length=lengths, repeatability=repeatability * 1e-3)
    report = fit_report(m, ident, np.concatenate([t.line for t in sets]))
    if ident.sigma_touch > MODEL_MISMATCH * repeatability * 1e-3 and not accept_mismatch:
        sys.stderr.write(report)
        raise UserError(
            f"the touches scatter {ident.sigma_touch * 1e3:.2f} um about the fitted model,"
            f" {ident.sigma_touch * 1e3 / repeatability:.1f} times the probe's repeatability"
            f" ({repeatability:g} um): the machine has errors the location model does not"
            " describe, and a map identified without them can make parts worse; give the"
            " component tables with --base-map (or check --repeatability); no map written"
            " (--accept-mismatch writes it anyway)", Location(str(results[0])))
    header = ["identified by postproc calibrate fit from " + " ".join(map(str, results))]
    header += [f"{n.name} = {v * _unit(n)[0]:.3f} +- {u * _unit(n)[0]:.3f} {_unit(n)[1]}"
               for n, v, u in zip(ident.names, ident.values, ident.uncertainty, strict=True)]
    write_output(format_error_map(ident.error_map, m, header), output)
    sys.stderr.write(report)


def fit_report(m, ident, lines=None) -> str:
    """The text report of an identification."""
    from postproc.calibrate.geometry import rotary_index

    letters = [m.axes[j].letter for j in rotary_index(m)]
    sp = ident.spheres
    L = [f"sphere centres ({sp.centres.shape[0]} positions, {int(sp.count.sum())} touches):"]
    for p in range(sp.centres.shape[0]):
        rot = " ".join(f"{c}{math.degrees(v):.3f}" for c, v in zip(letters, sp.rotary[p],
                                                                     strict=True))
        dev = np.linalg.norm(ident.centre_residuals[p]) * 1e3
        L.append(f"  {p + 1:2d} {rot}: centre {sp.centres[p, 0]:.4f} {sp.centres[p, 1]:.4f}"
                 f" {sp.centres[p, 2]:.4f}  D {2 * sp.radii[p]:.4f} mm  model - fit"
                 f" {dev:.2f} um")
    L.append(f"identified ({ident.iterations} Gauss-Newton iterations, condition number"
             f" {ident.condition:.1f}, touch sigma {ident.sigma_touch * 1e3:.2f} um,"
             f" {ident.dof} degrees of freedom):")
    for n, v, u in zip(ident.names, ident.values, ident.uncertainty, strict=True):
        f, unit = _unit(n)
        L.append(f"  {n.name:4s} {v * f:10.3f} {unit:4s} +- {u * f:.3f} (standard uncertainty)")
    centres = ident.centres if ident.centres is not None else ident.centre[None]
    uncs = (ident.centres_uncertainty if ident.centres_uncertainty is not None
            else ident.centre_uncertainty[None])
    for s, (c, cu) in enumerate(zip(centres, uncs * 1e3, strict=True)):
        label = "" if len(centres) == 1 else f" (setup {s + 1})"
        L.append(f"  sphere centre{label} {c[0]:.4f} {c[1]:.4f} {c[2]:.4f} mm +-"
                 f" {cu[0]:.2f} {cu[1]:.2f} {cu[2]:.2f} um")
        if ident.radii is not None:
            L.append(f"  contact radius{label} (sphere + stylus ball) {ident.radii[s]:.4f} mm")
    for err, combo in ident.unobservable:
        L.append(f"not separable: {err.name} (kept at its base value; {_combo(err, combo)})")
    L.append("residual per touch (um, distance to the identified sphere minus the contact"
             " radius):")
    for i, r in enumerate(ident.touch_residuals):
        where = f" (line {int(lines[i])})" if lines is not None else ""
        L.append(f"  touch {i + 1:3d}{where}: {r * 1e3:+.2f}")
    L += [f"warning: {n}" for n in ident.notes]
    return "\n".join(L) + "\n"


@calibrate_app.command("check")
@user_errors
def check_cmd(
    results: Annotated[list[Path], typer.Argument(help="result file(s) of an independent"
                                                  " check measurement: one per setup")],
    machine: MachineOpt,
    errors: Annotated[Path, Opt("--errors", help="the identified error map")],
    fmt: FormatOpt = "auto",
    probe_length: Annotated[list[float] | None, Opt(
        help="probe length to the stylus-ball centre, mm (machines with a tool-side rotary"
        " axis); default: the profile's tool_length; one per result file, or one for"
        " all")] = None,
) -> None:
    """Predicted vs measured sphere centres of a check measurement, with the map and
    with the nominal machine. Several result files (setups) each get their own sphere
    centre."""
    from postproc.calibrate.geometry import rotary_index
    from postproc.calibrate.identify import check
    from postproc.calibrate.results import read_results
    from postproc.compensate import load_error_map
    from postproc.machine import load_machine

    m = load_machine(machine)
    sets = [read_results(r, m, fmt) for r in results]
    lengths = None if not probe_length else (
        probe_length[0] if len(probe_length) == 1 else list(probe_length))
    res = check(m, sets, load_error_map(errors, m), lengths)
    letters = [m.axes[j].letter for j in rotary_index(m)]
    dev = np.linalg.norm(res.deviation, axis=1) * 1e3
    nom = np.linalg.norm(res.nominal_deviation, axis=1) * 1e3
    S = len(sets)
    for s, c in enumerate(res.centres):
        what = "" if S == 1 else f" setup {s + 1} ({results[s].name}):"
        count = int(np.sum(res.spheres.setup == s))
        print(f"check:{what} {count} positions; sphere centre {c[0]:.4f} {c[1]:.4f}"
              f" {c[2]:.4f} mm")
    print("position  rotary                 |predicted - measured| um   (nominal model)")
    for p in range(len(dev)):
        rot = " ".join(f"{c}{math.degrees(v):.3f}" for c, v in
                       zip(letters, res.spheres.rotary[p], strict=True))
        first = int(np.argmax(res.spheres.setup == res.spheres.setup[p]))
        label = (f"{p + 1:2d}" if S == 1 else
                 f"{res.spheres.setup[p] + 1}.{p - first + 1:<2d}")
        print(f"  {label}     {rot:22s} {dev[p]:8.2f}          ({nom[p]:.2f})")
    print(f"RMS {np.sqrt(np.mean(dev ** 2)):.2f} um, max {dev.max():.2f} um with the map;"
          f" nominal machine: RMS {np.sqrt(np.mean(nom ** 2)):.2f} um, max {nom.max():.2f} um")


@calibrate_app.command("simulate")
@user_errors
def simulate_cmd(
    program: Annotated[Path, typer.Argument(help="probing program (from calibrate plan)")],
    machine: MachineOpt,
    truth: Annotated[Path, Opt(help="the true machine's error map")],
    sphere: Annotated[str, Opt(help="true sphere centre X,Y,Z (mm, workpiece frame)")],
    sphere_diameter: Annotated[float, Opt(help="true sphere diameter, mm")],
    stylus_diameter: Annotated[float, Opt(help="true stylus ball diameter, mm")],
    output: OutputOpt = None,
    repeatability: Annotated[float, Opt(help="probe repeatability, um (1 sigma)")] = 1.0,
    seed: Annotated[int, Opt(help="seed of the probe noise")] = 0,
    probe_length: ProbeLengthOpt = None,
) -> None:
    """Run a probing program on a simulated true machine and write the result file the
    control would write (in its own format)."""
    from postproc.calibrate.results import format_results
    from postproc.calibrate.simulate import TrueSetup, run_program
    from postproc.compensate import load_error_map
    from postproc.machine import load_machine

    m = load_machine(machine)
    text = _text(program)
    setup = TrueSetup(load_error_map(truth, m), _vector(sphere, "--sphere"),
                      0.5 * (sphere_diameter + stylus_diameter), repeatability * 1e-3, seed)
    length = m.tool_length if probe_length is None else probe_length
    try:
        run = run_program(m, text, m.controller.dialect, setup, length)
    except ValueError as err:
        raise UserError(f"{program}: {err}") from None
    for line, what in run.violations:
        print(f"{program}:{line}: warning: unsafe move: {what}", file=sys.stderr)
    write_output(format_results(m.controller.dialect, m, run.touches, run.rotary_words),
                 output)
    print(f"simulated {len(run.touches)} touches", file=sys.stderr)


@calibrate_app.command("verify")
@user_errors
def verify_cmd(
    program: Annotated[Path, typer.Argument(help="probing program (from calibrate plan)")],
    machine: MachineOpt,
    sphere: Annotated[str, Opt(help="sphere centre X,Y,Z (mm, workpiece frame)")],
    sphere_diameter: Annotated[float, Opt(help="sphere diameter, mm")],
    stylus_diameter: Annotated[float, Opt(help="stylus ball diameter, mm")],
    dialect: Annotated[str | None, Opt(help="the program's dialect; default: the"
                                       " profile's")] = None,
    probe_length: ProbeLengthOpt = None,
    up: Annotated[str | None, Opt(help="direction stem -> sphere centre X,Y,Z;"
                                  " default: along the table axis")] = None,
    stem_diameter: Annotated[float | None, Opt(help="stem diameter, mm; default 0.4 x the"
                                               " sphere diameter")] = None,
    table: Annotated[float | None, Opt(help="distance from the sphere centre down to the"
                                       " table along the stem, mm; default 2 x the"
                                       " sphere diameter")] = None,
    table_radius: Annotated[float | None, Opt(help="radius of the table judged about the"
                                              " stem, mm; default 2 x the sphere"
                                              " diameter")] = None,
    max_overtravel: Annotated[float, Opt(help="largest programmed travel of a probing"
                                         " move inside the contact distance, mm")] = 3.0,
    top: Annotated[int, Opt(help="list this many worst moves")] = 10,
    report_only: Annotated[bool, Opt(help="exit 0 whatever the result")] = False,
) -> None:
    """Simulate a probing program block by block (the control model of postproc verify)
    and judge every move against the sphere, its stem and the table: probing moves may
    enter the contact zone only along their touch direction, no other move at all."""
    from postproc.calibrate.program import DIALECTS
    from postproc.calibrate.verify import reference, report_probing, verify_probing
    from postproc.machine import load_machine

    m = load_machine(machine)
    if dialect is not None and dialect not in DIALECTS:
        raise UserError(f"--dialect: one of {', '.join(DIALECTS)}, not {dialect!r}")
    if not (sphere_diameter > 0 and stylus_diameter > 0):
        raise UserError("--sphere-diameter and --stylus-diameter must be positive")
    ref = reference(m, _vector(sphere, "--sphere"), sphere_diameter, stylus_diameter,
                    None if up is None else _vector(up, "--up"), stem_diameter, table,
                    table_radius, max_overtravel)
    text = _text(program)
    length = m.tool_length if probe_length is None else probe_length
    safety = verify_probing(m, text, ref, length, dialect, source=str(program))
    print(f"program: {program} ({dialect or m.controller.dialect}, machine {m.name},"
          f" probe length {length:g} mm)")
    ok = report_probing(safety, ref, top=top)
    if not ok and not report_only:
        raise typer.Exit(1)


import_app = typer.Typer(
    help="Import error data from metrology software into an error map (merged into"
    " --base-map).", no_args_is_help=True, add_completion=False,
    pretty_exceptions_enable=False)
calibrate_app.add_typer(import_app, name="import")
BaseOpt = Annotated[Path | None, Opt("--base-map", help="map to merge into (its other"
                                     " blocks are kept)")]


def _write_merged(m, base_path: Path | None, add, output: Path | None, what: str) -> None:
    from postproc.calibrate.importers import merge
    from postproc.compensate.errormap import empty_map
    from postproc.compensate.mapfile import format_error_map

    base = _load_base(base_path, m) or empty_map(m)
    write_output(format_error_map(merge(base, add), m, [what]), output)


def _text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path} not found") from None
    except UnicodeDecodeError as err:
        raise UserError(f"{path}: not a text file ({err.reason})") from None


@import_app.command("isg")
@user_errors
def import_isg(
    source: Annotated[Path, typer.Argument(help="ISG CSV file (ISG kernel / TwinCAT"
                                           " volumetric compensation)")],
    machine: MachineOpt,
    output: OutputOpt = None,
    base_map: BaseOpt = None,
) -> None:
    """Read an ISG CSV error file."""
    from postproc.calibrate.importers import read_isg
    from postproc.machine import load_machine

    m = load_machine(machine)
    add = read_isg(_text(source), str(source), m)
    _write_merged(m, base_map, add, output, f"imported from ISG CSV {source}")


@import_app.command("columns")
@user_errors
def import_columns(
    source: Annotated[Path, typer.Argument(help="CSV table (e.g. a laser interferometer's"
                                           " export)")],
    machine: MachineOpt,
    axis: Annotated[str, Opt(help="the measured axis letter")],
    position: Annotated[str, Opt(help="header of the axis-position column (mm or deg)")],
    column: Annotated[list[str], Opt(help="ERROR=HEADER, e.g. 'EXX=Deviation'; repeat")],
    output: OutputOpt = None,
    base_map: BaseOpt = None,
    length_unit: Annotated[str, Opt(help="unit of the length values: mm, um, m")] = "mm",
    angle_unit: Annotated[str, Opt(help="unit of the angle values: rad, mrad, urad, deg,"
                                   " arcsec")] = "rad",
    sign: Annotated[str, Opt(help="actual-nominal (error) or nominal-actual"
                             " (correction)")] = "actual-nominal",
) -> None:
    """Read a column-mapped CSV table of one axis's component errors."""
    from postproc.calibrate.importers import read_columns
    from postproc.machine import load_machine

    m = load_machine(machine)
    mapping = {}
    for item in column:
        if "=" not in item:
            raise UserError(f"--column {item!r}: use ERROR=HEADER, e.g. EXX=Deviation")
        name, head = item.split("=", 1)
        mapping[name.strip()] = head.strip()
    add = read_columns(_text(source), str(source), m, axis.upper(), position, mapping,
                       length_unit, angle_unit, sign)
    _write_merged(m, base_map, add, output, f"imported from {source} (axis {axis})")
