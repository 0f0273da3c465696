"""Streaming runs (``postproc/stream.py``): the file read twice in pieces, the program
written window by window, byte for byte the whole run's (or refused)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from postproc.diagnostics import Diagnostics
from postproc.parse import read_toolpath
from postproc.pipeline import RunOptions, load_setup, post_stream
from postproc.windowed import WindowMismatch

from helpers import (
    BUNDLED,
    SAMPLES,
    drilled_plate,
    every_corpus_file,
    need_corpus,
    on_a_terminal,
    run_cli,
    whole_program,
)


def _streamed(path: Path, machine_name: str, window: int, piece_bytes: int,
              margin: int = 4):
    """(whole program or None when it does not post, streamed program or None when
    refused, windows), in pieces of ``piece_bytes`` and with seams ``margin`` poses from
    anything that looks across poses."""
    import postproc.stream as stream
    import postproc.windowed as windowed

    machine, whole, told = whole_program(path, machine_name)
    if whole is None:
        return None, None, 0
    out: list[bytes] = []
    real = stream.stream_program

    def small_pieces(*args, **kwargs):
        return real(*args, **dict(kwargs, piece_bytes=piece_bytes))

    stream.stream_program = small_pieces
    kept_margin, windowed.MARGIN = windowed.MARGIN, margin
    try:
        diag = Diagnostics(quiet=True)
        result = post_stream(path, machine, RunOptions(window=window), diag, out.append)
    except WindowMismatch:
        return whole, None, 0
    finally:
        stream.stream_program = real
        windowed.MARGIN = kept_margin
    assert result.program is None
    assert diag.messages == told, path.name  # the same warnings and notes
    return whole, b"".join(out).decode("utf-8"), result.figures["windows"]


@pytest.mark.parametrize("machine", BUNDLED)
@pytest.mark.parametrize("sample", sorted(p.name for p in SAMPLES.glob("*.cls")))
def test_samples_streamed_equal_the_whole_run(sample, machine):
    whole, got, _ = _streamed(SAMPLES / sample, machine, 5, 300)
    if whole is not None and got is not None:
        assert got == whole


def test_a_five_axis_sample_streams_in_many_pieces_and_windows():
    whole, got, windows = _streamed(SAMPLES / "impeller-5axis.cls", "xyzac-trt", 4, 97)
    assert got is not None and windows > 10
    assert got == whole


@pytest.mark.parametrize("machine", ["generic-3axis", "hermle-c42", "xyzac-trt"])
def test_corpus_streamed_equal_the_whole_run(machine):
    need_corpus()
    streamed = 0
    for path in every_corpus_file():
        whole, got, windows = _streamed(path, machine, 9, 1500)
        if whole is None or got is None:
            continue
        assert got == whole, path.name
        streamed += windows > 1
    assert streamed >= 1


def test_cli_streams_into_the_output_file(tmp_path):
    cl = SAMPLES / "impeller-5axis.cls"
    whole = run_cli("run", str(cl), "--machine", "xyzac-trt", "-o", str(tmp_path / "a.ngc"))
    streamed = run_cli("run", str(cl), "--machine", "xyzac-trt", "--window-poses", "4",
                       "-o", str(tmp_path / "b.ngc"))
    assert whole.returncode == 0 and streamed.returncode == 0, streamed.stderr
    assert (tmp_path / "a.ngc").read_bytes() == (tmp_path / "b.ngc").read_bytes()
    # the summary is the whole run's, but for the file's name
    assert whole.stderr.replace("a.ngc", "b.ngc") == streamed.stderr
    drilled = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine", "generic-3axis",
                      "--window-poses", "4", "-o", str(tmp_path / "c.nc"))
    assert drilled.returncode == 0 and "posted whole" not in drilled.stderr
    whole_drilled = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine",
                            "generic-3axis", "-o", str(tmp_path / "d.nc"))
    assert (tmp_path / "c.nc").read_bytes() == (tmp_path / "d.nc").read_bytes()
    assert whole_drilled.stderr.replace("d.nc", "c.nc") == drilled.stderr
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left


@pytest.mark.parametrize("machine", ["xyzac-trt", "hermle-c42", "dmu-65-monoblock"])
def test_compensated_runs_stream_the_same_program_and_report(machine, tmp_path):
    """Newton compensation window by window: the same program, and the report merged over
    the windows' own poses says what the whole run's says."""
    errors = tmp_path / "map.csv"
    made = run_cli("errors", "synth", "--machine", machine, "--seed", "3", "-o", str(errors))
    assert made.returncode == 0, made.stderr
    cl = SAMPLES / "impeller-5axis.cls"
    common = ("run", str(cl), "--machine", machine, "--errors", str(errors),
              "--tool-length", "120")
    whole = run_cli(*common, "-o", str(tmp_path / "a.nc"))
    streamed = run_cli(*common, "--window-poses", "5", "-o", str(tmp_path / "b.nc"))
    assert whole.returncode == 0 and streamed.returncode == 0, streamed.stderr
    assert (tmp_path / "a.nc").read_bytes() == (tmp_path / "b.nc").read_bytes()

    def report(stderr: str) -> list[str]:
        return [line for line in stderr.splitlines()
                if "compensation (newton" in line or "singular cone:" in line]

    assert report(streamed.stderr) == report(whole.stderr) and report(whole.stderr)
    assert "posted whole" not in streamed.stderr


def test_a_path_too_long_to_keep_is_read_twice(monkeypatch):
    """Beyond KEEP_BYTES the first pass keeps no piece and the second reads the file
    again: the same program."""
    import postproc.stream as stream

    monkeypatch.setattr(stream, "KEEP_BYTES", 0)
    whole, got, windows = _streamed(SAMPLES / "impeller-5axis.cls", "xyzac-trt", 4, 97)
    assert got is not None and windows > 10
    assert got == whole


def test_large_files_stream_by_default(tmp_path):
    """Over the reader's PIECES_ABOVE, ``run -o`` streams (the limit lowered in a child
    process, which says when ``post_stream`` runs); ``--window-poses 0`` posts whole."""
    import subprocess
    import sys

    code = ("import sys; import postproc.parse.reader as r; r.PIECES_ABOVE = 1000\n"
            "import postproc.pipeline as p; real = p.post_stream\n"
            "def told(*a, **k):\n    print('STREAMED', file=sys.stderr); return real(*a, **k)\n"
            "p.post_stream = told\n"
            "from postproc.cli import app; sys.argv = ['postproc'] + sys.argv[1:]; app()")
    cl = SAMPLES / "impeller-5axis.cls"

    def run(*extra: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-c", code, "run", str(cl), "--machine",
                               "xyzac-trt", *extra], capture_output=True, text=True)

    streamed = run("-o", str(tmp_path / "a.ngc"))
    assert streamed.returncode == 0, streamed.stderr
    assert "STREAMED" in streamed.stderr
    whole = run("--window-poses", "0", "-o", str(tmp_path / "b.ngc"))
    assert whole.returncode == 0 and "STREAMED" not in whole.stderr
    assert (tmp_path / "a.ngc").read_bytes() == (tmp_path / "b.ngc").read_bytes()


def test_a_bad_pose_late_in_a_streamed_file_is_the_whole_runs_error(tmp_path):
    """An unreachable tool axis near the end: the same located error as the whole run,
    exit code 2, and no output file (the temporary one removed)."""
    text = (SAMPLES / "impeller-5axis.cls").read_text()
    last = text.rindex("GOTO/")
    bad = text[:last] + "GOTO/60.0,-40.0,5.0,0.0,0.0,-1.0\n" + text[last:]
    cl = tmp_path / "bad.cls"
    cl.write_text(bad)
    whole = run_cli("run", str(cl), "--machine", "hermle-c42", "-o", str(tmp_path / "a.h"))
    streamed = run_cli("run", str(cl), "--machine", "hermle-c42", "--window-poses", "5",
                       "-o", str(tmp_path / "b.h"))
    assert whole.returncode == streamed.returncode == 2
    error = [line for line in whole.stderr.splitlines() if ": error: " in line]
    assert error and error == [line for line in streamed.stderr.splitlines()
                               if ": error: " in line]
    assert "Traceback" not in streamed.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.cls"]


def test_batch_streams_a_large_file_into_its_output(tmp_path, monkeypatch):
    """A batch input the reader reads in pieces is streamed into its program like
    ``run -o`` (the limit lowered here); the program is the whole run's."""
    import postproc.batch as batch
    import postproc.parse.reader as reader

    machine, _ = load_setup("xyzac-trt", RunOptions())
    batch._init_worker((machine, None))
    cl = SAMPLES / "impeller-5axis.cls"
    whole = tmp_path / "whole.ngc"
    outcome = batch.post_file(batch.Job(cl, whole), RunOptions())
    assert outcome.status == "ok"
    streamed: list = []
    real = batch.stream_file
    monkeypatch.setattr(batch, "stream_file",
                        lambda job, options: streamed.append(job) or real(job, options))
    monkeypatch.setattr(reader, "PIECES_ABOVE", 1000)
    target = tmp_path / "streamed.ngc"
    outcome = batch.post_file(batch.Job(cl, target), RunOptions())
    assert streamed and outcome.status == "ok", outcome.error
    assert target.read_bytes() == whole.read_bytes()
    assert outcome.output == str(target) and outcome.lines == outcome.summary["blocks"]


