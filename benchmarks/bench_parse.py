"""Benchmark: read CL files into a Toolpath.

    PYTHONPATH=. python benchmarks/bench_parse.py [--lines N] [--runs R] [--seed S]
    PYTHONPATH=. python benchmarks/bench_parse.py --corpus [--runs R] [--shared DIR]

Default: generates ``GOTO/x,y,z,i,j,k`` lines (NX-style 4/7 decimals, with some FEDRAT,
RAPID and ``$$`` lines) into a temporary folder, then reads the file with
``read_toolpath`` in a child process per run and prints lines/s and the child's peak
RSS. Target (issue 2): >= 400,000 lines/s and < 400 MB peak.

``--corpus``: every file of ``../shared/corpus/cl`` and ``../shared/corpus/cl-2``, read in
this process (the grammar's parser built once first, as a long-running process or a
batch has it; the statement caches emptied before every run, so each run is a first
read of its file), best of R runs: a table of lines, seconds (wall and CPU), lines/s and the
ratio to the target of 300,000 lines/s (issue 10). Files refused by default (NURBS,
ROTABL, turning) are read with ``--lenient`` (their row says so); files refused either
way are timed up to the refusal.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import resource, sys, time
from postproc.diagnostics import Diagnostics
from postproc.parse import read_toolpath
t0 = time.perf_counter()
tp = read_toolpath(sys.argv[1], diag=Diagnostics(quiet=True))
dt = time.perf_counter() - t0
peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(dt, len(tp), peak_kb)
"""


def write_cl_file(path: Path, lines: int, seed: int, three_axis: bool = False) -> int:
    """Write a 5-axis CL file of ``lines`` lines (``three_axis``: the same path as
    ``GOTO/x,y,z``, the tool upright); returns the number of GOTOs."""
    rng = np.random.default_rng(seed)
    n = lines
    t = np.linspace(0.0, 400.0 * math.pi, n)
    x = 100.0 * np.cos(t / 40.0) + rng.normal(0, 0.01, n)
    y = 100.0 * np.sin(t / 40.0) + rng.normal(0, 0.01, n)
    z = 20.0 * np.sin(t / 7.0)
    tilt = 0.4 * np.sin(t / 13.0)
    # the tool axis swings to and fro about Z (C within about a turn each way; an
    # axis winding on for 66 turns would leave a bounded C travel)
    rot = 2.0 * math.pi * np.sin(t / 60.0)
    i = np.sin(tilt) * np.cos(rot)
    j = np.sin(tilt) * np.sin(rot)
    k = np.cos(tilt)
    what = rng.random(n)
    gotos = 0
    chunk = []
    with path.open("w", encoding="ascii", newline="\n") as f:
        f.write("TOOL PATH/BENCH,TOOL,BALL6\nTLDATA/MILL,6.0000,3.0000,50.0000,0.0000,0.0000\n")
        f.write("MSYS/0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,"
                "1.0000000,0.0000000\nSPINDL/RPM,8000.0000,CLW\nFEDRAT/MMPM,1500.0000\n")
        written = 5
        for r in range(n - written - 1):
            w = what[r]
            if w < 0.002:
                chunk.append("RAPID\n")
            elif w < 0.004:
                chunk.append(f"FEDRAT/MMPM,{1000 + 1000 * w:.4f}\n")
            elif w < 0.006:
                chunk.append(f"$$ pass {r}\n")
            else:
                chunk.append(f"GOTO/{x[r]:.4f},{y[r]:.4f},{z[r]:.4f}\n" if three_axis else
                             f"GOTO/{x[r]:.4f},{y[r]:.4f},{z[r]:.4f},"
                             f"{i[r]:.7f},{j[r]:.7f},{k[r]:.7f}\n")
                gotos += 1
            if len(chunk) >= 10000:
                f.write("".join(chunk))
                chunk.clear()
        chunk.append("END-OF-PATH\n")
        f.write("".join(chunk))
    return gotos


CORPUS_TARGET = 300_000  # lines/s, every corpus file (issue 10)


