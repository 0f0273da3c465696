"""The ``newton`` solver as one compiled loop over poses (numba), when numba is present.

Same algorithm, step for step, as :func:`newton.newton_fast` on numpy arrays (the
fallback, and the reference the tests compare this with): the cubic pieces of the error
tables at q0, FK of the erroneous machine at q0, the actual axis lines at q0, the
structured step (rotary corrections from the orientation rows, linear ones from the 3x3
inverse), ``iterations`` chord steps for every pose and up to ``extra`` more until the
pose is within TOL_P / TOL_K. All of it per pose in registers: no (N,) temporaries.

A pose the loop does not finish is handed back (``status`` 1) for the numpy path to
redo: one whose correction leaves the cubic piece of a table it started on (the numpy
path re-evaluates the table there), one on a clamped table end (a constant piece of
length 0), and one not converged after ``iterations + extra`` steps (the numpy path
polishes it with full Newton).

numba is imported on first use only (it costs ~0.3 s at import). Set
``POSTPROC_NUMBA=0`` to force the numpy path. Inside ``run_size(n)`` (the pipeline wraps
each run's compensation in it) a run of fewer than ``JIT_MIN_POSES`` poses stays on the
numpy path: below that size, importing numba and loading the kernel costs more than it
saves (benchmarks/bench_jit_threshold.py measures it; docs/performance.md). A chunk is
split over ``threads()`` threads (the kernel runs without the GIL; same result, pose by
pose). ``python -m postproc.compensate.jitnewton`` compiles the kernel ahead of time.
The compiled code is cached on disk (numba's ``cache=True``: next to this file, or in
the user's cache directory where site-packages is read-only; ``NUMBA_CACHE_DIR`` moves
it); see docs/compensation.md.
"""

from __future__ import annotations

import math
import os
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

TWO_PI = 2.0 * math.pi
_KERNEL = None
_FAILED = False
_PLANS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _env_int(name: str, default: int) -> int:
    try:
        return int(os.environ.get(name, default))
    except ValueError:
        return default


# Runs below this many poses use the numpy path (measured: bench_jit_threshold.py).
JIT_MIN_POSES = _env_int("POSTPROC_JIT_MIN_POSES", 300_000)
# Chunks below this many poses per thread run in one thread.
THREAD_MIN_POSES = 2048
_RUN_POSES: int | None = None  # poses of the run being compensated (run_size)
def threads() -> int:
    """Threads the kernel uses: those of ``postproc.parallel.threads`` (``POSTPROC_THREADS``,
    else ``set_threads``, else all cores)."""
    from postproc.parallel import threads as process_threads

    return process_threads()


def set_threads(n: int | None) -> None:
    """Threads of the kernel and of every row-wise stage in this process (batch workers
    use 1: the pool has the cores); ``postproc.parallel.set_threads``."""
    from postproc.parallel import set_threads as set_process_threads

    set_process_threads(n)


@contextmanager
def run_size(poses: int, announce: Callable[[str], None] | None = None) -> Iterator[bool]:
    """Within: the compiled path only for a run of at least JIT_MIN_POSES poses. Yields
    whether it will be used; ``announce(text)`` is told when it must be compiled first."""
    global _RUN_POSES
    previous = _RUN_POSES
    _RUN_POSES = int(poses)
    try:
        use = available()
        if use and announce is not None and not kernel_ready():
            announce("compiling the compensation kernel (numba; once per install, 15-30 s;"
                     " later runs load it from the cache; `python -m"
                     " postproc.compensate.jitnewton` does it ahead of time)")
        yield use
    finally:
        _RUN_POSES = previous


def kernel_ready() -> bool:
    """True when the kernel is compiled in this process or cached on disk (so the first
    call does not compile). Asks numba's cache; True when that cannot be told."""
    from postproc.jit import cached

    try:
        from postproc.compensate import _jitkernel
    except Exception:  # noqa: BLE001 - numba missing or broken: nothing will compile
        return True
    return cached(_jitkernel._solve)


def available() -> bool:
    """True when the compiled path can be used (numba importable, not disabled, and the
    run inside ``run_size`` large enough to pay for it)."""
    from postproc.jit import numba_enabled

    if _RUN_POSES is not None and _RUN_POSES < JIT_MIN_POSES:
        return False
    return not _FAILED and numba_enabled()


def _kernel():
    global _KERNEL
    if _KERNEL is None:
        from postproc.compensate import _jitkernel

        _KERNEL = _jitkernel.solve
    return _KERNEL


