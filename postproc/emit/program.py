"""The emitter: one code path for every dialect, formatting the motion table at once.

Order of work: motion table (``motion``) -> non-motion blocks (``events``) -> modal
suppression and feeds over the whole table (numpy) -> block numbers -> byte-matrix
rendering (``numfmt.BlockMatrix``) -> the non-motion blocks spliced in between.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import BinaryIO

import numpy as np

from postproc.diagnostics import Diagnostics, Location, UserError
from postproc.emit.arcs import arc_pieces
from postproc.emit.events import EventWriter
from postproc.emit.motion import MotionTable, apply_arcs, build_motion_table, output_values
from postproc.emit.notes import (
    EmitCounts,
    arcs_note,
    closing_notes,
    own_count,
    planes_note,
    slowed_warning,
)
from postproc.emit.numfmt import BlockMatrix, fixed_point, format_fixed
from postproc.emit.setup import OutputSetup, resolve_setup
from postproc.emit.transitions import unmark
from postproc.emit.workplane import apply_work_planes
from postproc.kinematics.records import JointPath
from postproc.parse.records import Toolpath, arc_table


@dataclass
class Words:
    """Formatted motion rows (after dropping rows that change no word).

    fixed (M, k) int64 axis values; axis (M, k) bool word present; motion (M,) bool
    G0/G1 present; mode (M,) int8 feed mode word (-1 none, 0 G94, 1 G93); feed_fixed
    (M,) int64; feed_inverse (M,) bool (F has inverse-time decimals); feed_word (M,) bool
    """

    table: MotionTable
    fixed: np.ndarray
    axis: np.ndarray
    direction: np.ndarray  # (M, k) int8 for modulo words: 0 DC, 1 ACP, 2 ACN
    motion: np.ndarray
    mode: np.ndarray
    feed_fixed: np.ndarray
    feed_inverse: np.ndarray
    feed_word: np.ndarray
    slowed: np.ndarray  # (S,) int64 the CL moves of the feed moves slowed
    rows: np.ndarray  # (M,) index of each kept row in the table given to format_words
    code: np.ndarray | None = None  # (M,) int8 motion of the row: 0 G1, 1 G0, 2 G2, 3 G3
    plane_word: np.ndarray | None = None  # (M,) bool: state the row's plane (G17/G18/G19)
    offset: np.ndarray | None = None  # (M, 3) int64 fixed-point I J K (centre - start)
    polar: np.ndarray | None = None  # (M,) bool: Heidenhain CP helix block
    rise: np.ndarray | None = None  # (M,) int64 IZ of a CP block (Z's decimals)
    ipa: np.ndarray | None = None  # (M,) int64 IPA of a CP block (POLAR_DECIMALS)


def _axis_fixed(setup: OutputSetup, values: np.ndarray) -> np.ndarray:
    fixed = np.empty(values.shape, dtype=np.int64)
    for j, dec in enumerate(setup.decimals):
        fixed[:, j] = fixed_point(values[:, j], dec)
        if setup.rotary[j] and setup.modulo[j] and (
            setup.dialect.modulo_words is not None or setup.shortest_path
        ):
            fixed[:, j] %= 360 * 10**dec
    return fixed


def _previous(mask: np.ndarray) -> np.ndarray:
    """For every row, the index of the last row before it where ``mask`` (-1: none)."""
    idx = np.where(mask, np.arange(mask.size), -1)
    if idx.size == 0:
        return idx
    prev = np.maximum.accumulate(idx)
    out = np.empty_like(prev)
    out[0] = -1
    out[1:] = prev[:-1]
    return out


def _row_norm(delta: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Euclidean norm (M,) of the ``columns`` (bool mask) of ``delta`` (M, k)."""
    total = np.zeros(delta.shape[0])
    for j in np.flatnonzero(columns):
        total += delta[:, j] * delta[:, j]
    return np.sqrt(total)


