"""Helpers shared by every command: user errors to stderr, atomic output files."""

from __future__ import annotations

import contextlib
import os
import stat
import sys
import tempfile
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Any

import typer

from postproc.diagnostics import Location, UserError
from postproc.pipeline import BYTES_PER_POSE


def user_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a UserError into ``file:line:col: error: ...`` on stderr and its exit code."""

    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except UserError as err:
            print(err.format(), file=sys.stderr)
            raise typer.Exit(err.exit_code) from None
        except OSError as err:
            name = getattr(err, "filename", None) or ""
            print(f"{name}: error: {err.strerror or err}", file=sys.stderr)
            raise typer.Exit(2) from None
        except MemoryError:
            print("error: out of memory: a run holds the whole toolpath in memory (about "
                  f"{BYTES_PER_POSE // 1000} kB per CL point at its peak); split the CL "
                  "file (at a tool change) or run it on a machine with more memory; no "
                  "program written", file=sys.stderr)
            raise typer.Exit(3) from None

    return wrapper


def write_output(text: str, output: Path | None, *, inputs: tuple[Path, ...] = (),
                 follow_symlinks: bool = False) -> None:
    """Write ``text`` to stdout, or atomically to ``output`` (temp file + rename), so a
    failed run never leaves a partial file or clobbers an existing one.

    ``output`` must be a regular file or not exist: a device, FIFO or folder is refused,
    a symbolic link too unless ``follow_symlinks`` (then its target is replaced), and so
    is any of the ``inputs``. A new file gets the usual mode (0666 less the umask), a
    replaced one keeps its mode. Write errors (disk full, permissions) name the file."""
    if output is None:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    with atomic_output(output, inputs=inputs, follow_symlinks=follow_symlinks) as handle:
        handle.write(text.encode("utf-8"))


@contextlib.contextmanager
def atomic_output(output: Path, *, inputs: tuple[Path, ...] = (),
                  follow_symlinks: bool = False):
    """A binary file to write the program to, renamed onto ``output`` when the block
    ends without an exception (else removed: nothing written); the rules and errors of
    :func:`write_output`. The handle may be truncated and written again."""
    output = Path(output)
    target = _output_target(output, inputs, follow_symlinks)
    directory = target.parent if str(target.parent) else Path(".")
    try:
        existing = target.stat().st_mode & 0o7777
    except FileNotFoundError:
        existing = None
    except OSError as err:
        raise UserError(f"cannot write the program: {err.strerror}", Location(str(output))) \
            from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    except OSError as err:
        raise UserError(f"cannot write the program: {err.strerror} (folder "
                        f"{directory})", Location(str(output))) from None
    kept = "the file is unchanged" if existing is not None else "nothing written"
    try:
        try:
            os.fchmod(fd, existing if existing is not None else 0o666 & ~_umask())
            handle = os.fdopen(fd, "wb")
        except OSError as err:
            os.close(fd)
            raise UserError(f"cannot write the program: {err.strerror}; {kept}",
                            Location(str(output))) from None
        with handle:
            try:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
            except OSError as err:
                raise UserError(f"cannot write the program: {err.strerror}; {kept}",
                                Location(str(output))) from None
        try:
            os.replace(tmp, target)
        except OSError as err:
            raise UserError(f"cannot write the program: {err.strerror}; {kept}",
                            Location(str(output))) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def streamable(options, error_map) -> bool:
    """Whether a run can be streamed (``pipeline.post_stream``): no map, or newton."""
    return error_map is None or options.optimizer == "newton"


def streamed_options(cl_file: Path, options, error_map, output: Path | None):
    """``options`` with windows of ``windowed.WINDOW_POSES`` for a CL file the reader reads
    in pieces (over ``parse.reader.PIECES_ABOVE``) written to a file, when the user gave
    no ``--window-poses``: large files stream by default."""
    from dataclasses import replace

    from postproc.parse.reader import PIECES_ABOVE
    from postproc.windowed import WINDOW_POSES

    if options.window is not None or output is None or not streamable(options, error_map):
        return options
    try:
        large = Path(cl_file).stat().st_size > PIECES_ABOVE
    except OSError:
        return options  # the reader says why
    return replace(options, window=WINDOW_POSES) if large else options


def stream_to_file(cl_file: Path, machine, error_map, options, diag, output: Path, *,
                   inputs: tuple[Path, ...] | None = None, follow_symlinks: bool = False,
                   progress=None):
    """The program of ``cl_file`` streamed into ``output`` (atomically, ``pipeline.
    post_stream``), or posted whole (with a note) where windows cannot give it; the
    RunResult. ``progress``: ``progress.pose_bar``'s, or None."""
    from dataclasses import replace

    from postproc.diagnostics import Diagnostics
    from postproc.pipeline import post_process_full, post_stream
    from postproc.windowed import WindowMismatch

    inputs = (Path(cl_file),) if inputs is None else inputs
    since = len(diag.messages)
    with atomic_output(output, inputs=inputs, follow_symlinks=follow_symlinks) as handle:
        try:
            return post_stream(Path(cl_file), machine, options, diag, handle.write, error_map,
                               progress)
        except WindowMismatch as err:
            diag.note(f"--window-poses: the path is posted whole ({err})")
            handle.seek(0)
            handle.truncate()
            whole = Diagnostics(quiet=True)
            result = post_process_full(Path(cl_file), machine, error_map,
                                       replace(options, window=None), whole,
                                       on_stage=None if progress is None else progress.on_stage)
            diag.forward_untold(whole.messages, since)  # (the windows told some of them)
            handle.write(result.program.encode("utf-8"))
            return result


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _output_target(output: Path, inputs: tuple[Path, ...], follow_symlinks: bool) -> Path:
    """The file to replace for ``-o output``, or ``UserError`` if it must not be."""
    where = Location(str(output))
    target = output
    if output.is_symlink():
        if not follow_symlinks:
            raise UserError("is a symbolic link; postproc does not write through links "
                            "(give the real file, or --follow-symlinks)", where)
        target = Path(os.path.realpath(output))
    try:
        info = target.stat()
    except FileNotFoundError:
        info = None
    except OSError as err:
        raise UserError(f"cannot write the program: {err.strerror}", where) from None
    if info is not None and not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file (a device, " \
            "FIFO or socket)"
        raise UserError(f"is {kind}; programs are written to regular files only", where)
    for given in inputs:
        try:
            same = info is not None and os.path.samefile(given, target)
        except OSError:
            same = False
        if same:
            raise UserError(f"is the input file {given}; give another output name", where)
    return target


def write_target_check(output: Path, inputs: tuple[Path, ...], follow_symlinks: bool) -> None:
    """Refuse ``-o output`` up front (see ``write_output``), before any work is done."""
    _output_target(Path(output), tuple(Path(p) for p in inputs), follow_symlinks)