class Plan:
    """The erroneous machine packed into arrays for the kernel (one per model)."""

    def __init__(self, model) -> None:
        machine = model.machine
        k = machine.k
        self.k = k
        self.order = np.array(list(reversed(machine.product_order)), dtype=np.int64)
        self.rotary = np.array([a.rotary for a in model.axes], dtype=np.bool_)
        self.toolside = np.array([a.tool_side for a in model.axes], dtype=np.bool_)
        self.direction = np.array([a.direction for a in model.axes], dtype=float)
        self.point = np.array([a.point if a.rotary else np.zeros(3) for a in model.axes],
                              dtype=float)
        self.zero = np.array([a.zero for a in model.axes], dtype=float)
        self.basis = np.array([a.basis for a in model.axes], dtype=float)
        self.has_comp = np.array([bool(model.has_components[a.letter]) for a in model.axes],
                                 dtype=np.bool_)
        self.rot = np.flatnonzero(self.rotary).astype(np.int64)
        self.lin = np.flatnonzero(~self.rotary).astype(np.int64)
        self.spin = np.asarray(model.spindle_tilt, dtype=float).copy()
        self.gauge = np.asarray(model.gauge_point, dtype=float).copy()
        gw = model.workpiece_home
        self.wh_eye = bool(np.array_equal(gw, np.eye(4)))
        self.wh_R = np.ascontiguousarray(gw[:3, :3], dtype=float)
        self.wh_t = np.ascontiguousarray(gw[:3, 3], dtype=float)
        # tables: breaks padded, coefficients expanded to the 6 slots of the axis
        by = model.error_map.by_name()
        index = {a.letter: a.index for a in model.axes}
        tabs = [t for t in model.error_map.tables if t.axis in index]
        self.tables = tabs
        nt = len(tabs)
        nb = max((t._breaks.size for t in tabs), default=2)
        self.tab_axis = np.array([index[t.axis] for t in tabs], dtype=np.int64)
        self.tab_periodic = np.array([t.periodic for t in tabs], dtype=np.bool_)
        self.tab_single = np.array([t.positions.size == 1 for t in tabs], dtype=np.bool_)
        self.tab_lo = np.array([t.lo for t in tabs], dtype=float)
        self.tab_hi = np.array([t.hi for t in tabs], dtype=float)
        self.tab_nb = np.array([t._breaks.size for t in tabs], dtype=np.int64)
        self.breaks = np.zeros((nt, nb))
        self.coefs = np.zeros((nt, nb - 1, 4, 6))
        for i, t in enumerate(tabs):
            self.breaks[i, :t._breaks.size] = t._breaks
            slots = [by[n].slot for n in t.names]
            c = t._coeffs  # (4, pieces, n)
            for col, s in enumerate(slots):
                self.coefs[i, :c.shape[1], :, s] = c[:, :, col].T
        self.usable = self.lin.size == 3 and self.rot.size <= 2
        self._home: dict = {}

    def home(self, model, tool_length) -> np.ndarray:
        key = None if tool_length is None else float(tool_length)
        if key not in self._home:
            h = model.tool_home(tool_length)
            self._home[key] = np.ascontiguousarray(np.stack([h[:3, 3], h[:3, 2]]), dtype=float)
        return self._home[key]


def plan_for(model) -> Plan:
    plan = _PLANS.get(model)
    if plan is None:
        plan = Plan(model)
        _PLANS[model] = plan
    return plan


def _give_up(exc: Exception) -> None:
    """Use the numpy path from now on (the compiled one could not be built here)."""
    global _FAILED
    import warnings

    _FAILED = True
    warnings.warn(f"postproc: numba kernel unavailable ({type(exc).__name__}: {exc});"
                  " using the numpy path", RuntimeWarning, stacklevel=3)
    return None


