"""Windowed runs (``postproc/windowed.py``) give the whole run's program byte for byte,
or refuse (WindowMismatch) and the pipeline posts the path whole."""

from __future__ import annotations

from pathlib import Path

import pytest

from postproc.diagnostics import Diagnostics, UserError
from postproc.emit.tooltable import known_tool_lengths, program_tool_length
from postproc.parse import read_toolpath
from postproc.pipeline import RunOptions, load_setup, post_process_full, with_default_tool
from postproc.windowed import WindowMismatch, windowed_program

from helpers import (
    BUNDLED,
    CORPUS,
    SAMPLES,
    drilled_plate,
    every_corpus_file,
    need_corpus,
    run_cli,
    whole_program,
)


def _windowed(path: Path, machine_name: str, window: int, margin: int):
    """(whole program, windowed program or None where refused, number of windows);
    None for the whole when the file does not post on the machine. The windowed run's
    warnings and notes are asserted to be the whole run's."""
    machine, whole, told = whole_program(path, machine_name)
    if whole is None:
        return None, None, 0
    diag = Diagnostics(quiet=True)
    toolpath = with_default_tool(read_toolpath(path, diag=diag), None)
    lengths = known_tool_lengths(toolpath, None, None)
    length = program_tool_length(machine, toolpath, lengths, None)
    meta = dict(tool_lengths=lengths, spindle=None, spindle_check="error")
    pieces: list[bytes] = []
    try:
        figures = windowed_program(machine, toolpath, diag=diag, tool_length=length,
                                   meta=meta, write=pieces.append, window=window,
                                   margin=margin)
    except WindowMismatch:
        return whole, None, 0
    assert diag.messages == told, path.name
    return whole, b"".join(pieces).decode("utf-8"), figures["windows"]


@pytest.mark.parametrize("machine", BUNDLED)
@pytest.mark.parametrize("sample", sorted(p.name for p in SAMPLES.glob("*.cls")))
@pytest.mark.parametrize("window,margin", [(3, 3), (5, 16), (40, 3)])
def test_samples_in_windows_equal_the_whole_run(sample, machine, window, margin):
    whole, got, _ = _windowed(SAMPLES / sample, machine, window, margin)
    if whole is not None and got is not None:
        assert got == whole


@pytest.mark.parametrize("machine", ["generic-3axis", "hermle-c42", "xyzac-trt", "grob-g550"])
def test_corpus_in_windows_equal_the_whole_run(machine):
    need_corpus()
    windowed = 0
    for path in every_corpus_file():
        whole, got, windows = _windowed(path, machine, 7, 4)
        if whole is None or got is None:
            continue
        assert got == whole, path.name
        windowed += windows > 1
    assert windowed >= 1  # windows were really cut


def test_a_five_axis_path_is_cut_into_many_windows():
    """The impeller on xyzac-trt (LinuxCNC, inverse-time feeds): a window every few poses,
    no refusal, the same bytes."""
    whole, got, windows = _windowed(SAMPLES / "impeller-5axis.cls", "xyzac-trt", 5, 3)
    assert got is not None
    assert windows > 10
    assert got == whole


def test_a_window_that_does_not_continue_the_one_before_is_refused(monkeypatch):
    """A window unwrapped from other angles than the whole solve's (here a whole turn of
    C off, hermle-c42's C has no limits) writes other rows in the overlap: refused, not
    written."""
    import numpy as np

    import postproc.windowed as windowed

    path = SAMPLES / "impeller-5axis.cls"
    whole, got, windows = _windowed(path, "hermle-c42", 5, 3)
    assert got == whole and windows > 10  # as it is: the same bytes
    real = windowed._unwrapped
    monkeypatch.setattr(windowed, "_unwrapped",
                        lambda machine, joints: real(machine, joints) + [2 * np.pi, 0.0])
    with pytest.raises(WindowMismatch, match="does not continue the one before"):
        _windowed_or_raise(path, "hermle-c42", 5, 3)


def _windowed_or_raise(path: Path, machine_name: str, window: int, margin: int) -> None:
    machine, _ = load_setup(machine_name, RunOptions())
    diag = Diagnostics(quiet=True)
    toolpath = with_default_tool(read_toolpath(path, diag=diag), None)
    lengths = known_tool_lengths(toolpath, None, None)
    windowed_program(machine, toolpath, diag=diag, meta={"tool_lengths": lengths},
                     tool_length=program_tool_length(machine, toolpath, lengths, None),
                     write=lambda data: None, window=window, margin=margin)


