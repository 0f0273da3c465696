"""The transition planner: every block the post inserts between CL moves.

One sequence for every dialect (``../shared/reference/safe-transitions.md``, "The shared
pattern"); only the words differ (``postproc/emit/dialects.py``) and the profile's
``[motion]`` table chooses the machine-coordinate retract:

- **safe start** (rule 1): reset what an aborted program may have left active (planes,
  TCP, coordinate rotation, cycles, compensation), state units, plane, absolute mode and
  feed mode.
- **retract** (rule 2, before a tool change, a 3+2 plane in or out and at the end):
  along the tool axis of the last pose by ``retract_distance`` (clamped to the linear
  axis limits), TCP off, then to the machine-coordinate safe position (Heidenhain
  ``L M140 MB MAX`` or ``L Z.. R0 FMAX M91``, Sinumerik ``G0 SUPA Z.. D0``, Fanuc
  ``G0 G53 G49 Z..`` or ``G91 G28 G49 Z0.``, LinuxCNC ``G53 G0 Z..``); the length
  compensation is cancelled only there, in the retract block itself (Sinumerik ``D0``,
  Fanuc ``G49``), or after it (LinuxCNC ``G49``: no motion on LinuxCNC).
- **approach** (rule 3, after a tool change, at the program start and after a plane
  change): rotary axes alone, TCP on, X Y at the safe height, then Z down to a point
  ``retract_distance`` above the first pose along its tool axis, with the length
  compensation applied on that Z move (Fanuc / LinuxCNC ``G43 Z.. H..``, Fanuc TCP
  ``G43.4 X.. Y.. Z.. H..``); under TCP before the X Y move (LinuxCNC ``G43 H..``,
  Sinumerik ``D1``: the X Y words are the tip only with the length applied). The first CL
  move then goes from there along the tool axis.
- **reorientation** (rules 2 and 3 between two operations of one tool): a CL rapid
  whose rotary axes turn, in joint output, where the control's joint interpolation takes
  the tool off the CL's straight rapid (``reorienting_rapids``: the tip or the tool axis
  farther from it than the linearisation tolerance), is a retract and an approach: the
  CAM's rapid is a straight line, the joint move is a swing of the part (or the head)
  that can go through it. Spindle and coolant stay as they are.
- **end** (rule 6): retract, then the rotary axes back to 0 (``home_rotaries``).

All positions are in output units (mm, degrees) of the program's own axes.
"""

from __future__ import annotations

import numpy as np

from postproc.emit.geometry import linear_step
from postproc.emit.numfmt import format_fixed
from postproc.emit.setup import OutputSetup, machine_axes
from postproc.intsets import unique_ints

APPROACH_CLEARANCE = 2.0  # mm above the CL's safe envelope where an approach ends inside it
AXIS_RETRACT = "\x01"  # marks the retract along the tool axis (dropped after a plane)
_AUTO_RETRACT = {"heidenhain": "m140", "sinumerik": "supa", "fanuc": "g53", "linuxcnc": "g53"}
_ALLOWED = {"heidenhain": ("m140", "m91"), "sinumerik": ("supa",),
            "fanuc": ("g53", "g28"), "linuxcnc": ("g53", "g28")}


def machine_retract_kind(setup: OutputSetup, machine) -> str:
    """The profile's ``[motion] machine_retract``, resolved for the dialect."""
    from postproc.diagnostics import UserError

    motion = getattr(machine, "motion", None)
    kind = str(getattr(motion, "machine_retract", "auto"))
    name = setup.dialect.name
    if kind == "auto":
        return _AUTO_RETRACT[name]
    if kind not in _ALLOWED[name]:
        raise UserError(f"[motion] machine_retract = {kind!r} is not a {name} retract "
                        f"(use one of {', '.join(_ALLOWED[name])} or auto)")
    return kind


def safe_start_lines(setup: OutputSetup) -> list[str]:
    """Rule 1 blocks after the program header (the header itself states units etc.)."""
    name = setup.dialect.name
    if name == "heidenhain":
        lines = ["FUNCTION RESET TCPM", "PLANE RESET STAY"]
        return lines + ([] if setup.shortest_path else ["M127"])
    if name == "sinumerik":
        return ["TRAFOOF", "CYCLE800()", "MCALL"]
    if name == "fanuc":
        return ["G90 G94 G17 G40 G49 G80 G69"]
    lines = [f"G64 P{format_fixed(setup.path_tolerance, 4, strip_zeros=True)}", "G91.1"]
    return lines


