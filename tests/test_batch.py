"""postproc batch: the same bytes as single runs (process pool and Dask LocalCluster),
one bad or crashing file never stops the batch, --resume after an interruption."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import CORPUS, REPO, SAMPLES, on_a_terminal, run_cli

CORPUS_2 = CORPUS.parent / "cl-2"
SAMPLE_FILES = sorted(SAMPLES.glob("*.cls"))


def _cl_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.name != "SOURCES.md")


def _need(folder: Path) -> None:
    if not folder.is_dir():
        pytest.skip(f"shared CL corpus not found at {folder}")


def _single(path: Path, machine: str, errors: Path | None = None) -> tuple[str, str | None]:
    """("ok", program) or ("failed", error text) of a single run, as postproc run does it."""
    import postproc
    from postproc.diagnostics import UserError

    try:
        return "ok", postproc.post(path, machine, errors=errors)
    except UserError as err:
        return "failed", err.format()


@pytest.fixture(scope="module")
def error_map(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("map") / "hermle.csv"
    res = run_cli("errors", "synth", "--machine", "hermle-c42", "--seed", "3", "-o", str(path))
    assert res.returncode == 0, res.stderr
    return path


def _summary(path: Path) -> dict:
    data = json.loads(path.read_text())
    return {Path(f["input"]).name: f for f in data["files"]} | {"": data}


def test_batch_of_the_samples_writes_the_bytes_of_single_runs(tmp_path: Path, error_map: Path):
    out = tmp_path / "out"
    res = run_cli("batch", str(SAMPLES / "*.cls"), "--machine", "hermle-c42", "--errors",
                  str(error_map), "--out-dir", str(out), "--jobs", "2",
                  "--summary", str(tmp_path / "s.json"))
    assert res.returncode == 0, res.stderr
    summary = _summary(tmp_path / "s.json")
    assert summary[""]["totals"] == {"ok": 3, "failed": 0, "crashed": 0, "skipped": 0}
    assert sorted(p.name for p in out.iterdir()) == [
        "cone-frustum-5axis.h", "impeller-5axis.h", "pocket-3axis.h"]
    for cl in SAMPLE_FILES:
        single = run_cli("run", str(cl), "--machine", "hermle-c42", "--errors", str(error_map),
                         "-q")
        assert single.returncode == 0, single.stderr
        program = (out / (cl.stem + ".h")).read_text()
        assert program == single.stdout, cl.name
        row = summary[cl.name]
        assert row["status"] == "ok"
        assert row["lines"] == len(program.splitlines())
        assert row["summary"]["output"] == str(out / (cl.stem + ".h"))
        # the table names every file with its numbers
        table_row = next(line for line in res.stderr.splitlines()
                         if line.startswith(cl.name + " "))
        assert table_row.split()[1:4] == [f"{row['poses']:,}", f"{row['lines']:,}",
                                              str(row["warnings"])]


@pytest.fixture(scope="module")
def corpus_singles() -> dict[str, dict[str, tuple[str, str | None]]]:
    """Single-run outcomes of every corpus file on xyzac-trt, by folder and name."""
    out = {}
    for folder in (CORPUS, CORPUS_2):
        if folder.is_dir():
            out[folder.name] = {p.name: _single(p, "xyzac-trt") for p in _cl_files(folder)}
    return out


def _check_against_singles(out_dir: Path, summary: dict, singles: dict) -> None:
    assert set(singles) <= set(summary)
    for name, (status, text) in singles.items():
        row = summary[name]
        assert row["status"] == status, (name, row["error"])
        target = out_dir / (name.split(".")[0] + ".ngc")
        if status == "ok":
            assert target.read_text() == text, name
        else:
            assert not target.exists()
            assert row["error"] == text


@pytest.mark.parametrize("folder", [CORPUS, CORPUS_2], ids=["cl", "cl-2"])
def test_batch_of_a_corpus_folder_matches_single_runs(tmp_path: Path, folder: Path,
                                                      corpus_singles):
    _need(folder)
    files = _cl_files(folder)
    out = tmp_path / "out"
    res = run_cli("batch", *map(str, files), "--machine", "xyzac-trt", "--out-dir", str(out),
                  "--jobs", "2", "--summary", str(tmp_path / "s.json"), "-q", timeout=900)
    assert "Traceback" not in res.stderr
    singles = corpus_singles[folder.name]
    failed = sum(s == "failed" for s, _ in singles.values())
    assert res.returncode == (2 if failed else 0), res.stderr[-2000:]
    summary = _summary(tmp_path / "s.json")
    _check_against_singles(out, summary, singles)
    assert summary[""]["totals"]["ok"] == len(files) - failed
    # each failure is printed under its own name, with its located error
    for name, (status, text) in singles.items():
        if status == "failed":
            assert f"{folder / name}: failed\n  {text.splitlines()[0]}" in res.stderr


def test_batch_on_a_dask_local_cluster_matches_single_runs(tmp_path: Path, error_map: Path,
                                                          corpus_singles):
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    from postproc.batch import run_batch
    from postproc.pipeline import RunOptions

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        # the samples, compensated, through the command line
        res = run_cli("batch", *map(str, SAMPLE_FILES), "--machine", "hermle-c42",
                      "--errors", str(error_map), "--out-dir", str(tmp_path / "samples"),
                      "--scheduler", address, "--summary", str(tmp_path / "s.json"))
        assert res.returncode == 0, res.stderr
        for cl in SAMPLE_FILES:
            status, program = _single(cl, "hermle-c42", error_map)
            assert (tmp_path / "samples" / (cl.stem + ".h")).read_text() == program
        # both corpus folders, through the API the command calls
        for folder in (CORPUS, CORPUS_2):
            if not folder.is_dir():
                continue
            out = tmp_path / folder.name
            result = run_batch(list(map(str, _cl_files(folder))), "xyzac-trt", RunOptions(),
                               out, scheduler=address)
            summary = {Path(o.input).name: o.as_dict() for o in result.outcomes}
            _check_against_singles(out, summary, corpus_singles[folder.name])


def _write_cl(path: Path, lines: int, seed: int) -> None:
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        from bench_parse import write_cl_file
    finally:
        sys.path.pop(0)
    write_cl_file(path, lines, seed)


def test_an_interrupted_batch_is_finished_by_resume(tmp_path: Path):
    inputs = tmp_path / "in"
    inputs.mkdir()
    for i in range(8):
        _write_cl(inputs / f"part{i}.cls", 30_000, seed=i)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "postproc", "batch", str(inputs / "*.cls"), "--machine",
           "xyzac-trt", "--out-dir", str(out), "--jobs", "1", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if out.is_dir() and any(p.suffix == ".ngc" for p in out.iterdir()):
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the batch finished before it could be interrupted"
    os.killpg(proc.pid, signal.SIGKILL)  # the hardest interruption: no clean-up at all
    proc.wait()
    done = sorted(p.name for p in out.iterdir() if p.suffix == ".ngc")
    assert 1 <= len(done) < 8
    singles = {p.stem: _single(p, "xyzac-trt")[1] for p in sorted(inputs.iterdir())}
    for name in done:  # what was written is complete: no partial program
        assert (out / name).read_text() == singles[Path(name).stem]
    res = run_cli("batch", str(inputs / "*.cls"), "--machine", "xyzac-trt", "--out-dir",
                  str(out), "--resume", "--summary", str(tmp_path / "s.json"))
    assert res.returncode == 0, res.stderr
    totals = json.loads((tmp_path / "s.json").read_text())["totals"]
    assert totals == {"ok": 8 - len(done), "failed": 0, "crashed": 0, "skipped": len(done)}
    assert sorted(p.name for p in out.iterdir()) == [f"part{i}.ngc" for i in range(8)]
    for stem, program in singles.items():
        assert (out / f"{stem}.ngc").read_text() == program
    # an input changed after its program was written is posted again; the rest skipped
    time.sleep(0.01)
    (inputs / "part3.cls").write_text((inputs / "part3.cls").read_text())
    res = run_cli("batch", str(inputs / "*.cls"), "--machine", "xyzac-trt", "--out-dir",
                  str(out), "--resume", "--summary", str(tmp_path / "s.json"))
    summary = _summary(tmp_path / "s.json")
    assert [n for n in summary if n and summary[n]["status"] == "ok"] == ["part3.cls"]


def _crashing_worker(job, options):
    """A worker process that dies on one file (as a segfault in a library would)."""
    from postproc.batch import post_file

    if "crash" in job.input.name:
        os._exit(3)
    return post_file(job, options)


def test_a_worker_that_dies_is_that_files_crash(tmp_path: Path):
    from postproc.batch import run_batch
    from postproc.pipeline import RunOptions

    files = []
    for name in ("a.cls", "b_crash.cls", "c.cls", "d.cls"):
        (tmp_path / name).write_text((SAMPLES / "impeller-5axis.cls").read_text())
        files.append(str(tmp_path / name))
    result = run_batch(files, "hermle-c42", RunOptions(), tmp_path / "out", jobs=2,
                       worker=_crashing_worker)
    assert [o.status for o in result.outcomes] == ["ok", "crashed", "ok", "ok"]
    assert "worker process died" in result.outcomes[1].error
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.h", "c.h", "d.h"]


def test_an_exception_in_one_file_is_reported_as_its_crash(monkeypatch):
    from postproc import batch, pipeline
    from postproc.machine import load_machine

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(pipeline, "post_process_full", broken)
    out, program = batch.post_text("x.cls", "GOTO/1,2,3\n", (load_machine("hermle-c42"), None),
                                   pipeline.RunOptions())
    assert program is None
    assert out.status == "crashed"
    assert out.error.startswith("x.cls: internal error: ZeroDivisionError: a bug")


def test_globs_bad_files_and_unmatched_patterns(tmp_path: Path):
    bad = tmp_path / "bad.cls"
    bad.write_text("UNITS/MM\nGOTO/1,2\n")
    out = tmp_path / "out"
    res = run_cli("batch", str(SAMPLES / "*.cls"), str(bad), str(tmp_path / "none" / "*.cls"),
                  "--machine", "xyzac-trt", "--out-dir", str(out), "--summary",
                  str(tmp_path / "s.json"))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "cone-frustum-5axis.ngc", "impeller-5axis.ngc", "pocket-3axis.ngc"]
    assert f"{bad}: failed\n  {bad}:2:" in res.stderr
    assert f"{tmp_path / 'none' / '*.cls'}: error: no file matches" in res.stderr
    totals = json.loads((tmp_path / "s.json").read_text())["totals"]
    assert totals == {"ok": 3, "failed": 2, "crashed": 0, "skipped": 0}
    assert res.stderr.splitlines()[-1].startswith("batch: 5 files in ")


def test_progress_only_on_a_terminal(tmp_path: Path):
    """A pty gets the bar (files, rate); a pipe never does."""
    inputs = tmp_path / "in"
    inputs.mkdir()
    for i in range(4):
        _write_cl(inputs / f"p{i}.cls", 60_000, seed=i)

    def command(out: str) -> list[str]:
        return [sys.executable, "-m", "postproc", "batch", str(inputs / "*.cls"), "--machine",
                "xyzac-trt", "--out-dir", str(tmp_path / out), "--jobs", "1"]

    piped = subprocess.run(command("out"), capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0, piped.stderr
    assert "\r" not in piped.stderr and "file/s" not in piped.stderr
    code, shown = on_a_terminal(command("o2"))
    assert code == 0, shown
    assert "postproc batch" in shown and "/4" in shown and "file" in shown
