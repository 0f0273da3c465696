"""Many CL files for one machine: a process pool (or a Dask cluster) over files.

:func:`run_batch` posts every input into ``out_dir`` (one program each, named after the
input with the dialect's extension) and returns a :class:`FileOutcome` per input, in
input order. One bad file never stops the batch: a user error is that file's failure, an
internal error (an exception, or a worker process that dies) is that file's crash.
Programs are written atomically (temp file + rename), so an interrupted batch leaves
complete programs or none; ``resume=True`` skips inputs whose program is complete and
newer than the input, the profile and the error map.

The work of one file is :func:`post_file` (or :func:`post_text` where the worker may not
share the file system, as on a Dask cluster); both call the same
:func:`postproc.pipeline.post_process_full` as ``postproc run``, so a batch writes the
same bytes as single runs.
"""

from __future__ import annotations

import copy
import glob
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

from postproc.diagnostics import Diagnostics, UserError
from postproc.pipeline import PROGRAM_SUFFIX, RunOptions

STATUSES = ("ok", "failed", "crashed", "skipped")


@dataclass(frozen=True)
class Job:
    input: Path
    target: Path


@dataclass
class FileOutcome:
    """What became of one input. ``messages``: its warnings and notes (and the error),
    as ``postproc run`` would print them; ``summary``: RunSummary.as_dict() when ok."""

    input: str
    output: str | None
    status: str  # one of STATUSES
    poses: int = 0
    lines: int = 0
    warnings: int = 0
    seconds: float = 0.0
    messages: list[str] = field(default_factory=list)
    error: str | None = None
    summary: dict | None = None

    def as_dict(self) -> dict:
        return asdict(self)


# --- inputs and targets ------------------------------------------------------------


def expand_inputs(patterns: Iterable[str]) -> tuple[list[Path], list[FileOutcome]]:
    """Files named by ``patterns`` (paths or globs, ``**`` recursive), each once, in
    order; a glob that matches no file is a failed outcome of its own."""
    files: list[Path] = []
    seen: set[Path] = set()
    missing: list[FileOutcome] = []
    for pattern in patterns:
        pattern = str(pattern)
        if glob.has_magic(pattern):
            found = sorted(Path(p) for p in glob.glob(pattern, recursive=True)
                           if Path(p).is_file())
            if not found:
                missing.append(FileOutcome(pattern, None, "failed",
                                           error=f"{pattern}: error: no file matches"))
        else:
            found = [Path(pattern)]
        for path in found:
            key = path.resolve()
            if key not in seen:
                seen.add(key)
                files.append(path)
    return files, missing


def program_name(cl: Path, suffix: str) -> str:
    """``part.cls`` -> ``part`` + suffix (everything after the first dot goes)."""
    return cl.name.split(".")[0] + suffix


def plan_jobs(inputs: list[Path], out_dir: Path, suffix: str
              ) -> tuple[list[Job], list[FileOutcome]]:
    """A job per input; an input whose program would overwrite another's fails."""
    jobs: list[Job] = []
    failed: list[FileOutcome] = []
    owner: dict[Path, Path] = {}
    for cl in inputs:
        target = out_dir / program_name(cl, suffix)
        if target in owner:
            failed.append(FileOutcome(
                str(cl), None, "failed",
                error=f"{cl}: error: its program {target} would overwrite the one of "
                      f"{owner[target]}; rename one of the two"))
            continue
        owner[target] = cl
        jobs.append(Job(cl, target))
    return jobs, failed


def up_to_date(job: Job, depends_on: Iterable[Path]) -> bool:
    """The program exists (programs are renamed into place whole, so it is complete) and
    is at least as new as the input and every file in ``depends_on``."""
    try:
        made = job.target.stat().st_mtime_ns
        newest = max([job.input.stat().st_mtime_ns]
                     + [Path(p).stat().st_mtime_ns for p in depends_on])
    except OSError:
        return False
    return made >= newest


