"""A long path solved, linearised and written window by window, byte for byte as whole.

The whole-path run (``pipeline.post_process_full``) holds every refined pose, its joints
and the program text at once: about 1.1 kB per CL point. Here the parsed toolpath is cut
at *seams* (a pose between plain feed moves, with no event, arc, drilling cycle or tilted
plane within ``margin`` poses) into windows of about ``window`` poses; each window is solved
from the unwrapped angles of the pose before it (``solve_joints(prev=...)``), linearised,
and emitted with the writer's state, the block ordinal and the whole path's safe
envelope carried in, and only its own rows' text is kept and written.

Every window also solves and writes ``margin`` poses on each side. The rows of the
overlap with the window before must come out byte for byte as that window wrote them;
where they do not (the branch choice looks further ahead than the margin: a run that
leaves the limits later, a held angle bridged past the seam, a path that starts
singular), :class:`WindowMismatch` is raised and the caller runs the path whole. The
overlap is all that is checked: the evidence that nothing further ahead differs is the
equality of whole and windowed programs, in ``tests/test_windowed.py`` (every sample on
every bundled machine, every corpus file on four, in windows down to a few poses, with
and without a map), ``tests/test_stream.py`` and the 1 M and 10 M benchmark programs
(docs/performance.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator

import numpy as np

from postproc.diagnostics import Diagnostics
from postproc.emit.window import Window, WindowMismatch

WINDOW_POSES = 65_536  # CL poses a window keeps (its memory: ~1.1 kB each)
MARGIN = 64  # poses solved and written on each side of a window, and kept plain at seams
BYTES_PER_POSE = 40  # the program's bytes per CL pose, at least (a motion block: 40-70)

__all__ = ["WINDOW_POSES", "MARGIN", "WindowMismatch", "seams", "windowed_program"]


def plain_poses(toolpath, machine, singular: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: pose i and the move to it are a plain feed move (no event before it,
    not on an arc or a cycle, not of zero length, not singular (``singular`` (N,) bool)),
    where nothing of the emitter or the branch choice looks across poses."""
    plain = plain_moves(machine, np.asarray(toolpath.kinds), np.asarray(toolpath.positions),
                        np.asarray(toolpath.axes))
    if singular is not None:
        plain &= unbridged(singular)
    return without_events_and_arcs(plain, toolpath.events, toolpath.arcs)


def unbridged(singular: np.ndarray) -> np.ndarray:
    """(N,) bool: the poses a seam may be at as far as the singular cone goes (``singular``
    (N,) bool): those outside it, and those of a singular stretch that runs to the path's
    end (a 3-axis path on a 5-axis machine), which keep the angle of the pose before
    them. A singular stretch with a pose after it is bridged (its held angle looks at
    that pose): no seam inside it."""
    defined = np.flatnonzero(~singular)
    out = ~singular
    out[defined[-1] + 1 if defined.size else 0:] = True
    return out


