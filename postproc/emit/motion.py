"""The motion table: every motion block of a program as arrays, before formatting.

Built from the toolpath and the solved joints: output values (mm and degrees), rapid or
feed, the tool-tip feed and tool-tip position (for inverse-time feeds), the CL move each
row comes from, and the re-engage row inserted where the solver had to leave the
continuous branch (``JointPath.reconfigure``): the transition planner retracts to the safe
position and turns the rotary axes there (``EventWriter``), this row is where its approach
ends, and the CL move then re-engages from it along the tool axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.diagnostics import Diagnostics, Location
from postproc.emit.geometry import tool_tip_and_axis
from postproc.emit.setup import OutputSetup
from postproc.kinematics.records import JointPath
from postproc.parse.records import MoveKind, Toolpath


@dataclass
class MotionTable:
    """M motion rows. values (M, k): mm / degrees in output order; rapid (M,) bool;
    feed (M,) mm/min tool-tip feed (NaN for rapids); tip (M, 3) mm tool tip in the
    workpiece frame; src (M,) index of the CL move; line (M,) its CL source line;
    force (M,) bool: restate every word (after a block written outside the table);
    plane (M,) bool: the row lies in a tilted work plane (3+2): its X, Y, Z are in the
    plane's frame and its rotary words are left to the plane block."""

    values: np.ndarray
    rapid: np.ndarray
    feed: np.ndarray
    tip: np.ndarray
    src: np.ndarray
    line: np.ndarray
    force: np.ndarray
    plane: np.ndarray | None = None
    arc: np.ndarray | None = None  # (M,) int8: 0 straight, 2 G2 (clockwise), 3 G3
    center: np.ndarray | None = None  # (M, 3) mm arc centre in the program's X Y Z (NaN)
    normal: np.ndarray | None = None  # (M,) int8 plane normal of an arc: 2 Z, 1 Y, 0 X
    arc_length: np.ndarray | None = None  # (M,) mm path length of an arc block
    sweep: np.ndarray | None = None  # (M,) rad swept angle of an arc block (> 0)

    def __post_init__(self) -> None:
        m = self.values.shape[0]
        if self.plane is None:
            self.plane = np.zeros(m, dtype=bool)
        if self.arc is None:
            self.arc = np.zeros(m, dtype=np.int8)
        if self.center is None:
            self.center = np.full((m, 3), np.nan)
        if self.normal is None:
            self.normal = np.full(m, 2, dtype=np.int8)
        if self.arc_length is None:
            self.arc_length = np.zeros(m)
        if self.sweep is None:
            self.sweep = np.zeros(m)

    def __len__(self) -> int:
        return int(self.values.shape[0])

    def take(self, rows: np.ndarray) -> MotionTable:
        return MotionTable(*(getattr(self, f)[rows] for f in
                             ("values", "rapid", "feed", "tip", "src", "line", "force",
                              "plane", "arc", "center", "normal", "arc_length", "sweep")))


def apply_arcs(table: MotionTable, pieces, n_moves: int) -> tuple[MotionTable, np.ndarray]:
    """The table with the rows inside each circular block dropped and the rows ending one
    marked (``arc``, ``center``, ``normal``, ``arc_length``), and the rows (M',) of the
    given table that it keeps (row positions of work planes are mapped through them).
    ``pieces``: ``ArcPieces`` of ``postproc.emit.arcs``; pieces with a text block inside
    are left as points. ``n_moves``: the number of CL moves."""
    kept = np.arange(len(table))
    if len(pieces) == 0:
        return table, kept
    piece_at = np.full(n_moves, -1, dtype=np.int64)  # CL index of a piece's end -> piece
    inside = np.zeros(n_moves + 1, dtype=np.int64)  # difference array of interiors
    # CL moves an arc may not contain: rows after a text block (arc_pieces keeps each
    # arc within one work-plane run, or outside every run)
    blocked = np.zeros(n_moves, dtype=bool)
    blocked[table.src[table.force & ~table.rapid & ~table.plane]] = True
    span = np.cumsum(blocked)
    start, end = np.asarray(pieces.start), np.asarray(pieces.end)
    free = np.flatnonzero(span[end] == span[start])  # the pieces with no text block inside
    np.maximum.at(piece_at, end[free], free)  # the last piece ending there
    np.add.at(inside, start[free] + 1, 1)
    np.add.at(inside, end[free], -1)
    interior = np.cumsum(inside)[:n_moves] > 0
    keep = ~interior[table.src] | table.rapid
    if not keep.all():
        kept = np.flatnonzero(keep)
        table = table.take(kept)
    rows = np.flatnonzero(~table.rapid & (piece_at[table.src] >= 0))
    which = piece_at[table.src[rows]]
    table.arc[rows] = np.where(pieces.ccw[which], 3, 2)
    table.center[rows] = pieces.center[which]
    table.normal[rows] = pieces.normal[which]
    table.arc_length[rows] = pieces.length[which]
    table.sweep[rows] = pieces.sweep[which]
    return table, kept


FK_NOISE = 1e-9  # mm or rad: FK(IK(pose)) differs from the pose by IK round-off only


def exact_where_equal(computed: np.ndarray, given: np.ndarray) -> np.ndarray:
    """``computed`` (N, 3), with the rows that differ from ``given`` by round-off only
    (< FK_NOISE) replaced by ``given``: an uncompensated program writes the CL file's
    own numbers, so a last digit never flips on 1e-12 noise of the IK; a compensated one
    (differences of micrometres) keeps the computed values."""
    same = np.all(np.abs(computed - given) < FK_NOISE, axis=1)
    return np.where(same[:, None], given, computed)