def test_cli_window_poses(tmp_path):
    cl = SAMPLES / "impeller-5axis.cls"
    whole = run_cli("run", str(cl), "--machine", "xyzac-trt", "-q")
    windowed = run_cli("run", str(cl), "--machine", "xyzac-trt", "--window-poses", "5")
    assert whole.returncode == 0 and windowed.returncode == 0, windowed.stderr
    assert windowed.stdout == whole.stdout
    assert "posted whole" not in windowed.stderr
    cycles = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine", "generic-3axis",
                     "--window-poses", "5")
    whole_cycles = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine",
                           "generic-3axis")
    assert cycles.returncode == 0 and "posted whole" not in cycles.stderr
    assert (cycles.stdout, cycles.stderr) == (whole_cycles.stdout, whole_cycles.stderr)
    bad = run_cli("run", str(cl), "--machine", "xyzac-trt", "--window-poses", "-1")
    assert bad.returncode != 0 and "--window-poses -1" in bad.stderr
    assert "Traceback" not in bad.stderr


@pytest.mark.parametrize("machine,sample", [
    ("xyzac-trt", "cone-frustum-5axis.cls"), ("grob-g550", "cone-frustum-5axis.cls"),
    ("dmu-65-monoblock", "impeller-5axis.cls"), ("xyzac-trt", "short tables")])
def test_compensated_windows_equal_the_whole_run(machine, sample, tmp_path):
    """The program, the report and every message; "short tables": a map whose X and Y
    tables the path leaves (the clamped poses are counted over the path, not per
    window)."""
    from postproc.compensate import load_error_map
    from postproc.compensate.mapfile import parse_error_map

    errors = tmp_path / "map.csv"
    assert run_cli("errors", "synth", "--machine", machine, "--seed", "5", "-o",
                   str(errors)).returncode == 0
    options = RunOptions(errors=errors, tool_length=120.0)
    mach, _ = load_setup(machine, options)
    error_map = load_error_map(errors, mach)
    if sample == "short tables":
        sample = "cone-frustum-5axis.cls"
        error_map = parse_error_map("X, EXX, EAX\n-10, 2e-3, 1e-5\n10, -1e-3, 3e-5\n#\n"
                                    "Y, EYY\n-5, 0.004\n5, -0.004\n#\nX0C, B0C\n0.02, "
                                    "6e-5\n", "short.csv", mach)
    told = Diagnostics(quiet=True)
    whole = post_process_full(SAMPLES / sample, mach, error_map, options, told)
    diag = Diagnostics(quiet=True)
    windowed = post_process_full(SAMPLES / sample, mach, error_map,
                                 RunOptions(errors=errors, tool_length=120.0, window=6), diag)
    assert not any("posted whole" in m for m in diag.messages)
    assert windowed.figures["windows"] > 3
    assert windowed.program == whole.program
    assert windowed.report.summary() == whole.report.summary()
    assert diag.messages == told.messages
    if error_map.source == "short.csv":
        assert any("corrected pose(s) put the X axis outside" in m for m in told.messages)


def test_a_window_first_row_does_not_count_against_the_line_length():
    """A window's first row states every word (it is cut away); the line-length check
    looks at the rows the window keeps, so a profile whose max_line_length the whole
    program just meets posts the same program in windows."""
    machine, _ = load_setup("xyzac-trt", RunOptions())
    path = SAMPLES / "impeller-5axis.cls"

    def with_limit(limit: int):
        ctrl = machine.controller.model_copy(update={"max_line_length": limit})
        return machine.model_copy(update={"controller": ctrl})

    whole = post_process_full(path, machine, None, RunOptions(), Diagnostics(quiet=True))
    limit = max(len(line) for line in whole.program.splitlines())
    while limit > 40:  # the smallest limit the whole program meets
        try:
            post_process_full(path, with_limit(limit - 1), None, RunOptions(),
                              Diagnostics(quiet=True))
        except UserError:
            break
        limit -= 1
    tight = with_limit(limit)
    diag = Diagnostics(quiet=True)
    got = post_process_full(path, tight, None, RunOptions(window=4), diag)
    assert got.figures is not None and got.figures["windows"] > 10
    assert got.program == whole.program