def remove_stale_temps(jobs: Iterable[Job]) -> int:
    """Delete the temp files an interrupted batch left beside its targets."""
    count = 0
    for job in jobs:
        for tmp in job.target.parent.glob(f".{glob.escape(job.target.name)}.*.tmp"):
            tmp.unlink(missing_ok=True)
            count += 1
    return count


# --- the work of one file (runs in a worker process) --------------------------------

_SETUP: tuple | None = None  # (machine, error_map) of this worker process


def _init_worker(setup: tuple, threads: int | None = None) -> None:
    global _SETUP
    _SETUP = setup
    if threads is not None:  # the pool shares the cores: fewer kernel threads each
        from postproc import parallel

        parallel.set_threads(threads)  # the compensation kernel's threads too


def post_text(name: str, text: str | None, setup: tuple, options: RunOptions
              ) -> tuple[FileOutcome, str | None]:
    """Post one CL file (``text``, or read from the path ``name`` when None) with
    ``setup = (machine, error_map)``; return its outcome and program (None on failure).
    Never raises for a problem of the file: user errors and crashes are outcomes."""
    from postproc.pipeline import post_process_full

    def post(machine, emap, diag):
        return post_process_full(Path(name), machine, emap, options, diag, text=text), ""

    out, result = _outcome(name, setup, post)
    return out, None if result is None else result.program


def _outcome(name: str, setup: tuple, post) -> tuple[FileOutcome, object]:
    """The outcome of ``post(machine, error_map, diag) -> (RunResult, output name)`` for
    the input ``name``, and its RunResult (None on failure): user errors and crashes
    become the outcome's error, never an exception."""
    from postproc.summary import run_summary

    t0 = time.perf_counter()
    machine, error_map = setup
    diag = Diagnostics(quiet=True)
    out = FileOutcome(name, None, "failed")
    result = None
    try:
        emap = None if error_map is None else copy.deepcopy(error_map)  # fresh counters
        result, output = post(machine, emap, diag)
        summary = run_summary(result, machine, output=output, warnings=len(diag.warnings))
        out.status, out.poses, out.lines = "ok", summary.poses, summary.blocks
        out.summary = summary.as_dict()
    except UserError as err:
        out.error, result = err.format(), None
    except OSError as err:
        out.error, result = f"{name}: error: {err.strerror or err}", None
    except Exception as err:  # a bug: this file's crash, not the batch's
        out.status, result = "crashed", None
        tb = traceback.format_exception(err)
        out.error = (f"{name}: internal error: {type(err).__name__}: {err}\n"
                     + "".join(tb[-3:]).rstrip())
    out.messages = list(diag.messages)
    out.warnings = len(diag.warnings)
    out.seconds = time.perf_counter() - t0
    return out, result


def post_file(job: Job, options: RunOptions) -> FileOutcome:
    """Post ``job.input`` into ``job.target`` (atomically) with this worker's setup."""
    from postproc.cli_support import write_output

    assert _SETUP is not None, "worker not initialised"
    from postproc.cli_support import streamable, streamed_options

    streaming = streamed_options(job.input, options, _SETUP[1], job.target)
    if streaming.window and streamable(streaming, _SETUP[1]):
        return stream_file(job, streaming)
    out, program = post_text(str(job.input), None, _SETUP, options)
    if program is not None:
        try:
            write_output(program, job.target, inputs=(job.input,))
            out.output = str(job.target)
            out.summary["output"] = str(job.target)
        except UserError as err:
            out.status, out.error = "failed", err.format()
        except OSError as err:
            out.status, out.error = "failed", f"{job.target}: error: {err.strerror or err}"
    return out


def stream_file(job: Job, options: RunOptions) -> FileOutcome:
    """``post_file`` of a large CL file: streamed into ``job.target`` as ``run -o``
    streams it (``cli_support.stream_to_file``); the same outcome fields."""
    from postproc.cli_support import stream_to_file

    def post(machine, emap, diag):
        return (stream_to_file(job.input, machine, emap, options, diag, job.target),
                str(job.target))

    out, result = _outcome(str(job.input), _SETUP, post)
    if result is not None:
        out.output = str(job.target)
    return out


# --- running many -------------------------------------------------------------------