def format_words(setup: OutputSetup, table: MotionTable, diag: Diagnostics,
                 source: str = "", tell: bool = True) -> Words:
    """Modal suppression and feeds over the whole table (vectorized). ``tell``: warn
    of the feed moves slowed (a window counts them in ``Words.slowed``)."""
    fixed = _axis_fixed(setup, table.values)
    m = len(table)
    changed = np.ones(fixed.shape, dtype=bool)
    if m:
        changed[1:] = fixed[1:] != fixed[:-1]
    emitted = table.force | changed.any(axis=1) | (table.arc > 0)
    kept_rows = np.arange(m)
    if not emitted.all():
        kept_rows = np.flatnonzero(emitted)
        table = table.take(np.flatnonzero(emitted))
        fixed = fixed[emitted]
        changed = changed[emitted]
    m = len(table)
    force = table.force
    rotary = np.array(setup.rotary)
    linear = ~rotary
    rapid = table.rapid
    feedrow = ~rapid

    # --- geometry of each move -------------------------------------------------------
    delta = np.zeros_like(table.values)
    if m:
        delta[1:] = table.values[1:] - table.values[:-1]
    for j in np.flatnonzero(np.array(setup.modulo)):  # modulo axes take the short way
        delta[:, j] = (delta[:, j] + 180.0) % 360.0 - 180.0
    tip_len = np.zeros(m)
    if m:
        step = np.diff(table.tip, axis=0)
        tip_len[1:] = np.sqrt(np.einsum("ij,ij->i", step, step))
    lin_len = _row_norm(delta, linear)
    rot_len = _row_norm(delta, rotary)
    arc = table.arc > 0
    if arc.any():  # a circular block: the path is the arc (rigid in X Y Z), not the chord
        tip_len = np.where(arc, table.arc_length, tip_len)
        lin_len = np.where(arc, table.arc_length, lin_len)
    if setup.dialect.name in ("fanuc", "heidenhain"):
        cmd_len = np.hypot(lin_len, rot_len)  # F over the vector of all axes (deg as mm)
    else:
        cmd_len = np.where(lin_len > 0, lin_len, rot_len)  # F over XYZ, else rotaries
    rot_moves = (changed[:, rotary].any(axis=1) if rotary.any() else np.zeros(m, bool))
    rot_moves &= np.arange(m) > 0
    plane = table.plane
    if plane.any():  # rotation happens in the plane block; lengths across frames: the tip's
        boundary = np.zeros(m, bool)
        boundary[1:] = plane[1:] != plane[:-1]
        rot_moves &= ~plane & ~boundary
        cmd_len = np.where(boundary | plane, tip_len, cmd_len)
        delta[boundary] = 0.0
    inverse = feedrow & rot_moves & setup.inverse_time
    feed = np.where(np.isfinite(table.feed) & (table.feed > 0), table.feed, np.nan)
    missing = feedrow & np.isnan(feed)
    if missing.any():
        first = int(np.flatnonzero(missing)[0])
        raise UserError("feed move before any feed rate (FEDRAT)",
                        Location(source, int(table.line[first])))

    slow = np.zeros(m, bool)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if setup.tcp:
            f_value = np.minimum(feed, setup.max_feed)
            slow = feedrow & (feed > setup.max_feed)
        else:
            path = np.where(tip_len > 1e-9, tip_len, cmd_len)
            t_tip = path / feed
            limited = np.isfinite(setup.max_speed)
            if m and limited.any():
                t_axes = np.max(np.abs(delta[:, limited]) / setup.max_speed[limited], axis=1)
            else:
                t_axes = np.zeros(m)
            if arc.any():  # an in-plane axis of a circle moves at up to the path speed
                slowest = np.zeros(m)
                for normal, pair in ((2, "XY"), (1, "XZ"), (0, "YZ")):
                    v = min(setup.max_speed[setup.letters.index(c)] for c in pair)
                    slowest = np.where(arc & (table.normal == normal), 1.0 / v, slowest)
                t_axes = np.maximum(t_axes, np.where(arc, table.arc_length * slowest, 0.0))
            t_feed = np.where(inverse, lin_len, cmd_len) / setup.max_feed
            t_move = np.maximum(np.maximum(t_tip, t_axes), t_feed)
            if np.isfinite(setup.max_inverse_feed):  # the controller's largest G93 F
                t_move = np.where(inverse, np.maximum(t_move, 1.0 / setup.max_inverse_feed),
                                  t_move)
            slow = feedrow & (t_move > t_tip * (1 + 1e-9)) & (np.arange(m) > 0)
            g94 = np.where(cmd_len > 0, cmd_len / t_move, np.minimum(feed, setup.max_feed))
            f_value = np.where(inverse, 1.0 / t_move, g94)
    f_value = np.where(feedrow, f_value, 0.0)
    feed_fixed = np.where(
        inverse,
        fixed_point(np.where(inverse, f_value, 0.0), setup.inverse_decimals),
        fixed_point(np.where(inverse, 0.0, f_value), setup.feed_decimals),
    )
    feed_fixed = np.where(feedrow, np.maximum(feed_fixed, 1), 0)

    # --- which words each block writes -----------------------------------------------
    modal = setup.modal
    axis = (changed | force[:, None]) if modal else np.ones_like(changed)
    if plane.any():
        axis &= ~(plane[:, None] & rotary[None, :])
    code = np.where(rapid, 1, np.where(arc, table.arc, 0)).astype(np.int8)
    offset = np.zeros((m, 3), dtype=np.int64)
    plane_word = np.zeros(m, dtype=bool)
    polar = np.zeros(m, dtype=bool)
    rise = np.zeros(m, dtype=np.int64)  # IZ of a CP block, fixed point at Z's decimals
    ipa = np.zeros(m, dtype=np.int64)  # IPA of a CP block, fixed point at POLAR_DECIMALS
    if arc.any():
        lin = np.array([setup.letters.index(c) for c in "XYZ"])
        in_plane = np.zeros((m, 3), dtype=bool)
        for normal, pair in ((2, (0, 1)), (1, (0, 2)), (0, (1, 2))):
            for c in pair:
                in_plane[:, c] |= arc & (table.normal == normal)
        axis[:, lin] |= in_plane  # both in-plane words on every circular block
        axis &= ~(arc[:, None] & rotary[None, :])  # rotary words are held: not repeated
        rows = np.flatnonzero(arc)
        for c, j in enumerate(lin):
            centre = fixed_point(np.where(arc, table.center[:, c], 0.0), setup.decimals[j])
            offset[rows, c] = centre[rows] - fixed[rows - 1, j]  # incremental from the start
        offset[~in_plane] = 0
        state = np.where(arc, table.normal, 2)  # G17 again after a G18/G19 block
        before = np.empty_like(state)
        if m:
            before[0] = 2
            before[1:] = state[:-1]
        plane_word = (state != before) & (setup.dialect.name != "heidenhain")
        if setup.dialect.arc_direction is not None:  # Heidenhain helix: CP IPA IZ DR
            z = setup.letters.index("Z")
            polar[rows] = fixed[rows, z] != fixed[rows - 1, z]
            rise[rows] = fixed[rows, z] - fixed[rows - 1, z]
            turn = fixed_point(np.degrees(table.sweep), POLAR_DECIMALS)
            ipa[:] = np.where(table.arc == 3, turn, -turn)
            axis[polar] = False  # CP states no end point: the control computes it
            after = np.flatnonzero(polar) + 1
            after = after[after < m]
            axis[after[:, None], lin[None, :]] = True  # restate X Y Z after a helix
            code[polar] += 2  # 4 / 5: CP clockwise / counter-clockwise
    prev_row_rapid = np.zeros(m, bool)
    if m:
        prev_row_rapid[1:] = rapid[:-1]
    if setup.dialect.motion_modal:
        prev_code = np.empty_like(code)
        if m:
            prev_code[0] = -1
            prev_code[1:] = code[:-1]
        motion = force | (code != prev_code) | (not modal)
        if m:
            motion[0] = True
    else:
        motion = np.ones(m, bool)
    prev_feed = _previous(feedrow)  # index of the previous feed row (-1: none)
    has_prev = prev_feed >= 0
    prev = np.maximum(prev_feed, 0)
    # a block written outside the table (cycle, tool change) may leave another feed mode
    # or F: the next feed row states both. Row 0 starts from the header's G94.
    resets = np.cumsum(force & (np.arange(m) > 0))
    reset_since = has_prev & (resets != resets[prev]) | (force & (np.arange(m) > 0))
    mode_change = np.where(has_prev, inverse != inverse[prev], inverse)
    if setup.inverse_time:
        mode_word = feedrow & (mode_change | reset_since)
        mode = np.where(mode_word, inverse.astype(np.int8), -1).astype(np.int8)
    else:
        mode = np.full(m, -1, dtype=np.int8)
    feed_changed = np.where(has_prev, feed_fixed != feed_fixed[prev], True)
    feed_word = feedrow & (inverse | mode_change | reset_since | feed_changed | (not modal))
    if setup.dialect.rapid_resets_feed:
        feed_word |= feedrow & prev_row_rapid
    feed_word &= feedrow

    # --- direction words of modulo axes (Sinumerik ACP/ACN, or DC) --------------------
    direction = np.zeros(fixed.shape, dtype=np.int8)
    if setup.dialect.modulo_words is not None and not setup.shortest_path:
        step = (delta + 180.0) % 360.0 - 180.0
        direction = np.where(step > 0, 1, np.where(step < 0, 2, 0)).astype(np.int8)
        direction[:1] = 0  # (a program of cycles only has no motion rows)
    slowed = table.src[slow]
    if tell:
        for line in slowed_warning(EmitCounts(slowed=int(slowed.size))):
            diag.warn(line)
    return Words(table, fixed, axis, direction, motion, mode, feed_fixed,
                 inverse, feed_word, slowed, kept_rows, code, plane_word, offset, polar, rise,
                 ipa)


