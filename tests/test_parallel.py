"""Row-wise work in threads gives the single-thread values bit for bit."""

from __future__ import annotations

import numpy as np

from postproc import parallel
from postproc.diagnostics import Diagnostics
from postproc.kinematics import solve_joints
from postproc.kinematics.linearize import (
    MIDPOINT,
    deviation_at,
    joint_steps,
    moves_to_check,
)
from postproc.machine import load_machine
from postproc.parse import parse_text


def test_map_rows_joins_the_pieces_in_order(monkeypatch):
    monkeypatch.setenv("POSTPROC_THREADS", "3")
    rows = np.arange(1000)
    got = parallel.map_rows(lambda r: (r * 2, np.stack([r, r + 1], axis=1)), rows, min_rows=10)
    assert np.array_equal(got[0], rows * 2)
    assert np.array_equal(got[1], np.stack([rows, rows + 1], axis=1))


def test_map_rows_cuts_long_problems_into_bounded_pieces(monkeypatch):
    """One thread or two, no call of ``fn`` sees more than ``max_rows`` rows, and the
    pieces join to the whole in order."""
    rows = np.arange(1003)
    for threads in ("1", "2"):
        monkeypatch.setenv("POSTPROC_THREADS", threads)
        seen: list[int] = []

        def fn(r, seen=seen):
            seen.append(r.size)
            return (r * 3,)

        got = parallel.map_rows(fn, rows, min_rows=10, max_rows=100)
        assert np.array_equal(got[0], rows * 3)
        assert max(seen) <= 100 and sum(seen) == rows.size and len(seen) == 11


def test_deviations_in_threads_are_the_single_thread_ones(monkeypatch):
    machine = load_machine("hermle-c42")
    t = np.linspace(0, 40 * np.pi, 4000)
    tilt = 0.4 * np.sin(t / 3)
    lines = ["FEDRAT/1000"] + [
        f"GOTO/{80 * np.cos(a / 9):.4f},{80 * np.sin(a / 9):.4f},{5 * np.sin(a):.4f},"
        f"{np.sin(b) * np.cos(a):.7f},{np.sin(b) * np.sin(a):.7f},{np.cos(b):.7f}"
        for a, b in zip(t, tilt, strict=True)]
    diag = Diagnostics(quiet=True)
    tp = parse_text("\n".join(lines) + "\n", "t.cls", diag=diag)
    joints = solve_joints(machine, tp, diag=diag)
    steps = joint_steps(machine, joints.joints)
    moves = np.flatnonzero(moves_to_check(tp, joints, steps))
    assert moves.size > 3000
    one = deviation_at(machine, tp, joints, steps, moves, MIDPOINT)
    monkeypatch.setenv("POSTPROC_THREADS", "2")
    two = parallel.map_rows(
        lambda part: deviation_at(machine, tp, joints, steps, part, MIDPOINT), moves,
        min_rows=500)
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])


def test_a_forked_child_makes_its_own_pool(monkeypatch):
    """A pool inherited through fork has no threads: the child must not use it (it would
    wait for ever)."""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        return
    monkeypatch.setenv("POSTPROC_THREADS", "2")
    rows = np.arange(100)
    parallel.map_rows(lambda r: (r + 1,), rows, min_rows=10)  # the parent's pool exists
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        got = pool.apply_async(_child_sum, (rows,)).get(timeout=60)
    assert got == int((rows + 1).sum())


def _child_sum(rows: np.ndarray) -> int:
    return int(parallel.map_rows(lambda r: (r + 1,), rows, min_rows=10)[0].sum())


def _made(log: list, n: int, fail_at: int | None = None):
    """Items 0..n-1, each logged (with the thread that made it) as it is made."""
    import threading

    for i in range(n):
        if i == fail_at:
            raise ValueError(f"item {i} cannot be made")
        log.append((i, threading.current_thread().name))
        yield i


def test_ahead_gives_the_items_in_order_made_in_a_thread_at_most_one_ahead(monkeypatch):
    monkeypatch.setenv("POSTPROC_THREADS", "2")
    log: list = []
    got = []
    for item in parallel.ahead(_made(log, 6)):
        got.append(item)
        made = [i for i, _ in log]
        assert made[-1] <= item + 1  # never more than one made ahead of the one held
    assert got == list(range(6))
    assert {name for _, name in log} == {"postproc-ahead"}


def test_ahead_raises_the_producer_s_error_where_its_item_would_come(monkeypatch):
    monkeypatch.setenv("POSTPROC_THREADS", "2")
    got = []
    try:
        for item in parallel.ahead(_made([], 5, fail_at=3)):
            got.append(item)
    except ValueError as err:
        assert "item 3 cannot be made" in str(err)
    else:
        raise AssertionError("the producer's error was not raised")
    assert got == [0, 1, 2]


def test_ahead_stops_making_items_when_the_caller_stops(monkeypatch):
    """A caller that raises (a window that does not continue the one before) waits for the
    item being made and no further item is made: nothing runs on behind it."""
    import threading

    monkeypatch.setenv("POSTPROC_THREADS", "2")
    log: list = []
    try:
        for item in parallel.ahead(_made(log, 100)):
            if item == 2:
                raise KeyError("stop")
    except KeyError:
        pass
    assert [i for i, _ in log] in ([0, 1, 2], [0, 1, 2, 3])
    assert not any(t.name == "postproc-ahead" for t in threading.enumerate())


def test_ahead_in_one_thread_is_the_items_themselves(monkeypatch):
    import threading

    monkeypatch.setenv("POSTPROC_THREADS", "1")
    log: list = []
    assert list(parallel.ahead(_made(log, 4))) == [0, 1, 2, 3]
    assert {name for _, name in log} == {threading.current_thread().name}
    monkeypatch.setenv("POSTPROC_THREADS", "2")
    monkeypatch.setenv("POSTPROC_AHEAD", "0")
    log.clear()
    assert list(parallel.ahead(_made(log, 4))) == [0, 1, 2, 3]
    assert {name for _, name in log} == {threading.current_thread().name}