def safe_machine_z(z_axis) -> float:
    """Machine-coordinate Z (mm) of the safe position when the profile states no
    ``home_z``: the end of the Z travel that takes the tool away from the work (the upper
    limit for a spindle that moves along +Z, the lower for a table that does), 0 without
    limits. On a machine whose Z zero is its top (Z travel [-500, 0]) this is G53 Z0."""
    limits = getattr(z_axis, "limits", None)
    if limits is None:
        return 0.0
    direction = getattr(z_axis, "direction", (0.0, 0.0, 1.0))
    up = float(direction[2]) >= 0.0
    if getattr(z_axis, "chain", "tool") == "workpiece":
        up = not up
    return float(limits[1] if up else limits[0])


def unmark(lines: list[str], drop: bool = False) -> list[str]:
    """``lines`` of the planner without the mark of its retract along the tool axis (the
    line itself dropped when ``drop``: after a 3+2 plane the tool is up already)."""
    return [line.lstrip(AXIS_RETRACT) for line in lines
            if not (drop and line.startswith(AXIS_RETRACT))]


def start_lines(setup: OutputSetup) -> list[str]:
    """The blocks after the header: the safe start, then shortest-path rotaries (M126)."""
    shortest = list(setup.dialect.shortest_path_on) if setup.shortest_path else []
    return safe_start_lines(setup) + shortest


def tool_call_lines(setup: OutputSetup, tool: int, spindle: str = "") -> list[str]:
    """The tool change blocks of the dialect (``spindle``: Heidenhain's `` S..`` of the
    TOOL CALL); Sinumerik ``D0`` where the axis values carry the tool length."""
    fields = {"tool": tool, "program": setup.program_number, "machine": setup.machine_name,
              "spindle": spindle, "offset": "D1" if setup.tool_length_offset else "D0"}
    return [t.format(**fields).strip() for t in setup.dialect.tool_change]


def reorienting_rapids(setup: OutputSetup, machine, toolpath, joints) -> np.ndarray:
    """Indices (R,) of the CL rapids that become a retract and an approach: rapids (not
    the first move, not at a tool change, not a reconfiguration) whose rotary words change
    and whose joint interpolation (each axis linear in time, as the control moves a rapid
    in joint output; modulo axes also the shorter way) leaves the CL's straight segment by
    more than ``[motion] linearize_tol_mm`` at the tip or ``linearize_tol_deg`` at the tool
    axis, the tolerances within which the post calls a feed move followed. TCP output
    follows the CL's rapid (the control interpolates the tip): none."""
    from postproc.kinematics.linearize import SAMPLES, deviation_at
    from postproc.parse import records as rec
    from postproc.parse.records import MoveKind

    rotary = np.array(setup.rotary, dtype=bool)
    n = len(toolpath)
    if setup.tcp or not rotary.any() or n < 2 or not hasattr(machine, "tool_home"):
        return np.zeros(0, dtype=np.int64)
    q = np.asarray(joints.joints, dtype=float)
    kinds = np.asarray(toolpath.kinds)
    changes = {e.index for e in toolpath.events if isinstance(e, rec.ToolChange)}
    dec = np.array(setup.decimals)[rotary]
    deg = np.degrees(q[:, rotary])
    words = np.rint(deg * 10.0 ** dec)  # the rotary words as written (rounded)
    turned = np.any(words[1:] != words[:-1], axis=1)
    candidate = (kinds[1:] == MoveKind.RAPID) & turned
    candidate &= ~np.asarray(joints.reconfigure, dtype=bool)[1:]
    moves = np.array([i for i in np.flatnonzero(candidate) + 1 if int(i) not in changes],
                     dtype=np.int64)
    if moves.size == 0:
        return moves
    motion = getattr(machine, "motion", None)
    tol_mm = float(getattr(motion, "linearize_tol_mm", 0.005))
    tol_rad = np.radians(float(getattr(motion, "linearize_tol_deg", 0.01)))
    raw = np.diff(q, axis=0)
    short = raw.copy()
    modulo = np.array([bool(getattr(a, "rotary", False) and getattr(a, "modulo", False))
                       for a in machine.axes], dtype=bool)
    if modulo.shape == rotary.shape and modulo.any():
        short[:, modulo] = (short[:, modulo] + np.pi) % (2 * np.pi) - np.pi
    off = np.zeros(moves.size, dtype=bool)
    for steps in (raw, short):
        tip, ang = deviation_at(machine, toolpath, joints, steps, moves, SAMPLES)
        off |= (tip > tol_mm) | (ang > tol_rad)
    return moves[off]


