"""Shared test helpers: where the repo, samples and the shared corpus are, and how to run
the installed command line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "samples"
CORPUS = REPO.parent / "shared" / "corpus" / "cl"
BUNDLED = sorted(p.stem for p in (REPO / "machines").glob("*.toml"))  # the bundled machines


def corpus_files() -> list[Path]:
    if not CORPUS.is_dir():
        return []
    return sorted(p for p in CORPUS.iterdir() if p.is_file() and p.name != "SOURCES.md")


def every_corpus_file() -> list[Path]:
    """The files of both corpus folders (``cl`` and ``cl-2``), provenance notes left out."""
    files = corpus_files()
    second = CORPUS.with_name("cl-2")
    if second.is_dir():
        files += sorted(p for p in second.iterdir() if p.is_file() and p.name != "SOURCES.md")
    return files


def whole_program(path: Path, machine_name: str):
    """(machine, the program ``postproc run`` posts for ``path`` whole, or None when the
    file does not post on the machine, and the run's messages: warnings and notes)."""
    from postproc.diagnostics import Diagnostics, UserError
    from postproc.pipeline import RunOptions, load_setup, post_process_full

    machine, _ = load_setup(machine_name, RunOptions())
    diag = Diagnostics(quiet=True)
    try:
        return machine, post_process_full(path, machine, None, RunOptions(),
                                          diag).program, diag.messages
    except UserError:
        return machine, None, diag.messages


def need_corpus() -> None:
    if not CORPUS.is_dir():
        pytest.skip(f"shared CL corpus not found at {CORPUS}")


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:  # noqa: E501
    """Run ``python -m postproc ARGS`` as a user would, capturing stdout and stderr."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    return subprocess.run(
        [sys.executable, "-m", "postproc", *args],
        capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env,
    )


def calibration_truth(machine, tmp_path: Path, seed: int, components: bool):
    """For the calibrate CLI tests: the acceptance's sphere site of ``machine`` (a list,
    mm) and the same as the ``--sphere X,Y,Z`` text, and a true error map
    (``acceptance.truth_map``: raw grade, with or without its component tables) written
    to ``tmp_path / "truth.csv"``. Returns (site, sphere text, truth path)."""
    from postproc.calibrate.acceptance import sphere_site, truth_map
    from postproc.compensate.mapfile import format_error_map

    site = sphere_site(machine)
    truth = tmp_path / "truth.csv"
    truth.write_text(format_error_map(truth_map(machine, seed, components), machine))
    return site, ",".join(f"{v:g}" for v in site), truth


def drilled_plate(path: Path, second_tool: bool = False) -> Path:
    """A CL file of contours with drilling cycles between them (cycles of different
    depths and clearances, each hole higher than the one before: the last hole's
    clearance is the top of the path), written to ``path``; ``second_tool``: the last two
    operations with tool 5."""
    lines = ["UNIT/MM", "LOADTL/3", "TLDATA/MILL,10.0,0.0,100.0,0.0,0.0",
             "SPINDL/3000,RPM,CLW", "COOLNT/FLOOD", "FEDRAT/MMPM,800.0", "RAPID",
             "GOTO/0.0000,0.0000,20.0000"]
    for op in range(4):
        y = 10.0 * op
        if second_tool and op == 2:
            lines += ["LOADTL/5", "TLDATA/MILL,8.0,0.0,100.0,0.0,0.0", "SPINDL/3000,RPM,CLW",
                      "FEDRAT/MMPM,800.0"]
        lines += [f"GOTO/{x:.4f},{y:.4f},{-1.0 - op:.4f}" for x in range(0, 40, 2)]
        lines += ["RAPID", f"GOTO/0.0000,{y:.4f},20.0000",
                  f"CYCLE/DRILL,FEDTO,{-8.0 - 5 * op:.4f},MMPM,150.0,RAPTO,{13.0 - op:.4f},"
                  f"RTRCTO,{15.0 - op:.4f}"]
        lines += [f"GOTO/{5.0 * i:.4f},{y + 5:.4f},{3.0 * i:.4f}" for i in range(6)]
        lines += ["CYCLE/OFF", "RAPID", f"GOTO/0.0000,{y + 10:.4f},20.0000",
                  "FEDRAT/MMPM,800.0"]
    lines += ["COOLNT/OFF", "SPINDL/OFF", "END", "FINI"]
    path.write_text("\n".join(lines) + "\n")
    return path


def on_a_terminal(command: list[str], env: dict | None = None) -> tuple[int, str]:
    """(exit code, what ``command`` wrote to its stderr, a pseudo-terminal)."""
    import pty

    main, sub = pty.openpty()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=sub,
                            stdin=subprocess.DEVNULL, env=env)
    os.close(sub)
    chunks = []
    while True:
        try:
            data = os.read(main, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=300)
    os.close(main)
    return proc.returncode, b"".join(chunks).decode("utf-8", "replace")
