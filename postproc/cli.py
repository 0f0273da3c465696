"""Command line: each command loads its inputs, calls the functional core, writes.

G-code goes to stdout (or ``-o FILE``, written atomically); diagnostics go to stderr.
Bad input ends with ``file:line:col: error: ...`` and exit code 2, never a traceback.
"""

from __future__ import annotations

import sys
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
    OutputOpt,
    QuietOpt,
    SeedOpt,
    SpindleOpt,
    StrictOpt,
    ToolLengthOpt,
    ToolOpt,
    ToolsOpt,
    WindowOpt,
)
from postproc.cli_options import run_options as _options
from postproc.cli_support import (
    stream_to_file,
    streamable,
    streamed_options,
    user_errors,
    write_output,
    write_target_check,
)
from postproc.diagnostics import Diagnostics

_SETTINGS = dict(
    name="postproc",
    help="APT/CL cutter-location files to G-code for real 3-, 4- and 5-axis machines.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
_app = typer.Typer(**_SETTINGS)  # ``app``: this with every command (see __getattr__)


@_app.command()
@user_errors
def run(
    cl_file: Annotated[Path, typer.Argument(help="APT/CL cutter-location file")],
    machine: MachineOpt,
    output: OutputOpt = None,
    errors: ErrorsOpt = None,
    optimizer: OptimizerOpt = "newton",
    seed: SeedOpt = 0,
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
    window: WindowOpt = None,
) -> None:
    """Post-process CL_FILE for a machine and write the G-code program."""
    from postproc import progress
    from postproc.pipeline import load_setup, post_process_full
    from postproc.summary import run_summary

    options = _options(lenient, strict, arc_convention, normalize_axes, tool_length, errors,
                       optimizer, seed, msys, tools=tools, spindle=spindle, tool=tool,
                       window=window)
    if output is not None:  # refuse a bad -o before the work, and again when writing
        write_target_check(output, (cl_file,), follow_symlinks)
    mach, error_map = load_setup(machine, options)
    diag = Diagnostics(quiet=quiet)
    options = streamed_options(cl_file, options, error_map, output)
    if options.window and output is not None and streamable(options, error_map):
        with progress.pose_bar(progress.wanted(quiet), diag, progress.size_of(cl_file)) as bar:
            result = stream_to_file(cl_file, mach, error_map, options, diag, output,
                                    follow_symlinks=follow_symlinks, progress=bar)
    else:
        with progress.stage_bar(progress.wanted(quiet), diag=diag) as on_stage:
            result = post_process_full(cl_file, mach, error_map, options, diag,
                                       on_stage=on_stage)
        write_output(result.program, output, inputs=(cl_file,), follow_symlinks=follow_symlinks)
    if not quiet:
        summary = run_summary(result, mach, output=str(output) if output else "stdout",
                              warnings=len(diag.warnings))
        print(summary.format(), file=sys.stderr)


@_app.command()
@user_errors
def batch(
    cl_files: Annotated[list[str], typer.Argument(help="APT/CL files or globs ('cl/**/*.cls')")],
    machine: MachineOpt,
    out_dir: Annotated[Path, Opt("--out-dir", "-d", help="folder for the programs")],
    errors: ErrorsOpt = None,
    jobs: Annotated[int | None, Opt("--jobs", "-j", min=1,
                                    help="worker processes (default: all cores)")] = None,
    resume: Annotated[bool, Opt("--resume", help="skip inputs whose program is complete "
                                "and newer than the input")] = False,
    summary: Annotated[Path | None, Opt("--summary", help="write the outcome of every "
                                        "file as JSON here")] = None,
    scheduler: Annotated[str | None, Opt("--scheduler", help="run on a Dask distributed "
                                         "cluster: tcp://HOST:PORT (postproc[dask])")] = None,
    optimizer: OptimizerOpt = "newton",
    seed: SeedOpt = 0,
    lenient: LenientOpt = False,
    strict: StrictOpt = False,
    arc_convention: ArcOpt = None,
    normalize_axes: NormalizeOpt = False,
    tool_length: ToolLengthOpt = None,
    msys: MsysOpt = "first",
    quiet: QuietOpt = False,
    tools: ToolsOpt = None,
    spindle: SpindleOpt = None,
    tool: ToolOpt = None,
) -> None:
    """Post-process many CL files for one machine into OUT_DIR (one program each, named
    after the CL file with the dialect's extension), in parallel. A file that fails is
    reported under its name and the others still run; exit code 2 if any failed."""
    from postproc import batch as batches
    from postproc import progress

    options = _options(lenient, strict, arc_convention, normalize_axes, tool_length, errors,
                       optimizer, seed, msys, tools=tools, spindle=spindle, tool=tool)
    bar = progress.file_bar(progress.wanted(quiet), len(cl_files))

    def on_done(out, done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.update(1)
        text = batches.file_report(out, quiet)
        if text:
            progress.write_above(bar, text)

    try:
        result = batches.run_batch(cl_files, machine, options, out_dir, jobs=jobs,
                                   resume=resume, scheduler=scheduler, on_done=on_done)
    except KeyboardInterrupt:
        print("batch: interrupted; the programs written so far are complete (rerun with"
              " --resume to finish)", file=sys.stderr)
        raise typer.Exit(130) from None
    finally:
        if bar is not None:
            bar.close()
    if summary is not None:
        batches.write_json(result.as_dict(machine=machine, errors=errors and str(errors),
                                          out_dir=str(out_dir)), summary)
    print(batches.summary_table(result) if not quiet else
          batches.summary_table(result).splitlines()[-1], file=sys.stderr)
    if not result.ok:
        raise typer.Exit(2)


def _register_subcommands() -> None:
    """The other commands and command groups, on ``_app`` (their modules are imported
    here: a ``postproc run`` parsed by :func:`_alone` needs none of them)."""
    from postproc.compensate import cli as compensate_cli
    from postproc.emit import cli as emit_cli
    from postproc.machine import cli as machine_cli

    _app.add_typer(machine_cli.app, name="machines")
    _app.add_typer(compensate_cli.errors_app, name="errors")
    _app.command("study")(user_errors(compensate_cli.study))
    _app.command("verify")(user_errors(emit_cli.verify))
    from postproc.calibrate import cli as calibrate_cli
    from postproc.report import cli as report_cli
    from postproc.ui import cli as ui_cli

    _app.add_typer(calibrate_cli.calibrate_app, name="calibrate")
    _app.command("report")(user_errors(report_cli.report))
    _app.command("ui")(user_errors(ui_cli.ui))


def _full_app() -> typer.Typer:
    """``_app`` with every command, registered on first use (``app``)."""
    if "app" not in globals():
        _register_subcommands()
        _set_short_helps(_app)
        globals()["app"] = _app
    return _app


def _set_short_helps(app: typer.Typer) -> None:
    """Every command of ``app`` and its groups without a short help gets its docstring's
    first sentence (:func:`short_help`) for the ``--help`` lists."""
    for command in app.registered_commands:
        if command.short_help is None and command.callback is not None:
            command.short_help = short_help(command.callback.__doc__ or "")
    for group in app.registered_groups:
        if group.typer_instance is not None:
            _set_short_helps(group.typer_instance)


def short_help(doc: str) -> str:
    """The first sentence of a command's docstring on one line, for ``postproc --help``'s
    list (the docstring's own line breaks would show there)."""
    first = " ".join(doc.strip().split("\n\n")[0].split()).replace("``", "'")
    end = first.find(". ")
    return first if end < 0 else first[:end + 1]


def __getattr__(name: str):
    if name == "app":  # ``from postproc.cli import app``: the whole command line
        return _full_app()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: commands whose runs are parsed by an app holding that command alone (see main)
_ALONE = ("run",)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] in _ALONE:
        _alone(sys.argv[1])()
        return
    _full_app()()


def _alone(name: str) -> typer.Typer:
    """An app with ``app``'s settings and its command ``name`` only: ``postproc run ...``
    parses and runs the same, without building the click commands of all the others
    (~20 ms of every start). A callback keeps it a group, so ``run`` stays a word."""
    one = typer.Typer(**_SETTINGS)
    one.registered_commands = [c for c in _app.registered_commands
                               if (c.name or c.callback.__name__) == name]

    @one.callback()
    def _group() -> None:
        pass

    return one


if __name__ == "__main__":
    main()