def test_counted_warnings_and_notes_are_the_whole_run_s(tmp_path):
    """A warning or note that counts (feed moves slowed, points added, arcs written as
    circles) is told once over the whole path in windows: not once per window, and the
    overlaps not counted twice."""
    arc = ["GOTO/160,0,5,0,0,1", "CIRCLE/170,0,5,0,0,1,10", "GOTO/180,0,5,0,0,1"]
    cl = _tilt_passes(tmp_path / "passes.cls", 1.0,
                      arc + [f"GOTO/{180 + 2 * x},0,5,0,0,1" for x in range(1, 9)])
    whole, got, windows = _windowed(cl, "xyzac-trt", 7, 4)  # asserts the messages
    assert whole is not None and got == whole and windows > 5
    _, _, told = whole_program(cl, "xyzac-trt")
    assert any("feed moves slowed" in m for m in told)
    assert any("linearisation added" in m for m in told)
    assert any("CL arcs written as 1 circular blocks" in m for m in told)


def _with_cycles() -> list[Path]:
    """The samples and corpus files with drilling cycles."""
    from postproc.parse.records import MoveKind

    out = []
    for path in [*sorted(SAMPLES.glob("*.cls")), *every_corpus_file()]:
        try:
            toolpath = read_toolpath(path, diag=Diagnostics(quiet=True))
        except UserError:
            continue
        if (toolpath.kinds == MoveKind.CYCLE).any():
            out.append(path)
    return out


@pytest.mark.parametrize("machine", ["generic-3axis", "hermle-c42", "xyzac-trt", "grob-g550"])
def test_drilling_cycles_in_windows_give_the_whole_run_s_program_and_summary(
        machine, monkeypatch, tmp_path):
    """A path with drilling cycles, in windows of 7 poses (seams 4 poses from anything
    that looks across poses), in memory and streamed in pieces of 200 bytes (a cycle
    started in one piece drills in the next): the whole run's program, messages and
    summary (the holes' bottoms in the axis ranges, the cycle time)."""
    import postproc.stream as stream
    import postproc.windowed as windowed
    from postproc.pipeline import post_stream
    from postproc.summary import run_summary

    monkeypatch.setattr(windowed, "MARGIN", 4)
    real = stream.stream_program
    monkeypatch.setattr(stream, "stream_program",
                        lambda *a, **k: real(*a, **dict(k, piece_bytes=200)))
    machine_, _ = load_setup(machine, RunOptions())
    cut = 0
    files = [drilled_plate(tmp_path / "plate.cls"), *_with_cycles()]
    corpus = CORPUS.is_dir()  # (without it: the plate and the drilled sample)
    assert len(files) >= (4 if corpus else 2)
    for path in files:
        whole_diag = Diagnostics(quiet=True)
        try:
            whole = post_process_full(path, machine_, None, RunOptions(), whole_diag)
        except UserError:
            continue
        said = run_summary(whole, machine_, output="x.nc", warnings=0).format()
        diag = Diagnostics(quiet=True)
        got = post_process_full(path, machine_, None, RunOptions(window=7), diag)
        assert not any("posted whole" in m for m in diag.messages), path.name
        assert (got.program, diag.messages) == (whole.program, whole_diag.messages), path.name
        assert run_summary(got, machine_, output="x.nc", warnings=0).format() == said
        out: list[bytes] = []
        diag = Diagnostics(quiet=True)
        streamed = post_stream(path, machine_, RunOptions(window=7), diag, out.append)
        assert b"".join(out).decode("utf-8") == whole.program, path.name
        assert diag.messages == whole_diag.messages, path.name
        assert run_summary(streamed, machine_, output="x.nc", warnings=0).format() == said
        if path.name == "plate.cls":
            assert got.figures["windows"] >= 8 and streamed.figures["windows"] >= 8
        cut += got.figures["windows"] > 1
    # the plate, and a corpus file but on grob-g550 (where they need a tool length)
    assert cut >= 1 + (corpus and machine != "grob-g550")