def plain_moves(machine, kinds: np.ndarray, positions: np.ndarray, axes: np.ndarray,
                before: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The part of :func:`plain_poses` that looks at the moves alone (kinds (N,),
    positions and axes (N, 3)); ``before``: (position, axis) (3,) of the pose before the
    first, when the moves continue a path."""
    from postproc.parse.records import MoveKind

    n = kinds.size
    plain = kinds == MoveKind.FEED
    if before is not None:
        positions = np.vstack([before[0][None, :], positions])
        axes = np.vstack([before[1][None, :], axes])
    pos, ax = positions, axes
    lin_step, rot_step = output_steps(machine)
    moved = ((np.abs(pos[1:] - pos[:-1]).max(axis=1, initial=0.0) >= 2.0 * lin_step)
             | (np.abs(ax[1:] - ax[:-1]).max(axis=1, initial=0.0) >= 2.0 * rot_step))
    same = np.all(ax[1:] == ax[:-1], axis=1)
    if before is None:  # the first pose: no move of zero length, no stretch before
        moved, same = np.concatenate([[True], moved]), np.concatenate([[False], same])
    plain &= moved  # a move below the words' last digit may have no row of its own
    if any(a.rotary for a in machine.axes) and machine.controller.work_plane:
        # no seam inside an indexed stretch (a tilted work plane may be open there)
        upright = np.all(ax[len(ax) - n:] == (0.0, 0.0, 1.0), axis=1)
        plain &= ~same | upright
    return plain


def output_steps(machine) -> tuple[float, float]:
    """(mm, rad): the last digit of the program's coarsest linear and rotary words. A CL
    move whose tip moves less than two of the first in every coordinate and whose tool
    axis turns less than two of the second in every component may round to the block
    before it, which the modal writer then leaves out: no seam there."""
    from postproc.emit.setup import resolve_setup

    rotary = tuple(bool(a.rotary) for a in machine.axes)
    setup = resolve_setup(machine, tuple(machine.letters), rotary)
    lin = [d for d, r in zip(setup.decimals, rotary, strict=True) if not r]
    rot = [d for d, r in zip(setup.decimals, rotary, strict=True) if r]
    return (10.0 ** -min(lin, default=6),
            float(np.radians(10.0 ** -min(rot, default=6))))


def without_events_and_arcs(plain: np.ndarray, events, arcs, offset: int = 0) -> np.ndarray:
    """``plain`` (in place) without the poses an event comes before, nor those of an
    arc's points and its ends (``offset``: the index of ``plain[0]`` in the path)."""
    from postproc.parse.records import arc_table

    n = plain.size
    at = np.array([e.index for e in events], dtype=np.int64) - offset
    at = at[(at >= 0) & (at < n)]
    plain[at] = False
    if arcs:
        table = arc_table(tuple(arcs))
        edge = np.zeros(n + 1, dtype=np.int64)
        np.add.at(edge, np.clip(table.start_index - 1 - offset, 0, n), 1)
        np.add.at(edge, np.clip(table.end_index + 1 - offset, 0, n), -1)
        plain &= np.cumsum(edge)[:n] == 0
    return plain


def singular_poses(machine, toolpath, rows: int = 65_536) -> np.ndarray | None:
    """(N,) bool: the tool axis is within the singular cone (None: fewer than two rotary
    axes, nothing is held); solved ``rows`` poses at a time."""
    from postproc.kinematics.inverse import rotary_geometry, rotary_solutions

    geo = rotary_geometry(machine)
    if geo.r != 2:
        return None
    axes = np.asarray(toolpath.axes, float)
    return np.concatenate([rotary_solutions(machine, axes[i:i + rows], geo).singular
                           for i in range(0, len(axes), rows)] or [np.zeros(0, bool)])


def seams(toolpath, machine, window: int, margin: int) -> list[int]:
    """The first pose of every window after the first: poses with ``margin`` plain poses
    on both sides (the move to each included), about ``window`` poses apart, the first
    past the first pose that is not singular (a path that starts singular holds the angle
    the first defined pose chooses)."""
    n = len(toolpath)
    if n <= window + 2 * margin + 2:
        return []
    singular = singular_poses(machine, toolpath)
    return seams_of(plain_poses(toolpath, machine, singular), singular, window, margin)


def seams_of(plain: np.ndarray, singular: np.ndarray | None, window: int, margin: int
             ) -> list[int]:
    """:func:`seams` of a path's :func:`plain_poses` and singular flags (N,) bool."""
    n = plain.size
    if n <= window + 2 * margin + 2:
        return []
    first = 0
    if singular is not None and singular.any():
        first = int(np.argmin(singular)) if not singular.all() else 0
    run = np.concatenate([[0], np.cumsum(plain.astype(np.int64))])
    at = np.arange(margin + 1, n - margin - 1)
    ok = at[run[at + margin + 1] - run[at - margin - 1] == 2 * margin + 2]
    ok = ok[ok > first + margin]
    out: list[int] = []
    last = 0
    while True:
        k = int(np.searchsorted(ok, last + window))
        if k >= ok.size:
            return out
        last = int(ok[k])
        out.append(last)


def window_toolpath(toolpath, s: int, e: int):
    """Poses s..e-1 of ``toolpath`` as a toolpath (events and arcs inside it re-indexed;
    the events after the last move go with the window that ends the path)."""
    n = len(toolpath)
    top = e if e == n else e - 1
    events = tuple(dataclasses.replace(ev, index=ev.index - s) for ev in toolpath.events
                   if s <= ev.index <= top)
    arcs = tuple(dataclasses.replace(a, start_index=a.start_index - s,
                                     end_index=a.end_index - s)
                 for a in toolpath.arcs if a.start_index - 1 >= s and a.end_index < e)
    return dataclasses.replace(
        toolpath, positions=toolpath.positions[s:e], axes=toolpath.axes[s:e],
        feeds=toolpath.feeds[s:e], kinds=toolpath.kinds[s:e], lines=toolpath.lines[s:e],
        events=events, arcs=arcs, start=toolpath.start if s == 0 else None)


def _unwrapped(machine, joints) -> np.ndarray:
    """(N, r) rad: the rotary joints with the whole turns the solve chose, in the order
    of the solve's ``prev`` (``rotary_geometry(machine).rotary``)."""
    from postproc.kinematics.inverse import rotary_geometry

    got = joints.meta.get("unwrapped")
    if got is not None:
        return got
    return joints.joints[:, list(rotary_geometry(machine).rotary)]  # the solve's order


def windowed_program(machine, toolpath, *, diag: Diagnostics, tool_length: float,
                     meta: dict, write: Callable[[bytes], None],
                     window: int = WINDOW_POSES, margin: int | None = None,
                     error_map=None) -> dict:
    """Solve, linearise and emit ``toolpath`` (parsed, whole) window by window, passing
    the program's text to ``write`` in order. ``meta``: what the pipeline puts into the
    joints' meta (tool lengths, spindle, spindle check). Returns the run's figures
    (:func:`run_windows`).

    Raises WindowMismatch where windows cannot give the whole run's bytes, possibly
    after windows were passed to ``write`` (the caller drops them: the pipeline collects
    them, and a file would be a temporary one); UserError as the whole run does.
    ``margin`` >= 3 (None: MARGIN): the overlap check starts at an overlap's third pose."""
    from postproc.emit.verify import safe_envelope

    margin = MARGIN if margin is None else margin
    if margin < 3 or window < 1:
        raise ValueError("windows need window >= 1 and margin >= 3")
    singular = singular_poses(machine, toolpath)
    note_path(machine, diag, toolpath, tool_length, singular, lambda i: int(toolpath.lines[i]))
    cuts = seams_of(plain_poses(toolpath, machine, singular), singular, window, margin)
    return run_windows(machine, len(toolpath), cuts, safe_envelope(toolpath),
                       lambda s, e: window_toolpath(toolpath, s, e), diag=diag,
                       tool_length=tool_length, meta=meta, write=write, margin=margin,
                       error_map=error_map)


def note_path(machine, diag: Diagnostics, toolpath, tool_length: float,
              singular: np.ndarray | None, line_of: Callable[[int], int]) -> None:
    """What the whole run's solve tells of the whole path (a window's solve sees its own
    poses and events only): the tools sharing one length (told once: the windows' solves
    then leave it out) and the singular poses (``singular`` (N,) bool; ``line_of(i)``:
    the CL line of pose i). ``toolpath``: the path's first poses and every event."""
    from postproc.diagnostics import Location
    from postproc.kinematics.solve import note_singular, warn_one_tool_length

    warn_one_tool_length(machine, toolpath, tool_length, diag)
    if singular is not None and singular.any():
        i = int(np.argmax(singular))
        note_singular(machine, diag, int(singular.sum()), singular.size,
                      Location(toolpath.source, line_of(i)))


def run_windows(machine, n: int, cuts: list[int], envelope, get: Callable, *,
                diag: Diagnostics, tool_length: float, meta: dict,
                write: Callable[[bytes], None], margin: int, error_map=None,
                done: Callable[[int], None] | None = None) -> dict:
    """The windows of a path of ``n`` poses cut at ``cuts`` (:func:`seams`), each
    toolpath ``get(s, e)`` (poses s..e-1, asked for in order), written to ``write``;
    ``done(poses)`` is told the CL poses written so far after each window (progress).
    Returns ``lines``, ``poses`` (refined), ``low``/``high`` (k,) joint ranges,
    ``ranges`` (the program check's axis word ranges), ``cycle`` (cutting minutes,
    rapid minutes, cutting mm), ``windows`` and ``report`` (the compensation's against
    ``error_map``, newton, merged over the windows' own poses; None without a map)."""
    from contextlib import ExitStack

    from postproc.emit.check import program_size

    args = (machine, n, cuts, envelope, get, diag, tool_length, meta, write, margin,
            error_map, done)
    with ExitStack() as sizes:  # numba or numpy: by the run's size, not a window's
        sizes.enter_context(program_size(n * BYTES_PER_POSE))
        if error_map is not None:
            from postproc.compensate import jitnewton

            sizes.enter_context(jitnewton.run_size(n, announce=diag.note_now))
        return _run_windows(*args)


def _run_windows(machine, n: int, cuts: list[int], envelope, get: Callable,
                 diag: Diagnostics, tool_length: float, meta: dict,
                 write: Callable[[bytes], None], margin: int, error_map,
                 done: Callable[[int], None] | None) -> dict:
    from postproc.emit.check import ScanState
    from postproc.emit.notes import EmitCounts, tell
    from postproc.emit.program import program_pieces
    from postproc.kinematics.linearize import note_added, warn_unlinearised
    from postproc.parallel import ahead
    from postproc.summary import cycle_bottom_joints, cycle_minutes

    rapid_feed = float(machine.controller.rapid_feed)
    bounds = [0, *cuts, n]
    context, ordinal = None, 0
    tail: bytes = b""  # the previous window's text from its overlap's third pose
    tail_from = -1  # ... the whole path's pose that text starts at
    figures = {"lines": 0, "poses": 0, "low": None, "high": None, "windows": len(bounds) - 1,
               "cycle": (0.0, 0.0, 0.0), "report": None}
    reports: list = []  # (report, kept stats, blend, counted poses) of every window
    counts = EmitCounts()  # the emitter's notes, over the windows' own poses
    scan_state = ScanState()  # the feed mode the program check carries across windows
    stuck: list = []  # (tip, ang, CL lines) of the moves not linearised, own poses
    source = first_part = ""
    solved = _solved_windows(machine, n, bounds, get, diag, tool_length, meta, margin,
                             error_map, reports, stuck)
    # each window is solved in a thread while the one before is written (the stages
    # release the GIL in numpy and in the compiled kernels); the same steps in the same
    # order on each side, so the same bytes and messages
    for k, (b, s, part, joints, refined, own, wdiag) in enumerate(ahead(solved)):
        source = part.source
        if k == 0:
            first_part = _first_line(part)
        spec = Window(envelope, first=k == 0, last=b == n, rows=own, ordinal=ordinal,
                      context=context)
        data = b"".join(program_pieces(machine, part, joints, diag=wdiag, window=spec))
        if k > 0:  # the overlap's rows, as the window before wrote them
            if data[spec.start_of(int(refined[tail_from - s])):spec.start_of(spec.rows[0])] \
                    != tail:
                raise WindowMismatch(f"the window from CL line {int(part.lines[spec.rows[0]])}"
                                     " does not continue the one before it")
        kept, ordinal = spec.kept(data)
        counts = counts + spec.counts
        if b < n:
            tail_from = b - margin + 2
            tail = data[spec.start_of(int(refined[tail_from - s])):spec.start_of(spec.rows[1])]
        context = spec.next_context
        _forward(wdiag, diag)
        check_window(kept, machine, part, joints, figures, scan_state)
        write(kept)
        if done is not None:
            done(b)
        figures["lines"] += kept.count(b"\n")
        lo, hi = spec.rows
        _add_ranges(figures, joints.joints[lo:hi])
        bottoms = cycle_bottom_joints(machine, part, joints)  # (a window's holes are its own)
        if bottoms is not None:
            _add_ranges(figures, bottoms)
        first = max(lo - 1, 0)  # the move into the window's first pose is its own
        got = cycle_minutes(np.asarray(part.positions[first:hi], float),
                            np.asarray(part.feeds[first:hi], float), rapid_feed)
        figures["cycle"] = tuple(x + y for x, y in zip(figures["cycle"], got, strict=True))
        figures["poses"] += hi - lo
    tip, ang, lines = (np.concatenate(c) for c in zip(*stuck, strict=True))
    warn_unlinearised(machine, diag, source, tip.size, tip, ang, lines)
    note_added(machine, diag, figures["poses"] - n)
    if error_map is not None:
        from postproc.compensate.compensate import merged_report, warn_past_limits
        from postproc.compensate.hold import merged_blend
        from postproc.emit.check import check_compensation

        report = figures["report"] = merged_report([r[:2] for r in reports])
        empty = np.zeros((0, machine.k))  # (the per-pose checks ran window by window)
        check_compensation(machine, first_part, empty, empty, report)
        error_map.warn_clamped(diag, np.sum([r[3][0] for r in reports], axis=0))
        diag.note(report.summary())
        blend = merged_blend([r[2] for r in reports])
        if blend.candidates:
            diag.note(blend.summary())
        warn_past_limits(machine, diag, np.concatenate([r[3][1] for r in reports]))
    tell(counts, diag)
    return figures


def _solved_windows(machine, n: int, bounds: list[int], get: Callable, diag: Diagnostics,
                    tool_length: float, meta: dict, margin: int, error_map,
                    reports: list, stuck: list) -> Iterator[tuple]:
    """The windows between ``bounds`` (0, the seams, n) solved, linearised and (with
    ``error_map``) compensated, in order: ``(b, s, part, joints, refined, own, wdiag)``
    (own poses up to b-1 of the whole path; ``part`` starts at its pose s; ``refined`` maps
    its poses into the refined path, whose rows ``own`` the window keeps; ``wdiag`` its
    messages so far). Appends to ``reports`` and ``stuck`` (see ``_run_windows``)."""
    from postproc.kinematics import linearize, solve_joints

    prev = None
    for k in range(len(bounds) - 1):
        a, b = bounds[k], bounds[k + 1]
        s = max(0, a - margin)
        e = min(n, b + margin + 1) if b < n else n
        part = get(s, e)
        wdiag = diag.child()
        joints = solve_joints(machine, part, diag=wdiag, tool_length=tool_length, prev=prev)
        part, joints = linearize(machine, part, joints, diag=wdiag, prev=prev, index_map=True)
        refined = joints.meta.pop("refined_index")
        own = (int(refined[a - s]), int(refined[b - s]) if b < n else len(part))
        bad, tip, ang, lines = joints.meta.pop("unlinearised")
        mine = (bad >= own[0]) & (bad < own[1])
        stuck.append((tip[mine], ang[mine], lines[mine]))
        if b < n:  # the next window unwraps from the pose before its overlap
            prev = _unwrapped(machine, joints)[refined[b - margin - 1 - s]].copy()
        for key in ("solved_rows", "unwrapped"):
            joints.meta.pop(key, None)
        joints.meta.update(meta)
        if error_map is not None:
            joints = _compensated(machine, error_map, part, joints, wdiag, reports, refined,
                                  a - s, b - s if b < n else None)
        yield b, s, part, joints, refined, own, wdiag


def _first_line(part):
    """``part`` (a window's toolpath) cut to its first pose: where the compensation's
    whole-run check reports."""
    return dataclasses.replace(part, positions=part.positions[:1], axes=part.axes[:1],
                               feeds=part.feeds[:1], kinds=part.kinds[:1],
                               lines=part.lines[:1], events=(), arcs=())


def _compensated(machine, error_map, part, joints, wdiag: Diagnostics, reports: list,
                 refined: np.ndarray, a: int, b: int | None):
    """The window's joints compensated (newton), checked pose by pose; its report kept
    for the rows the window writes (refined poses of ``a`` .. ``b``, None: to the end)."""
    from postproc.compensate import compensate_joints
    from postproc.compensate.compensate import kept_stats
    from postproc.emit.check import check_compensation

    nominal = joints
    joints, report = compensate_joints(machine, error_map, part, joints, optimizer="newton",
                                       diag=wdiag, tell_counts=False)
    check_compensation(machine, part, nominal.joints, joints.joints, None)
    lo, hi = int(refined[a]), int(refined[b]) if b is not None else len(part)
    blend = joints.meta.pop("compensation_blend_report")
    counted = (joints.meta["compensation_clamped"][lo:hi].sum(axis=0),
               joints.meta["compensation_past_limits"][lo:hi])
    reports.append((report, kept_stats(joints.meta, lo, hi), (blend, lo, hi), counted))
    return joints


def _add_ranges(figures: dict, rows: np.ndarray) -> None:
    if rows.size:
        low, high = rows.min(axis=0), rows.max(axis=0)
        figures["low"] = low if figures["low"] is None else np.minimum(figures["low"], low)
        figures["high"] = high if figures["high"] is None else np.maximum(figures["high"], high)


def _forward(wdiag: Diagnostics, diag: Diagnostics) -> None:
    """A window's warnings, each once (its notes count one window: not told)."""
    for message in wdiag.messages:
        warning = ": warning: " in message or message.startswith("warning: ")
        if warning and message not in diag.messages:
            diag.forward(message)


def check_window(text: bytes, machine, part, joints, figures: dict, state) -> None:
    """``emit.check.check_program`` of a window's text (line numbers counted from the
    program's start), in the check's ``state`` (``check.ScanState``) the windows before
    left (updated); the axis word ranges are merged into ``figures["ranges"]``."""
    from postproc.diagnostics import UserError
    from postproc.emit.check import check_program

    try:
        got = check_program(text, machine, part, joints, state)  # (bytes: no decoded copy)
    except UserError as err:
        before = figures["lines"]
        if before and err.message.startswith("program line "):
            number, rest = err.message[len("program line "):].split(" ", 1)
            err.message = f"program line {int(number) + before} {rest}"
            err.args = (err.message,)
        raise
    ranges = figures.setdefault("ranges", {})
    for letter, (low, high) in got.items():
        old = ranges.get(letter)
        ranges[letter] = (low, high) if old is None else (min(old[0], low), max(old[1], high))
