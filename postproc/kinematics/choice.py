"""Choosing one IK solution per pose over a whole toolpath.

The path is cut into *runs*: maximal stretches of poses where every branch is continuous
(no singular pose, no two branches trading places) and stretches of singular poses. Inside
a run the branch is fixed and the angles are unwrapped (vectorized); between runs a short
scalar loop picks, for each run, the branch and the whole turns that

1. keep every rotary axis inside its limits over the run,
2. move the rotary axes least from the previous pose (at the start: the profile's
   preferred sign, then least distance from home),
3. and, when no continuous choice stays inside the limits, leave the continuous branch
   (the run start is flagged *reconfigure*: the emitter retracts there).

Singular runs hold the first rotary angle (previous value, or the next defined one at
the start of the path); a singular run between two defined poses bridges linearly from the
value before it to the value after it (:func:`_bridge_held`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

TWO_PI = 2.0 * math.pi
FAST_RUNS = 16  # with more runs than this (and than N / FAST_POSES_PER_RUN) ...
FAST_POSES_PER_RUN = 256  # ... try the vectorized choice first (the loop costs ~15 us/run)
RECONFIGURE_SLACK = math.radians(1.0)  # extra rotary motion (rad) that marks a reconfiguration


@dataclass(frozen=True)
class AxisRule:
    """What the choice needs of one rotary axis (rad)."""

    lo: float
    hi: float
    home: float
    prefer: int  # +1 positive, -1 negative, 0 none


class LimitViolation(Exception):
    """No branch reaches pose ``index`` inside the limits."""

    def __init__(self, index: int, axis: int, value: float, lo: float, hi: float):
        super().__init__(index, axis, value, lo, hi)
        self.index, self.axis, self.value, self.lo, self.hi = index, axis, value, lo, hi


@dataclass
class Choice:
    theta: np.ndarray  # (N, r) continuous angles (rad)
    branch: np.ndarray  # (N,) int8
    reconfigure: np.ndarray  # (N,) bool
    runs: int


def wrap(x: np.ndarray) -> np.ndarray:
    """Angles to [-pi, pi] (the nearest value modulo 2 pi)."""
    return x - TWO_PI * np.rint(x * (1.0 / TWO_PI))


def _nearest(value: float, target: float) -> float:
    return value + TWO_PI * round((target - value) / TWO_PI)


def _steps(raw: np.ndarray) -> np.ndarray:
    """(B, r, N) wrapped pose-to-pose steps (0 at the first pose)."""
    step = np.empty_like(raw)
    step[:, :, 0] = 0.0
    np.subtract(raw[:, :, 1:], raw[:, :, :-1], out=step[:, :, 1:])
    return _wrap_in_place(step)


def _wrap_in_place(x: np.ndarray) -> np.ndarray:
    """:func:`wrap` without temporaries beyond one (same operations)."""
    turns = x * (1.0 / TWO_PI)
    np.rint(turns, out=turns)
    turns *= TWO_PI
    x -= turns
    return x


def _axis_sum(a: np.ndarray) -> np.ndarray:
    """Sum over the axis index (second to last of ``(..., r, N)``), contiguous adds."""
    out = a[..., 0, :].copy()
    for j in range(1, a.shape[-2]):
        out += a[..., j, :]
    return out


def _run_starts(raw: np.ndarray, step: np.ndarray, singular: np.ndarray) -> np.ndarray:
    """Indices where a new run begins (always 0): singular changes, and poses where the
    two branches trade places (a branch is then closer to the other's previous pose)."""
    n = singular.shape[0]
    start = np.zeros(n, dtype=bool)
    start[0] = True
    start[1:] = singular[1:] != singular[:-1]
    if raw.shape[0] == 2 and n > 1:
        d_same = _axis_sum(np.abs(step[:, :, 1:]))  # (2, N-1)
        gap = _axis_sum(np.abs(wrap(raw[0] - raw[1])))  # (N,)
        # crossing needs gap[i] < d_same_b[i] + d_cross_b[i] < 2 d_same_b[i]
        maybe = np.flatnonzero(gap[1:] < 2.0 * np.maximum(d_same[0], d_same[1]) + 1e-15)
        if maybe.size:
            i = maybe + 1
            d_cross0 = np.abs(wrap(raw[1][:, i] - raw[0][:, i - 1])).sum(axis=0)
            d_cross1 = np.abs(wrap(raw[0][:, i] - raw[1][:, i - 1])).sum(axis=0)
            crossed = (d_cross0 < d_same[0, maybe]) | (d_cross1 < d_same[1, maybe])
            crossed &= ~singular[i] & ~singular[i - 1]
            start[i[crossed]] = True
    return np.flatnonzero(start)


def choose(
    theta: np.ndarray, singular: np.ndarray, rules: list[AxisRule],
    prev: np.ndarray | None = None,
) -> Choice:
    """Pick one continuous solution per pose.

    theta: (B, N, r) raw angles (rad) of every branch; at singular poses the first angle
    is ignored (held) and the second is the value to use there; singular: (N,) bool.
    prev: (r,) rad, the unwrapped angles of the pose before the first (a stretch of a
    longer path, solved again: the start rule is then least motion from ``prev``).
    """
    n_branch, n, r = theta.shape
    raw = np.ascontiguousarray(theta.transpose(0, 2, 1)).copy()  # (B, r, N)
    raw[:, 0, singular] = 0.0
    step = _steps(raw)
    starts = _run_starts(raw, step, singular)
    ends = np.append(starts[1:], n)
    tables = _run_tables(raw, step, starts, ends, rules)
    if prev is None and n_branch == 2 and starts.size > max(FAST_RUNS, n // FAST_POSES_PER_RUN):
        fast = _choose_fast(raw, tables, singular, starts, ends, rules)
        if fast is not None:
            return fast
    runs = _Runs(starts.tolist(), ends.tolist(), singular[starts].tolist(), *tables)
    picks = _pick(runs, rules, raw, n_branch, r, prev=None if prev is None else
                  [float(v) for v in prev])
    starts = np.array(runs.starts)
    ends = np.append(starts[1:], n)
    lengths = ends - starts

    branch_run = np.array([p[0] for p in picks], dtype=np.int8)
    start_val = np.array([p[1] for p in picks], dtype=float).reshape(-1, r)
    branch = np.repeat(branch_run, lengths)
    if n_branch == 2 and branch_run.any():
        one = branch == 1
        chosen_raw = np.where(one, raw[1], raw[0])
        chosen_step = np.where(one, step[1], step[0])
    else:
        chosen_raw, chosen_step = raw[0], step[0].copy()
    chosen_step[:, starts] = 0.0
    cum = np.cumsum(chosen_step, axis=1)
    chosen_rel = cum - np.repeat(cum[:, starts], lengths, axis=1)
    approx = np.repeat(start_val.T, lengths, axis=1) + chosen_rel
    # exact values: the raw angle plus the whole turns the unwrapping found
    out = chosen_raw + TWO_PI * np.rint((approx - chosen_raw) * (1.0 / TWO_PI))  # (r, N)
    held_runs = np.array(runs.singular, dtype=bool)
    if held_runs.any():
        # held: the exact value of the pose before (the start value for the first poses)
        held = np.repeat(held_runs, lengths)
        out[0, held] = np.repeat(start_val[:, 0], lengths)[held]
        defined = np.flatnonzero(~held)
        if defined.size:
            idx = np.where(held, 0, np.arange(n))
            np.maximum.accumulate(idx, out=idx)
            after = held & (np.arange(n) > defined[0])
            out[0, after] = out[0, idx[after]]
    reconf = np.zeros(n, dtype=bool)
    reconf[starts[np.array([p[2] for p in picks], dtype=bool)]] = True
    return Choice(_bridge_held(out, singular).T, branch, reconf, int(starts.size))


def _bridge_held(out: np.ndarray, singular: np.ndarray) -> np.ndarray:
    """Held first angles (``out`` (r, N), in place) of every singular run that has a
    defined pose on both sides go linearly, by pose, from the value before the run to the
    value after it, instead of staying at the value before and jumping at the exit.

    Inside the singular cone any first angle leaves the tool axis within the cone (the
    second angle is solved for it), so the bridge costs no accuracy, and the joints stay
    continuous: linearisation can then split a move through the cone into pieces that
    each turn the first axis a little, where a held value would jump in one move."""
    n = singular.shape[0]
    if n < 3 or not singular[1:-1].any():
        return out
    edge = np.diff(np.concatenate([[0], singular.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)
    inner = (starts > 0) & (ends < n)
    for s, e in zip(starts[inner].tolist(), ends[inner].tolist(), strict=True):
        a, b = out[0, s - 1], out[0, e]
        frac = np.arange(1, e - s + 1) / (e - s + 1)
        out[0, s:e] = a + frac * (b - a)
    return out


def _choose_fast(
    raw: np.ndarray, tables: tuple, singular: np.ndarray, starts: np.ndarray,
    ends: np.ndarray, rules: list[AxisRule],
) -> Choice | None:
    """The same choice as the scalar loop, vectorized, for paths with many runs.

    The scalar loop decides the start (up to the first non-singular run); after that each
    run's branch is a function of the previous non-singular run's branch (least motion),
    i.e. a map {0, 1} -> {0, 1} per run, and the branches follow from a prefix composition
    of those maps (log2(R) vector steps). Continuity is then one global unwrap. Returns
    None (the caller runs the scalar loop) when the result would leave an axis limit,
    where the scalar loop's limit handling and reconfiguration are needed.
    """
    n = singular.shape[0]
    run_singular = singular[starts]
    nonsing = np.flatnonzero(~run_singular)
    if nonsing.size == 0:
        return None
    i0 = int(nonsing[0])
    prefix = _Runs(
        starts[: i0 + 1].tolist(), ends[: i0 + 1].tolist(), run_singular[: i0 + 1].tolist(),
        *[t[:, : i0 + 1] for t in tables],
    )
    try:
        picks = _pick(prefix, rules, raw, 2, raw.shape[1], allow_split=False)
    except _NeedsSplit:
        return None  # the start needs a cut: limits bind, the scalar loop handles it
    c0 = picks[i0][0]
    ns = nonsing[1:]
    branch_run = np.zeros(starts.size, dtype=np.int8)
    branch_run[: i0 + 1] = [p[0] for p in picks]
    if ns.size:
        prev_ns = np.concatenate([[i0], ns[:-1]])
        e_p = ends[prev_ns] - 1
        after_singular = run_singular[ns - 1]
        e_s = ends[ns - 1] - 1
        cost = np.empty((2, 2, ns.size))  # [b, c]
        for c in range(2):
            t1 = raw[c, 0, e_p]
            t2 = np.where(after_singular, raw[0, 1, e_s], raw[c, 1, e_p])
            for b in range(2):
                cost[b, c] = np.abs(wrap(raw[b, 0, starts[ns]] - t1)) + np.abs(
                    wrap(raw[b, 1, starts[ns]] - t2))
        g0 = (cost[1, 0] < cost[0, 0]).astype(np.int8)  # branch if the previous was 0
        g1 = (cost[1, 1] < cost[0, 1]).astype(np.int8)  # ... if it was 1
        d = 1
        while d < ns.size:  # inclusive prefix composition G_u = F_u o G_{u-1}
            prev0, prev1 = g0[:-d], g1[:-d]
            cur0, cur1 = g0[d:], g1[d:]
            new0 = np.where(prev0 == 0, cur0, cur1)
            new1 = np.where(prev1 == 0, cur0, cur1)
            g0 = np.concatenate([g0[:d], new0])
            g1 = np.concatenate([g1[:d], new1])
            d *= 2
        branch_run[ns] = g0 if c0 == 0 else g1
    lengths = ends - starts
    branch = np.repeat(branch_run, lengths)
    chosen = np.where(branch == 1, raw[1], raw[0])  # (r, N)
    first_ns = int(starts[i0])
    # hold the first angle through singular poses (from the pose before), and before the
    # first defined pose at the value the start rule chose
    held = singular.copy()
    held[:first_ns] = False
    if held.any():
        idx = np.where(singular, 0, np.arange(n))
        np.maximum.accumulate(idx, out=idx)
        chosen[0, held] = chosen[0, idx[held]]
    start0 = np.array(picks[0][1], dtype=float)
    if first_ns:
        chosen[0, :first_ns] = picks[0][1][0]
    step = np.empty_like(chosen)
    step[:, 0] = 0.0
    np.subtract(chosen[:, 1:], chosen[:, :-1], out=step[:, 1:])
    approx = start0[:, None] + np.cumsum(wrap(step), axis=1)
    out = chosen + TWO_PI * np.rint((approx - chosen) * (1.0 / TWO_PI))
    for j, rule in enumerate(rules):
        if math.isfinite(rule.lo) or math.isfinite(rule.hi):
            if out[j].min() < rule.lo - 1e-12 or out[j].max() > rule.hi + 1e-12:
                return None
    return Choice(_bridge_held(out, singular).T, branch, np.zeros(n, dtype=bool),
                  int(starts.size))


def _run_tables(raw: np.ndarray, step: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                rules: list[AxisRule]):
    """Per run (B, R, r): first raw value, min and max unwrapped offset from the run's
    first pose (only for axes with limits; 0 otherwise), offset at the last pose.
    Zeroes ``step`` at the run starts (in place)."""
    step[:, :, starts] = 0.0
    last = np.add.reduceat(step, starts, axis=2)
    n_branch, r, n = step.shape
    rel_min = np.zeros((n_branch, r, starts.size))
    rel_max = np.zeros((n_branch, r, starts.size))
    limited = [j for j, rule in enumerate(rules) if math.isfinite(rule.lo) or
               math.isfinite(rule.hi)]
    if limited:
        cum = np.cumsum(step[:, limited], axis=2)
        rel = cum - np.repeat(cum[:, :, starts], np.diff(np.append(starts, n)), axis=2)
        rel_min[:, limited] = np.minimum.reduceat(rel, starts, axis=2)
        rel_max[:, limited] = np.maximum.reduceat(rel, starts, axis=2)
    return (
        raw[:, :, starts].transpose(0, 2, 1),
        rel_min.transpose(0, 2, 1),
        rel_max.transpose(0, 2, 1),
        last.transpose(0, 2, 1),
    )


@dataclass
class _Runs:
    starts: list[int]
    ends: list[int]
    singular: list[bool]
    first: np.ndarray  # (B, R, r)
    rel_min: np.ndarray
    rel_max: np.ndarray
    last_rel: np.ndarray
    forced: set[int] = field(default_factory=set)  # run starts cut by _split


def _fit_turns(value: float, mn: float, mx: float, rule: AxisRule, target: float) -> float | None:
    """``value + 2 pi m`` with the run inside the limits, closest to ``target``."""
    if math.isinf(rule.lo) and math.isinf(rule.hi):
        return _nearest(value, target)
    m_lo = math.ceil((rule.lo - mn - value) / TWO_PI - 1e-12)
    m_hi = math.floor((rule.hi - mx - value) / TWO_PI + 1e-12)
    if m_lo > m_hi:
        return None
    m_best = round((target - value) / TWO_PI)
    m = min(max(m_best, m_lo), m_hi)
    return value + TWO_PI * m


class _NeedsSplit(Exception):
    """A run must be cut (limits bind) where cutting is not allowed."""


def _pick(runs: _Runs, rules: list[AxisRule], raw: np.ndarray,
          n_branch: int, r: int, allow_split: bool = True, prev: list[float] | None = None
          ) -> list[tuple[int, list[float], bool]]:
    """Scalar loop over runs: (branch, start values, reconfigure) per run; ``prev``: the
    angles before the first run (None: the start rule of a whole path)."""
    first = runs.first.tolist()
    mn = runs.rel_min.tolist()
    mx = runs.rel_max.tolist()
    last = runs.last_rel.tolist()
    picks: list[tuple[int, list[float], bool]] = []
    deferred: list[int] = []  # singular runs at the start, waiting for a defined angle
    i = 0
    while i < len(runs.starts):
        if runs.singular[i]:
            if prev is None:
                deferred.append(i)
                picks.append((0, [math.nan] * r, False))
                i += 1
                continue
            values = [prev[0]]
            for j in range(1, r):
                v = _fit_turns(first[0][i][j], mn[0][i][j], mx[0][i][j], rules[j], prev[j])
                if v is None:
                    _violation(runs, raw, rules, i, 0)
                values.append(v)  # type: ignore[arg-type]
            _check_held(runs, i, values[0], rules[0])
            picks.append((0, values, False))
            prev = [values[0]] + [values[j] + last[0][i][j] for j in range(1, r)]
            i += 1
            continue

        best: tuple | None = None
        free_cost = math.inf  # least rotary motion from prev, limits ignored
        for b in range(n_branch):
            values, cost_motion, pref = [], 0.0, 0
            continuous = True
            ok = True
            if prev is not None:
                free_cost = min(free_cost, sum(
                    abs(_nearest(first[b][i][j], prev[j]) - prev[j]) for j in range(r)))
            for j in range(r):
                rule = rules[j]
                target = prev[j] if prev is not None else rule.home
                if prev is not None:
                    v = _nearest(first[b][i][j], target)
                    if not (rule.lo <= v + mn[b][i][j] and v + mx[b][i][j] <= rule.hi):
                        continuous = False
                        v = _fit_turns(first[b][i][j], mn[b][i][j], mx[b][i][j], rule, target)
                else:
                    v = _fit_turns(first[b][i][j], mn[b][i][j], mx[b][i][j], rule, target)
                if v is None:
                    ok = False
                    break
                values.append(v)
                cost_motion += abs(v - target)
                if rule.prefer and v * rule.prefer < -1e-12:
                    pref += 1
            if not ok:
                continue
            key = (not continuous, pref if prev is None else 0, cost_motion, b)
            if best is None or key < best[0]:
                best = (key, b, values, not continuous, cost_motion)
        if best is None:
            if not allow_split:
                raise _NeedsSplit
            _split(runs, raw, rules, i, prev, n_branch, r)
            first = runs.first.tolist()
            mn, mx, last = runs.rel_min.tolist(), runs.rel_max.tolist(), runs.last_rel.tolist()
            continue
        _, b, values, reconf, cost = best
        # Leaving the branch that moves least (a limit forces another branch or turn) is a
        # reconfiguration even when the new branch itself fits the limits; so is the start
        # of a run that only exists because the limits cut the path.
        forced = runs.starts[i] in runs.forced
        reconf = reconf or forced or cost > free_cost + RECONFIGURE_SLACK
        picks.append((b, values, reconf and prev is not None))
        if deferred:
            for d in deferred:
                held = [values[0]]
                for j in range(1, r):
                    v = _fit_turns(first[0][d][j], mn[0][d][j], mx[0][d][j], rules[j], values[j])
                    if v is None:
                        _violation(runs, raw, rules, d, 0)
                    held.append(v)  # type: ignore[arg-type]
                _check_held(runs, d, held[0], rules[0])
                picks[d] = (0, held, False)
            deferred = []
        prev = [values[j] + last[b][i][j] for j in range(r)]
        i += 1
    for d in deferred:  # the whole path is singular: hold the first angle at home
        rule0 = rules[0]
        held = [min(max(rule0.home, rule0.lo), rule0.hi)]
        for j in range(1, r):
            v = _fit_turns(first[0][d][j], mn[0][d][j], mx[0][d][j], rules[j], rules[j].home)
            if v is None:
                _violation(runs, raw, rules, d, 0)
            held.append(v)  # type: ignore[arg-type]
        picks[d] = (0, held, False)
    return picks


def _check_held(runs: _Runs, i: int, value: float, rule: AxisRule) -> None:
    if not rule.lo <= value <= rule.hi:
        raise LimitViolation(runs.starts[i], 0, value, rule.lo, rule.hi)


def _split(runs: _Runs, raw: np.ndarray, rules: list[AxisRule], i: int,
           prev: list[float] | None, n_branch: int, r: int) -> None:
    """No choice keeps run i inside the limits throughout: cut it where the longest
    feasible prefix ends (the rest becomes a new run), or report the violation."""
    s, e = runs.starts[i], runs.ends[i]
    best_len = 0
    for b in range(n_branch):
        local = np.zeros((e - s, r))
        if e - s > 1:
            local[1:] = np.cumsum(wrap(np.diff(raw[b, :, s:e], axis=1)), axis=1).T
        seg = local
        inside = np.ones(e - s, dtype=bool)
        for j in range(r):
            rule = rules[j]
            target = prev[j] if prev is not None else rule.home
            v = _nearest(float(raw[b, j, s]), target)
            vals = v + seg[:, j]
            shifted = [vals + TWO_PI * m for m in (-1, 0, 1)]
            ok_any = np.zeros(e - s, dtype=bool)
            for sv in shifted:
                ok = (sv >= rule.lo) & (sv <= rule.hi)
                # a shift counts from the start only while it stays inside
                ok_any |= np.cumprod(ok).astype(bool)
            inside &= ok_any
        length = int(np.argmin(inside)) if not inside.all() else e - s
        best_len = max(best_len, length)
    if best_len == 0:
        _violation(runs, raw, rules, i, 0)
    cut = s + best_len
    runs.starts.insert(i + 1, cut)
    runs.ends.insert(i + 1, e)
    runs.ends[i] = cut
    runs.singular.insert(i + 1, False)
    runs.forced.add(cut)
    starts = np.array(runs.starts)
    ends = np.array(runs.ends)
    runs.first, runs.rel_min, runs.rel_max, runs.last_rel = _run_tables(
        raw, _steps(raw), starts, ends, rules)


def _violation(runs: _Runs, raw: np.ndarray, rules: list[AxisRule], i: int, _b: int) -> None:
    """Raise for the first pose of run i that no branch reaches inside the limits."""
    s, e = runs.starts[i], runs.ends[i]
    for idx in range(s, e):
        worst = None
        for b in range(raw.shape[0]):
            bad = None
            for j, rule in enumerate(rules):
                if j == 0 and runs.singular[i]:
                    continue
                v = float(raw[b, j, idx])
                fits = any(rule.lo <= v + TWO_PI * m <= rule.hi for m in (-2, -1, 0, 1, 2))
                if not fits:
                    bad = (j, v)
                    break
            if bad is None:
                break
            if worst is None:
                worst = bad
        else:
            j, v = worst  # type: ignore[misc]
            raise LimitViolation(idx, j, v, rules[j].lo, rules[j].hi)
    raise LimitViolation(s, 0, float(raw[0, 0, s]), rules[0].lo, rules[0].hi)
