"""Blocks written outside the motion table: tool changes, spindle, coolant, dwell, stops,
comments, passthrough statements and drilling cycles (few; formatted one by one with the
same rounding rule as the table, ``numfmt.format_fixed``).

Each block list is keyed by the CL move index it precedes; ``disturbs`` marks blocks
after which the next motion block restates every word (tool change, cycles, TCP).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from postproc.diagnostics import Diagnostics, Location, UserError
from postproc.emit.geometry import linear_step
from postproc.emit.numfmt import format_fixed
from postproc.emit.setup import OutputSetup
from postproc.emit.transitions import (
    length_by_word,
    reorienting_rapids,
    start_lines,
    tool_call_lines,
)
from postproc.intsets import union_ints
from postproc.kinematics.records import JointPath
from postproc.parse import records as rec
from postproc.parse.records import MoveKind, Toolpath


@dataclass
class TextBlock:
    index: int  # CL move index the lines precede (N: after the last move)
    lines: list[str]
    disturbs: bool = False
    approach: bool = False  # the planner's approach (left out where a 3+2 plane opens)
    retract: bool = False  # a retract alone (left out where a 3+2 plane closes: the tool is
    # at the safe position already)


def _check_tool_known(setup, toolpath) -> None:
    """Fanuc applies the tool length by its offset number (``G43 H..``, ``G43.4 H..``), and
    H0 is no length at all: a CL file that loads no tool cannot give it. LinuxCNC's ``G43``
    without H takes the loaded tool's; Heidenhain and Sinumerik keep the active tool's."""
    if setup.dialect.name != "fanuc" or not (setup.tool_length_offset or setup.tcp):
        return
    if any(isinstance(e, rec.ToolChange) for e in toolpath.events):
        return
    line = int(toolpath.lines[0]) if len(toolpath) else 1
    raise UserError("the CL file loads no tool (no LOADTL or LOAD/TOOL), and Fanuc's G43 needs "
                    "the tool's offset number H (H0 is no length at all): give --tool N, the "
                    "tool in the spindle", Location(toolpath.source, line, 1))


@dataclass
class _State:
    tool: int = 0
    rpm: float | None = None
    tcp: bool = False
    cycle: rec.CycleStart | None = None
    native_run: tuple | None = None  # (rotary words, z-step ok) of the active canned cycle
    last_cycle_z: float | None = None
    notes: dict = field(default_factory=dict)
    spindle: bool = False  # spindle turning
    coolant: bool = False
    length: bool = False  # the controller's length compensation applied (G43, G43.4)
    approach: int | None = None  # CL move the next approach goes to (pending)
    z_before: tuple[int, float] | None = None  # (CL move i, output Z of the tool before it)
    # (CL move i, mm up the tool axis of the hole before it where its cycle left the tool)
    up_before: tuple[int, float] | None = None


def _num(setup: OutputSetup, value: float, decimals: int) -> str:
    return format_fixed(value, decimals, sign=setup.force_sign, strip_zeros=setup.strip_zeros,
                        point=setup.point)


def _plain(value: float, decimals: int = 3) -> str:
    return format_fixed(value, decimals, strip_zeros=True)


def axis_words(setup: OutputSetup, row: np.ndarray, mask: np.ndarray | None = None) -> str:
    """The axis words of one row of output values (mm, degrees), all or where ``mask``."""
    words = []
    for j, letter in enumerate(setup.letters):
        if mask is not None and not mask[j]:
            continue
        value = row[j]
        if setup.rotary[j] and setup.modulo[j] and (
            setup.dialect.modulo_words is not None or setup.shortest_path
        ):
            value = value % 360.0
        text = _num(setup, value, setup.decimals[j])
        if setup.dialect.modulo_words is not None and setup.rotary[j] and setup.modulo[j]:
            words.append(f"{letter}{setup.dialect.modulo_words[0]}{text})")
        else:
            words.append(f"{letter}{text}")
    return " ".join(words)


def motion_line(setup: OutputSetup, row: np.ndarray, rapid: bool, feed: float | None,
                mask: np.ndarray | None = None) -> str:
    """One full motion block (rapid, or feed in mm/min) outside the table."""
    d = setup.dialect
    words = axis_words(setup, row, mask)
    if rapid:
        return f"{d.rapid_words[0]} {words}{d.rapid_words[1]}".rstrip()
    f = format_fixed(feed, setup.feed_decimals, point=setup.point,
                     strip_zeros=setup.feed_strip)
    return f"{d.feed_word} {words} F{f}"


@dataclass
class WriterContext:
    """The writer's state carried from one window of a program to the next."""

    state: _State
    target: np.ndarray  # the planner's last approach end (output units)
    length_cancelled: bool


