"""The options ``postproc run`` shares with ``batch`` and ``report``: one definition, so
every command that runs the pipeline takes them with the same names, help and checks.

(A module of its own: ``postproc.report.cli`` needs them when it is defined, and
``postproc.cli`` imports that module while it registers the commands.)
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from postproc.diagnostics import UserError

Opt = typer.Option
MachineOpt = Annotated[str, Opt("--machine", "-m", help="bundled profile name or TOML path")]
OutputOpt = Annotated[
    Path | None, Opt("--output", "-o", help="write here (atomically) instead of stdout")
]
ErrorsOpt = Annotated[Path | None, Opt("--errors", help="volumetric error map (CSV)")]
OptimizerOpt = Annotated[str, Opt(help="compensation solver: newton, qhga, ga, pso")]
SeedOpt = Annotated[int, Opt(help="seed of the random optimizers")]
LenientOpt = Annotated[
    bool, Opt("--lenient", help="unsupported motion statements become warnings (skipped)")
]
StrictOpt = Annotated[bool, Opt("--strict", help="every unknown statement is an error")]
ArcOpt = Annotated[
    str | None,
    Opt(help="arc direction: nx (clockwise about the axis) or rhr; default: from the file"),
]
NormalizeOpt = Annotated[
    bool, Opt("--normalize-axes", help="normalise non-unit tool axes with a warning")
]
ToolLengthOpt = Annotated[
    float | None, Opt(help="tool length (mm) for tool-side rotary axes; default: profile")
]
MsysOpt = Annotated[
    str, Opt(help="NX MSYS frames: first (the first MCS is the program zero) or absolute")
]
QuietOpt = Annotated[bool, Opt("--quiet", "-q", help="no warnings on stderr")]
FollowOpt = Annotated[
    bool, Opt("--follow-symlinks", help="-o may be a symbolic link: replace its target")
]
ToolsOpt = Annotated[Path | None, Opt("--tools", help="tool table CSV (tool,length in mm)")]
SpindleOpt = Annotated[
    float | None, Opt(help="spindle speed (rpm) for a CL file that starts no spindle")
]
ToolOpt = Annotated[
    int | None, Opt("--tool", help="the tool (number) in the spindle for a CL file that "
                    "loads none (no LOADTL): called at the start like a LOADTL")
]


WindowOpt = Annotated[
    int | None, Opt("--window-poses", help="solve and write the path in windows of about "
                    "this many CL points (the same program; posted whole where windows "
                    "cannot give it, with a note); with -o, the file is streamed. Default: "
                    "65536 for a CL file over 32 MB written with -o; 0: whole")
]


def run_options(lenient: bool, strict: bool, arc_convention: str | None,
                normalize_axes: bool, tool_length: float | None, errors: Path | None,
                optimizer: str, seed: int, msys: str, tools: Path | None = None,
                spindle: float | None = None, tool: int | None = None,
                window: int | None = None):
    """The ``pipeline.RunOptions`` of the command-line options (``UserError`` for a bad
    combination or value)."""
    from postproc.pipeline import RunOptions

    if lenient and strict:
        raise UserError("--lenient and --strict exclude each other")
    if tool_length is not None and not 0.0 <= tool_length <= 2000.0:  # nan fails too
        raise UserError(f"--tool-length {tool_length}: give a length in mm, 0 to 2000")
    if tool is not None and not 1 <= tool <= 99_999_999:
        raise UserError(f"--tool {tool}: give a tool number, 1 or more")
    if spindle is not None and not 1.0 <= spindle <= 200_000.0:  # nan fails too
        raise UserError(f"--spindle {spindle}: give a spindle speed in rpm, 1 to 200000")
    if window is not None and window < 0:
        raise UserError(f"--window-poses {window}: give a number of CL points, 1 or more "
                        "(0: the path whole)")
    return RunOptions(
        policy="strict" if strict else "lenient" if lenient else "default",
        arc_convention=arc_convention,
        normalize_axes=normalize_axes,
        msys=msys,
        tool_length=tool_length,
        errors=errors,
        optimizer=optimizer,
        seed=seed,
        window=window,
        tools=tools,
        spindle=spindle,
        tool=tool,
    )