def test_windows_of_a_long_program_are_scanned_as_the_whole_program(monkeypatch):
    """The program check picks its scan (numba kernel or numpy) by the whole program's
    size, not a window's: the windows of a program above SCAN_JIT_MIN_BYTES go through
    the kernel (a 4 MB window took 0.21 s on the numpy path, 0.009 s in the kernel), and
    the program is the same."""
    import postproc.emit.check as check
    import postproc.windowed as windowed

    path = SAMPLES / "impeller-5axis.cls"
    poses = len(read_toolpath(path, diag=Diagnostics(quiet=True)))
    # the whole program is above the threshold, every window below it
    monkeypatch.setattr(check, "SCAN_JIT_MIN_BYTES", poses * windowed.BYTES_PER_POSE - 1)
    real, calls = check._scan_with_kernel, []

    def kernel(body, *args, **kwargs):
        calls.append(len(body))
        return real(body, *args, **kwargs)

    monkeypatch.setattr(check, "_scan_with_kernel", kernel)
    whole, got, windows = _windowed(path, "xyzac-trt", 40, 8)  # the whole run, then windows
    assert got == whole and windows > 3
    assert len(calls) == 1 + windows and calls[0] > check.SCAN_JIT_MIN_BYTES
    assert max(calls[1:]) < check.SCAN_JIT_MIN_BYTES


def test_moves_not_linearised_are_told_once_over_the_whole_path(monkeypatch):
    """Moves linearisation cannot refine (made up here: three CL lines of the path, two of
    them within a window's overlap with the next) are one warning in windows as in the
    whole run: their count over the windows' own poses and the worst of them."""
    import numpy as np

    import postproc.kinematics as kinematics
    from postproc.kinematics.linearize import warn_unlinearised

    real = kinematics.linearize
    path = SAMPLES / "impeller-5axis.cls"
    lines = np.unique(read_toolpath(path, diag=Diagnostics(quiet=True)).lines)
    chosen = lines[[20, 61, 62]]

    def stuck(machine, toolpath, joints, *, diag, prev=None, index_map=False):
        toolpath, joints = real(machine, toolpath, joints, diag=diag, prev=prev,
                                index_map=index_map)
        bad = np.flatnonzero(np.isin(toolpath.lines, chosen))
        tip = np.asarray(toolpath.lines, float)[bad] / 1000.0  # the last line is the worst
        got = (bad, tip, np.zeros(bad.size), np.asarray(toolpath.lines)[bad])
        if index_map:
            joints.meta["unlinearised"] = got
        else:
            warn_unlinearised(machine, diag, toolpath.source, bad.size, *got[1:])
        return toolpath, joints

    monkeypatch.setattr(kinematics, "linearize", stuck)
    whole, got, windows = _windowed(path, "xyzac-trt", 7, 4)  # asserts the messages
    assert got == whole and windows > 10
    _, _, told = whole_program(path, "xyzac-trt")
    said = [m for m in told if "cannot be linearised" in m]
    assert len(said) == 1 and "3 move(s)" in said[0] and f":{chosen[-1]}:" in said[0]


def test_the_tools_sharing_one_length_are_told_of_the_whole_path(tmp_path):
    """On a machine whose tool-side rotary axis puts the tool length into the axis values,
    a path with two tools gets one warning naming both, as the whole run gives it, though
    each window sees one tool only."""
    cl = drilled_plate(tmp_path / "two-tools.cls", second_tool=True)
    whole, got, windows = _windowed(cl, "grob-g550", 7, 4)  # asserts the messages
    assert whole is not None and got == whole and windows >= 8
    _, _, told = whole_program(cl, "grob-g550")
    assert sum("2 tools (T3, T5) on grob-g550" in m for m in told) == 1


def _tilt_passes(path: Path, off_deg: float, after: list[str] | None = None) -> Path:
    """Three passes that tilt the tool across the C axis, ``off_deg`` from it (near it,
    the linearised moves are short: large inverse-time feeds on xyzac-trt), then the
    statements ``after``."""
    import numpy as np

    lines = ["SPINDL/RPM,8000,CLW", "FEDRAT/MMPM,1000"]
    for rep in range(3):
        for t in np.linspace(-1.0, 1.0, 41):
            axis = np.array([np.sin(np.radians(20 * t)), np.sin(np.radians(off_deg)), 1.0])
            axis /= np.linalg.norm(axis)
            lines.append(f"GOTO/{10 * t + 50 * rep:.4f},{5 * rep:.4f},0.0000,"
                         + ",".join(f"{c:.7f}" for c in axis))
        lines.append(f"GOTO/{50 * rep + 20:.4f},0.0000,5.0000,0.0000000,0.3000000,0.9539392")
    path.write_text("\n".join(lines + (after or [])) + "\n")
    return path


