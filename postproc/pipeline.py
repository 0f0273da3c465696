"""The four stages, called in order: parse -> kinematics -> compensate -> emit."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from postproc.diagnostics import Diagnostics

# File name extension of a program, by controller dialect (for batch output).
PROGRAM_SUFFIX = {"heidenhain": ".h", "sinumerik": ".mpf", "fanuc": ".nc", "linuxcnc": ".ngc"}

# Names of the stages, in order, as they appear in RunResult.seconds.
STAGES = ("parse", "kinematics", "compensate", "emit")

# Peak memory of a run per CL point (pose), bytes: 0.9-1.3 kB measured at 0.2-1 M poses
# with and without a map (docs/performance.md, third session); the run holds every pose.
BYTES_PER_POSE = 1_100


@dataclass(frozen=True)
class RunOptions:
    policy: str = "default"  # "default", "lenient" or "strict" (unknown statements)
    arc_convention: str | None = None  # "nx" (clockwise about the axis) or "rhr"
    normalize_axes: bool = False
    msys: str = "first"  # NX MSYS: "first" (program frame) or "absolute"
    tool_length: float | None = None  # mm; None: the profile's
    errors: Path | None = None  # error map to compensate against
    optimizer: str = "newton"
    seed: int = 0
    tools: Path | None = None  # tool table CSV (tool,length): issue 8 tool lengths
    spindle: float | None = None  # rpm when the CL file starts no spindle
    tool: int | None = None  # the tool in the spindle when the CL file loads none
    window: int | None = None  # CL poses per window (postproc/windowed.py); None: whole


@dataclass
class RunResult:
    """A whole run: the program, the arrays it was made from, and seconds per stage."""

    program: str
    toolpath: object  # parse.records.Toolpath
    joints: object  # kinematics.records.JointPath (compensated when a map was given)
    seconds: dict[str, float] = field(default_factory=dict)  # wall, by STAGES name
    cpu_seconds: dict[str, float] = field(default_factory=dict)  # this process's CPU time
    nominal: object = None  # kinematics.records.JointPath before compensation
    report: object = None  # compensate's report (None without a map)
    # lowest and highest word of each axis letter in the program's blocks (mm / degrees as
    # written, transitions and machine-coordinate retracts included; emit.check)
    axis_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    parsed: object = None  # parse.records.Toolpath as read, before linearisation
    # a windowed run's figures (windowed.run_windows): its program's lines, refined poses
    # and cycle time, summed window by window; ``program`` is None when it was streamed
    figures: dict | None = None


def load_setup(machine_spec: str, options: RunOptions):
    """The machine profile and the error map (or None) of a run, loaded once."""
    from postproc.machine import load_machine

    machine = load_machine(machine_spec)
    if options.errors is None:
        return machine, None
    from postproc.compensate import load_error_map

    return machine, load_error_map(options.errors, machine)


def post_process_full(cl_path: Path | str, machine, error_map, options: RunOptions,
                      diag: Diagnostics, *, text: str | None = None,
                      on_stage: Callable[[str], None] | None = None,
                      settings=None) -> RunResult:
    """Read ``cl_path`` (or parse ``text``, reported under the name ``cl_path``), solve it
    on ``machine``, compensate it against ``error_map`` (if not None), emit the program.

    ``on_stage(name)`` is called as each stage of STAGES starts (for progress).
    ``settings``: ``PopulationSettings`` of QHGA/GA/PSO (None: the defaults ``run``
    uses; set by ``postproc report --population/--generations`` and the dialog)."""
    from postproc.emit import emit_program
    from postproc.emit.check import check_compensation, check_program, check_toolpath
    from postproc.emit.tooltable import known_tool_lengths, program_tool_length, read_tool_table
    from postproc.kinematics import linearize, solve_joints
    from postproc.parse import parse_text, read_toolpath

    seconds: dict[str, float] = {}
    cpu: dict[str, float] = {}
    started: list = []  # [(name, perf_counter, process_time)] of the running stage

    def stage(name: str | None) -> None:
        now, now_cpu = time.perf_counter(), time.process_time()
        if started:
            seconds[started[0][0]] = now - started[0][1]
            cpu[started[0][0]] = now_cpu - started[0][2]
            started.clear()
        if name is not None:
            started.append((name, now, now_cpu))
            if on_stage is not None:
                on_stage(name)

    stage("parse")
    read_opts = dict(diag=diag, **_read_options(options))
    if text is None:
        toolpath = read_toolpath(cl_path, **read_opts)
    else:
        toolpath = parse_text(text, str(cl_path), **read_opts)
    toolpath = with_default_tool(toolpath, options.tool)
    check_toolpath(toolpath, machine)
    warn_memory(len(toolpath), toolpath.source, diag)
    parsed = toolpath
    stage("kinematics")
    table = read_tool_table(options.tools) if options.tools is not None else None
    lengths = known_tool_lengths(toolpath, table, options.tool_length)
    length = program_tool_length(machine, toolpath, lengths, options.tool_length)
    if options.window:
        done = _windowed(machine, toolpath, error_map, options, diag, length, lengths)
        if done is not None:
            program, figures = done
            stage(None)
            return _windowed_result(machine, program, toolpath, figures, seconds, cpu)
    joints = solve_joints(machine, toolpath, diag=diag, tool_length=length)
    toolpath, joints = linearize(machine, toolpath, joints, diag=diag)
    for key in ("solved_rows", "unwrapped"):  # linearisation's, no longer needed
        joints.meta.pop(key, None)
    joints.meta.update(tool_lengths=lengths, **_spindle_meta(options))
    nominal, report = joints, None
    stage("compensate")
    if error_map is not None:
        from postproc.compensate import compensate_joints, jitnewton

        with jitnewton.run_size(len(toolpath), announce=diag.note):
            joints, report = compensate_joints(
                machine, error_map, toolpath, joints,
                optimizer=options.optimizer, seed=options.seed, diag=diag,
                settings=settings,
            )
        check_compensation(machine, toolpath, nominal.joints, joints.joints, report)
    stage("emit")
    program = emit_program(machine, toolpath, joints, diag=diag)
    ranges = check_program(program, machine, toolpath, joints)
    stage(None)
    return RunResult(program, toolpath, joints, seconds, cpu, nominal=nominal, report=report,
                     axis_ranges=ranges, parsed=parsed)


def _read_options(options: RunOptions) -> dict:
    """The reader's keyword options of a run."""
    return dict(policy=options.policy, arc_convention=options.arc_convention,
                normalize_axes=options.normalize_axes, msys=options.msys)