def newton_jit(model, q0: np.ndarray, target_p: np.ndarray, target_k: np.ndarray,
               tool_length, *, singular: np.ndarray | None, hold_sin: float,
               iterations: int, extra: int, tol_p: float, tol_k: float, arm: float):
    """Run the compiled solver on poses q0 (N, k) rad/mm with targets (N, 3).

    Returns ``q (N, k), before (N, 6), after (N, 6), evaluations (N,), held (N,) bool,
    status (N,) int8`` (0 done, 1 to redo on the numpy path) and adds the clamped table
    evaluations of the finished poses to the tables' counters. ``None`` when the machine
    does not fit the kernel (not exactly 3 linear axes, more than 2 rotary)."""
    plan = plan_for(model)
    if not plan.usable:
        return None
    q0 = np.ascontiguousarray(q0, dtype=float)
    tp = np.ascontiguousarray(target_p, dtype=float)
    tk = np.ascontiguousarray(target_k, dtype=float)
    n = q0.shape[0]
    sing = (np.zeros(n, dtype=np.bool_) if singular is None
            else np.ascontiguousarray(singular, dtype=np.bool_))
    q = np.empty_like(q0)
    before = np.empty((n, 6))
    after = np.empty((n, 6))
    evals = np.empty(n, dtype=np.int64)
    held = np.empty(n, dtype=np.bool_)
    status = np.empty(n, dtype=np.int8)
    clamped = np.zeros(len(plan.tables), dtype=np.int64)
    try:
        kernel = _kernel()
    except Exception as exc:  # numba present but unusable here (e.g. a broken install)
        return _give_up(exc)
    common = (plan.order, plan.rotary, plan.toolside, plan.direction, plan.point, plan.zero,
              plan.basis, plan.has_comp, plan.rot, plan.lin, plan.home(model, tool_length),
              plan.spin, plan.gauge, plan.wh_eye, plan.wh_R, plan.wh_t, plan.tab_axis,
              plan.tab_periodic, plan.tab_single, plan.tab_lo, plan.tab_hi, plan.tab_nb,
              plan.breaks, plan.coefs, float(hold_sin), float(tol_p) ** 2, float(tol_k) ** 2,
              int(iterations), int(extra), float(arm), 1e-12)

    def part(sl: slice, counts: np.ndarray) -> None:
        kernel(q0[sl], tp[sl], tk[sl], sing[sl], *common, q[sl], before[sl], after[sl],
               evals[sl], held[sl], status[sl], counts)

    parts = max(1, min(threads(), n // THREAD_MIN_POSES))
    try:
        if parts == 1:
            part(slice(0, n), clamped)
        else:
            edges = np.linspace(0, n, parts + 1).astype(int)
            counts = np.zeros((parts, clamped.size), dtype=np.int64)
            futures = [_thread_pool().submit(part, slice(edges[i], edges[i + 1]), counts[i])
                       for i in range(parts)]
            for fut in futures:
                fut.result()
            clamped += counts.sum(axis=0)
    except Exception as exc:
        from numba.core.errors import NumbaError

        if isinstance(exc, NumbaError | KeyError):  # compilation failed: numpy it is
            return _give_up(exc)
        raise
    for t, c in zip(plan.tables, clamped, strict=True):
        t.clamped += int(c)
    return q, before, after, evals, held, status


def _thread_pool():
    """This process's pool of kernel threads (made again after a fork)."""
    from postproc.parallel import thread_pool

    return thread_pool("newton", max(2, threads()))


def compile_ahead() -> float:
    """Compile (or load) the kernel and cache it on disk, on a few poses of a bundled
    5-axis machine; returns the seconds it took. The signature does not depend on the
    machine, so this serves every profile."""
    import time

    from postproc.compensate.model import ErroneousMachine
    from postproc.compensate.newton import TOL_K, TOL_P
    from postproc.compensate.problem import ORIENTATION_ARM
    from postproc.compensate.synth import synthetic_map
    from postproc.machine import load_machine

    machine = load_machine("hermle-c42")
    model = ErroneousMachine(machine, synthetic_map(machine, seed=0, grade="raw"))
    q0 = np.zeros((4, machine.k))
    target_p = np.zeros((4, 3))
    target_k = np.tile([0.0, 0.0, 1.0], (4, 1))
    t0 = time.perf_counter()
    res = newton_jit(model, q0, target_p, target_k, None, singular=None, hold_sin=1e-3,
                     iterations=2, extra=4, tol_p=TOL_P, tol_k=TOL_K, arm=ORIENTATION_ARM)
    if res is None:
        raise RuntimeError("the compiled kernel is not available here")
    return time.perf_counter() - t0


if __name__ == "__main__":
    import sys

    if not available():
        sys.exit("postproc: numba is not available (or POSTPROC_NUMBA=0): nothing to compile")
    from postproc.jit import compile_text_kernels

    seconds = compile_ahead()
    print(f"postproc: compensation kernel ready in {seconds:.1f} s (cached by numba)")
    seconds = compile_text_kernels()
    print(f"postproc: text kernels (program check, CL numbers) ready in {seconds:.1f} s")
