"""The probing program of a Plan in the machine's dialect.

A program is a list of ``Move`` (dialect-free) turned into text by ``format_program``.
Its frame and every block between the touches come from the emitter of ``postproc run``
(``postproc/emit``), with the profile's ``[controller]`` and ``[motion]`` settings: the
header and footer, the safe start (``transitions.start_lines``), the tool call
(``transitions.tool_call_lines``), and the ``TransitionPlanner`` (safe-programs rules 2,
3 and 6, ../shared/reference/safe-transitions.md): before the tool call and between
rotary positions retract along the tool axis by ``retract_distance``, then to the
machine-coordinate safe position (``machine_retract``, ``home_z``; the length
compensation cancelled there); turn the rotary axes alone, position X Y, descend in Z
(the length compensation applied on that move) to ``retract_distance`` above the first
touch; at the end retract and turn the rotary axes home (``home_rotaries``). Block
numbers are the profile's as well.

Each touch: positioning feed to the point above its start (at the clearance height along
the tool axis), down to the start, the control's probing move (LinuxCNC ``G38.2``,
Fanuc ``G31``, Sinumerik ``MEAS=1``, Heidenhain ``TCH PROBE 4`` MEASURING IN 3-D), the
control's own record of the trigger position (LinuxCNC ``PROBEOPEN`` log, Fanuc
``DPRNT`` of #5061.., Sinumerik ``WRITE`` of $AA_MM / $AA_MW, Heidenhain Q parameters
printed by ``FN 16: F-PRINT`` at the end), a rapid back to the start and up again.
The files are described in docs/calibration.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from postproc.calibrate.design import Plan
from postproc.calibrate.geometry import linear_index, rotary_index, tip_axis
from postproc.diagnostics import UserError

DIALECTS = ("linuxcnc", "fanuc", "sinumerik", "heidenhain")
SUFFIX = {"heidenhain": ".h", "sinumerik": ".mpf", "fanuc": ".nc", "linuxcnc": ".ngc"}
# Fanuc O number of the probing program: an ordinary program number (O1-O7999), not a
# part program's default (1000). Not O9001: O8000-O9999 are the edit-protected ranges
# (parameter 3202 NE8/NE9), and O9001-O9009 are the custom macros that M codes call
# (parameters 6071-6079), where a machine builder's macro may live (docs/calibration.md).
PROGRAM_NUMBER = 7001


@dataclass(frozen=True)
class Move:
    """One step of the program: ``kind`` rapid, feed or probe (a block of the touches),
    or approach, retract or end (the planner's transition to, from or after the touches
    at ``joints``); the joint values after it (k,) mm / rad; the output-order axes it
    writes; feed mm/min; for a probe move its 1-based touch number."""

    kind: str
    joints: np.ndarray
    axes: tuple[int, ...] = ()
    feed: float = 0.0
    touch: int = 0
    comment: str = ""


def plan_moves(plan: Plan) -> list[Move]:
    """Every step of the probing program of ``plan``: per rotary position the approach,
    its touches and the retract (the last one: the end)."""
    machine = plan.machine
    lin = tuple(int(i) for i in linear_index(machine))
    probe = plan.probe
    moves: list[Move] = []
    touch = 0
    P, m = plan.normals.shape[:2]
    for p in range(P):
        deg = " ".join(f"{machine.axes[j].letter}{math.degrees(v):.3f}"
                       for j, v in zip(rotary_index(machine), plan.rotary[p], strict=True))
        moves.append(Move("approach", plan.joints[p, 0, 0],
                          comment=f"position {p + 1} of {P}: {deg}"))
        for t in range(m):
            above, start, end = plan.joints[p, t]
            touch += 1
            pole = bool(np.allclose(above, start, atol=1e-9))
            moves.append(Move("feed", above, lin, probe.position_feed))
            if not pole:
                moves.append(Move("feed", start, lin, probe.position_feed))
            moves.append(Move("probe", end, lin, probe.probe_feed, touch))
            moves.append(Move("rapid", start, lin))
            if not pole:
                moves.append(Move("rapid", above, lin))
        moves.append(Move("end" if p == P - 1 else "retract", moves[-1].joints))
    return moves


# --- formatting ----------------------------------------------------------------------


def _num(value: float, decimals: int, plus: bool = False) -> str:
    from postproc.emit.numfmt import format_fixed

    return format_fixed(value, decimals, sign=plus)


def rotary_text(machine, q: np.ndarray, dialect: str) -> str:
    """The rotary words of ``q`` as the result lines of the tagged dialects show them
    (degrees, 3 decimals; Heidenhain with a sign)."""
    return " ".join(machine.axes[j].letter + _num(math.degrees(q[j]), 3,
                                                  plus=dialect == "heidenhain")
                    for j in rotary_index(machine))


def result_variable(machine) -> str:
    """Sinumerik: $AA_MM (machine coordinates) when the joints are machine coordinates
    (tool length in the kinematics), else $AA_MW (workpiece coordinates)."""
    return "$AA_MM" if machine.has_tool_rotary else "$AA_MW"


def probe_setup(machine, dialect: str | None = None):
    """The emitter's OutputSetup for the probing program: the profile's ``[controller]``
    (``dialect`` instead of its own if given) in joint output, the axes in profile
    order. The program's axis words are joints, whatever the profile's output mode."""
    from postproc.emit.setup import resolve_setup

    ctrl = machine.controller
    update = {"output_mode": "joint"} | ({"dialect": dialect} if dialect else {})
    joint = machine.model_copy(update={"controller": ctrl.model_copy(update=update)})
    return resolve_setup(joint, tuple(machine.letters), tuple(bool(r) for r in
                                                              machine.rotary_mask))


def format_program(plan: Plan, moves: list[Move], dialect: str, *, name: str = "CALIB",
                   result_file: str = "calib_result.txt", tool: int = 1,
                   number: int = PROGRAM_NUMBER) -> tuple[str, str | None]:
    """(program text, Heidenhain F-PRINT format file text or None)."""
    from postproc.emit.events import axis_words, motion_line
    from postproc.emit.numfmt import format_fixed
    from postproc.emit.program import is_numbered, number_blocks, program_frame
    from postproc.emit.transitions import (
        TransitionPlanner,
        length_by_word,
        start_lines,
        tool_call_lines,
        unmark,
    )

    if dialect not in DIALECTS:
        raise UserError(f"unknown dialect {dialect!r}")
    machine = plan.machine
    setup = probe_setup(machine, dialect)
    lin = linear_index(machine)
    linear = ~np.asarray(setup.rotary)
    letters = [machine.axes[j].letter for j in lin]
    rows = np.array([mv.joints for mv in moves], dtype=float)
    values = rows.copy()
    values[:, ~linear] = np.degrees(rows[:, ~linear])
    _, axes = tip_axis(machine, rows, plan.probe.probe_length)
    planner = TransitionPlanner(setup, machine, rows, axes, plan.probe.probe_length, values)
    head = (f"postproc calibrate plan: machine {machine.name}, sphere"
            f" {' '.join(f'{v:.3f}' for v in plan.probe.sphere)} D{plan.probe.sphere_diameter:g},"
            f" stylus D{plan.probe.stylus_diameter:g}, {plan.rotary.shape[0]} positions,"
            f" {plan.touch_count} touches, condition {plan.condition:.1f}")

    def comment(text: str) -> list[str]:
        return [setup.dialect.comment(text)] if setup.comments else []

    def feed(value: float) -> str:
        return "F" + format_fixed(value, setup.feed_decimals, point=setup.point,
                                  strip_zeros=setup.feed_strip)

    header, footer = program_frame(setup, name, number)
    if dialect == "sinumerik":  # definitions before the first statement
        first = next((i for i, line in enumerate(header) if is_numbered(setup, line)),
                     len(header))
        header.insert(first, "DEF INT _CALERR")
    L = header + start_lines(setup) + comment(head)
    L += planner.retract(None, [], False, tool) + tool_call_lines(setup, tool)
    planner.length_cancelled = False  # the tool call's D1 applies the length
    L += {"linuxcnc": [f"(PROBEOPEN {result_file})"], "fanuc": ["POPEN"]}.get(dialect, [])
    fmt_lines: list[str] = []
    var = result_variable(machine)
    length = False
    for i, mv in enumerate(moves):
        if mv.kind == "approach":
            L += comment(mv.comment)
            L += planner.approach(i, tool, [], setup.tool_length_offset)
            length = length_by_word(setup)
            continue
        if mv.kind in ("retract", "end"):
            if mv.kind == "end":
                L += {"linuxcnc": ["(PROBECLOSE)"], "fanuc": ["PCLOS"], "heidenhain": [
                    f"FN 16: F-PRINT TNC:\\{name}.A / TNC:\\{result_file}"]}.get(dialect, [])
                L += planner.end(i, [], length, tool)
            else:
                L += planner.retract(i, [], length, tool)
            length = False
            continue
        if mv.kind != "probe":
            L.append(motion_line(setup, values[i], mv.kind == "rapid",
                                 mv.feed if mv.kind == "feed" else None, linear))
            continue
        words, t = axis_words(setup, values[i], linear), mv.touch
        if dialect == "linuxcnc":
            L.append(f"G38.2 {words} {feed(mv.feed)}")
        elif dialect == "fanuc":
            L.append(f"G31 {words} {feed(mv.feed)}")
            L.append(f"#100={t}")
            cols = "*".join(f"{c}#{5061 + j}[44]" for j, c in enumerate(machine.letters))
            L.append(f"DPRNT[T#100[30]*{cols}]")
        elif dialect == "sinumerik":
            L.append(f"MEAS=1 G1 {words} {feed(mv.feed)}")
            L.append("STOPRE")
            parts = "".join(f'<<" {c}"<<{var}[{c}]' for c in letters)
            rot = rotary_text(machine, mv.joints, dialect)
            L.append(f'WRITE(_CALERR,"{result_file}","T{t}"{parts}<<" {rot}")')
        else:
            d = rows[i, lin] - rows[i - 1, lin]
            dist = float(np.linalg.norm(d))
            u = d / dist
            L += ["TCH PROBE 4.0 MEASURING IN 3-D", "TCH PROBE 4.1 Q1",
                  "TCH PROBE 4.2 " + " ".join(f"I{c}{_num(v, 4, plus=True)}"
                                              for c, v in zip(letters, u, strict=True)),
                  f"TCH PROBE 4.3 DIST{_num(dist, 3, plus=True)} {feed(mv.feed)}"
                  f" MB{_num(dist, 3, plus=True)} REFERENCE SYSTEM:0"]
            base = 3 * (t - 1)
            L += [f"FN 0: QR{base + n} =+Q{1 + n}" for n in range(3)]
            rot = rotary_text(machine, mv.joints, dialect)
            fields = " ".join(f"{c}%10.4LF" for c in letters)
            params = ", ".join(f"QR{base + n}" for n in range(3))
            fmt_lines.append(f'"T{t} {rot} {fields}", {params};')
    L, _ = number_blocks(setup, unmark(L) + footer)
    fmt = "\n".join(fmt_lines) + "\n" if dialect == "heidenhain" else None
    return "\n".join(L) + "\n", fmt


@dataclass(frozen=True)
class ProbingProgram:
    """What ``calibrate plan`` writes: the program text, the Heidenhain F-PRINT format
    file (else None), and the moves found unsafe on the nominal machine ((line, what);
    empty for a program to write)."""

    text: str
    format_file: str | None
    violations: list


def probing_program(plan: Plan, dialect: str | None = None, *, name: str = "CALIB",
                    result_file: str = "calib_result.txt", tool: int = 1,
                    number: int = PROGRAM_NUMBER) -> ProbingProgram:
    """The probing program of ``plan`` in ``dialect`` (default: the profile's), checked
    on the nominal machine (``unsafe_lines``)."""
    dialect = dialect or plan.machine.controller.dialect
    text, fmt = format_program(plan, plan_moves(plan), dialect, name=name,
                               result_file=result_file, tool=tool, number=number)
    return ProbingProgram(text, fmt, unsafe_lines(plan, text, dialect))


def unsafe_lines(plan: Plan, text: str, dialect: str) -> list[tuple[int, str]]:
    """(line number, what) of the moves of the probing program ``text`` that would be
    unsafe on the nominal machine with the sphere where the plan has it, the program's
    own check before it is written: the program read back and run as ``calibrate
    simulate`` runs it (simulate.run_program), then simulated block by block by the
    control model of ``postproc verify`` and judged against the sphere as ``calibrate
    verify`` judges it (calibrate/verify.py, its default stem and table)."""
    from postproc.calibrate.simulate import TrueSetup, run_program
    from postproc.calibrate.verify import reference, verify_probing
    from postproc.compensate.errormap import empty_map

    machine = plan.machine
    probe = plan.probe
    setup = TrueSetup(empty_map(machine), probe.sphere, probe.rho, 0.0)
    out = run_program(machine, text, dialect, setup, probe.probe_length).violations
    ref = reference(machine, probe.sphere, probe.sphere_diameter, probe.stylus_diameter,
                    probe.up)
    safety = verify_probing(machine, text, ref, probe.probe_length, dialect)
    out += [(f.line, f"{f.what} (calibrate verify)") for f in safety.findings]
    return sorted(out, key=lambda v: v[0])


def unsafe_positions(plan: Plan, dialect: str) -> list[int]:
    """Indices of the rotary positions of ``plan`` whose moves the program's checks
    (``unsafe_lines``) refuse in ``dialect``: the position the machine is at, or turns
    to, on each refused line (the turn home at the end: the last position)."""
    from postproc.calibrate.geometry import rotary_index
    from postproc.calibrate.readprobe import read_probe_program

    text, _ = format_program(plan, plan_moves(plan), dialect)
    bad = unsafe_lines(plan, text, dialect)
    if not bad:
        return []
    prog = read_probe_program(text, plan.machine, dialect,
                              probe_length=plan.probe.probe_length)
    rot = prog.joints[:, rotary_index(plan.machine)]
    out = set()
    for line, _ in bad:
        rows = np.flatnonzero(prog.line <= line)
        here = rot[rows[-1]] if rows.size else np.full(rot.shape[1], np.nan)
        d = np.angle(np.exp(1j * (plan.rotary - here)))
        match = np.flatnonzero(np.all(np.abs(d) < 1e-5, axis=1))
        out.add(int(match[0]) if match.size else plan.rotary.shape[0] - 1)
    return sorted(out)