def length_by_word(setup: OutputSetup) -> bool:
    """The approach applies the tool length with a word on its Z move (Fanuc / LinuxCNC
    ``G43 Z.. H..``), which the retract then cancels (``G49``)."""
    return setup.tool_length_offset and setup.dialect.name in ("fanuc", "linuxcnc")


class TransitionPlanner:
    """Text blocks of the transitions of one program (``postproc run``, and the probing
    program of ``postproc calibrate plan``).

    The poses the transitions start from and go to, row by row: ``joints`` (N, k) (mm,
    rad), their tool axes ``axes`` (N, 3) (unit, workpiece frame), the kinematics' tool
    length ``tool_length`` (mm) and the output values ``values`` (N, k) (mm, degrees)."""

    def __init__(self, setup: OutputSetup, machine, joints, axes, tool_length: float,
                 values: np.ndarray, tips: np.ndarray | None = None, envelope=None):
        self.setup = setup
        # the CL's tool tips (N, 3) and safe envelope (emit.verify.Envelope): an approach
        # ends above the envelope, not only retract_distance above its first move
        self.tips = tips
        self.envelope = envelope
        self.machine = machine
        self.joints = joints
        self.axes = axes
        self.tool_length = tool_length
        self.values = np.array(values, dtype=float)  # a copy: planes rewrite the table's
        self.rotary = np.array(setup.rotary, dtype=bool)
        self.kind = machine_retract_kind(setup, machine)
        motion = getattr(machine, "motion", None)
        self.home_rotaries = bool(getattr(motion, "home_rotaries", True))
        axes_by_letter = machine_axes(machine)
        home_z = getattr(motion, "home_z", None)
        self.home_z = (float(home_z) if home_z is not None
                       else safe_machine_z(axes_by_letter.get("Z")))
        lo, hi = [], []
        for letter in setup.letters:
            limits = getattr(axes_by_letter.get(letter), "limits", None)
            lo.append(-np.inf if limits is None else float(limits[0]))
            hi.append(np.inf if limits is None else float(limits[1]))
        self.lo, self.hi = np.array(lo), np.array(hi)
        self.target = np.zeros(len(setup.letters))  # the last approach's end (output units)
        self._steps: dict[int, np.ndarray] = {}  # CL move -> output step per mm up its axis
        self._ups: dict[int, np.ndarray] = {}  # CL move -> machine +Z, workpiece frame
        # Sinumerik: a SUPA retract writes D0, which cancels the tool length the tool
        # change's D1 applied; the next Z move must apply it again (D1)
        self.length_cancelled = False

    # --- words ----------------------------------------------------------------------
    def _num(self, value: float, letter: str) -> str:
        s = self.setup
        return format_fixed(value, s.word_decimals(letter), sign=s.force_sign,
                            strip_zeros=s.strip_zeros, point=s.point)

    def rapid(self, row: np.ndarray, letters: str) -> str:
        from postproc.emit.events import motion_line

        mask = np.array([c in letters for c in self.setup.letters])
        return motion_line(self.setup, row, True, None, mask)

    # --- geometry -------------------------------------------------------------------
    def prefetch(self, indices) -> None:
        """Compute for the CL moves ``indices`` at once (one vectorised FK call, not one per
        transition) what ``above`` and ``approach_distance`` need: the machine's +Z in the
        workpiece frame and, in joint output, the joint step per mm up the tool axis."""
        n = len(self.values)
        if n == 0 or not hasattr(self.machine, "tool_home"):
            return
        idx = unique_ints(np.clip(np.asarray(indices, dtype=np.int64), 0, n - 1))
        if idx.size == 0:
            return
        from postproc.kinematics.forward import workpiece_transform

        q = np.asarray(self.joints, dtype=float)[idx]
        ups = workpiece_transform(self.machine, q)[:, 2, :3]
        self._ups.update(zip(idx.tolist(), ups, strict=True))
        if not self.setup.tcp:
            k = np.asarray(self.axes, dtype=float)[idx]
            steps = linear_step(self.machine, q, self.rotary, k, self.tool_length)
            steps[:, self.rotary] = 0.0
            self._steps.update(zip(idx.tolist(), steps, strict=True))

    def _step(self, i: int) -> np.ndarray:
        if i not in self._steps:
            self.prefetch([i])
        return self._steps[i]

    def _up(self, i: int) -> np.ndarray:
        if i not in self._ups:
            self.prefetch([i])
        return self._ups[i]

    def above(self, i: int, distance: float) -> np.ndarray:
        """Output values (k,) of CL move ``i`` moved ``distance`` mm up its tool axis
        (rotary axes held), clamped so that no linear axis leaves its limits."""
        s = self.setup
        row = self.values[i].copy()
        k = np.asarray(self.axes[i], dtype=float)
        if s.tcp:
            step = np.zeros(len(s.letters))
            for c, letter in enumerate("XYZ"):
                step[s.letters.index(letter)] = k[c]
        elif not hasattr(self.machine, "tool_home"):  # a profile without kinematics: +Z
            step = np.array([1.0 if c == "Z" else 0.0 for c in s.letters])
        else:
            step = self._step(i)
        if not s.tcp:  # the largest t <= distance keeping every linear axis in its limits
            with np.errstate(divide="ignore", invalid="ignore"):
                up = np.where(step > 1e-12, (self.hi - row) / step, np.inf)
                down = np.where(step < -1e-12, (self.lo - row) / step, np.inf)
            distance = float(max(0.0, min(distance, np.min(up), np.min(down))))
        return row + step * distance

    def approach_distance(self, i: int) -> float:
        """mm up the tool axis of CL move ``i`` where its approach ends: ``retract_distance``,
        or farther where that point lies below the CL's safe envelope as seen from above
        along the machine's +Z (a face mill whose path leaves along its own axis, say):
        then ``APPROACH_CLEARANCE`` above the envelope, so that the descent from the safe
        height comes down outside it and only the CL's own move enters it."""
        distance = float(self.setup.retract_distance)
        if self.envelope is None or self.tips is None or not hasattr(self.machine, "tool_home"):
            return distance
        from postproc.emit.verify import depth_below

        k = np.asarray(self.axes[i], dtype=float)
        up = self._up(i)  # machine +Z, workpiece frame
        start = np.asarray(self.tips[i], dtype=float) + distance * k
        need = float(depth_below(self.envelope, start[None], up[None])[0])
        if need <= 0.0 or float(k @ up) < 0.5:  # clear already, or the axis points sideways
            return distance
        return distance + (need + APPROACH_CLEARANCE) / float(k @ up)

    def joint_above(self, i: int, distance: float) -> np.ndarray:
        """Joint values (k,) (mm, degrees) of CL move ``i`` moved ``distance`` mm up its
        tool axis: the machine positions of a TCP program's point ``above``."""
        q = np.asarray(self.joints[i], dtype=float).copy()
        k = np.asarray(self.axes[i : i + 1], dtype=float)
        joint = q + linear_step(self.machine, q[None], self.rotary, distance * k,
                                self.tool_length)[0]
        joint[self.rotary] = np.degrees(joint[self.rotary])
        return joint

    # --- sequences ------------------------------------------------------------------
    def retract(self, last: int | None, tcp_off: list[str], length_active: bool,
                tool: int, up: float = 0.0) -> list[str]:
        """Rule 2 from CL move ``last`` (None: position unknown, e.g. program start);
        ``up``: the tool is that far up the move's tool axis already (a drilling cycle
        left it at its clearance): the retract goes on up from there, never down."""
        s = self.setup
        lines: list[str] = []
        distance = max(float(s.retract_distance), float(up))
        if last is not None and distance > 0:
            row = self.above(last, distance)
            here = self.above(last, up) if up > 0 else self.values[last]
            if np.any(np.abs(row - here) > 1e-9):
                lines.append(AXIS_RETRACT + self.rapid(row, "XYZ"))
        name = s.dialect.name
        if name != "fanuc":
            lines += tcp_off
        z = self._num(self.home_z, "Z")
        if self.kind == "m140":
            lines.append("L M140 MB MAX")
        elif self.kind == "m91":
            lines.append(f"L Z{z} R0 FMAX M91")
        elif self.kind == "supa":
            lines.append(f"G0 SUPA Z{z} D0")
            self.length_cancelled = True
        elif self.kind == "g53":
            cancel = " G49" if name == "fanuc" else ""
            lines.append(f"G0 G53{cancel} Z{z}" if name == "fanuc" else f"G53 G0 Z{z}")
        else:  # g28: the reference point, through an incremental intermediate point 0
            cancel = " G49" if name == "fanuc" else ""
            zero = format_fixed(0.0, 0, point=s.point)
            lines += [f"G91 G28{cancel} Z{zero}", "G90"]
        if name == "linuxcnc" and length_active:
            lines.append("G49")  # no motion on LinuxCNC; the tool is at the top
        return lines

    def approach(self, i: int, tool: int, tcp_on: list[str], apply_length: bool) -> list[str]:
        """Rule 3 to CL move ``i``: rotary axes alone, TCP on, X Y, then Z (length
        compensation applied on it) to ``retract_distance`` above the move along its tool
        axis; after a Sinumerik ``SUPA .. D0`` retract (``length_cancelled``) ``D1`` again."""
        s = self.setup
        name = s.dialect.name
        target = self.above(i, self.approach_distance(i))
        self.target = target
        lines: list[str] = []
        if self.rotary.any():
            lines.append(self.rapid(target, "".join(c for c, r in zip(s.letters, self.rotary,
                                                                       strict=True) if r)))
        if s.tcp and name == "fanuc":  # G43.4 goes on the first Z move: X Y as joints first
            joint = self.joint_above(i, s.retract_distance)
            lines.append(self.rapid(joint, "XY"))
            words = self.rapid(target, "XYZ")[len(s.dialect.rapid_words[0]) + 1:]
            on = tcp_on[0] if tcp_on else f"G43.4 H{tool}"
            lines.append(on.replace(" H", f" {words} H", 1) if " H" in on
                         else f"{on} {words}")
            return lines
        lines += tcp_on
        if s.tcp and apply_length:
            # under TCP the X Y words are the tip only with the length applied: apply it
            # here, at the safe height (no motion: LinuxCNC G43 H, Sinumerik D1 after a
            # SUPA .. D0), not on the Z move, which would come down where the gauge point
            # was put, a tool length sideways from the tip on a tilted tool
            if length_by_word(s):
                lines.append(f"G43 H{tool}" if tool else "G43")
                apply_length = False
            elif self.length_word(apply_length):
                lines.append("D1")
        lines.append(self.rapid(target, "XY"))
        z = self._num(target[s.letters.index("Z")], "Z")
        if apply_length and length_by_word(s):
            # tool 0: the CL file loads none; LinuxCNC's G43 without H takes the loaded
            # tool's length (H0 would be no length at all); Fanuc is refused before this
            lines.append(f"G43 Z{z} H{tool}" if tool else f"G43 Z{z}")
        else:
            lines.append(self.rapid(target, "Z") + self.length_word(apply_length))
        return lines

    def length_word(self, apply_length: bool) -> str:
        """`` D1`` for the first Z move after a Sinumerik ``SUPA .. D0`` retract (the tool
        length applied again), else nothing."""
        if apply_length and self.kind == "supa" and self.length_cancelled:
            self.length_cancelled = False
            return " D1"
        return ""

    def end(self, last: int | None, tcp_off: list[str], length_active: bool,
            tool: int, up: float = 0.0) -> list[str]:
        """Rule 6: retract, rotary axes back to 0."""
        lines = self.retract(last, tcp_off, length_active, tool, up)
        if self.home_rotaries and self.rotary.any():
            lines.append(self.rapid(np.zeros(len(self.setup.letters)),
                                    "".join(c for c, r in zip(self.setup.letters, self.rotary,
                                                              strict=True) if r)))
        return lines