def _number_lines(setup: OutputSetup, ordinals: np.ndarray) -> np.ndarray:
    """Block numbers (int64) of the numbered lines with the given 0-based ordinals."""
    per_cycle = max(1, (setup.line_wrap - setup.line_start) // setup.line_step + 1)
    return setup.line_start + setup.line_step * (ordinals % per_cycle)


POLAR_DECIMALS = 4  # IPA of a Heidenhain helix (the TNC takes 4 decimals of a degree)


def _in_plane(words: Words, c: int) -> np.ndarray:
    """(M,) bool: X Y Z coordinate ``c`` lies in the plane of the row's arc."""
    normal = words.table.normal
    return (words.table.arc > 0) & (normal != c)


def _block_matrix(setup: OutputSetup, words: Words, numbers: np.ndarray | None) -> BlockMatrix:
    d = setup.dialect
    m = len(words.table)
    b = BlockMatrix(m)
    rapid = words.table.rapid
    if numbers is not None:
        b.text(d.number_prefix)
        b.number(numbers, 0)
        b.text(" ")
    code = words.code if words.code is not None else rapid.astype(np.int8)
    arc = code >= 2
    if words.plane_word is not None and words.plane_word.any():
        b.choice(["G19 ", "G18 ", "G17 "], words.table.normal.astype(np.intp)
                 * words.table.arc.astype(bool) + 2 * ~words.table.arc.astype(bool),
                 words.plane_word)
    # motion word
    options = [d.feed_word, d.rapid_words[0], *d.arc_words, "CP", "CP"]
    if d.motion_modal:
        b.choice(options, code.astype(np.intp), words.motion)
        sep = words.motion.copy()
    else:
        b.choice(options, code.astype(np.intp))
        sep = np.ones(m, bool)
    if setup.inverse_time:
        present = words.mode >= 0
        b.text(" ", present & sep)
        b.choice(list(d.inverse_words), np.maximum(words.mode, 0).astype(np.intp), present)
        sep = sep | present
    for j, letter in enumerate(setup.letters):
        present = words.axis[:, j]
        b.text(" ", present & sep)
        sep = sep | present
        if d.modulo_words is not None and setup.rotary[j] and setup.modulo[j]:
            b.text(letter, present)
            index = words.direction[:, j] if not setup.shortest_path else np.zeros(m, np.intp)
            b.choice(list(d.modulo_words), index, present)
            b.number(words.fixed[:, j], setup.decimals[j], sign=setup.force_sign,
                     strip_zeros=setup.strip_zeros, point=setup.point, present=present)
            b.text(")", present)
        else:
            b.text(letter, present)
            b.number(words.fixed[:, j], setup.decimals[j], sign=setup.force_sign,
                     strip_zeros=setup.strip_zeros, point=setup.point, present=present)
    if arc.any():
        if d.arc_direction is not None:  # Heidenhain C ... DR- / DR+, CP IPA IZ DR
            polar = words.polar if words.polar is not None else np.zeros(m, bool)
            if polar.any():
                z = setup.letters.index("Z")
                b.text(" IPA", polar)
                b.number(words.ipa, POLAR_DECIMALS, sign=True, strip_zeros=setup.strip_zeros,
                         present=polar)
                b.text(" IZ", polar)
                b.number(words.rise, setup.decimals[z], sign=True,
                         strip_zeros=setup.strip_zeros, present=polar)
            b.choice([" " + d.arc_direction[0], " " + d.arc_direction[1]],
                     ((code == 3) | (code == 5)).astype(np.intp), arc)
        else:  # incremental centre I J K
            for c, letter in enumerate("IJK"):
                present = arc & (words.offset[:, c] != 0) | arc & _in_plane(words, c)
                if not present.any():
                    continue
                j = setup.letters.index("XYZ"[c])
                b.text(" " + letter, present)
                b.number(words.offset[:, c], setup.decimals[j], sign=setup.force_sign,
                         strip_zeros=setup.strip_zeros, point=setup.point, present=present)
    if d.rapid_words[1]:
        b.text(d.rapid_words[1], rapid)
    present = words.feed_word
    inv = words.feed_inverse
    b.text(" F", present)
    extra = setup.inverse_decimals - setup.feed_decimals
    if setup.inverse_time and extra >= 0 and (setup.feed_decimals == 0 or setup.strip_zeros):
        # one column: mm/min values are whole at feed_decimals, so in the inverse-time
        # scale with trailing zeros dropped they print the same
        scaled = np.where(inv, words.feed_fixed, words.feed_fixed * 10**extra)
        b.number(scaled, setup.inverse_decimals, strip_zeros=True, point=setup.point,
                 present=present)
        return b
    b.number(np.where(inv, 0, words.feed_fixed), setup.feed_decimals,
             strip_zeros=setup.feed_strip, point=setup.point, present=present & ~inv)
    if setup.inverse_time:
        b.number(np.where(inv, words.feed_fixed, 0), setup.inverse_decimals,
                 strip_zeros=True, point=setup.point, present=present & inv)
    return b


def emit_program(machine, toolpath: Toolpath, joints: JointPath, *, diag: Diagnostics) -> str:
    """The G-code program (str, ``\\n`` line ends) for ``joints`` solved from ``toolpath``
    on ``machine``, in the dialect and mode of ``machine.controller``."""
    return b"".join(program_pieces(machine, toolpath, joints, diag=diag)).decode("utf-8")


def write_program(machine, toolpath: Toolpath, joints: JointPath, out: BinaryIO, *,
                  diag: Diagnostics) -> int:
    """Write the program to the binary file ``out`` (UTF-8); return its number of lines."""
    lines = 0
    for piece in program_pieces(machine, toolpath, joints, diag=diag):
        out.write(piece)
        lines += piece.count(b"\n")
    return lines


def emit_program_parts(machine, toolpath: Toolpath, joints: JointPath, *,
                       diag: Diagnostics) -> list[str]:
    """The program as a list of text pieces (write them in order, or join them)."""
    return [p.decode("utf-8") for p in program_pieces(machine, toolpath, joints, diag=diag)]


def program_pieces(machine, toolpath: Toolpath, joints: JointPath, *,
                   diag: Diagnostics, window=None) -> list[bytes]:
    """The program as UTF-8 pieces in order: header, motion text and the non-motion blocks
    spliced into it, footer.

    ``window`` (``emit.window.Window``): the toolpath is a window of a longer one; the
    header and start are written only for the first window, the finish and footer only
    for the last, the writer starts from the carried state, the block ordinal is set so
    that the row of ``window.rows[0]`` gets ``window.ordinal``, and ``window`` is told
    where each row begins (``Window.took``)."""
    setup = resolve_setup(machine, tuple(joints.letters), tuple(joints.rotary))
    if len(joints) != len(toolpath):
        raise ValueError("joints and toolpath differ in length")
    if len(toolpath) and not np.all(np.isfinite(joints.joints)):
        raise ValueError("joint values must be finite")
    values, tips = output_values(setup, machine, toolpath, joints)
    first = window is None or window.first
    last = window is None or window.last
    writer = EventWriter(setup, machine, toolpath, joints, values, diag,
                         context=None if window is None else window.context,
                         envelope=None if window is None else window.envelope)
    table, reconfigured = build_motion_table(setup, machine, toolpath, joints, diag,
                                             values=values, tips=tips, planner=writer.planner)
    own = None if window is None else window.rows  # the poses whose notes are counted
    counts = EmitCounts(reconfigurations=own_count(reconfigured, own))
    start_lines = writer.start() if first else []
    blocks = writer.blocks()
    end_lines = writer.finish() if last else []
    # a disturbing block forces every word on the next motion row
    positions = np.searchsorted(table.src, [b.index for b in blocks], side="left")
    breaks = np.zeros(len(table) + 1, dtype=bool)
    retracted = np.zeros(len(table) + 1, dtype=bool)  # a retract block alone before the row
    for block, pos in zip(blocks, positions, strict=True):
        if block.disturbs:
            breaks[pos] = True
            if pos < len(table):
                table.force[pos] = True
        retracted[pos] |= block.retract
    planes = []
    if setup.work_plane and not setup.tool_length_offset:
        diag.warn_once("work-plane-length", "work planes need the controller's tool length "
                       "compensation, which joint output on this machine (a tool-side rotary "
                       "axis) leaves off: indexed moves are written as axis positions")
    elif setup.work_plane and setup.dialect.work_plane and not setup.tcp:
        planes = apply_work_planes(setup, machine, table, joints.tool_length, breaks[:-1],
                                   np.asarray(toolpath.axes, dtype=float), writer.planner,
                                   _tool_at(toolpath), retracted[:-1])
        counts.planes = own_count([table.src[p.position] for p in planes if p.opens], own)
    elif setup.work_plane:
        diag.warn_once("work-plane", f"work planes are not implemented for "
                       f"{setup.dialect.name}{' in TCP output' if setup.tcp else ''}: "
                       "indexed moves are written as axis positions")
    frames = [(table.src[p.position], table.src[p.stop - 1], p.frame) for p in planes
              if p.opens]
    pieces, _ = arc_pieces(setup, machine, toolpath, joints, values, frames)
    table, kept = apply_arcs(table, pieces, len(toolpath))
    # the planes' rows, in the table without the rows inside circular blocks (a plane
    # after an arc would open that many rows late, in the middle of the next operation)
    planes = [replace(p, position=int(np.searchsorted(kept, p.position)),
                      stop=int(np.searchsorted(kept, p.stop))) for p in planes]
    _count_arcs(setup, table, toolpath, joints, counts, own)
    if window is None:
        for line in planes_note(counts) + arcs_note(counts):
            diag.note(line)
    words = format_words(setup, table, diag, toolpath.source, tell=window is None)
    counts.slowed = own_count(words.slowed, own)
    table = words.table
    positions = np.searchsorted(table.src, [b.index for b in blocks], side="left")
    # (position, order, lines): a plane reset before the events at a row, a plane after
    opened = {int(np.searchsorted(words.rows, p.position)) for p in planes if p.opens}
    closed = {int(np.searchsorted(words.rows, p.position)) for p in planes if not p.opens}
    # a plane's own transitions replace the approach of the events there, and after a
    # plane (closed at the safe position) no retract along the tool axis is needed, nor
    # a retract of its own (a reorientation's)
    placed = [(int(pos), 1, i, unmark(b.lines, int(pos) in closed))
              for i, (b, pos) in enumerate(zip(blocks, positions, strict=True))
              if not (b.approach and int(pos) in opened)
              and not (b.retract and int(pos) in closed)]
    placed += [(int(np.searchsorted(words.rows, p.position)), 2 if p.opens else 0, i,
                unmark(p.lines)) for i, p in enumerate(planes)]
    placed += _arc_text(setup, words)
    placed.sort(key=lambda t: (t[0], t[1], t[2]))

    head_lines, foot_lines = program_frame(
        setup, toolpath.part_name or _stem(toolpath.source))
    header = (head_lines if first else []) + start_lines
    footer = unmark(end_lines, len(table) in closed) + (foot_lines if last else [])

    def numbered(line: str) -> bool:
        return is_numbered(setup, line)

    def text(lines: list[str], ordinal: int) -> tuple[bytes, int]:
        """Lines with their block numbers from ``ordinal`` on; the next ordinal."""
        out, ordinal = number_blocks(setup, lines, ordinal)
        return ("\n".join(out) + "\n").encode("utf-8") if out else b"", ordinal

    head, counter = text(header, 0)
    m = len(table)
    # numbered text lines before motion row r (r = m: after the last row)
    text_before = np.zeros(m + 1, dtype=np.int64)
    by_pos: dict[int, list[str]] = {}
    state = np.where(table.arc > 0, table.normal, 2)
    for pos, _, _, lines in placed:
        if pos not in by_pos and 0 < pos and state[pos - 1] != 2:
            lines = ["G17", *lines]  # leave G18/G19 before a cycle or tool change
        by_pos.setdefault(pos, []).extend(lines)
        text_before[pos] += sum(1 for line in lines if numbered(line))
    if not first:  # the ordinal the row of the window's first emitted pose has
        counter = window.ordinal - window.ordinal_of(table.src, text_before)
    row_ordinals = counter + np.cumsum(text_before)[:m] + np.arange(m)
    numbers = _number_lines(setup, row_ordinals) if setup.line_numbers else None
    matrix = _block_matrix(setup, words, numbers)
    pieces: list[bytes] = [head]
    if not by_pos and window is None:
        chunks = list(matrix.render_chunks())
        pieces.extend(chunks)
        body = None
    else:
        body, ends = matrix.render()
    if body is not None or m:
        texts, offset = (pieces[1:] if body is None else [body]), 0
        if window is not None and m:  # only the rows the window keeps (its first row
            # states every word, where the whole program's may leave some out)
            lo = 0 if first else window.row_of(table.src, window.rows[0])
            hi = m if last else window.row_of(table.src, window.rows[1])
            texts, offset = [body[int(ends[lo - 1]) if lo else 0:
                                  int(ends[hi - 1]) if hi else 0]], lo
        longest, where = _longest_line(texts)
        if longest > setup.max_line_length:
            row = where + offset
            raise UserError(f"a motion block is {longest} characters long, over the "
                            f"profile's max_line_length {setup.max_line_length}",
                            Location(toolpath.source, int(table.line[min(row, m - 1)])))
    ordinal = counter
    if body is not None:
        cursor = 0
        shift = np.zeros(m + 1, dtype=np.int64)  # bytes of blocks before each row's text
        for pos in sorted(by_pos):
            stop = int(ends[pos - 1]) if pos > 0 else 0
            if stop > cursor:
                pieces.append(body[cursor:stop])
                cursor = stop
            at = int(row_ordinals[pos] - text_before[pos]) if pos < m else (
                int(row_ordinals[m - 1]) + 1 if m else counter)
            chunk, ordinal = text(by_pos[pos], at)
            pieces.append(chunk)
            shift[pos] += len(chunk)
        pieces.append(body[cursor:])
        if window is not None:  # where each row's own text begins in the pieces joined
            begins = np.concatenate([[0], ends[:m - 1]]).astype(np.int64) if m else shift[:0]
            window.took(table.src, len(head) + begins + np.cumsum(shift)[:m], row_ordinals,
                        writer)
    if m:
        ordinal = max(ordinal, int(row_ordinals[m - 1]) + 1)
    tail, _ = text(footer, ordinal)
    pieces.append(tail)
    counts.reorientations = own_count(writer.reoriented, own)
    counts.expanded_holes, counts.cycle_holes = writer.expanded_holes, writer.cycle_holes
    if window is None:
        for line in closing_notes(counts):
            diag.note(line)
    else:
        window.counts = counts
    return pieces


def program_frame(setup: OutputSetup, name: str, program: int | None = None
                  ) -> tuple[list[str], list[str]]:
    """The header and footer lines of the profile (``[controller] header/footer``, else
    the dialect's) for the program ``name`` (sanitised for the controller) and number
    ``program`` (default: the profile's)."""
    fields = {"part": setup.dialect.program_name(name), "machine": setup.machine_name,
              "program": setup.program_number if program is None else program, "tool": 0}
    return ([t.format(**fields) for t in setup.header],
            [t.format(**fields) for t in setup.footer])


def is_numbered(setup: OutputSetup, line: str) -> bool:
    """The line gets a block number (the profile numbers blocks, and the dialect numbers
    this kind of line)."""
    return setup.line_numbers and not line.startswith(setup.dialect.unnumbered or ("\0",))


def number_blocks(setup: OutputSetup, lines: list[str], ordinal: int = 0
                  ) -> tuple[list[str], int]:
    """``lines`` with their block numbers from the 0-based ``ordinal`` on; the next
    ordinal."""
    out = []
    for line in lines:
        if is_numbered(setup, line):
            out.append(_prefix(setup, ordinal) + line)
            ordinal += 1
        else:
            out.append(line)
    return out, ordinal


def _tool_at(toolpath: Toolpath):
    """``tool(cl_index)``: the tool number loaded before CL move ``cl_index`` (0: none)."""
    from postproc.parse.records import ToolChange

    changes = sorted((e.index, e.tool) for e in toolpath.events if isinstance(e, ToolChange))
    at = np.array([c[0] for c in changes], dtype=np.int64)

    def tool(index: int) -> int:
        k = int(np.searchsorted(at, index, side="right"))
        return changes[k - 1][1] if k else 0

    return tool


def _count_arcs(setup: OutputSetup, table: MotionTable, toolpath: Toolpath,
                joints: JointPath, counts: EmitCounts, own: tuple[int, int] | None) -> None:
    """The CL arcs of ``counts`` (those ending on the poses ``own``, None: all): written
    as circular blocks, and the blocks."""
    if not toolpath.arcs or not setup.arcs:
        return
    ends = arc_table(toolpath.arcs).end_index
    if "compensation" in joints.meta:
        counts.arcs_as_points = own_count(ends, own)
        return
    circular = np.zeros(len(toolpath) + 1, dtype=bool)
    circular[table.src[table.arc > 0]] = True
    counts.arcs = own_count(ends, own)
    counts.arcs_written = own_count(ends[circular[ends]], own)
    counts.arc_blocks = own_count(table.src[table.arc != 0], own)


def _arc_text(setup: OutputSetup, words: Words) -> list[tuple[int, int, int, list[str]]]:
    """Heidenhain: the ``CC X Y`` block before every ``C`` block (placed after every
    other text block at that row)."""
    if setup.dialect.arc_direction is None:
        return []
    table = words.table
    out = []
    xi, yi = setup.letters.index("X"), setup.letters.index("Y")
    last = None
    for r in np.flatnonzero(table.arc > 0):
        cx = format_fixed(table.center[r, 0], setup.decimals[xi], sign=setup.force_sign,
                          strip_zeros=setup.strip_zeros, point=setup.point)
        cy = format_fixed(table.center[r, 1], setup.decimals[yi], sign=setup.force_sign,
                          strip_zeros=setup.strip_zeros, point=setup.point)
        text = f"CC X{cx} Y{cy}"
        if not (last is not None and last[0] == r - 1 and last[1] == text):
            out.append((int(r), 3, int(r), [text]))  # the pole is modal: once per run
        last = (r, text)
    return out


def _longest_line(texts: list[bytes]) -> tuple[int, int]:
    """(length, 0-based line index) of the longest line of the motion text."""
    best, where, row = 0, 0, 0
    for text in texts:
        ends = np.flatnonzero(np.frombuffer(text, dtype=np.uint8) == 10)
        if ends.size:
            lengths = np.diff(ends, prepend=-1) - 1
            i = int(np.argmax(lengths))
            if lengths[i] > best:
                best, where = int(lengths[i]), row + i
            row += ends.size
    return best, where


def _prefix(setup: OutputSetup, ordinal: int) -> str:
    number = int(_number_lines(setup, np.array([ordinal]))[0])
    return f"{setup.dialect.number_prefix}{number} "


def _stem(source: str) -> str:
    from pathlib import PurePath

    return PurePath(source).stem or "PART"
