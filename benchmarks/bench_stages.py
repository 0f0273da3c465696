"""Benchmark: CPU seconds of each stage of a run, in one process, on the 5-axis file of
``bench_parse.py``.

    python benchmarks/bench_stages.py [--lines N] [--machine NAME] [--errors] [--runs R]

Writes the synthetic CL file (and with ``--errors`` a synthetic raw-grade map), then
calls the stages the pipeline calls, in turn, each ``--runs`` times: read, inverse
kinematics, linearisation, compensation, emit, program check, and prints the least CPU
seconds (``time.process_time``, all threads) of each, the total, and the MD5 of the
program (the same input gives the same bytes: compare it across versions). CPU seconds
are the steadier figure on a shared machine; ``bench_pipeline.py`` gives the wall time
of the whole run in a fresh process.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_parse import write_cl_file  # noqa: E402


def best_cpu(fn, runs: int):
    """(least CPU seconds over ``runs`` calls, the last result)."""
    best, result = float("inf"), None
    for _ in range(runs):
        t0 = time.process_time()
        result = fn()
        best = min(best, time.process_time() - t0)
    return best, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--machine", default="hermle-c42")
    ap.add_argument("--errors", action="store_true", help="compensate with a synthetic map")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--runs", type=int, default=2)
    args = ap.parse_args()
    from postproc.compensate import compensate_joints, jitnewton, load_error_map
    from postproc.diagnostics import Diagnostics
    from postproc.emit import emit_program
    from postproc.emit.check import check_program
    from postproc.kinematics import linearize, solve_joints
    from postproc.machine import load_machine
    from postproc.parse import read_toolpath

    with tempfile.TemporaryDirectory() as tmp:
        cl = Path(tmp) / "bench.cls"
        write_cl_file(cl, args.lines, args.seed)
        machine = load_machine(args.machine)
        error_map = None
        if args.errors:
            emap = Path(tmp) / "map.csv"
            subprocess.run([sys.executable, "-m", "postproc", "errors", "synth", "--machine",
                            args.machine, "--seed", "3", "-o", str(emap)], check=True)
            error_map = load_error_map(emap, machine)
        diag = Diagnostics(quiet=True)
        cpu = {}
        cpu["parse"], tp = best_cpu(lambda: read_toolpath(cl, diag=diag), args.runs)
        cpu["IK"], joints = best_cpu(lambda: solve_joints(
            machine, tp, diag=diag, tool_length=machine.tool_length), args.runs)
        cpu["linearise"], (tp, joints) = best_cpu(
            lambda: linearize(machine, tp, joints, diag=diag), args.runs)
        joints.meta.update(tool_lengths={}, spindle=None, spindle_check="error")
        if error_map is not None:
            with jitnewton.run_size(len(tp)):
                compensate_joints(machine, error_map, tp, joints, diag=diag)  # kernel loaded
                cpu["compensate"], (joints, _) = best_cpu(lambda: compensate_joints(
                    machine, error_map, tp, joints, diag=diag), args.runs)
        cpu["emit"], program = best_cpu(lambda: emit_program(machine, tp, joints, diag=diag),
                                        args.runs)
        cpu["check"], _ = best_cpu(lambda: check_program(program, machine, tp, joints),
                                   args.runs)
    total = sum(cpu.values())
    print(f"{args.machine}, {args.lines:,} CL lines, {len(tp):,} poses"
          f"{', compensated' if args.errors else ''}: CPU seconds (least of {args.runs})")
    for name, seconds in cpu.items():
        print(f"  {name:12s} {seconds:7.2f}")
    print(f"  {'total':12s} {total:7.2f}")
    print(f"  program MD5 {hashlib.md5(program.encode()).hexdigest()}, "
          f"{program.count(chr(10)):,} lines")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
