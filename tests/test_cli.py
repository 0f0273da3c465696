"""The command line as a user meets it: exit codes, stdout/stderr, atomic output."""

from __future__ import annotations

from pathlib import Path

from helpers import SAMPLES, run_cli


def test_run_writes_gcode_to_stdout_and_nothing_else():
    res = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine", "generic-3axis", "-q")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    lines = res.stdout.splitlines()
    assert len(lines) > 80  # 93 lines: 24 corner arcs are G2/G3 blocks
    assert "Traceback" not in res.stdout


def test_run_is_deterministic(tmp_path: Path):
    a = run_cli("run", str(SAMPLES / "impeller-5axis.cls"), "--machine", "hermle-c42", "-q")
    b = run_cli("run", str(SAMPLES / "impeller-5axis.cls"), "--machine", "hermle-c42", "-q")
    assert a.returncode == 0, a.stderr
    assert a.stdout == b.stdout


def test_output_file_is_written_atomically(tmp_path: Path):
    out = tmp_path / "part.nc"
    res = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine", "generic-3axis",
                  "-o", str(out), "-q")
    assert res.returncode == 0, res.stderr
    assert res.stdout == ""
    good = out.read_text()
    assert len(good.splitlines()) > 80
    # A failing run must leave the existing file untouched and no temporary file behind.
    bad = tmp_path / "bad.cls"
    bad.write_text("UNITS/MM\nGOTO/1.0,2.0,\nFINI\n")
    res = run_cli("run", str(bad), "--machine", "generic-3axis", "-o", str(out))
    assert res.returncode == 2
    assert out.read_text() == good
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.cls", "part.nc"]


def test_bad_cl_line_is_reported_with_location_and_no_traceback(tmp_path: Path):
    bad = tmp_path / "bad.cls"
    bad.write_text("UNITS/MM\nGOTO/1.0,2.0,3.0\nGOTO/1.0,abc,3.0\nFINI\n")
    res = run_cli("run", str(bad), "--machine", "generic-3axis")
    assert res.returncode == 2
    assert res.stdout == ""
    assert "Traceback" not in res.stderr
    errors = [line for line in res.stderr.splitlines() if ": error: " in line]
    assert len(errors) == 1, res.stderr
    assert errors[0].startswith(f"{bad}:3:10: error: "), res.stderr
    assert "GOTO/1.0,abc,3.0" in res.stderr  # the offending line is shown


def test_unknown_machine_is_a_user_error(tmp_path: Path):
    res = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine", "no-such-machine")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "no-such-machine" in res.stderr


def test_missing_cl_file_is_a_user_error(tmp_path: Path):
    res = run_cli("run", str(tmp_path / "absent.cls"), "--machine", "generic-3axis")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "absent.cls" in res.stderr


def test_lenient_and_strict_exclude_each_other():
    res = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine", "generic-3axis",
                  "--lenient", "--strict")
    assert res.returncode == 2
    assert "exclude" in res.stderr


def test_batch_converts_what_it_can_and_reports_the_rest(tmp_path: Path):
    bad = tmp_path / "bad.cls"
    bad.write_text("UNITS/MM\nGOTO/1,2\n")
    twin = tmp_path / "pocket-3axis.apt"
    twin.write_text((SAMPLES / "pocket-3axis.cls").read_text())
    out = tmp_path / "out"
    res = run_cli("batch", str(SAMPLES / "pocket-3axis.cls"), str(bad),
                  str(SAMPLES / "cone-frustum-5axis.cls"), str(twin),
                  "--machine", "xyzac-trt", "--out-dir", str(out), "-q")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["cone-frustum-5axis.ngc", "pocket-3axis.ngc"]
    assert f"{bad}:2:" in res.stderr
    assert "would overwrite" in res.stderr
    assert res.stderr.strip().splitlines()[-1].endswith(": 2 ok, 2 failed")
    single = run_cli("run", str(SAMPLES / "pocket-3axis.cls"), "--machine", "xyzac-trt", "-q")
    assert (out / "pocket-3axis.ngc").read_text() == single.stdout


def test_running_out_of_memory_is_reported_without_a_traceback(tmp_path: Path):
    """A MemoryError in a stage (a CL file too large for this machine's memory) ends the
    run with a plain message, a non-zero exit code and no program file."""
    import subprocess
    import sys

    out = tmp_path / "part.h"
    script = (
        "import sys\n"
        "import postproc.pipeline as pipeline\n"
        "def boom(*args, **kwargs):\n"
        "    raise MemoryError\n"
        "pipeline.post_process_full = boom\n"
        "from postproc.cli import main\n"
        f"sys.argv = ['postproc', 'run', {str(SAMPLES / 'impeller-5axis.cls')!r},"
        f" '--machine', 'hermle-c42', '-o', {str(out)!r}]\n"
        "main()\n")
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 3, res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.startswith("error: out of memory: a run holds the whole toolpath")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_run_too_large_for_the_memory_available_is_warned_of(monkeypatch):
    from postproc import pipeline
    from postproc.diagnostics import Diagnostics

    diag = Diagnostics(quiet=True)
    monkeypatch.setattr(pipeline, "memory_available", lambda: 4 << 30)
    pipeline.warn_memory(10_000_000, "big.cls", diag)
    assert diag.messages == [
        "big.cls: warning: this CL file has 10,000,000 points: posting it needs about "
        "11.0 GB of memory at the peak and 4.3 GB is available now, so it may run out; "
        "split the file at a tool change if it does"]
    quiet = Diagnostics(quiet=True)
    pipeline.warn_memory(2_000_000, "fits.cls", quiet)  # 2.2 GB of 4.3
    monkeypatch.setattr(pipeline, "memory_available", lambda: None)  # not Linux
    pipeline.warn_memory(10_000_000, "unknown.cls", quiet)
    pipeline.warn_memory(1_000, "small.cls", quiet)
    assert quiet.messages == []


def test_help_lists_give_each_command_its_first_sentence():
    """``postproc --help`` lists every command with the first sentence of its docstring
    (the docstring's own line breaks, which rich would keep, are joined)."""
    from typer.testing import CliRunner

    from postproc.cli import app, short_help

    assert short_help("Do this for\n    ``postproc run``. Then that.\n\nMore.") == (
        "Do this for 'postproc run'.")
    lines = CliRunner().invoke(app, ["--help"]).output.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("│ batch "))
    entry = [lines[start][len("│ batch "):]]
    for line in lines[start + 1:]:  # the entry's wrapped lines: blank under the name
        if not line.startswith("│           "):
            break
        entry.append(line)
    text = " ".join(part.strip(" │") for part in entry)
    assert text == ("Post-process many CL files for one machine into OUT_DIR (one program "
                    "each, named after the CL file with the dialect's extension), in "
                    "parallel.")
