"""Simulate a program block by block as the control moves the machine (for ``verify``).

:func:`simulate_program` reads a program of any of the four dialects and returns every
motion the control makes, as **end points in machine joint space** (the axis values of
the profile's kinematic model, mm / rad) with the interpolation of the move into each:

- joint interpolation (``JOINT``): without TCP the control interpolates every axis
  linearly, so the tool tip sweeps the forward kinematics of the linearly interpolated
  joints (rapids, feeds, circular blocks as chords of <= 1 um, the rotary turns of a work
  plane, retracts in machine coordinates);
- tool-tip interpolation (``TIP``): under TCP (Heidenhain ``M128`` / ``FUNCTION TCPM``,
  Sinumerik ``TRAORI``, Fanuc ``G43.4``, the profile's ``tcp_on``) the tip moves on the
  straight line between the programmed tips while the rotary axes move linearly;
- probing moves (``PROBE``: LinuxCNC ``G38.2``..``G38.5``, Fanuc ``G31``, Sinumerik
  ``MEAS=``/``MEAW=``, Heidenhain ``TCH PROBE 4`` MEASURING IN 3-D, which returns by its
  ``MB``): joint interpolation to the programmed end, the trigger being the judge's
  (``postproc calibrate verify``);
- tilted work planes (``PLANE SPATIAL``/``PLANE VECTOR``, ``CYCLE800``, ``G68.2``): X Y Z
  are the tip in the plane's frame; the rotary axes stay where the plane put them (its
  ``TURN``/``G53.1``/``CYCLE800`` swivel is a joint move of the rotary axes alone, after
  the retract the block states).

Coordinates: the program's axis words equal the model's joints (the work offset is the
model's workpiece frame). Machine-coordinate moves (Heidenhain ``M91``/``M92``, ``M140 MB``,
Sinumerik ``SUPA``/``G53``, Fanuc ``G53``/``G28``/``G30``, LinuxCNC ``G53``/``G28``/``G30``)
position the spindle gauge point, without the length offset, at the joint values they state
(G28/G30: each axis's ``home``). Length compensation (``TOOL CALL``; ``G43 H``/``G43.4 H``
/``G49``; Sinumerik ``D1``/``D0``) shifts the machine Z axis by the tool length: with it on,
program Z is the tool tip; with it off, the gauge point. Fanuc applies a change at once
(a lone ``G49`` moves Z by the tool length); the others with the next move.

Design choices and limits: docs/verify.md. One Python pass per line (a checking tool);
the sampling and forward kinematics of the motions are whole-array numpy calls.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from postproc.diagnostics import Location, UserError
from postproc.emit.geometry import joints_for_tip, linear_step, tool_tip_and_axis
from postproc.emit.readback import arc_points
from postproc.emit.setup import resolve_setup

JOINT, TIP = 0, 1  # interpolation of a move
RAPID, FEED, CONTROL, TOOL_CHANGE, PROBE = 0, 1, 2, 3, 4  # kind of a move
KIND_NAMES = {RAPID: "rapid", FEED: "feed", CONTROL: "control move", TOOL_CHANGE: "tool change",
              PROBE: "probing move"}
ARC_SAGITTA = 1e-3  # mm: chords of circular blocks

_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)"
_WORD = re.compile(rf"([A-Z])\s*({_NUMBER})")
_MODULO = re.compile(rf"([A-Z])\s*=\s*(?:DC|ACP|ACN)\s*\(\s*({_NUMBER})\s*\)")
_PAREN = re.compile(r"\([^)]*\)")
_HH_BLOCK = re.compile(r"^\s*\d+\s*")
_ISO_BLOCK = re.compile(r"^\s*N\d+\s*")
_Q = re.compile(rf"\bQ(\d+)\s*=\s*({_NUMBER})")
_REFUSED_ISO = re.compile(r"\b(G92|G52|G10|G68(?!\.2)|G51)\b(?![.\d])"
                          r"|\b(TRANS|ATRANS|ROT|AROT|SCALE|MIRROR)\b")


@dataclass
class Simulation:
    """E motion end points of a program (entry 0: the start position).

    q (E, k): machine joints (mm, rad) at each end point; line (E,): 1-based program
    line of the block that made it; kind (E,): RAPID / FEED / CONTROL / TOOL_CHANGE of the
    move into it; interp (E,): JOINT / TIP; length (E,): the physical tool length in the
    spindle (mm, enters the forward kinematics); texts: program line -> block text;
    blocks: motion blocks read."""

    q: np.ndarray
    line: np.ndarray
    kind: np.ndarray
    interp: np.ndarray
    length: np.ndarray
    texts: dict[int, str]
    blocks: int
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.q.shape[0])


def tip_pose(machine, joints: np.ndarray, length: float | None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Tool tip (N, 3) and axis (N, 3), workpiece frame, of a tool ``length`` mm long
    from the gauge point (on every machine: the profile's FK adds it only where a
    tool-side rotary axis makes it part of the axis values)."""
    joints = np.atleast_2d(np.asarray(joints, float))
    if machine.has_tool_rotary:
        return tool_tip_and_axis(machine, joints, length)
    tips, axes = tool_tip_and_axis(machine, joints, 0.0)
    return tips - float(length or 0.0) * axes, axes


