"""Streaming runs: a CL file posted window by window without its toolpath ever whole.

The file is read twice in pieces (``parse/pieces.toolpath_pieces``):

1. the first pass keeps what the windows take from the whole path: every event and arc
   (few), the safe envelope (a box merged piece by piece), and two flags per pose (plain
   feed move, singular tool axis; 2 bytes a pose) for the seams; and the pieces
   themselves while their arrays take at most KEEP_BYTES (about 4 M poses);
2. the second pass reads the moves again (or takes the kept pieces), keeps only the
   pieces the current window needs (:class:`_Buffer`), and runs ``windowed.run_windows``
   over them, writing each window's text as it is made.

The program is the whole run's byte for byte, or ``WindowMismatch`` is raised (as in
``windowed``). Peak memory: about two pieces of text and their moves, one window's work
and the flags, not the path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from postproc.diagnostics import Diagnostics
from postproc.parse.records import CycleStart, Toolpath

__all__ = ["PathFacts", "first_pass", "stream_program"]


@dataclass
class PathFacts:
    """What the first pass keeps of a path."""

    skeleton: Toolpath  # the first piece's moves, and every event and arc of the path
    n: int  # poses
    plain: np.ndarray  # (n,) bool, windowed.plain_poses
    singular: np.ndarray | None  # (n,) bool, windowed.singular_poses
    box: tuple[np.ndarray, np.ndarray] | None  # safe_envelope's box before the tool radius
    singular_line: int  # the CL line of the first singular pose (0: none)


KEEP_BYTES = 256 << 20  # the first pass keeps the pieces up to this many bytes of arrays


def first_pass(pieces, machine, keep: list | None = None) -> PathFacts:
    """:class:`PathFacts` of the toolpath ``pieces`` (``toolpath_pieces``); ``keep``: a
    list the pieces are put into while their arrays take at most KEEP_BYTES (emptied
    and set to None-like ``[None]`` beyond: the second pass reads the file again)."""
    from postproc.emit.verify import safe_envelope
    from postproc.kinematics.inverse import rotary_geometry, rotary_solutions
    from postproc.windowed import plain_moves, unbridged, without_events_and_arcs

    geo = rotary_geometry(machine)
    events, arcs, plain, singular = [], [], [], []
    box = None
    cycle = None  # the last drilling cycle started (its holes' depths and clearances)
    singular_line = 0
    first = last = before = None
    n = 0
    kept_bytes = 0
    for piece in pieces:
        first = piece if first is None else first
        last = piece
        if keep is not None and keep != [None]:
            kept_bytes += sum(getattr(piece, f).nbytes for f in
                              ("positions", "axes", "feeds", "kinds", "lines"))
            if kept_bytes <= KEEP_BYTES:
                keep.append(piece)
            else:
                keep[:] = [None]
        events += piece.events
        arcs += piece.arcs
        m = len(piece)
        if not m:
            continue
        axes = np.asarray(piece.axes, float)
        plain.append(plain_moves(machine, np.asarray(piece.kinds), piece.positions, axes,
                                 None if before is None else (before[0], before[1])))
        if geo.r == 2:
            singular.append(np.concatenate(
                [rotary_solutions(machine, axes[i:i + 65_536], geo).singular
                 for i in range(0, m, 65_536)]))
            if not singular_line and singular[-1].any():
                singular_line = int(piece.lines[int(np.argmax(singular[-1]))])
        got = safe_envelope(_with_before(piece, before, n, cycle))
        starts = [e for e in piece.events if isinstance(e, CycleStart)]
        cycle = max(starts, key=lambda e: e.index) if starts else cycle
        if got is not None:
            box = (got.lo, got.hi) if box is None else (np.minimum(box[0], got.lo),
                                                       np.maximum(box[1], got.hi))
        before = (piece.positions[-1].copy(), piece.axes[-1].copy(), int(piece.kinds[-1]),
                  int(piece.lines[-1]), float(piece.feeds[-1]))
        n += m
    flags = np.concatenate(plain) if plain else np.zeros(0, bool)
    sing = np.concatenate(singular) if singular else None
    if sing is not None:
        flags &= unbridged(sing)
    without_events_and_arcs(flags, events, arcs)
    skeleton = replace(first, events=tuple(events), arcs=tuple(arcs), start=last.start,
                       part_name=last.part_name, units=last.units, cam_system=last.cam_system)
    return PathFacts(skeleton, n, flags, sing, box, singular_line)


def _with_before(piece: Toolpath, before, offset: int, cycle=None) -> Toolpath:
    """``piece`` with the pose before it in front (a feed move starts from it), its own
    arcs re-indexed, of its events only the drilling cycles' starts, with ``cycle`` (the
    start of the cycle running into the piece, or None) at its first pose: its holes'
    depths and clearances reach out of the points (the tool radius is added once, for
    the whole path)."""
    shift = offset - (before is not None)  # the piece's first pose comes after ``before``
    arcs = tuple(replace(a, start_index=a.start_index - shift, end_index=a.end_index - shift)
                 for a in piece.arcs)
    starts = [replace(e, index=e.index - shift) for e in piece.events
              if isinstance(e, CycleStart)]
    events = tuple(([replace(cycle, index=0)] if cycle is not None else []) + starts)
    if before is None:
        return replace(piece, events=events, arcs=arcs)
    pos, axis, kind, line, feed = before
    return replace(piece, events=events, arcs=arcs,
                   positions=np.vstack([pos[None, :], piece.positions]),
                   axes=np.vstack([axis[None, :], piece.axes]),
                   kinds=np.concatenate([[kind], piece.kinds]).astype(np.uint8),
                   lines=np.concatenate([[line], piece.lines]).astype(np.int32),
                   feeds=np.concatenate([[feed], piece.feeds]))


class _Buffer:
    """The poses of the toolpath pieces a window asks for (:meth:`get`, in order),
    keeping only the pieces from the lowest pose still asked for."""

    def __init__(self, pieces, skeleton: Toolpath, n: int):
        self.pieces = iter(pieces)
        self.n = n  # poses of the whole path
        self.kept: list[tuple[int, Toolpath]] = []  # (first pose, piece)
        self.end = 0  # poses read so far
        self.skeleton = skeleton
        self.event_at = np.array([e.index for e in skeleton.events], dtype=np.int64)
        self.arc_start = np.array([a.start_index for a in skeleton.arcs], dtype=np.int64)

    def get(self, s: int, e: int) -> Toolpath:
        while self.end < e:
            piece = next(self.pieces)
            if len(piece):
                self.kept.append((self.end, piece))
                self.end += len(piece)
        self.kept = [(at, p) for at, p in self.kept if at + len(p) > s]
        parts = [(p, max(s - at, 0), min(e - at, len(p))) for at, p in self.kept if at < e]

        def column(name: str) -> np.ndarray:
            got = [getattr(p, name)[lo:hi] for p, lo, hi in parts]
            return got[0] if len(got) == 1 else np.concatenate(got)

        return self.window(s, e, column)

    def window(self, s: int, e: int, column: Callable) -> Toolpath:
        """``windowed.window_toolpath`` of the whole path, from the pieces."""
        sk = self.skeleton
        top = e if e == self.n else e - 1  # events after the last move: the last window
        lo, hi = np.searchsorted(self.event_at, [s, top + 1])
        events = tuple(replace(ev, index=ev.index - s) for ev in sk.events[lo:hi])
        lo, hi = np.searchsorted(self.arc_start, [s + 1, e + 1])
        arcs = tuple(replace(a, start_index=a.start_index - s, end_index=a.end_index - s)
                     for a in sk.arcs[lo:hi] if a.end_index < e)
        return replace(sk, positions=column("positions"), axes=column("axes"),
                       feeds=column("feeds"), kinds=column("kinds"), lines=column("lines"),
                       events=events, arcs=arcs, start=sk.start if s == 0 else None)


def stream_program(path: Path, machine, *, read_options: dict, diag: Diagnostics,
                   tool: int | None, tool_lengths: Callable, meta: dict,
                   write: Callable[[bytes], None], window: int, margin: int,
                   piece_bytes: int | None = None, error_map=None,
                   progress=None) -> tuple[Toolpath, dict]:
    """Post the CL file ``path`` window by window (the two passes of the module doc),
    passing the program's text to ``write``. ``tool_lengths(skeleton) -> (lengths,
    length)``: the pipeline's tool lengths of the path; ``meta``: the joints' meta of the
    pipeline (``tool_lengths`` is set here); ``progress``: told the bytes the first pass
    has read (``read(done, size)``) and the poses written (``wrote(poses, total)``), or
    None. Returns the
    skeleton toolpath (every event) and the figures of ``windowed.run_windows`` (with
    ``n``, the CL points)."""
    from postproc.emit.check import check_toolpath
    from postproc.emit.verify import Envelope, _tool_radius
    from postproc.parse.pieces import toolpath_pieces
    from postproc.pipeline import with_default_tool
    from postproc.windowed import note_path, run_windows, seams_of

    extra = {} if piece_bytes is None else {"piece_bytes": piece_bytes}
    kept: list = []
    told = {} if progress is None else {"on_bytes": progress.read}
    facts = first_pass(toolpath_pieces(path, diag=diag, **read_options, **extra, **told),
                       machine, kept)
    skeleton = with_default_tool(facts.skeleton, tool)
    check_toolpath(skeleton, machine)
    lengths, length = tool_lengths(skeleton)
    meta = dict(meta, tool_lengths=lengths)
    envelope = None
    if facts.box is not None:
        r = _tool_radius(skeleton)
        envelope = Envelope(facts.box[0] - r, facts.box[1] + np.array([r, r, 0.0]), r)
    cuts = seams_of(facts.plain, facts.singular, window, margin)
    note_path(machine, diag, skeleton, length, facts.singular, lambda i: facts.singular_line)
    if kept == [None]:  # too many to keep: read again (the first pass told its messages)
        kept = toolpath_pieces(path, diag=Diagnostics(quiet=True), **read_options, **extra)
    buffer = _Buffer(kept, skeleton, facts.n)
    done = None if progress is None else (lambda poses: progress.wrote(poses, facts.n))
    figures = run_windows(machine, facts.n, cuts, envelope, buffer.get, diag=diag,
                          tool_length=length, meta=meta, write=write, margin=margin,
                          error_map=error_map, done=done)
    figures["n"] = facts.n
    return skeleton, figures