def _crashed(job: Job, why: str) -> FileOutcome:
    return FileOutcome(str(job.input), None, "crashed",
                       error=f"{job.input}: internal error: {why}")


def run_pool(jobs: list[Job], setup: tuple, options: RunOptions, workers: int,
             worker: Callable[[Job, RunOptions], FileOutcome] = post_file
             ) -> Iterator[tuple[int, FileOutcome]]:
    """Yield ``(index into jobs, outcome)`` as files finish, ``workers`` processes at a
    time. At most ``workers`` files are in flight, so a worker process that dies (the
    pool breaks) leaves only those as suspects: each is retried alone in a fresh pool,
    and the one that kills it again is reported as crashed; the rest go on."""
    todo = list(range(len(jobs)))
    todo.reverse()  # pop() from the end = input order
    while todo:
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                   initargs=(setup, max(1, default_jobs() // workers)))
        running: dict = {}
        broken: list[int] = []
        try:
            while (todo or running) and not broken:
                while todo and len(running) < workers:
                    i = todo.pop()
                    running[pool.submit(worker, jobs[i], options)] = i
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = running.pop(fut)
                    try:
                        yield i, fut.result()
                    except BrokenProcessPool:
                        broken.append(i)
            broken.extend(running.values())  # the pool is broken: suspects too
            running.clear()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        for i in sorted(broken):
            yield i, _retry_alone(jobs[i], setup, options, worker)


def _retry_alone(job: Job, setup: tuple, options: RunOptions, worker) -> FileOutcome:
    with ProcessPoolExecutor(max_workers=1, initializer=_init_worker,
                             initargs=(setup,)) as pool:
        try:
            return pool.submit(worker, job, options).result()
        except BrokenProcessPool:
            return _crashed(job, "the worker process died while posting this file")


def run_dask(jobs: list[Job], setup: tuple, options: RunOptions, scheduler: str
             ) -> Iterator[tuple[int, FileOutcome]]:
    """As :func:`run_pool`, on the Dask distributed cluster at ``scheduler``
    (``tcp://HOST:PORT``). The CL text goes to the workers and the program comes back, so
    they need not share this file system; programs are written here, atomically."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UserError("--scheduler needs Dask distributed: pip install 'postproc[dask]'"
                        ) from None
    from postproc.cli_support import write_output

    try:
        client = Client(scheduler, timeout=20)
    except (OSError, TimeoutError) as err:
        raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None
    try:
        setup_f = client.scatter(setup, broadcast=True)
        futures = {}
        for i, job in enumerate(jobs):
            try:
                text = job.input.read_bytes()
            except OSError as err:
                yield i, FileOutcome(str(job.input), None, "failed",
                                     error=f"{job.input}: error: cannot read the CL file: "
                                           f"{err.strerror or err}")
                continue
            decoded = _decode(text)
            futures[client.submit(post_text, str(job.input), decoded, setup_f, options,
                                  pure=False)] = i
        for fut in as_completed(futures):
            i = futures[fut]
            job = jobs[i]
            try:
                out, program = fut.result()
            except Exception as err:  # the worker died (KilledWorker) or similar
                yield i, _crashed(job, f"{type(err).__name__}: {err}")
                continue
            if program is not None:
                try:
                    write_output(program, job.target, inputs=(job.input,))
                    out.output = str(job.target)
                    out.summary["output"] = str(job.target)
                except UserError as err:
                    out.status, out.error = "failed", err.format()
                except OSError as err:
                    out.status = "failed"
                    out.error = f"{job.target}: error: {err.strerror or err}"
            yield i, out
    finally:
        client.close()


def _decode(data: bytes) -> str:
    """As the reader decodes a file: UTF-8, else Latin-1."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@dataclass
class BatchResult:
    outcomes: list[FileOutcome]
    seconds: float

    def count(self, status: str) -> int:
        return sum(o.status == status for o in self.outcomes)

    @property
    def ok(self) -> bool:
        return self.count("failed") == 0 and self.count("crashed") == 0

    def as_dict(self, **about) -> dict:
        return {**about, "seconds": round(self.seconds, 3),
                "totals": {s: self.count(s) for s in STATUSES},
                "files": [o.as_dict() for o in self.outcomes]}


def run_batch(patterns: Iterable[str], machine_spec: str, options: RunOptions,
              out_dir: Path, *, jobs: int | None = None, resume: bool = False,
              scheduler: str | None = None,
              on_done: Callable[[FileOutcome, int, int], None] | None = None,
              worker: Callable[[Job, RunOptions], FileOutcome] = post_file) -> BatchResult:
    """Post every file of ``patterns`` for ``machine_spec`` into ``out_dir``.

    Loads the profile and the error map first (a bad one is a UserError for the whole
    batch). ``on_done(outcome, done, total)`` is called as each file finishes (in
    completion order); the result lists the outcomes in input order."""
    from postproc.machine.loader import machine_path
    from postproc.pipeline import load_setup

    t0 = time.perf_counter()
    setup = load_setup(machine_spec, options)
    suffix = PROGRAM_SUFFIX[setup[0].controller.dialect]
    inputs, unmatched = expand_inputs(patterns)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    all_jobs, clashes = plan_jobs(inputs, out_dir, suffix)
    outcomes: dict[Path, FileOutcome] = {}
    pending: list[Job] = []
    depends = [machine_path(machine_spec)]
    if options.errors is not None:
        depends.append(Path(options.errors))
    if resume:
        remove_stale_temps(all_jobs)
    for job in all_jobs:
        if resume and up_to_date(job, depends):
            outcomes[job.input] = FileOutcome(str(job.input), str(job.target), "skipped")
        else:
            pending.append(job)
    total = len(all_jobs) + len(clashes) + len(unmatched)
    done = 0
    for out in [*unmatched, *clashes, *outcomes.values()]:
        done += 1
        if on_done is not None:
            on_done(out, done, total)
    if pending:
        if scheduler is not None:
            stream = run_dask(pending, setup, options, scheduler)
        else:
            workers = max(1, min(jobs or default_jobs(), len(pending)))
            stream = run_pool(pending, setup, options, workers, worker)
        for i, out in stream:
            outcomes[pending[i].input] = out
            done += 1
            if on_done is not None:
                on_done(out, done, total)
    clash_by_input = {o.input: o for o in clashes}
    ordered = [*unmatched]
    for cl in inputs:
        job_out = outcomes.get(cl)
        ordered.append(job_out if job_out is not None else clash_by_input[str(cl)])
    return BatchResult(ordered, time.perf_counter() - t0)


# --- reporting ----------------------------------------------------------------------


def summary_table(result: BatchResult) -> str:
    """The table of a batch: file, poses, lines, warnings, seconds, status."""
    rows = [("file", "poses", "lines", "warnings", "seconds", "status")]
    for o in result.outcomes:
        rows.append((Path(o.input).name, f"{o.poses:,}", f"{o.lines:,}", str(o.warnings),
                     f"{o.seconds:.2f}", o.status))
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = []
    for r in rows:
        cells = [r[0].ljust(widths[0])] + [r[c].rjust(widths[c]) for c in range(1, 5)]
        lines.append("  ".join([*cells, r[5]]))
    totals = ", ".join(f"{result.count(s)} {s}" for s in STATUSES if result.count(s))
    lines.append(f"batch: {len(result.outcomes)} files in {result.seconds:.1f} s: {totals}")
    return "\n".join(lines)


def file_report(out: FileOutcome, quiet: bool) -> str:
    """What to print under a file's name when it finishes ("" for nothing)."""
    body = [] if quiet else list(out.messages)
    if out.error:
        body.append(out.error)
    if not body:
        return ""
    head = f"{out.input}: {out.status}" + (f" -> {out.output}" if out.output else "")
    return "\n".join([head, *("  " + line for m in body for line in m.splitlines())])


def write_json(data: dict, path: Path) -> None:
    import json

    from postproc.cli_support import write_output

    write_output(json.dumps(data, indent=2) + "\n", Path(path))


def stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False
