"""The success summary of a run: what a machinist checks before cycle start.

Output file, blocks, tools, each axis's travel against its limits, an estimated cycle
time from the feeds and path lengths, and the number of warnings -- computed from the
arrays of a :class:`~postproc.pipeline.RunResult`, printed on stderr by ``postproc run``
and kept per file in the batch summary.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class AxisTravel:
    """Range of one axis over the program, in the profile's units (mm or degrees)."""

    letter: str
    unit: str  # "mm" or "deg"
    low: float
    high: float
    limit_low: float | None  # None: unlimited
    limit_high: float | None

    @property
    def within(self) -> bool:
        tol = 1e-6
        return ((self.limit_low is None or self.low >= self.limit_low - tol)
                and (self.limit_high is None or self.high <= self.limit_high + tol))

    def margin(self) -> float | None:
        """Smallest distance (mm or deg) to a limit; negative when outside."""
        if self.limit_low is None:
            return None
        return min(self.low - self.limit_low, self.limit_high - self.high)


@dataclass(frozen=True)
class RunSummary:
    output: str
    blocks: int  # lines of the program
    poses: int  # points of the toolpath (after linearisation)
    tools: tuple[int, ...]  # tool numbers in the order they are loaded
    travel: tuple[AxisTravel, ...]
    feed_minutes: float  # cutting time at the programmed feeds
    rapid_minutes: float  # positioning time at the profile's rapid rate
    cut_length_mm: float
    warnings: int
    seconds: dict

    def as_dict(self) -> dict:
        out = asdict(self)
        out["travel"] = [dict(asdict(t), within=t.within) for t in self.travel]
        out["cycle_minutes"] = self.feed_minutes + self.rapid_minutes
        return out

    def format(self) -> str:
        """A few lines for stderr, in the machinist's words."""
        tools = " ".join(f"T{t}" for t in self.tools) if self.tools else "none"
        warn = f"{self.warnings} warning{'s' if self.warnings != 1 else ''}"
        where = "the program to stdout" if self.output == "stdout" else self.output
        lines = [
            f"wrote {where}: {self.blocks:,} blocks, tools {tools}, {warn}",
            f"  estimated cycle time {_duration(self.feed_minutes + self.rapid_minutes)}"
            f" ({_duration(self.feed_minutes)} cutting over {self.cut_length_mm / 1000:,.2f} m"
            f", {_duration(self.rapid_minutes)} rapid; feeds and path lengths only,"
            " no acceleration)",
        ]
        for t in self.travel:
            if t.limit_low is None:
                limits = "no limits"
                verdict = ""
            else:
                limits = f"limits {t.limit_low:g} .. {t.limit_high:g}"
                margin = t.margin()
                verdict = (f", {margin:.3f} {t.unit} to spare" if t.within
                           else f", OUTSIDE by {-margin:.3f} {t.unit}")
            lines.append(f"  {t.letter} {t.low:10.3f} .. {t.high:10.3f} {t.unit:<3}"
                         f" ({limits}{verdict})")
        return "\n".join(lines)


def _duration(minutes: float) -> str:
    seconds = int(round(minutes * 60.0))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    if h:
        return f"{h} h {m:02d} min"
    if m:
        return f"{m} min {s:02d} s"
    return f"{s} s"


def cycle_minutes(positions: np.ndarray, feeds: np.ndarray, rapid_feed: float
                  ) -> tuple[float, float, float]:
    """(cutting minutes, rapid minutes, cutting length mm) of the tool-tip path.

    positions (N, 3) mm; feeds (N,) mm/min of the move *to* each point, NaN for rapids.
    Each segment takes its length over its feed; rotary-only moves count as no time."""
    if positions.shape[0] < 2:
        return 0.0, 0.0, 0.0
    seg = np.sqrt(np.sum(np.diff(positions, axis=0) ** 2, axis=1))
    f = feeds[1:]
    rapid = ~np.isfinite(f) | (f <= 0)
    cut_len = float(seg[~rapid].sum())
    cut = float(np.sum(seg[~rapid] / f[~rapid]))
    return cut, float(seg[rapid].sum()) / rapid_feed, cut_len