@pytest.mark.parametrize("piece_bytes", [60, 200, 1000])
def test_the_first_pass_envelope_is_the_whole_path_s(tmp_path, piece_bytes):
    """The safe envelope merged piece by piece is the whole path's, with drilling cycles
    whose holes fall in a later piece than the cycle's start (their clearance is the top
    of the path)."""
    from postproc.emit.verify import _tool_radius, safe_envelope
    from postproc.parse.pieces import toolpath_pieces
    from postproc.stream import first_pass

    cl = drilled_plate(tmp_path / "plate.cls")
    machine, _ = load_setup("generic-3axis", RunOptions())
    pieces = list(toolpath_pieces(cl, diag=Diagnostics(quiet=True), piece_bytes=piece_bytes))
    assert len(pieces) > 3
    whole = read_toolpath(cl, diag=Diagnostics(quiet=True))
    want = safe_envelope(whole)
    r = _tool_radius(whole)
    box = first_pass(iter(pieces), machine).box
    assert np.array_equal(box[0] - r, want.lo) and np.array_equal(box[1] + [r, r, 0.0],
                                                                    want.hi)


def _mismatch_at_window(monkeypatch, k: int) -> None:
    """Windows from the ``k``-th on do not continue the ones before (as where the branch
    choice looks past the margin): the run goes whole. Seams 4 poses from anything that
    looks across poses (short test paths get many windows)."""
    import postproc.windowed as windowed

    monkeypatch.setattr(windowed, "MARGIN", 4)
    real, calls = windowed.check_window, []

    def checked(*args):
        calls.append(1)
        if len(calls) >= k:
            raise WindowMismatch("the window does not continue the one before it (test)")
        return real(*args)

    monkeypatch.setattr(windowed, "check_window", checked)