def corpus_table(shared: Path, runs: int) -> None:
    """Print the per-file read rates of both corpus folders."""
    from postproc.diagnostics import Diagnostics, UserError
    from postproc.parse import read_toolpath
    from postproc.parse.grammar import clear_caches, shared_parser

    t0 = time.perf_counter()
    assert shared_parser().lark is not None  # built on first use otherwise
    print(f"grammar parser built once: {time.perf_counter() - t0:.3f} s")
    files = [p for folder in ("cl", "cl-2") if (shared / "corpus" / folder).is_dir()
             for p in sorted((shared / "corpus" / folder).iterdir())
             if p.is_file() and p.name != "SOURCES.md"]
    if not files:
        raise SystemExit(f"no corpus under {shared / 'corpus'}")
    print(f"{'file':<46} {'lines':>7} {'wall s':>9} {'cpu s':>9} {'lines/s':>10} "
          f"{'ratio':>6}  note")
    total_lines = total_wall = 0.0
    worst = math.inf
    for path in files:
        n = path.read_bytes().count(b"\n")
        note = ""
        best = (math.inf, math.inf)
        for policy in ("default", "lenient"):
            try:
                read_toolpath(path, diag=Diagnostics(quiet=True), policy=policy)
            except UserError as err:
                if policy == "default":
                    continue
                note = f"refused: {err.message[:40]}"
            note = note or ("--lenient" if policy == "lenient" else "")
            break
        for _ in range(runs):
            clear_caches()  # a first read: no statement of this file seen before
            w, c = time.perf_counter(), time.process_time()
            try:
                read_toolpath(path, diag=Diagnostics(quiet=True), policy=policy)
            except UserError:
                pass
            best = min(best, (time.perf_counter() - w, time.process_time() - c))
        rate = n / best[0]
        worst = min(worst, rate)
        total_lines += n
        total_wall += best[0]
        print(f"{path.parent.name + '/' + path.name:<46} {n:>7} {best[0]:>9.6f} {best[1]:>9.6f} "
              f"{rate:>10,.0f} {rate / CORPUS_TARGET:>6.2f}  {note}")
    print(f"all files: {total_lines:,.0f} lines in {total_wall:.2f} s "
          f"({total_lines / total_wall:,.0f} lines/s); slowest file {worst:,.0f} lines/s; "
          f"target >= {CORPUS_TARGET:,} lines/s for every file: "
          f"{'met' if worst >= CORPUS_TARGET else 'NOT met'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--corpus", action="store_true", help="per-file table of both corpus folders")
    ap.add_argument("--shared", type=Path, default=None, help="the shared folder (../shared)")
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    if args.corpus:
        corpus_table(args.shared or root.parent / "shared", args.runs)
        return
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root) + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench5x.cls"
        t0 = time.perf_counter()
        gotos = write_cl_file(path, args.lines, args.seed)
        size = path.stat().st_size
        print(f"generated {args.lines} lines ({gotos} GOTOs, {size / 1e6:.1f} MB) "
              f"in {time.perf_counter() - t0:.1f} s")
        rates = []
        peaks = []
        for run in range(args.runs):
            out = subprocess.run([sys.executable, "-c", CHILD, str(path)], env=env,
                                 capture_output=True, text=True, check=True)
            dt, moves, peak_kb = out.stdout.split()
            rate = args.lines / float(dt)
            rates.append(rate)
            peaks.append(int(peak_kb) / 1024)
            print(f"run {run + 1}: {float(dt):.2f} s, {rate:,.0f} lines/s, {moves} moves, "
                  f"peak RSS {int(peak_kb) / 1024:.0f} MB")
        children_peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    med = sorted(rates)[len(rates) // 2]
    print(f"median: {med:,.0f} lines/s; peak RSS {max(peaks):.0f} MB "
          f"(RUSAGE_CHILDREN max {children_peak:.0f} MB)")
    print(f"target: >= 400,000 lines/s and < 400 MB: "
          f"{'met' if med >= 400_000 and max(peaks) < 400 else 'NOT met'}")


if __name__ == "__main__":
    main()