def run_summary(result, machine, *, output: str, warnings: int) -> RunSummary:
    """The summary of ``result`` (a RunResult) posted for ``machine``."""
    from postproc.parse.records import ToolChange

    toolpath, joints = result.toolpath, result.joints
    q = np.asarray(joints.joints, dtype=float)
    figures = getattr(result, "figures", None)  # a windowed run's, summed by window
    bottoms = None if figures is not None else cycle_bottom_joints(machine, toolpath, joints)
    if bottoms is not None:  # (a windowed run's joint ranges have them)
        q = np.concatenate([q, bottoms])
    travel = []
    # joint output: the axis words of the program itself (approaches, retracts and the
    # machine-coordinate safe position included); TCP output writes tool-tip X Y Z, so
    # there the linear axes' travel is that of the joints
    written = getattr(result, "axis_ranges", None) or {}
    joint_output = machine.controller.output_mode == "joint"
    for j, letter in enumerate(joints.letters):
        axis = machine.axis(letter)
        scale = math.degrees(1.0) if axis.rotary else 1.0
        col = q[:, j] * scale if q.shape[0] else np.zeros(1)
        low, high = float(col.min()), float(col.max())
        if letter in written and (joint_output or axis.rotary) and not axis.modulo:
            low, high = min(low, written[letter][0]), max(high, written[letter][1])
        lim = axis.limits
        travel.append(AxisTravel(letter, "deg" if axis.rotary else "mm", low, high,
                                 None if lim is None else float(lim[0]),
                                 None if lim is None else float(lim[1])))
    tools = tuple(e.tool for e in toolpath.events if isinstance(e, ToolChange))
    if figures is not None:
        (cut, rapid, length), blocks, poses = figures["cycle"], figures["lines"], \
            figures["poses"]
    else:
        cut, rapid, length = cycle_minutes(np.asarray(toolpath.positions, float),
                                           np.asarray(toolpath.feeds, float),
                                           float(machine.controller.rapid_feed))
        blocks, poses = result.program.count("\n"), len(toolpath)
    return RunSummary(output, blocks, poses, tools,
                      tuple(travel), cut, rapid, length, warnings,
                      {k: round(v, 4) for k, v in result.seconds.items()})


def cycle_bottom_joints(machine, toolpath, joints) -> np.ndarray | None:
    """Joints (M, k) at the bottom of every drilled hole (the hole position moved down the
    tool axis by the cycle's DEPTH / FEDTO), where the controller's cycle takes the linear
    axes though no CL point is there (rotary axes as at the hole); None without cycles."""
    from postproc.kinematics import solve_joints
    from postproc.parse.records import CycleEnd, CycleStart, MoveKind, Toolpath

    kinds = np.asarray(toolpath.kinds)
    idx, depth = [], []
    start = None
    for event in [*toolpath.events, None]:
        if start is not None and (event is None or isinstance(event, CycleEnd | CycleStart)):
            stop = len(toolpath) if event is None else event.index
            p = dict(start.params)
            d = p.get("DEPTH", p.get("FEDTO", start.positional[0] if start.positional else None))
            holes = np.flatnonzero(kinds[start.index:stop] == int(MoveKind.CYCLE)) + start.index
            if d is not None and holes.size:
                idx.append(holes)
                depth.append(np.full(holes.size, abs(float(d))))
            start = None
        if isinstance(event, CycleStart):
            start = event
    if not idx:
        return None
    rows, d = np.concatenate(idx), np.concatenate(depth)
    axes = np.asarray(toolpath.axes, float)[rows]
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    bottom = Toolpath(source=toolpath.source,
                      positions=np.asarray(toolpath.positions, float)[rows] - d[:, None] * axes,
                      axes=axes, feeds=np.full(rows.size, np.nan),
                      kinds=np.full(rows.size, int(MoveKind.FEED), np.uint8),
                      lines=np.asarray(toolpath.lines)[rows])
    from postproc.diagnostics import UserError

    try:
        solved = solve_joints(machine, bottom, diag=None, tool_length=joints.tool_length)
    except UserError:  # a hole bottom the machine cannot reach: the emitter reports it
        return None
    out = np.asarray(solved.joints, dtype=float).copy()
    rotary = np.asarray(joints.rotary, dtype=bool)
    out[:, rotary] = np.asarray(joints.joints, float)[rows][:, rotary]  # a cycle turns none
    return out
