"""Row-wise work over both cores: numpy releases the GIL inside its array operations, so
a row-wise function of a long (M, ...) problem runs in threads on pieces of the rows with
the single-thread result, bit for bit (each row is computed by the same operations).

``POSTPROC_THREADS`` sets the number of threads (default: the cores this process may
use); batch workers set 1 through ``set_threads`` (the pool has the cores).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, TypeVar

import numpy as np

if TYPE_CHECKING:  # imported where a pool is made (~10 ms a start that needs none)
    from concurrent.futures import ThreadPoolExecutor

MIN_ROWS_PER_THREAD = 65_536  # below this, a thread costs more than it saves
MAX_ROWS_PER_PIECE = 131_072  # longer problems go in pieces of this (bounded temporaries)
_POOLS: dict[str, tuple[int, ThreadPoolExecutor]] = {}  # name -> (pid, pool)
_THREADS: int | None = None
T = TypeVar("T")


def thread_pool(name: str, workers: int) -> ThreadPoolExecutor:
    """This process's thread pool ``name``: made on first use, and made again in a child
    process (a pool inherited through ``fork`` has no threads and would never run)."""
    found = _POOLS.get(name)
    if found is None or found[0] != os.getpid():
        from concurrent.futures import ThreadPoolExecutor

        found = _POOLS[name] = (os.getpid(), ThreadPoolExecutor(
            max_workers=workers, thread_name_prefix=f"postproc-{name}"))
    return found[1]


def threads() -> int:
    """Threads for row-wise work: ``POSTPROC_THREADS``, else ``set_threads``, else the
    cores of this process."""
    try:
        n = int(os.environ.get("POSTPROC_THREADS", "0")) or _THREADS
    except ValueError:
        n = _THREADS
    if not n:
        try:
            n = len(os.sched_getaffinity(0))
        except AttributeError:
            n = os.cpu_count() or 1
    return max(1, n)


def set_threads(n: int | None) -> None:
    """Threads for this process's compiled kernels and row-wise work (None: the cores)."""
    global _THREADS
    _THREADS = n


def map_rows(fn: Callable[[np.ndarray], tuple[np.ndarray, ...]], rows: np.ndarray,
             min_rows: int = MIN_ROWS_PER_THREAD, max_rows: int = MAX_ROWS_PER_PIECE
             ) -> tuple[np.ndarray, ...]:
    """``fn(rows)`` (a tuple of arrays whose first axis follows ``rows``), computed on
    pieces of ``rows`` in threads and joined in order; ``fn`` must be row-wise. No piece
    is longer than ``max_rows``, so the temporaries of ``fn`` stay a few pieces' worth
    however long ``rows`` is (at 1 M moves the linearisation screen peaked 370 MB above
    its inputs in two halves)."""
    count = min(threads(), max(1, rows.size // max(1, min_rows)))
    pieces = max(count, -(-rows.size // max(1, max_rows)))
    if pieces <= 1:
        return fn(rows)
    split = np.array_split(rows, pieces)
    if count <= 1:
        parts = [fn(part) for part in split]
    else:
        parts = list(thread_pool("rows", max(2, threads())).map(fn, split))
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(len(parts[0])))


def ahead(items: Iterable[T], depth: int = 1) -> Iterator[T]:
    """``items`` made in a thread, up to ``depth`` ahead of the one the caller holds: the
    next is made while the caller works on this one (stages that release the GIL, numpy
    and the compiled kernels, then overlap). Made one at a time, in order, by the same
    code as without the thread. The producer's exception is raised where its item would
    have come. A caller that stops early (an exception, a break) waits for the item being
    made, and no more is made. With one thread (``threads() == 1``: a batch worker) or
    ``POSTPROC_AHEAD=0``: ``items`` as they are, in the caller's thread."""
    if threads() < 2 or os.environ.get("POSTPROC_AHEAD", "1") == "0":
        yield from items
        return
    import queue
    import threading

    slots = threading.Semaphore(depth + 1)  # items alive: being made, waiting, held
    made: queue.SimpleQueue = queue.SimpleQueue()
    stop = threading.Event()
    end = object()

    def produce() -> None:
        try:
            source = iter(items)
            while True:
                slots.acquire()
                if stop.is_set():
                    return
                made.put((next(source, end), None))
        except BaseException as err:  # (raised in the caller's thread)
            made.put((end, err))

    worker = threading.Thread(target=produce, name="postproc-ahead", daemon=True)
    worker.start()
    try:
        while True:
            item, err = made.get()
            if item is end:
                if err is not None:
                    raise err
                return
            yield item
            slots.release()  # the caller is done with it
    finally:
        stop.set()
        slots.release()  # a producer waiting for a slot sees the stop
        worker.join()