def _spindle_meta(options: RunOptions) -> dict:
    """What the emitter takes from the options into the joints' meta: the default
    spindle speed and what a feed move with the spindle stopped is."""
    return dict(spindle=options.spindle,
                spindle_check="warn" if options.policy == "lenient" else "error")


def _windowed(machine, toolpath, error_map, options: RunOptions, diag: Diagnostics,
              length: float, lengths: dict) -> tuple[str, dict] | None:
    """The program written window by window (``postproc/windowed.py``), or None (with a
    note) where the run goes whole: a map to compensate against with a population
    optimizer, or windows that cannot give the whole run's bytes."""
    from postproc.windowed import WindowMismatch, windowed_program

    why = (f"compensation with {options.optimizer} is not windowed (newton is)"
           if error_map is not None and options.optimizer != "newton" else None)
    if why is None:
        pieces: list[bytes] = []
        meta = dict(tool_lengths=lengths, **_spindle_meta(options))
        told = diag.buffer()  # told once the windows are done (else the whole run's)
        try:
            figures = windowed_program(machine, toolpath, diag=told, tool_length=length,
                                       meta=meta, write=pieces.append, window=options.window,
                                       error_map=error_map)
        except WindowMismatch as err:
            why = str(err)
        else:
            diag.take(told)
            return b"".join(pieces).decode("utf-8"), figures
    diag.note(f"--window-poses: the path is posted whole ({why})")
    return None