def output_values(setup: OutputSetup, machine, toolpath: Toolpath, joints: JointPath
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Output values (N, k) (mm, degrees) and tool tips (N, 3) for every CL move.

    Joint output: the joints, rotary axes in degrees. TCP output: X, Y, Z are the tool tip
    of the (possibly compensated) joints under the nominal kinematics, i.e. what the
    controller's TCP function needs to reach those joints; the rotary axes as joints."""
    rotary = np.array(setup.rotary)
    q = np.asarray(joints.joints, dtype=float)
    values = q.copy()
    values[:, rotary] = np.degrees(q[:, rotary])
    tips = np.asarray(toolpath.positions, dtype=float)
    if setup.tcp and len(q):
        tips = exact_where_equal(tool_tip_and_axis(machine, q, joints.tool_length)[0], tips)
        for c, letter in enumerate("XYZ"):
            if letter not in setup.letters:
                raise ValueError(f"TCP output needs axis {letter}")
            values[:, setup.letters.index(letter)] = tips[:, c]
    return values, tips


def _reconfigure_rows(toolpath: Toolpath, at: int, planner) -> tuple[np.ndarray, np.ndarray]:
    """The rapid row (1, k) in output units and its tip (1, 3) where the planner's approach
    to move ``at`` ends (``TransitionPlanner.approach``: up the move's tool axis, on the
    new branch): the feed of move ``at`` then goes from there (its inverse-time F is
    timed from it). The retract before it, to the safe position, and the turn of the
    rotary axes there are the planner's text blocks (``EventWriter.reorientation``)."""
    distance = planner.approach_distance(at)
    row = planner.above(at, distance)
    tip = (np.asarray(toolpath.positions[at], dtype=float)
           + distance * np.asarray(toolpath.axes[at], dtype=float))
    return row[None], tip[None]


def build_motion_table(setup: OutputSetup, machine, toolpath: Toolpath, joints: JointPath,
                       diag: Diagnostics, values: np.ndarray | None = None,
                       tips: np.ndarray | None = None, planner=None
                       ) -> tuple[MotionTable, np.ndarray]:
    """The motion rows of the program (CYCLE moves left out: the cycle writer does them)
    and the CL moves (int64 indices) where a retract-rotate-re-engage sequence is
    inserted. ``values``/``tips``:
    ``output_values`` when the caller has them; ``planner``: the program's
    ``TransitionPlanner`` (needed where the path reconfigures)."""
    n = len(toolpath)
    if values is None or tips is None:
        values, tips = output_values(setup, machine, toolpath, joints)
    kinds = np.asarray(toolpath.kinds)
    keep = kinds != MoveKind.CYCLE
    rapid = kinds == MoveKind.RAPID
    feeds = np.asarray(toolpath.feeds, dtype=float)
    src = np.arange(n)
    lines = np.asarray(toolpath.lines, dtype=np.int64)
    reconf = np.flatnonzero(np.asarray(joints.reconfigure, dtype=bool) & keep)
    reconf = reconf[reconf > 0]
    if reconf.size == 0 and keep.all():  # the common case: the arrays as they are
        force = np.zeros(n, bool)
        if n:
            force[0] = True
        return MotionTable(values, rapid, feeds, tips, src, lines, force), reconf
    pieces = []
    start = 0
    for at in reconf:
        if planner is None:
            raise ValueError("a reconfiguring path needs the transition planner")
        rows, rtips = _reconfigure_rows(toolpath, int(at), planner)
        pieces.append(np.arange(start, at))
        pieces.append(("insert", at, rows, rtips))
        start = at
        _report_reconfiguration(setup, toolpath, joints, int(at), diag)
    pieces.append(np.arange(start, n))
    cols = {"values": [], "rapid": [], "feed": [], "tip": [], "src": [], "line": [], "force": []}
    for piece in pieces:
        if isinstance(piece, tuple):
            _, at, rows, rtips = piece
            r = len(rows)
            cols["values"].append(rows)
            cols["rapid"].append(np.ones(r, bool))
            cols["feed"].append(np.full(r, np.nan))
            cols["tip"].append(rtips)
            cols["src"].append(np.full(r, at))
            cols["line"].append(np.full(r, lines[at]))
            cols["force"].append(np.zeros(r, bool))
        else:
            idx = piece[keep[piece]]
            cols["values"].append(values[idx])
            cols["rapid"].append(rapid[idx])
            cols["feed"].append(feeds[idx])
            cols["tip"].append(tips[idx])
            cols["src"].append(src[idx])
            cols["line"].append(lines[idx])
            cols["force"].append(np.zeros(idx.size, bool))
    k = len(setup.letters)
    empty = {"values": np.zeros((0, k)), "tip": np.zeros((0, 3))}
    table = MotionTable(**{
        name: (np.concatenate(parts) if parts else empty.get(name, np.zeros(0)))
        for name, parts in cols.items()
    })
    if len(table):
        table.force[0] = True
    return table, reconf


def _report_reconfiguration(setup: OutputSetup, toolpath: Toolpath, joints: JointPath,
                            at: int, diag: Diagnostics) -> None:
    rotary = np.flatnonzero(np.array(setup.rotary))
    before = np.degrees(joints.joints[at - 1, rotary])
    after = np.degrees(joints.joints[at, rotary])
    change = ", ".join(
        f"{setup.letters[r]} {b:.3f} -> {a:.3f}"
        for r, b, a in zip(rotary, before, after, strict=True) if abs(a - b) > 1e-9
    )
    diag.warn(
        f"rotary limit: retract {setup.retract_distance:g} mm along the tool axis and to "
        f"the safe position, rotate ({change or 'no rotary change'}) there, approach and "
        "re-engage",
        Location(toolpath.source, int(toolpath.lines[at])),
    )