def rotation_spatial(spa: float, spb: float, spc: float) -> np.ndarray:
    """Heidenhain PLANE SPATIAL: R = Rz(SPC) Ry(SPB) Rx(SPA) (rad), about the fixed axes."""
    from postproc.emit.workplane import rotation_xy

    c, s = np.cos(spc), np.sin(spc)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ rotation_xy(spa, spb)


def frame_from_vectors(base: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """PLANE VECTOR: plane Z along ``normal``, X along ``base`` (made orthogonal)."""
    z = normal / np.linalg.norm(normal)
    x = base - (base @ z) * z
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class _Machine:
    """Kinematic helpers bound to one machine: program <-> machine joints."""

    def __init__(self, machine, letters, rotary):
        self.m = machine
        self.letters = letters
        self.rotary = np.array(rotary, bool)
        self.k = len(letters)
        self.lin = [letters.index(c) if c in letters else None for c in "XYZ"]
        self.zi = letters.index("Z") if "Z" in letters else None
        axes = {a.letter: a for a in machine.axes}
        self.home = np.array([np.radians(axes[c].home) if r else axes[c].home
                              for c, r in zip(letters, rotary, strict=True)], float)
        self.limits = [None if axes[c].limits is None else
                       (np.radians(np.array(axes[c].limits)) if r else np.array(axes[c].limits))
                       for c, r in zip(letters, rotary, strict=True)]
        self.retract = float(machine.motion.retract_distance)
        self.safe_z = machine.motion.safe_z

    def top(self) -> float | None:
        """Machine Z of the tool-change / retract position: the upper Z travel limit,
        else ``safe_z``."""
        if self.zi is None:
            return None
        lim = self.limits[self.zi]
        return float(lim[1]) if lim is not None else self.safe_z

    def start(self) -> np.ndarray:
        """The position before the program: every axis at ``home``, Z at ``top``."""
        q = self.home.copy()
        top = self.top()
        if top is not None:
            q[self.zi] = top
        return q

    def tips(self, q: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
        return tip_pose(self.m, q, length)

    def from_program(self, words: np.ndarray, mode: str, frame, origin, comp_length: float
                     ) -> np.ndarray:
        """Machine joints (N, k) for program words (N, k) (mm, rad) in ``mode``."""
        q = np.array(words, float)
        if mode == "joint" and frame is None:
            if self.zi is not None:
                q[:, self.zi] += comp_length
            return q
        xyz = q[:, self.lin]
        tip = xyz if frame is None else xyz @ frame.T + origin
        return joints_for_tip(self.m, q, self.rotary, tip, comp_length, pose=tip_pose)

    def to_program(self, q: np.ndarray, mode: str, frame, origin, comp_length: float
                   ) -> np.ndarray:
        """Program words (k,) of machine joints ``q`` (k,) in ``mode`` (the inverse)."""
        words = np.array(q, float)
        if mode == "joint" and frame is None:
            if self.zi is not None:
                words[self.zi] -= comp_length
            return words
        tip, _ = self.tips(q, comp_length)
        tip = tip[0]
        words[self.lin] = tip if frame is None else frame.T @ (tip - origin)
        return words

    def retract_along_tool(self, q: np.ndarray, length: float, distance: float | None
                           ) -> np.ndarray:
        """Joints after moving the tool back along its axis (rotaries held) by
        ``distance`` mm, or (None) to the first linear travel limit."""
        _, axis = self.tips(q, length)
        step = linear_step(self.m, np.atleast_2d(q), self.rotary, axis, length,
                           pose=tip_pose)[0]
        if distance is None:
            room = []
            for j in np.flatnonzero(~self.rotary):
                lim = self.limits[j]
                if lim is None or abs(step[j]) < 1e-12:
                    continue
                room.append(((lim[1] if step[j] > 0 else lim[0]) - q[j]) / step[j])
            distance = max(0.0, min(room)) if room else self.retract
        return q + distance * step

    def turn_rotaries(self, q: np.ndarray, tool_axis: np.ndarray, length: float,
                      positive: bool | None) -> np.ndarray:
        """Rotary joints a control chooses for a work plane whose Z is ``tool_axis``
        (workpiece frame): the branch with the first rotary axis >= 0 (``positive``
        True; False: < 0), else the one nearest the current angles, each angle the turn
        nearest the current one inside its limits; linear joints unchanged."""
        from postproc.kinematics.inverse import rotary_geometry, rotary_solutions

        geo = rotary_geometry(self.m)
        if geo.r == 0:
            return q.copy()
        sol = rotary_solutions(self.m, tool_axis[None, :], geo)
        held = bool(sol.singular[0])  # tool along the first axis: it need not turn
        best, best_cost = None, np.inf
        first = int(np.flatnonzero(self.rotary)[0])
        for b in range(sol.theta.shape[0]):
            cand = q.copy()
            ok = True
            for r, j in enumerate(geo.rotary):
                value = float(q[j]) if (held and r == 0) else float(sol.theta[b, 0, r])
                value += 2 * np.pi * np.round((q[j] - value) / (2 * np.pi))
                lim = self.limits[j]
                if lim is not None:
                    for shift in (0.0, 2 * np.pi, -2 * np.pi):
                        if lim[0] - 1e-9 <= value + shift <= lim[1] + 1e-9:
                            value += shift
                            break
                    else:
                        ok = False
                cand[j] = value
            if not ok:
                continue
            cost = float(np.abs(cand[self.rotary] - q[self.rotary]).sum())
            if positive is not None and (cand[first] >= -1e-9) != positive:
                cost += 1e6
            if cost < best_cost:
                best, best_cost = cand, cost
        if best is None:
            raise ValueError("no rotary position reaches the plane's tool axis")
        return best


@dataclass
class _Ctl:
    """Modal state of the control while reading."""

    mode: str = "joint"  # "joint" or "tcp"
    frame: np.ndarray | None = None
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    comp: bool = False
    comp_value: float | None = None  # offset register length; None: the spindle tool's
    length: float = 0.0  # physical length of the tool in the spindle
    tool: int | None = None
    next_tool: int | None = None
    motion: str = "G0"
    incremental: bool = False
    plane: int = 2
    cycle: dict | None = None  # active canned cycle (ISO G8x)
    retract_initial: bool = True  # G98 (back to the initial height) / G99 (to R)


class _Program:
    """Collects the end points while the control model reads the program."""

    def __init__(self, mach: _Machine, lengths, default_length: float, source: str,
                 offsets=None):
        self.mach = mach
        self.lengths = lengths
        self.offsets = dict(offsets or {})  # offset register lengths, where not physical
        self.default_length = default_length
        self.source = source
        self.ctl = _Ctl(length=default_length)
        q0 = mach.start()
        self.q = [q0]
        self.pending: list[tuple] = [None]  # per end point: None (q known) or a spec
        self.line = [0]
        self.kind = [CONTROL]
        self.interp = [JOINT]
        self.length = [default_length]
        self.prog = mach.to_program(q0, "joint", None, np.zeros(3), 0.0)
        self.texts: dict[int, str] = {}
        self.blocks = 0
        self.notes: list[str] = []

    # --- positions -------------------------------------------------------------------
    def comp_length(self) -> float:
        c = self.ctl
        if not c.comp:
            return 0.0
        if c.comp_value is None:
            return float(self.offsets.get(c.tool, c.length))
        return c.comp_value

    def register(self, tool: int) -> float:
        """The length in the offset register of ``tool`` (``G43 H``): ``offsets``, else
        the tool's physical length."""
        if tool in self.offsets:
            return float(self.offsets[tool])
        return float(self.lengths.get(tool, self.default_length))

    def current_q(self) -> np.ndarray:
        """Machine joints of the last end point (resolved now if still pending)."""
        spec = self.pending[-1]
        if spec is not None:
            words, mode, frame, origin, comp = spec
            self.q[-1] = self.mach.from_program(words[None], mode, frame, origin, comp)[0]
            self.pending[-1] = None
        return self.q[-1]

    def resync(self) -> None:
        """Program words from the machine position (after machine-coordinate moves,
        control moves or a change of mode, frame or compensation)."""
        c = self.ctl
        self.prog = self.mach.to_program(self.current_q(), c.mode, c.frame, c.origin,
                                         self.comp_length())

    def _append(self, number: int, kind: int, interp: int, q=None, spec=None) -> None:
        self.q.append(q)
        self.pending.append(spec)
        self.line.append(number)
        self.kind.append(kind)
        self.interp.append(interp)
        self.length.append(self.ctl.length)

    def move_program(self, number: int, words: np.ndarray, kind: int) -> None:
        """A move to program words (k,) (mm, rad) in the current mode."""
        c = self.ctl
        interp = TIP if c.mode == "tcp" else JOINT
        self.prog = np.array(words, float)
        self._append(number, kind, interp,
                     spec=(self.prog.copy(), c.mode, c.frame, c.origin.copy(),
                           self.comp_length()))

    def move_machine(self, number: int, q: np.ndarray, kind: int = RAPID,
                     interp: int = JOINT) -> None:
        """A move to machine joints ``q`` (k,)."""
        self.current_q()
        self._append(number, kind, interp, q=np.array(q, float))
        self.resync()

    def comp_change(self, number: int, on: bool, value: float | None, immediate: bool
                    ) -> None:
        """Length compensation on/off (``value``: the offset register, None: the spindle
        tool's length); ``immediate``: the control moves Z at once to keep the program
        position (Fanuc), else the next move goes there with the new offset."""
        self.current_q()
        old = self.comp_length()
        self.ctl.comp = on
        self.ctl.comp_value = value
        if self.comp_length() == old:
            return
        if immediate:
            c = self.ctl
            q = self.mach.from_program(self.prog[None], c.mode, c.frame, c.origin,
                                       self.comp_length())[0]
            self._append(number, RAPID, JOINT, q=q)
        else:
            self.resync()

    def tool_change(self, number: int, tool: int | None) -> None:
        """The spindle gets ``tool`` at the current position (checked there)."""
        self.current_q()
        self._append(number, TOOL_CHANGE, JOINT, q=self.q[-1].copy())
        self.ctl.tool = tool
        self.ctl.length = float(self.lengths.get(tool, self.default_length))
        self.resync()

    def set_mode(self, mode: str) -> None:
        if mode == self.ctl.mode:
            return
        self.current_q()
        self.ctl.mode = mode
        self.resync()

    def set_frame(self, frame, origin=None) -> None:
        self.current_q()
        self.ctl.frame = frame
        self.ctl.origin = np.zeros(3) if origin is None else np.asarray(origin, float)
        self.resync()

    def plane_turn(self, number: int, retract: float | None | str, positive: bool | None,
                   tip_fixed: bool = False, to_zero: bool = False) -> None:
        """The rotary turn of a work plane: the retract (``"max"``: to the travel limit
        along the tool axis; a distance in mm; ``"z"``: machine Z to the top; None:
        none), then the rotary axes alone (``tip_fixed``: with the tip held, TIP)."""
        q = self.current_q().copy()
        length = self.ctl.length
        if retract == "max":
            q = self.mach.retract_along_tool(q, length, None)
        elif retract == "z":
            q = self.retract_z(q)
        elif retract is not None:
            q = self.mach.retract_along_tool(q, length, float(retract))
        if retract is not None:
            self.move_machine(number, q, CONTROL)
        if to_zero:
            target = q.copy()
            target[self.mach.rotary] = 0.0
        else:
            target = self.mach.turn_rotaries(q, self.ctl.frame[:, 2], length, positive)
        if tip_fixed:
            tip, _ = self.mach.tips(q, length)
            target = joints_for_tip(self.mach.m, target[None], self.mach.rotary, tip,
                                    length, pose=tip_pose)[0]
        self.move_machine(number, target, CONTROL, TIP if tip_fixed else JOINT)

    def retract_z(self, q: np.ndarray) -> np.ndarray:
        """Machine Z up to ``top`` (a retract of unstated height)."""
        q = q.copy()
        zi = self.mach.zi
        if zi is None:
            return q
        top = self.mach.top()
        q[zi] = max(q[zi], top if top is not None else q[zi] + self.mach.retract)
        return q

    def error(self, message: str, number: int, raw: str) -> UserError:
        return UserError(message, Location(self.source, number, 0, raw))

    # --- canned cycles (program coordinates of the current mode) -----------------------
    def drill(self, number: int, top: float, bottom: float, retract: float) -> None:
        """One hole at the current X Y: rapid to ``top``, feed to ``bottom``, rapid to
        ``retract`` (program Z)."""
        zi = self.mach.zi
        for z, kind in ((top, RAPID), (bottom, FEED), (retract, RAPID)):
            w = self.prog.copy()
            w[zi] = z
            self.move_program(number, w, kind)

    # --- result ------------------------------------------------------------------------
    def finish(self) -> Simulation:
        groups: dict[tuple, list[int]] = {}
        for i, spec in enumerate(self.pending):
            if spec is None:
                continue
            _, mode, frame, origin, comp = spec
            key = (mode, None if frame is None else frame.tobytes(), origin.tobytes(), comp)
            groups.setdefault(key, []).append(i)
        for rows in groups.values():
            _, mode, frame, origin, comp = self.pending[rows[0]]
            words = np.array([self.pending[i][0] for i in rows])
            q = self.mach.from_program(words, mode, frame, origin, comp)
            for i, qi in zip(rows, q, strict=True):
                self.q[i] = qi
        return Simulation(np.array(self.q, float).reshape(-1, self.mach.k),
                          np.array(self.line, np.int64), np.array(self.kind, np.int8),
                          np.array(self.interp, np.int8), np.array(self.length, float),
                          self.texts, self.blocks, self.notes)


def simulate_program(text: str, machine, *, source: str = "<program>",
                     tool_lengths: dict[int | None, float] | None = None,
                     default_length: float | None = None,
                     offset_lengths: dict[int | None, float] | None = None) -> Simulation:
    """Every motion the control makes for ``text`` (a program for ``machine``'s dialect).

    ``tool_lengths``: physical tool length (mm) by tool number; tools not in it (and the
    tool in the spindle before the first change) get ``default_length`` (default: the
    profile's ``tool_length``). ``offset_lengths``: the length the control's offset
    register holds (``TOOL CALL``, ``G43 H``, ``D1``) by tool number where it is not the
    physical length (e.g. 0 for a probe whose length the axis values carry). Unsupported
    constructs that move or transform the axes are a :class:`UserError` naming the line
    (the simulation refuses rather than guesses)."""
    letters = tuple(machine.letters)
    rotary = tuple(bool(r) for r in np.asarray(machine.rotary_mask))
    setup = resolve_setup(machine, letters, rotary)
    mach = _Machine(machine, letters, rotary)
    base = float(machine.tool_length if default_length is None else default_length)
    prog = _Program(mach, dict(tool_lengths or {}), base, source, offset_lengths)
    if setup.dialect.name == "heidenhain":
        from postproc.emit.simulate_dialects import read_heidenhain

        read_heidenhain(text, prog, setup)
    else:
        from postproc.emit.simulate_dialects import read_iso

        read_iso(text, prog, setup)
    return prog.finish()


def sample_moves(machine, sim: Simulation, spacing: float = 0.5, max_samples: int = 20000,
                 refine: int = 4, pose=None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points along every move of ``sim``: (move index (M,) into ``sim`` (the end point the
    move goes to), tool tips (M, 3) mm and the machine +Z direction (M, 3) in the
    workpiece frame, joints (M, k)).

    Sampling rule: a move into end point i is sampled at t = j / n_i, j = 1..n_i (t = 0
    is the previous move's last sample), n_i chosen so that consecutive tip samples are at
    most ``spacing`` mm apart: n_i starts from the tip chord plus the rotary sweep times
    the tip's distance from the workpiece origin and is multiplied until the rule holds
    (at most ``refine`` rounds, ``max_samples`` per move). Tool changes: one sample.
    ``pose(machine, joints, length) -> (tips, axes)``: the machine's FK (default
    :func:`tip_pose`; an error map's erroneous machine for compensated programs)."""
    from postproc.kinematics.forward import workpiece_transform

    pose = pose or tip_pose
    q, m = sim.q, len(sim)
    if m < 2:
        z = np.zeros((0, 3))
        return np.zeros(0, np.int64), z, z, np.zeros((0, q.shape[1]))
    rot = np.asarray(machine.rotary_mask, bool)
    ends = np.empty((m, 3))
    for length in np.unique(sim.length):
        rows = sim.length == length
        ends[rows] = pose(machine, q[rows], float(length))[0]
    idx = np.arange(1, m)
    chord = np.linalg.norm(ends[1:] - ends[:-1], axis=1)
    sweep = np.abs(q[1:, rot] - q[:-1, rot]).sum(axis=1) if rot.any() else np.zeros(m - 1)
    reach = np.maximum(np.linalg.norm(ends[1:], axis=1), np.linalg.norm(ends[:-1], axis=1))
    count = np.ceil((chord + sweep * (reach + 100.0)) / spacing).astype(np.int64)
    count = np.clip(count, 1, max_samples)
    count[sim.kind[1:] == TOOL_CHANGE] = 1
    prev = np.empty((m - 1, 3))  # each move's start tip, with the tool of that move
    for length in np.unique(sim.length[1:]):
        rows = sim.length[1:] == length
        prev[rows] = pose(machine, q[:-1][rows], float(length))[0]
    for _ in range(refine):
        seg, tips, qs = _evaluate(machine, sim, ends, prev, idx, count, pose)
        start = np.cumsum(count) - count
        step = np.linalg.norm(tips[1:] - tips[:-1], axis=1)
        into = np.concatenate([[0.0], step])
        into[start] = 0.0
        worst = np.maximum.reduceat(into, start)
        worst = np.maximum(worst, np.linalg.norm(tips[start] - prev, axis=1))
        # a move's first step is from its start tip (the step across moves is not)
        bad = (worst > spacing * 1.0001) & (count < max_samples)
        if not bad.any():
            break
        count[bad] = np.minimum(max_samples,
                                np.ceil(count[bad] * worst[bad] / spacing * 1.1).astype(np.int64))
    up = np.empty_like(tips)
    chunk = 200000
    for a in range(0, len(qs), chunk):
        g = workpiece_transform(machine, qs[a:a + chunk])
        up[a:a + chunk] = g[:, 2, :3]  # R_bw^T e_z: row 2 of R_bw
    return seg, tips, up, qs


def _evaluate(machine, sim: Simulation, ends: np.ndarray, prev: np.ndarray, idx: np.ndarray,
              count: np.ndarray, pose):
    """Samples of the moves into ``idx`` with ``count`` points each."""
    seg = np.repeat(idx, count)
    start = np.repeat(np.cumsum(count) - count, count)
    t = (np.arange(seg.size) - start + 1) / np.repeat(count, count)
    q0, q1 = sim.q[seg - 1], sim.q[seg]
    qs = q0 + t[:, None] * (q1 - q0)
    tips = np.empty((seg.size, 3))
    joint = sim.interp[seg] == JOINT
    lengths = sim.length[seg]
    for length in np.unique(lengths[joint]):
        rows = joint & (lengths == length)
        tips[rows] = pose(machine, qs[rows], float(length))[0]
    tip_rows = ~joint
    if tip_rows.any():
        # TIP: the control's straight line from the previous tip to this one (both with
        # the tool of this move)
        p1 = ends[seg[tip_rows]]
        p0 = prev[seg[tip_rows] - 1]
        tips[tip_rows] = p0 + t[tip_rows, None] * (p1 - p0)
    return seg, tips, qs


def arc_words(prog: _Program, end: np.ndarray, center: np.ndarray, normal: int, ccw: bool
              ) -> np.ndarray:
    """Program words (n, k) of the chord points of a circular block from the current
    program position to ``end`` (k,) about the absolute ``center`` (3,)."""
    lin = prog.mach.lin
    start = prog.prog
    pts = arc_points(start[lin], end[lin], center, normal, ccw, ARC_SAGITTA)
    rows = np.repeat(end[None], len(pts), axis=0)
    frac = np.arange(1, len(pts) + 1) / len(pts)
    rot = prog.mach.rotary
    rows[:, rot] = start[rot] + frac[:, None] * (end[rot] - start[rot])
    rows[:, lin] = pts
    return rows