def _told_late(path: Path) -> Path:
    """A 3-axis pass whose whole run tells a warning and a note at its end: feed moves
    slowed (its last moves at F90000, over the profiles' feeds) and a CL arc."""
    lines = ["LOADTL/1", "SPINDL/RPM,8000,CLW", "FEDRAT/MMPM,1000"]
    lines += [f"GOTO/{i:.4f},{0.5 * (i % 2):.4f},0.0000" for i in range(60)]
    lines += ["FEDRAT/MMPM,90000"]
    lines += [f"GOTO/{60 + i:.4f},{0.5 * (i % 2):.4f},0.0000" for i in range(10)]
    lines += ["CIRCLE/74.0,0.5,0.0,0.0,0.0,1.0,5.0", "GOTO/79.0000,0.5000,0.0000"]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("machine", ["xyzac-trt", "generic-3axis"])
def test_a_stream_posted_whole_tells_the_whole_run_s_messages(machine, tmp_path, monkeypatch):
    """A streamed run that must go whole has told the messages of its first windows; the
    whole run's are told too, each once: none lost (the whole run's own were dropped: the
    slowed feeds at the path's end never reached the machinist) and none twice."""
    from collections import Counter

    from postproc.cli_support import stream_to_file

    path = _told_late(tmp_path / "late.cls")
    machine_, whole, told = whole_program(path, machine)
    assert any("feed moves slowed" in m for m in told)
    assert whole is not None and told
    _mismatch_at_window(monkeypatch, 3)
    diag = Diagnostics(quiet=True)
    out = tmp_path / "x.nc"
    stream_to_file(path, machine_, None, RunOptions(window=5), diag, out)
    assert out.read_text() == whole
    said = [m for m in diag.messages if "posted whole" not in m]
    assert Counter(said) == Counter(told)
    assert sum("posted whole" in m for m in diag.messages) == 1