def test_a_window_that_starts_in_inverse_time_is_checked_as_inverse_time(tmp_path):
    """The program check reads the feed mode from the program's words: a window whose
    text starts inside a G93 stretch (LinuxCNC's inverse time on xyzac-trt) must read its
    F words as inverse time, as the whole program's check does (a G93 F58000 is fine; as
    mm/min it is over max_feed, and the windowed run was refused with that error)."""
    cl = _tilt_passes(tmp_path / "inverse.cls", 0.03)
    machine, whole, _ = whole_program(cl, "xyzac-trt")
    assert whole is not None and "G93" in whole and "F58000" in whole
    whole, got, windows = _windowed(cl, "xyzac-trt", 7, 4)
    assert got == whole and windows > 5


def test_a_window_s_check_error_is_the_whole_run_s(tmp_path):
    """A program the check refuses (an inverse-time F over the controller's largest):
    the windowed run refuses it at the same program line, block, word and CL line."""
    cl = _tilt_passes(tmp_path / "too-fast.cls", 0.001)
    machine, _ = load_setup("xyzac-trt", RunOptions())
    errors = []
    for run in (lambda: post_process_full(cl, machine, None, RunOptions(),
                                          Diagnostics(quiet=True)),
                lambda: _windowed_or_raise(cl, "xyzac-trt", 7, 4)):
        try:
            run()
        except UserError as err:
            errors.append((err.where, err.message.split(" [and")[0]))
    assert len(errors) == 2 and errors[0] == errors[1]
    assert errors[0][1].startswith("program line 60 col 50 ('N590 ")


def _micro_moves(path: Path) -> Path:
    """A 3-axis pass of 1 mm moves where every 13th move is 0.0002 mm long (in X alone):
    below the last digit of the program's words, such a move has no block of its own (the
    modal writer leaves an unchanged block out)."""
    lines = ["LOADTL/1", "SPINDL/RPM,8000,CLW", "FEDRAT/MMPM,1000"]
    x = y = 0.0
    for i in range(240):
        micro = i % 13 == 12
        x += 0.0002 if micro else 1.0
        y = 0.5 * (i % 2) if not micro else y
        lines.append(f"GOTO/{x:.4f},{y:.4f},0.0000")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("machine", ["generic-3axis", "hermle-c42"])
def test_seams_are_never_at_a_move_below_the_output_resolution(tmp_path, machine):
    """A seam is a pose whose row both windows write: a move shorter than the program's
    last digit has none (the whole program leaves it out), and windows cut there were
    refused ("pose ... has no motion row of its own") and the path posted whole. Such
    moves are no seams (nor in a seam's margin): every window size gives the whole run's
    bytes."""
    cl = _micro_moves(tmp_path / "micro.cls")
    for window, margin in [(3, 3), (5, 4), (7, 3), (11, 4)]:
        whole, got, windows = _windowed(cl, machine, window, margin)
        assert whole is not None
        assert got is not None, (window, margin)
        assert got == whole and windows > 5


def test_a_windowed_run_says_at_once_that_the_kernel_compiles(tmp_path, monkeypatch):
    """A windowed run in memory tells its messages when its windows are done (where they
    are refused the whole run's are told instead); the note that the compensation kernel
    is about to compile is told when it is made, before the first window is solved (the
    run is silent for as long as the compilation takes)."""
    import io

    import postproc.compensate.jitnewton as jitnewton
    import postproc.windowed as windowed

    errors = tmp_path / "map.csv"
    assert run_cli("errors", "synth", "--machine", "xyzac-trt", "--seed", "5", "-o",
                   str(errors)).returncode == 0
    options = RunOptions(errors=errors, tool_length=120.0, window=6)
    machine, error_map = load_setup("xyzac-trt", options)
    monkeypatch.setattr(jitnewton, "kernel_ready", lambda: False)
    monkeypatch.setattr(jitnewton, "available", lambda: True)
    printed = io.StringIO()
    seen: list[str] = []
    real = windowed._solved_windows

    def solved(*args, **kwargs):
        seen.append(printed.getvalue())  # what the user saw as the first window starts
        yield from real(*args, **kwargs)

    monkeypatch.setattr(windowed, "_solved_windows", solved)
    diag = Diagnostics(stream=printed)
    post_process_full(SAMPLES / "cone-frustum-5axis.cls", machine, error_map, options, diag)
    assert "compiling the compensation kernel" in seen[0]
    assert sum("compiling the compensation kernel" in m for m in diag.messages) == 1
