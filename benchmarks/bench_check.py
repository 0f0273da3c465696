"""Program check throughput: blocks/s of ``postproc.emit.check.program_violations`` on a
real program repeated to about 1,000,000 lines (the pocket sample on generic-3axis,
Fanuc dialect; and the cone sample on grob-g550, Sinumerik).

    PYTHONPATH=. python benchmarks/bench_check.py
"""

from __future__ import annotations

import time
from pathlib import Path

from postproc.diagnostics import Diagnostics
from postproc.emit.check import program_violations
from postproc.machine import load_machine
from postproc.pipeline import RunOptions, run_file

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def main() -> None:
    for sample, name in (("pocket-3axis", "generic-3axis"), ("cone-frustum-5axis", "grob-g550")):
        machine = load_machine(name)
        # a head machine's joint output needs the tool length (the profile's here)
        options = RunOptions(tool_length=float(machine.tool_length) or 150.0)
        program = run_file(SAMPLES / f"{sample}.cls", name, options, Diagnostics(quiet=True))
        lines = program.count("\n")
        text = program * max(1, 1_000_000 // lines)
        total = text.count("\n")
        cpu, wall = time.process_time(), time.perf_counter()
        found = program_violations(text, machine)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        print(f"{name}: {total:,} lines ({len(text) / 1e6:.1f} MB) checked in {wall:.2f} s "
              f"wall, {cpu:.2f} s CPU: {total / cpu:,.0f} lines/s CPU; {len(found)} violations")


if __name__ == "__main__":
    main()
