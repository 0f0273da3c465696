"""``postproc report PART.cls --machine M [options of run] [--population P] [--generations G]
-o report.html``: the program ``postproc run`` writes with the same options, drawn."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from postproc.cli_options import (
    ArcOpt,
    ErrorsOpt,
    FollowOpt,
    LenientOpt,
    MachineOpt,
    MsysOpt,
    NormalizeOpt,
    Opt,
    OptimizerOpt,
    QuietOpt,
    SeedOpt,
    SpindleOpt,
    StrictOpt,
    ToolLengthOpt,
    ToolOpt,
    ToolsOpt,
)
from postproc.diagnostics import Diagnostics, UserError


def report(
    cl_file: Annotated[Path, typer.Argument(help="APT/CL cutter-location file")],
    machine: MachineOpt,
    output: Annotated[Path | None, Opt("--output", "-o", help="the HTML file (written "
                                       "atomically) instead of stdout")] = None,
    errors: ErrorsOpt = None,
    optimizer: OptimizerOpt = "newton",
    seed: SeedOpt = 0,
    population: Annotated[int | None, Opt(help="population size (QHGA, GA, PSO)")] = None,
    generations: Annotated[int | None, Opt(help="generations / iterations")] = None,
    lenient: LenientOpt = False,
    strict: StrictOpt = False,
    arc_convention: ArcOpt = None,
    normalize_axes: NormalizeOpt = False,
    tool_length: ToolLengthOpt = None,
    msys: MsysOpt = "first",
    quiet: QuietOpt = False,
    follow_symlinks: FollowOpt = False,
    tools: ToolsOpt = None,
    spindle: SpindleOpt = None,
    tool: ToolOpt = None,
) -> None:
    """Write one self-contained HTML report (plots, summary, events, warnings) of CL_FILE
    post-processed for a machine exactly as ``postproc run`` does with the same options
    (the same pipeline, checks and errors); opens offline (plotly.js is inlined)."""
    from postproc import progress
    from postproc.cli_options import run_options
    from postproc.cli_support import write_output, write_target_check
    from postproc.pipeline import load_setup
    from postproc.report import build_report_data, report_html
    from postproc.report.settings import population_settings

    options = run_options(lenient, strict, arc_convention, normalize_axes, tool_length,
                          errors, optimizer, seed, msys, tools=tools, spindle=spindle,
                          tool=tool)
    if errors is None and (population is not None or generations is not None):
        raise UserError("--population/--generations need --errors (they set the optimizer)")
    settings = population_settings(population, generations)
    if output is not None:  # refuse a bad -o before the work, and again when writing
        write_target_check(output, (cl_file,), follow_symlinks)
    mach, error_map = load_setup(machine, options)
    diag = Diagnostics(quiet=quiet)
    with progress.stage_bar(progress.wanted(quiet), diag=diag) as on_stage:
        data = build_report_data(cl_file, mach, error_map, options, diag=diag,
                                 settings=settings, on_stage=on_stage)
    write_output(report_html(data), output, inputs=(cl_file,),
                 follow_symlinks=follow_symlinks)