class EventWriter:
    def __init__(self, setup: OutputSetup, machine, toolpath: Toolpath, joints: JointPath,
                 values: np.ndarray, diag: Diagnostics, *, context: WriterContext | None = None,
                 envelope=None):
        """``context``: the state a window of a longer program starts from (the writer's
        :meth:`context` at the end of the window before); ``envelope``: the safe envelope
        of the whole path (default: of ``toolpath``'s)."""
        from postproc.emit.transitions import TransitionPlanner

        self.setup = setup
        self.machine = machine
        self.toolpath = toolpath
        self.joints = joints
        self.values = values  # (N, k) output values of every CL move
        self.diag = diag
        self.state = _State() if context is None else copy.deepcopy(context.state)
        self.cycle_holes = 0
        self.expanded_holes = 0
        from postproc.emit.verify import safe_envelope

        if context is None:  # (a later window's tool was checked by the first)
            _check_tool_known(setup, toolpath)
        self.planner = TransitionPlanner(setup, machine, joints.joints, toolpath.axes,
                                         joints.tool_length, values,
                                         tips=np.asarray(toolpath.positions, float),
                                         envelope=safe_envelope(toolpath) if envelope is None
                                         else envelope)
        if context is not None:
            self.planner.target = context.target.copy()
            self.planner.length_cancelled = context.length_cancelled
        # CL rapids that turn the rotary axes off the CAM's straight line, and the moves
        # where the path reconfigures at a rotary limit: retract, turn, approach
        kinds = np.asarray(toolpath.kinds)
        reconf = np.flatnonzero(np.asarray(joints.reconfigure, dtype=bool)
                                & (kinds != MoveKind.CYCLE))
        changes = {e.index for e in toolpath.events if isinstance(e, rec.ToolChange)}
        reconf = np.array([i for i in reconf if i > 0 and int(i) not in changes], np.int64)
        self.reorient = union_ints(reorienting_rapids(setup, machine, toolpath, joints),
                                   reconf).astype(np.int64)
        self.reoriented: list[int] = []  # the CL rapids written as retract, turn, approach
        # the moves transitions start from or go to, solved in one call
        marks = [self.reorient, np.array([e.index for e in toolpath.events], np.int64),
                 np.flatnonzero(kinds == MoveKind.CYCLE)]
        near = np.concatenate([m + d for m in marks for d in (-1, 0, 1)] + [[0, len(kinds) - 1]])
        self.planner.prefetch(near[(near >= 0) & (near < len(kinds))])

    def context(self) -> WriterContext:
        """What the next window of the program starts from (after :meth:`blocks`; the
        move-indexed fields, about the moves of this window, are dropped)."""
        state = copy.deepcopy(self.state)
        state.approach = state.z_before = state.up_before = None
        return WriterContext(state, self.planner.target.copy(), self.planner.length_cancelled)

    # --- helpers ------------------------------------------------------------------
    def comment(self, text: str) -> list[str]:
        if not self.setup.comments or not text.strip():  # PPRINT/'' says nothing
            return []
        line = self.setup.dialect.comment(text)
        limit = self.setup.max_line_length - 10
        if len(line) > limit:
            self.diag.warn_once("comment-long", f"comments longer than {limit} characters are cut")
            body = self.setup.dialect.comment(text[: max(1, limit - 4)])
            line = body[:limit]
        return [line]

    def fmt(self, template: str, **extra) -> str:
        fields = {"tool": self.state.tool, "program": self.setup.program_number,
                  "machine": self.setup.machine_name}
        fields.update(extra)
        return template.format(**fields).strip()

    def tcp_lines(self, on: bool) -> list[str]:
        if not self.setup.tcp or self.state.tcp == on:
            return []
        self.state.tcp = on
        return [self.fmt(t) for t in (self.setup.tcp_on if on else self.setup.tcp_off)]

    # --- events -------------------------------------------------------------------
    def blocks(self) -> list[TextBlock]:
        """Every non-motion block of the program, in order."""
        tp = self.toolpath
        kinds = np.asarray(tp.kinds)
        items: list[tuple[int, int, int, object]] = []
        for seq, event in enumerate(tp.events):
            items.append((event.index, 0, seq, event))
        for i in np.flatnonzero(kinds == MoveKind.CYCLE):
            items.append((int(i), 1, 0, None))
        for i in self.reorient:  # before the events at the move: the retract comes first
            items.append((int(i), 0, -1, _REORIENT))
        items.sort(key=lambda t: (t[0], t[1], t[2]))
        out: list[TextBlock] = []
        events = [t[3] for t in items]
        n = len(tp)
        self._checked = 0
        for pos, (index, is_hole, _, event) in enumerate(items):
            pending = self.state.approach
            if pending is not None and (index > pending or is_hole):
                out.append(TextBlock(pending, self.approach(pending), True, True))
            self.check_spindle(index)
            if is_hole:
                lines = self.hole(index)
                out.append(TextBlock(index, lines, True))
                continue
            if event is _REORIENT:
                ended = self.cycle_end()
                if ended:
                    out.append(TextBlock(index, ended, True))
                out.append(TextBlock(index, self.reorientation(index), True, retract=True))
                continue
            following = events[pos + 1] if pos + 1 < len(events) else None
            lines, disturbs = self.event(event, following)
            if lines:
                out.append(TextBlock(index, lines, disturbs))
        pending = self.state.approach
        if pending is not None and pending < n:
            out.append(TextBlock(pending, self.approach(pending), True, True))
        self.state.approach = None
        self.check_spindle(n)
        return out

    def check_spindle(self, upto: int) -> None:
        """A feed move (or hole) before CL move ``upto`` with the spindle stopped: an
        error, or a warning under ``--lenient`` (``joints.meta["spindle_check"]``, set by
        the pipeline)."""
        policy = self.joints.meta.get("spindle_check")
        start, self._checked = self._checked, max(self._checked, upto)
        if policy is None or self.state.spindle or upto <= start:
            return
        kinds = np.asarray(self.toolpath.kinds[start:upto])
        cutting = np.flatnonzero(kinds != MoveKind.RAPID)
        if cutting.size == 0:
            return
        where = Location(self.toolpath.source, int(self.toolpath.lines[start + cutting[0]]))
        text = ("feed move with the spindle stopped (no SPINDL/ before it): give the CL "
                "file a SPINDL statement or --spindle RPM")
        if policy == "warn":
            self.diag.warn_once("spindle-stopped", text, where)
            return
        from postproc.diagnostics import UserError

        raise UserError(text, where)

    def tool_length(self, tool: int) -> float | None:
        """The length (mm) of ``tool`` the program uses: the kinematics' length where the
        axis values carry it (joint output, tool-side rotary axis), else the known one."""
        s = self.setup
        if not s.tool_length_offset and not s.tcp:
            return float(self.joints.tool_length)
        known = self.joints.meta.get("tool_lengths", {}).get(tool)
        return None if known is None else float(known[0])

    def approach(self, index: int) -> list[str]:
        """The approach to CL move ``index`` (transition rule 3)."""
        s = self.setup
        self.state.approach = None
        if index >= len(self.toolpath):
            return []
        lines: list[str] = []
        rpm = self.joints.meta.get("spindle")
        if rpm is not None and not self.state.spindle:  # --spindle: the default speed
            lines += [self.fmt(t, rpm=_plain(rpm, 0), m="M3") for t in s.dialect.spindle_on]
            self.state.spindle = True
            self.state.rpm = rpm
        tcp_on = self.tcp_lines(True)
        lines += self.planner.approach(index, self.state.tool, tcp_on, s.tool_length_offset)
        if "Z" in s.letters:
            self.state.z_before = (index, float(self.planner.target[s.letters.index("Z")]))
        if length_by_word(s):
            self.state.length = True
        return lines

    def retract(self, index: int) -> list[str]:
        """Spindle and coolant off, then the retract (transition rule 2) from the CL move
        before ``index``."""
        d = self.setup.dialect
        lines: list[str] = []
        if self.state.spindle:
            lines += list(d.spindle_off)
            self.state.spindle = False
        if self.state.coolant:
            lines.append(d.coolant["OFF"])
            self.state.coolant = False
        last = index - 1 if index > 0 else None
        lines += self.planner.retract(last, self.tcp_lines(False), self.state.length,
                                      self.state.tool, self.up_before(index))
        self.state.length = False
        return lines

    def up_before(self, index: int) -> float:
        """mm up the tool axis of CL move ``index - 1`` where the tool is before move
        ``index``: a drilling cycle's clearance after a hole, else 0 (at the move)."""
        up = self.state.up_before
        return up[1] if up is not None and up[0] == index else 0.0

    def reorientation(self, index: int) -> list[str]:
        """A CL rapid to move ``index`` that turns the rotary axes off the CAM's straight
        line (``reorienting_rapids``), or a move where the path reconfigures at a rotary
        limit: a retract from the move before it (spindle and coolant as they are); the
        approach to ``index`` follows the events there (a reconfiguration re-engages from
        where it ends, the motion table's inserted row)."""
        if not self.joints.reconfigure[index]:
            self.reoriented.append(index)
        lines = self.planner.retract(index - 1, self.tcp_lines(False), self.state.length,
                                     self.state.tool, self.up_before(index))
        self.state.length = False
        self.state.approach = index
        return lines

    def event(self, event, following) -> tuple[list[str], bool]:
        s, d = self.setup, self.setup.dialect
        if isinstance(event, rec.ToolChange):
            lines: list[str] = self.cycle_end()
            lines += self.retract(event.index)
            self.state.tool = event.tool
            length = self.tool_length(event.tool)
            label = " ".join(p for p in (
                f"T{event.tool}", event.name,
                f"D{_plain(event.diameter)}" if event.diameter is not None else None,
                f"L{_plain(length)}" if length is not None else None,
                "in the axis values" if length is not None and not s.tool_length_offset
                and not s.tcp else None,
            ) if p)
            lines += self.comment(label)
            spindle = ""
            if (d.name == "heidenhain" and isinstance(following, rec.Spindle)
                    and following.index == event.index and following.rpm
                    and round(following.rpm) >= 1):
                spindle = f" S{_plain(following.rpm, 0)}"
                self.state.rpm = following.rpm
                self._merged_rpm = following
            if d.name == "heidenhain" and not s.tool_length_offset:
                self.diag.warn_once(
                    "heidenhain-length", "joint output for a machine with a tool-side rotary "
                    "axis carries the tool length in the axis values, and TOOL CALL applies "
                    "the table's length too: give the tool length 0 in the TNC tool table, or "
                    'use output_mode = "tcp"', Location(self.toolpath.source, event.line))
            lines += tool_call_lines(s, event.tool, spindle)
            self.planner.length_cancelled = False  # the tool change's D1 applies it
            if spindle:
                self.state.spindle = True
            self.state.approach = event.index  # the length goes on the approach's Z move
            return lines, True
        if isinstance(event, rec.ToolPreselect):
            pre = {"heidenhain": "TOOL DEF {t}"}.get(d.name, "T{t}")
            return [pre.format(t=event.tool)], False
        if isinstance(event, rec.Spindle):
            if event.direction == "OFF":
                self.state.spindle = False
                return list(d.spindle_off), False
            self.state.spindle = True
            self.state.notes["direction"] = event.direction
            m = "M3" if event.direction == "CW" else "M4"
            if getattr(self, "_merged_rpm", None) is event:
                return [m], False
            rpm = event.rpm if event.rpm is not None else self.state.rpm
            if rpm is not None and round(rpm) < 1:
                from postproc.diagnostics import UserError

                raise UserError(f"spindle speed {rpm:g} rpm is below 1 rpm (S0): check the "
                                "SPINDL statement's units",
                                Location(self.toolpath.source, event.line))
            self.state.rpm = rpm
            if rpm is None:
                return [m], False
            return [self.fmt(t, rpm=_plain(rpm, 0), m=m) for t in d.spindle_on], False
        if isinstance(event, rec.Coolant):
            code = d.coolant.get(event.mode)
            if code is None:
                self.diag.warn_once(
                    f"coolant-{event.mode}", f"coolant {event.mode} not known to {d.name}: "
                    "written as flood", Location(self.toolpath.source, event.line))
                code = d.coolant["FLOOD"]
            self.state.coolant = event.mode != "OFF"
            return [code], False
        if isinstance(event, rec.Dwell):
            return [self.fmt(t, seconds=(" " if d.name == "heidenhain" else "")
                             + _plain(event.seconds), ms=_plain(event.seconds * 1000, 0))
                    for t in d.dwell], False
        if isinstance(event, rec.Stop):
            code = d.optional_stop if event.optional else d.stop
            # the operator's instruction is written even with comments off: a stop
            # without its reason leaves the machinist guessing
            told = [self.setup.dialect.comment(event.message)] if event.message else []
            return [*told, code], False
        if isinstance(event, rec.Comment):
            return self.comment(event.text), False
        if isinstance(event, rec.Passthrough):
            self.diag.warn_once("passthrough", "CL statements the post does not model are "
                                "written as comments" if s.comments else "CL statements the "
                                "post does not model are dropped (comments off)",
                                Location(self.toolpath.source, event.line))
            return self.comment(event.raw), False
        if isinstance(event, rec.CycleStart):
            lines = self.cycle_end()
            self.state.cycle = event
            return lines, bool(lines)
        if isinstance(event, rec.CycleEnd):
            lines = self.cycle_end()
            self.state.cycle = None
            return lines, bool(lines)
        return [], False  # Frame: already applied by the reader (or reported by it)

    def finish(self) -> list[str]:
        """Blocks before the footer: close a cycle, spindle and coolant off, retract to
        the safe position, rotary axes home (transition rule 6)."""
        d = self.setup.dialect
        lines = self.cycle_end()
        if self.state.spindle:
            lines += list(d.spindle_off)
            self.state.spindle = False
        if self.state.coolant:
            lines.append(d.coolant["OFF"])
            self.state.coolant = False
        n = len(self.toolpath)
        if n:  # a program without moves moves nothing
            lines += self.planner.end(n - 1, self.tcp_lines(False), self.state.length,
                                      self.state.tool, self.up_before(n))
        self.state.length = False
        return lines

    def start(self) -> list[str]:
        """Blocks after the header: the safe start (transition rule 1), shortest-path
        rotaries, and the retract to the safe position when no tool change comes first
        (the approach to the first move follows the events before it)."""
        lines = start_lines(self.setup)
        if len(self.toolpath) and not any(isinstance(e, rec.ToolChange) and e.index == 0
                                          for e in self.toolpath.events):
            lines += self.planner.retract(None, [], False, 0)
        self.state.approach = 0
        return lines

    # --- drilling cycles ----------------------------------------------------------
    def cycle_params(self, index: int) -> dict[str, float]:
        c = self.state.cycle
        params = dict(c.params) if c is not None else {}
        pos = list(c.positional) if c is not None else []
        depth = params.get("DEPTH", params.get("FEDTO", pos[0] if pos else None))
        if depth is None:
            raise_location = Location(self.toolpath.source, int(self.toolpath.lines[index]))
            from postproc.diagnostics import UserError

            raise UserError("drilling cycle without a depth (DEPTH or FEDTO)", raise_location)
        rapto = params.get("RAPTO", params.get("CLEAR", pos[1] if len(pos) > 1 else 2.0))
        feed = params.get("MMPM", float(self.toolpath.feeds[index]))
        if not np.isfinite(feed) or feed <= 0:
            feed = 100.0
            self.diag.warn_once("cycle-feed", "drilling cycle without a feed: 100 mm/min",
                                Location(self.toolpath.source, int(self.toolpath.lines[index])))
        return {
            "depth": abs(float(depth)),
            "rapto": float(rapto),
            "rtrcto": float(params.get("RTRCTO", rapto)),
            "feed": float(feed),
            "dwell": float(params.get("DWELL", 0.0)),
            "step": float(params.get("STEP", params.get("1STPECK", params.get("INCR", 0.0)))),
            "kind": (c.kind if c is not None else "DRILL").upper(),
        }

    def cycle_end(self) -> list[str]:
        if self.state.native_run is None:
            return []
        self.state.native_run = None
        return list(_CYCLE_END[self.setup.dialect.cycles])

    def current_z(self, i: int) -> float | None:
        """Output Z of the tool before CL move ``i`` (None: unknown)."""
        s = self.setup
        if self.state.z_before is not None and self.state.z_before[0] == i:
            return self.state.z_before[1]
        if i > 0 and "Z" in s.letters:
            return float(self.values[i - 1][s.letters.index("Z")])
        return None

    def clearance(self, i: int, row: np.ndarray, clear_z: float) -> list[str]:
        """Transition rule 5: reach the hole's X Y at the clearance height ``clear_z``
        (from above: X Y, then down; from below: up at the old X Y first)."""
        s = self.setup
        z = s.letters.index("Z")
        target = row.copy()
        target[z] = clear_z
        xyz = np.array([c in ("X", "Y", "Z") for c in s.letters])
        zonly = np.array([c == "Z" for c in s.letters])
        cur = self.current_z(i)
        if cur is not None and cur > clear_z + 1e-9:
            high = target.copy()
            high[z] = cur
            return [motion_line(s, high, True, None, xyz),
                    motion_line(s, target, True, None, zonly)]
        return [motion_line(s, target, True, None, zonly),
                motion_line(s, target, True, None, xyz)]

    def hole(self, i: int) -> list[str]:
        """The blocks of one hole (CYCLE move ``i``)."""
        s = self.setup
        self.cycle_holes += 1
        p = self.cycle_params(i)
        q = np.asarray(self.joints.joints[i : i + 1], dtype=float)
        k = np.asarray(self.toolpath.axes[i : i + 1], dtype=float)
        rotary = np.array(s.rotary)
        if s.tcp:
            step = np.zeros((1, len(s.letters)))
            for c, letter in enumerate("XYZ"):
                step[0, s.letters.index(letter)] = k[0, c]
        else:
            step = linear_step(self.machine, q, rotary, k, self.joints.tool_length)
        step = step[0]
        along_z = (
            "Z" in s.letters and abs(step[s.letters.index("Z")] - 1.0) < 1e-9
            and np.all(np.abs(np.delete(step, s.letters.index("Z"))) < 1e-9)
        )
        row = self.values[i]
        family = s.dialect.cycles
        self._hole = i
        if p["kind"] == "TAP":
            return self.tap_hole(i, row, p, along_z)
        if s.drill_cycles and along_z and p["kind"] in _CYCLE_KINDS.get(family, ()):
            top = row[s.letters.index("Z")]
            if family == "sinumerik":
                lines = self.sinumerik_hole(row, p)
            elif family == "heidenhain":
                lines = self.heidenhain_hole(row, p)
            else:
                lines = self.native_hole(i, row, p)
            self.state.z_before = (i + 1, float(top + max(p["rapto"], p["rtrcto"])))
            # G98/G99, CYCL DEF 200 (Q204), CYCLE81 (RTP): the clearance of the cycle
            self.state.up_before = (i + 1, float(max(p["rapto"], p["rtrcto"])))
            return lines
        self.expanded_holes += 1
        lines = self.expanded_hole(i, row, step, p)
        if "Z" in s.letters:
            self.state.z_before = (i + 1, float((row + step * p["rtrcto"])[s.letters.index("Z")]))
        self.state.up_before = (i + 1, float(p["rtrcto"]))
        return lines

    def tap_hole(self, i: int, row: np.ndarray, p: dict, along_z: bool) -> list[str]:
        """Rigid tapping with the controller's cycle (Fanuc ``M29 S`` + ``G84``/``G74``,
        LinuxCNC ``G33.1 K``, Sinumerik ``CYCLE84``, Heidenhain ``CYCL DEF 207``), the
        pitch from the CL (``PITCH``, or ``MMPR`` feed per revolution); anything else is
        refused naming the CYCLE line: a tap fed without spindle synchronisation breaks."""
        from postproc.diagnostics import UserError

        s = self.setup
        c = self.state.cycle
        where = Location(self.toolpath.source, c.line if c is not None
                         else int(self.toolpath.lines[i]))
        params = dict(c.params) if c is not None else {}
        pitch = params.get("PITCH", params.get("MMPR"))
        if pitch is None or not np.isfinite(pitch) or pitch <= 0:
            raise UserError("tapping cycle without a thread pitch (PITCH or MMPR): rigid "
                            "tapping needs it; the post does not guess it", where)
        rpm = self.state.rpm
        if not self.state.spindle or rpm is None or round(rpm) < 1:
            raise UserError("tapping cycle without a spindle speed (SPINDL before it)", where)
        if not along_z or s.tcp and not along_z:
            raise UserError("tapping only along the machine Z axis (the controller's rigid "
                            "tapping cycle); this hole's axis is tilted", where)
        left = self.state.notes.get("direction") == "CCW"
        z = s.letters.index("Z")
        top, dec = row[z], s.decimals[z]
        clear = top + max(p["rapto"], p["rtrcto"])
        key = ("tap", axis_words(s, row, np.array(s.rotary)), top, tuple(p.items()), pitch)
        lines, new = self._prepare(row, key)
        xy = axis_words(s, row, np.array([c_ in ("X", "Y") for c_ in s.letters]))
        family = s.dialect.name
        self.state.z_before = (i + 1, float(clear))
        self.state.up_before = (i + 1, float(clear - top))
        bottom = _num(s, top - p["depth"], dec)
        if new:
            lines += self.clearance(i, row, clear)
        if family == "fanuc":
            feed = format_fixed(pitch * rpm, s.feed_decimals, point=s.point)
            if new:
                code = "G74" if left else "G84"
                return lines + [f"M29 S{_plain(rpm, 0)}",
                                f"G98 {code} {xy} Z{bottom} R{_num(s, top + p['rapto'], dec)} "
                                f"F{feed}"]
            return lines + [f"{xy} Z{bottom} R{_num(s, top + p['rapto'], dec)}"]
        if family == "linuxcnc":  # spindle-synchronised, the direction is the spindle's
            self.state.native_run = None  # G33.1 is no modal cycle
            return lines + ([] if new else [f"G0 {xy}"]) + [
                f"G0 Z{_num(s, top + p['rapto'], dec)}",
                f"G33.1 Z{bottom} K{_plain(pitch, 4)}",
                f"G0 Z{_num(s, clear, dec)}"]
        if family == "sinumerik":
            if new:
                rtp, rfp = _plain(clear, dec), _plain(top, dec)
                sdis, dp = _plain(p["rapto"], dec), _plain(top - p["depth"], dec)
                sdac = 4 if left else 3
                lines.append(f"MCALL CYCLE84({rtp},{rfp},{sdis},{dp},,{_plain(p['dwell'])},"
                             f"{sdac},,{_plain(-pitch if left else pitch, 4)},0,"
                             f"{_plain(rpm, 0)},{_plain(rpm, 0)})")
            return lines + [f"G0 {xy}" if new else xy]
        if new:  # heidenhain: cycle 207, the pitch's sign is the thread's hand
            q = [("Q200", _num(s, p["rapto"], dec), "SET-UP CLEARANCE"),
                 ("Q201", _num(s, -p["depth"], dec), "DEPTH"),
                 ("Q239", _num(s, -pitch if left else pitch, 4), "PITCH"),
                 ("Q203", _num(s, top, dec), "SURFACE COORDINATE"),
                 ("Q204", _num(s, clear - top, dec), "2ND SET-UP CLEARANCE")]
            lines.append("CYCL DEF 207 RIGID TAPPING NEW ~")
            for j, (name, value, label) in enumerate(q):
                more = " ~" if j < len(q) - 1 else ""
                lines.append(f"  {name}={value} ;{label}{more}")
        return lines + [f"L {xy} R0 FMAX M99"]

    def native_hole(self, i: int, row: np.ndarray, p: dict) -> list[str]:
        s = self.setup
        rotary = np.array(s.rotary)
        z = s.letters.index("Z")
        top = row[z]
        rot_words = axis_words(s, row, rotary) if rotary.any() else ""
        lines: list[str] = []
        dec = s.decimals[z]
        xy = axis_words(s, row, np.array([c in ("X", "Y") for c in s.letters]))
        key = (rot_words, p["kind"], p["depth"], p["rapto"], p["feed"], p["step"], p["dwell"])
        if self.state.native_run != key:
            lines += self.cycle_end()
            if s.inverse_time:
                lines.append("G94")
            if rot_words:
                lines.append(f"G0 {rot_words}")
            code = _ISO_CYCLES[p["kind"]]
            if p["dwell"] > 0 and code == "G81":
                code = "G82"
            if p["dwell"] > 0 and code == "G85":
                code = "G89"
            extra = ""
            if code in ("G83", "G73"):
                peck = p["step"] if p["step"] > 0 else p["depth"]
                extra += f" Q{_num(s, peck, dec)}"
            if code in ("G82", "G89"):  # Fanuc: P in ms; LinuxCNC: seconds
                dwell = p["dwell"] * 1000 if s.dialect.name == "fanuc" else p["dwell"]
                extra += f" P{_plain(dwell, 0 if s.dialect.name == 'fanuc' else 3)}"
            feed = format_fixed(p["feed"], s.feed_decimals, point=s.point)
            ret = "G98" if p["rtrcto"] > p["rapto"] else "G99"
            # G98 returns to the Z where the cycle starts (top + RTRCTO), G99 to R
            lines += self.clearance(i, row, top + max(p["rtrcto"], p["rapto"]))
            lines.append(
                f"{ret} {code} {xy} Z{_num(s, top - p['depth'], dec)} "
                f"R{_num(s, top + p['rapto'], dec)}{extra} F{feed}"
            )
            self.state.native_run = key
        else:
            bottom, clear = _num(s, top - p["depth"], dec), _num(s, top + p["rapto"], dec)
            lines.append(f"{xy} Z{bottom} R{clear}")
        return lines

    def _prepare(self, row: np.ndarray, key: tuple) -> tuple[list[str], bool]:
        """Blocks before the first hole of a run of the same cycle: end the previous
        run, G94, turn the rotary axes. True when a new run starts."""
        s = self.setup
        if self.state.native_run == key:
            return [], False
        lines = self.cycle_end()
        if s.inverse_time:
            lines.append("G94")
        rotary = np.array(s.rotary)
        if rotary.any():
            lines.append(motion_line(s, row, True, None, rotary))
        self.state.native_run = key
        return lines, True

    def sinumerik_hole(self, row: np.ndarray, p: dict) -> list[str]:
        """MCALL CYCLE81/82/83(RTP, RFP, SDIS, DP, ...) once per run, then the position."""
        s = self.setup
        z = s.letters.index("Z")
        top, dec = row[z], s.decimals[z]
        key = ("sinumerik", axis_words(s, row, np.array(s.rotary)), top, tuple(p.items()))
        lines, new = self._prepare(row, key)
        if new:
            rtp, rfp = _plain(top + p["rtrcto"], dec), _plain(top, dec)
            sdis, dp = _plain(p["rapto"], dec), _plain(top - p["depth"], dec)
            feed = format_fixed(p["feed"], s.feed_decimals)
            lines += self.clearance(self._hole, row, top + max(p["rtrcto"], p["rapto"]))
            lines.append(f"F{feed}")
            if p["kind"] == "DRILL" and p["dwell"] <= 0:
                call = f"CYCLE81({rtp},{rfp},{sdis},{dp})"
            elif p["kind"] == "DRILL":
                call = f"CYCLE82({rtp},{rfp},{sdis},{dp},,{_plain(p['dwell'])})"
            else:  # DEEP: chip removal (VARI=1); BRKCHP: chip breaking (VARI=0)
                peck = p["step"] if 0 < p["step"] < p["depth"] else p["depth"]
                fdep = _plain(top - peck, dec)
                vari = 1 if p["kind"] == "DEEP" else 0
                call = (f"CYCLE83({rtp},{rfp},{sdis},{dp},,{fdep},,0,{_plain(p['dwell'])},0,1,"
                        f"{vari})")
            lines.append(f"MCALL {call}")
        xy = axis_words(s, row, np.array([c in ("X", "Y") for c in s.letters]))
        lines.append(f"G0 {xy}" if new else xy)
        return lines

    def heidenhain_hole(self, row: np.ndarray, p: dict) -> list[str]:
        """CYCL DEF 200 DRILLING once per run (Q parameters on continuation lines), then
        ``L X Y R0 FMAX M99`` at each hole (pre-positioned at the 2nd set-up clearance)."""
        s = self.setup
        z = s.letters.index("Z")
        top, dec = row[z], s.decimals[z]
        key = ("heidenhain", axis_words(s, row, np.array(s.rotary)), top, tuple(p.items()))
        lines, new = self._prepare(row, key)
        if new:
            peck = p["step"] if 0 < p["step"] < p["depth"] else p["depth"]
            feed = format_fixed(p["feed"], s.feed_decimals, strip_zeros=s.feed_strip)
            q = [("Q200", _num(s, p["rapto"], dec), "SET-UP CLEARANCE"),
                 ("Q201", _num(s, -p["depth"], dec), "DEPTH"),
                 ("Q206", "+" + feed, "FEED RATE FOR PLNGNG"),
                 ("Q202", _num(s, peck, dec), "PLUNGING DEPTH"),
                 ("Q210", "+0", "DWELL TIME AT TOP"),
                 ("Q203", _num(s, top, dec), "SURFACE COORDINATE"),
                 ("Q204", _num(s, p["rtrcto"], dec), "2ND SET-UP CLEARANCE"),
                 ("Q211", "+" + _plain(p["dwell"]), "DWELL TIME AT DEPTH")]
            lines.append("CYCL DEF 200 DRILLING ~")
            for j, (name, value, label) in enumerate(q):
                more = " ~" if j < len(q) - 1 else ""
                lines.append(f"  {name}={value} ;{label}{more}")
            lines += self.clearance(self._hole, row, top + max(p["rtrcto"], p["rapto"]))
        xy = axis_words(s, row, np.array([c in ("X", "Y") for c in s.letters]))
        lines.append(f"L {xy} R0 FMAX M99")
        return lines

    def expanded_hole(self, i: int, row: np.ndarray, step: np.ndarray, p: dict) -> list[str]:
        """G0/G1 moves along the tool axis: above the hole, down (in pecks), back up."""
        s = self.setup
        lines = self.cycle_end()
        if s.inverse_time:
            lines.append("G94")
        unit = step.copy()
        rotary = np.array(s.rotary)
        unit[rotary] = 0.0  # joint increment per mm along the tool axis (output units)

        def at(offset: float) -> np.ndarray:
            return row + unit * offset

        clear = max(p["rapto"], p["rtrcto"])
        lines.append(motion_line(s, at(clear), True, None))
        if p["rapto"] < clear:
            lines.append(motion_line(s, at(p["rapto"]), True, None))
        depth, peck = p["depth"], p["step"]
        targets = [depth]
        if p["kind"] in ("DEEP", "BRKCHP") and 0 < peck < depth:
            targets = [min(depth, peck * (j + 1)) for j in range(int(np.ceil(depth / peck)))]
        reached = -p["rapto"]
        for j, target in enumerate(targets):
            if j:
                if p["kind"] == "DEEP":
                    lines.append(motion_line(s, at(p["rapto"]), True, None))
                    lines.append(motion_line(s, at(-reached + 0.5), True, None))
                else:
                    lines.append(motion_line(s, at(-reached + 0.5), True, None))
            lines.append(motion_line(s, at(-target), False, p["feed"]))
            reached = target
        if p["dwell"] > 0:
            lines += [self.fmt(t, seconds=(" " if s.dialect.name == "heidenhain" else "")
                               + _plain(p["dwell"]), ms=_plain(p["dwell"] * 1000, 0))
                      for t in s.dialect.dwell]
        if p["kind"] in ("BORE", "REAM", "TAP"):
            if p["kind"] == "TAP":
                self.diag.warn_once("tap-expanded", "tapping cycle expanded as feed in / feed "
                                    "out without spindle reversal: check the program",
                                    Location(self.toolpath.source, int(self.toolpath.lines[i])))
            lines.append(motion_line(s, at(p["rapto"]), False, p["feed"]))
        lines.append(motion_line(s, at(p["rtrcto"]), True, None))
        return lines


_REORIENT = object()  # the item of a reorienting CL rapid among the events
_ISO_CYCLES = {"DRILL": "G81", "DEEP": "G83", "BRKCHP": "G73", "BORE": "G85", "REAM": "G85"}
_CYCLE_KINDS = {"iso": tuple(_ISO_CYCLES), "sinumerik": ("DRILL", "DEEP", "BRKCHP"),
                "heidenhain": ("DRILL", "DEEP")}
_CYCLE_END = {"iso": ("G80",), "sinumerik": ("MCALL",), "heidenhain": ()}
# a LinuxCNC tapping run (G33.1 per hole) leaves no modal cycle: native_run is cleared
