"""Benchmark: a whole run, CL file to G-code, on a 1,000,000-line 5-axis file.

    python benchmarks/bench_pipeline.py [--lines N] [--machine NAME] [--errors] [--runs R]

Writes the synthetic 5-axis CL file of ``bench_parse.py`` into a temporary folder (and,
with ``--errors``, a synthetic raw-grade error map), then ``--runs`` times runs a fresh
child process that does what ``postproc run FILE --machine NAME [--errors MAP] -o OUT``
does (the same ``pipeline.post_process_full`` and atomic write) and reports the seconds
of each stage. Prints, for the best run (least wall time): the wall time from process
start to the written file, the seconds per stage (imports and profile loading, parse,
kinematics, compensate, emit, write), the child's peak RSS, and the ratio of the wall
time to ``numpy.loadtxt`` reading the same numbers (the GOTO lines as plain CSV, timed in
this process). The machine is shared: the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_parse import write_cl_file  # noqa: E402

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from pathlib import Path
from postproc.cli_support import write_output
from postproc.diagnostics import Diagnostics
from postproc.pipeline import RunOptions, load_setup, post_process_full
errors = {errors!r}
options = RunOptions(errors=Path(errors) if errors else None, window={window!r})
machine, error_map = load_setup({machine!r}, options)
setup = time.perf_counter() - t0
if {stream!r}:
    from postproc.cli_support import atomic_output
    from postproc.pipeline import post_stream
    with atomic_output(Path({out!r})) as handle:
        result = post_stream(Path({cl!r}), machine, options, Diagnostics(quiet=True),
                             handle.write, error_map)
    t1 = time.perf_counter()
else:
    result = post_process_full(Path({cl!r}), machine, error_map, options,
                               Diagnostics(quiet=True))
    t1 = time.perf_counter()
    write_output(result.program, Path({out!r}))
seconds = dict(setup=setup, **result.seconds, write=time.perf_counter() - t1)
poses = result.figures["n"] if result.program is None else len(result.toolpath)
print(json.dumps(dict(seconds=seconds, cpu=result.cpu_seconds, poses=poses,
                      rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def goto_numbers_csv(cl: Path, csv: Path) -> int:
    """The numbers of the GOTO lines of ``cl`` as CSV (same digits); returns the rows."""
    rows = 0
    with cl.open() as src, csv.open("w") as dst:
        for line in src:
            if line.startswith("GOTO/"):
                dst.write(line[5:])
                rows += 1
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    # hermle-c42, the machine: on xyzac-trt the program check refuses this path
    # (an inverse-time F over 1e6 1/min at a short move near the C axis; docs/performance.md)
    ap.add_argument("--machine", default="hermle-c42")
    ap.add_argument("--errors", action="store_true", help="compensate with a synthetic map")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--window-poses", type=int, default=None,
                    help="run window by window (postproc/windowed.py), this many CL points each")
    ap.add_argument("--stream", action="store_true",
                    help="with --window-poses: stream (postproc/stream.py: the file read "
                    "twice in pieces, the program written as it is made)")
    ap.add_argument("--three-axis", action="store_true",
                    help="the same path as GOTO/x,y,z lines (a 3-axis job on the machine)")
    ap.add_argument("--keep", type=Path, default=None, help="copy the program here")
    ap.add_argument("--runs", type=int, default=3, help="report the best of this many")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cl = Path(tmp) / "bench.cls"
        gotos = write_cl_file(cl, args.lines, args.seed, three_axis=args.three_axis)
        out = Path(tmp) / "bench.nc"
        emap = ""
        if args.errors:
            emap = str(Path(tmp) / "map.csv")
            subprocess.run([sys.executable, "-m", "postproc", "errors", "synth", "--machine",
                            args.machine, "--seed", "3", "-o", emap], check=True)
        code = CHILD.format(errors=emap, machine=args.machine, cl=str(cl), out=str(out),
                            window=args.window_poses, stream=args.stream)
        runs = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", code], check=True,
                                 capture_output=True, text=True)
            wall = time.perf_counter() - t0
            runs.append((wall, json.loads(res.stdout.strip().splitlines()[-1])))
        written = sum(1 for _ in out.open())
        if args.keep is not None:
            import shutil

            shutil.copyfile(out, args.keep)
        csv = Path(tmp) / "numbers.csv"
        rows = goto_numbers_csv(cl, csv)
        loadtxt = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            np.loadtxt(csv, delimiter=",")
            loadtxt.append(time.perf_counter() - t0)
    wall, best = min(runs, key=lambda r: r[0])
    label = "run + newton compensation" if args.errors else "run"
    stages = ", ".join(f"{k} {v:.2f}" for k, v in best["seconds"].items())
    print(f"{label} on {args.machine}: {args.lines:,} CL lines ({gotos:,} GOTOs, "
          f"{best['poses']:,} poses) -> {written:,} G-code lines")
    print(f"  end to end {wall:.2f} s (best of {args.runs}; all: "
          f"{', '.join(f'{r[0]:.2f}' for r in runs)}) = {gotos / wall:,.0f} poses/s, "
          f"peak RSS {best['rss_mb']:,.0f} MB")
    print(f"  stages (s): {stages}; interpreter start and the rest "
          f"{wall - sum(best['seconds'].values()):.2f}")
    print("  CPU seconds of the stages (both threads): "
          + ", ".join(f"{k} {v:.2f}" for k, v in best["cpu"].items()))
    print(f"  numpy.loadtxt of the same {rows:,} x {3 if args.three_axis else 6} numbers: "
          f"{min(loadtxt):.2f} s -> "
          f"ratio {wall / min(loadtxt):.1f}x (target <= 4x)")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared machine)")


if __name__ == "__main__":
    main()