def _windowed_result(machine, program: str, toolpath, figures: dict, seconds: dict,
                     cpu: dict) -> RunResult:
    """The RunResult of a windowed run: its joints are the lowest and highest value of
    every axis (what the run summary reads of them)."""
    from postproc.kinematics.records import JointPath

    k = machine.k
    q = (np.vstack([figures["low"], figures["high"]]) if figures["low"] is not None
         else np.zeros((0, k)))
    joints = JointPath(q, machine.letters, tuple(bool(x) for x in machine.rotary_mask),
                       np.zeros(len(q), bool), np.zeros(len(q), bool), 0.0, {})
    return RunResult(program, toolpath, joints, seconds, cpu, nominal=joints,
                     report=figures.get("report"), axis_ranges=figures.get("ranges", {}),
                     parsed=toolpath, figures=figures)


def post_stream(cl_path: Path, machine, options: RunOptions, diag: Diagnostics,
                write: Callable[[bytes], None], error_map=None, progress=None) -> RunResult:
    """Post ``cl_path`` window by window without its toolpath whole (``postproc/
    stream.py``: two passes over the file), passing the program to ``write``. Raises
    ``windowed.WindowMismatch`` where the run must go whole (the caller drops what was
    written, and runs ``post_process_full``). ``error_map``: compensated with newton;
    ``progress``: ``progress.pose_bar``'s, or None."""
    from postproc import windowed
    from postproc.emit.tooltable import known_tool_lengths, program_tool_length, read_tool_table
    from postproc.stream import stream_program

    started = time.perf_counter(), time.process_time()
    table = read_tool_table(options.tools) if options.tools is not None else None

    def tool_lengths(skeleton):
        lengths = known_tool_lengths(skeleton, table, options.tool_length)
        return lengths, program_tool_length(machine, skeleton, lengths, options.tool_length)

    skeleton, figures = stream_program(
        Path(cl_path), machine, read_options=_read_options(options), diag=diag, tool=options.tool,
        tool_lengths=tool_lengths, meta=_spindle_meta(options), write=write,
        window=options.window or windowed.WINDOW_POSES, margin=windowed.MARGIN,
        error_map=error_map, progress=progress)
    seconds = {"stream": time.perf_counter() - started[0]}
    cpu = {"stream": time.process_time() - started[1]}
    return _windowed_result(machine, None, skeleton, figures, seconds, cpu)


def post_process(cl_path: Path, machine, error_map, options: RunOptions,
                 diag: Diagnostics) -> str:
    """Read ``cl_path``, solve it on ``machine``, compensate it against ``error_map``
    (if not None), and return the G-code program."""
    return post_process_full(cl_path, machine, error_map, options, diag).program


def run_file(cl_path: Path, machine_spec: str, options: RunOptions, diag: Diagnostics) -> str:
    """``post_process`` for a machine given by bundled name or TOML path."""
    machine, error_map = load_setup(machine_spec, options)
    return post_process(cl_path, machine, error_map, options, diag)


def with_default_tool(toolpath, tool: int | None):
    """``toolpath`` with a tool change to ``tool`` before its first move when the CL file
    loads no tool (``--tool``); unchanged otherwise."""
    from dataclasses import replace

    from postproc.parse.records import ToolChange

    if tool is None or any(isinstance(e, ToolChange) for e in toolpath.events):
        return toolpath
    line = int(toolpath.lines[0]) if len(toolpath) else 1
    return replace(toolpath, events=(ToolChange(0, line, int(tool)), *toolpath.events))


def memory_available() -> int | None:
    """Bytes of memory the system can give now (Linux ``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def warn_memory(poses: int, source: str, diag: Diagnostics) -> None:
    """Warn before the long stages when a run of ``poses`` CL points will likely need
    more memory at its peak than the system has available now (BYTES_PER_POSE)."""
    from postproc.diagnostics import Location

    need = poses * BYTES_PER_POSE
    if need < 256 << 20:  # small runs: not worth a look
        return
    available = memory_available()
    if available is not None and need > available:
        diag.warn(f"this CL file has {poses:,} points: posting it needs about "
                  f"{need / 1e9:.1f} GB of memory at the peak and {available / 1e9:.1f} GB "
                  "is available now, so it may run out; split the file at a tool change "
                  "if it does", Location(source))