def test_a_windowed_run_posted_whole_tells_the_whole_run_s_messages(tmp_path, monkeypatch):
    """The same for windows in memory (``run --window-poses`` of a file read whole): the
    whole run's messages, none told twice."""
    from collections import Counter

    from postproc.pipeline import post_process_full

    path = _told_late(tmp_path / "late.cls")
    machine, whole, told = whole_program(path, "xyzac-trt")
    _mismatch_at_window(monkeypatch, 3)
    diag = Diagnostics(quiet=True)
    got = post_process_full(path, machine, None, RunOptions(window=5), diag).program
    assert got == whole
    said = [m for m in diag.messages if "posted whole" not in m]
    assert Counter(said) == Counter(told)


def test_a_streamed_run_shows_its_progress_on_a_terminal_only(tmp_path):
    """A streamed run (``-o`` with windows) shows the file's bytes read, then the poses
    written of all with the time left, on a terminal; a warning of the run is printed above the
    bar, whole on its line; a pipe or ``-q`` gets no bar. (The bar's delay is set to 0 s
    for the test: ``POSTPROC_PROGRESS_DELAY``.)"""
    import os
    import subprocess
    import sys

    cl = _told_late(tmp_path / "late.cls")
    env = dict(os.environ, POSTPROC_PROGRESS_DELAY="0")
    command = [sys.executable, "-m", "postproc", "run", str(cl), "--machine", "generic-3axis",
               "--window-poses", "8", "-o", str(tmp_path / "a.nc")]
    piped = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert piped.returncode == 0 and "\r" not in piped.stderr and "pose/s" not in piped.stderr
    slowed = [line for line in piped.stderr.splitlines() if "feed moves slowed" in line]
    assert len(slowed) == 1
    code, shown = on_a_terminal(command, env)
    assert code == 0, shown
    assert "postproc: reading" in shown and "postproc: writing" in shown
    assert "149/149" in shown and "pose/s" in shown  # (the CL arc read as points)
    assert f"/{cl.stat().st_size / 1024:.2f}k [" in shown  # the first pass: of the bytes
    assert f"\r{slowed[0]}\r\n" in shown  # the bar cleared, the line whole
    quiet = on_a_terminal(command + ["-q"], env)
    assert quiet == (0, "")
    whole = tmp_path / "b.nc"
    assert subprocess.run(command[:-1] + [str(whole)] + ["--window-poses", "0"],
                          capture_output=True, env=env, timeout=300).returncode == 0
    assert (tmp_path / "a.nc").read_bytes() == whole.read_bytes()


def test_a_whole_run_prints_its_warnings_above_the_stage_bar(tmp_path):
    """``run`` posted whole shows its stage on a terminal; a warning of the run comes on a
    line of its own (the bar cleared first), as on a pipe."""
    import os
    import subprocess
    import sys

    cl = _told_late(tmp_path / "late.cls")
    env = dict(os.environ, POSTPROC_PROGRESS_DELAY="0")
    command = [sys.executable, "-m", "postproc", "run", str(cl), "--machine", "generic-3axis",
               "-o", str(tmp_path / "a.nc")]
    piped = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    slowed = [line for line in piped.stderr.splitlines() if "feed moves slowed" in line]
    assert piped.returncode == 0 and len(slowed) == 1 and "\r" not in piped.stderr
    code, shown = on_a_terminal(command, env)
    assert code == 0, shown
    assert "postproc: emit" in shown and "stages" in shown
    assert f"\r{slowed[0]}\r\n" in shown


def test_a_stream_posted_whole_shows_the_whole_run_s_stages(tmp_path):
    """Where the windows are refused, the bar shows the whole run's stages instead of a
    count of poses that no longer moves."""
    import os
    import sys

    cl = _told_late(tmp_path / "late.cls")
    code = ("import sys\nimport postproc.windowed as w\nw.MARGIN = 4\n"
            "def refused(*a, **k):\n    raise w.WindowMismatch('refused (test)')\n"
            "w.check_window = refused\n"
            "from postproc.cli import app; sys.argv = ['postproc'] + sys.argv[1:]; app()")
    env = dict(os.environ, POSTPROC_PROGRESS_DELAY="0")
    status, shown = on_a_terminal(
        [sys.executable, "-c", code, "run", str(cl), "--machine", "generic-3axis",
         "--window-poses", "8", "-o", str(tmp_path / "a.nc")], env)
    assert status == 0, shown
    assert "posted whole (refused (test))" in shown
    assert "postproc: posted whole: emit" in shown
