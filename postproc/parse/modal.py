"""Non-motion CL statements: feed, spindle, tools, coolant, cycles, units, frames, text,
and the classification of everything else (inert, pass-through, unknown, hazardous).

:class:`ModalStatements` is a mixin of :class:`~postproc.parse.interpret.Interpreter`; it
uses the interpreter's state and helpers (``_event``, ``_warn_once``, ``_hazard``, ...).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from postproc.parse import records as rec
from postproc.parse import statements as st
from postproc.parse.grammar import NUMBER_RE

INCH = 25.4
AXIS_TOLERANCE = 1e-6

#: known statements without effect on the motion: dropped silently
INERT = {"PAINT", "MACHIN", "MODE", "SETUP", "MOVE_ATTRIB", "BOX", "TRNTYP", "END", "FINI",
         "END-OF-PATH", "OPFEATSTART", "OPFEATEND", "TOOLPATH_TYPE", "START_OP", "END_OP",
         "CATMAT", "CLRSRF", "LINTOL", "INTOL", "OUTTOL", "TOLER"}
#: known statements passed through as comments (a warning once, never an error)
KNOWN_PASSTHROUGH = {"CUTCOM", "TOOLNO", "SEQNO", "AUXFUN", "PREFUN", "OPSKIP", "CLAMP",
                     "SAFETY", "RETRCT", "LEADER", "MFGNO", "FEATNO", "ORIENT"}
#: statements that change the motion or geometry and that the reader cannot honour
HAZARDOUS = {
    "NURBS": "NURBS curves are not supported",
    "KNOT": "NURBS curves are not supported",
    "CNTRL": "NURBS curves are not supported",
    "GODLTA": "GODLTA (incremental move) is not supported",
    "INDIRV": "INDIRV/GOFWD (APT-source motion) is not supported",
    "INDIRP": "INDIRP/GOFWD (APT-source motion) is not supported",
    "GOFWD": "GOFWD (APT-source motion) is not supported",
    "GOLFT": "GOLFT (APT-source motion) is not supported",
    "GORGT": "GORGT (APT-source motion) is not supported",
    "GOBACK": "GOBACK (APT-source motion) is not supported",
    "GOUP": "GOUP (APT-source motion) is not supported",
    "GODOWN": "GODOWN (APT-source motion) is not supported",
    "TLON": "APT-source motion (TLON,GO...) is not supported",
    "ROTABL": "ROTABL (rotated set-up frame) is not supported",
    "ROTHED": "ROTHED (rotary head move) is not supported",
    "TRACUT": "TRACUT (transformed cutter path) is not supported",
    "COPY": "COPY (repeated transformed path) is not supported",
    "ORIGIN": "ORIGIN (frame shift) is not supported",
    "TLAXIS": "this TLAXIS form is not supported (only TLAXIS/i,j,k)",
    "SPLINE": "SPLINE motion is not supported",
    "ARC": "this arc form is not supported",
    "LOOP": "LOOP/START..LOOP/END (a repeated block) is not supported: the block would be "
            "cut once",
}
#: statements that make a lathe (turning) program: major -> minor words that tell (None: any)
TURNING: dict[str, set[str] | None] = {"TOOLNO": {"TURN", "GROOVE", "THREAD", "BORE"},
                                       "TURRET": None}
CYCLE_LENGTHS = {"DEPTH", "FEDTO", "RAPTO", "RTRCTO", "STEP", "1STPECK", "SUBPECK", "CLEAR",
                 "INCR", "PECKING", "DECR", "ZPECK", "CLEARANCE", "RETURN", "OFFSET"}
CYCLE_FEEDS = {"MMPM": 1.0, "IPM": INCH}


class LineError(Exception):
    """A problem at source ``line``; ``arg`` is the index of the offending argument of the
    statement (for the column), or None (the major word)."""

    def __init__(self, message: str, line: int, arg: int | None = None):
        super().__init__(message)
        self.message = message
        self.line = line
        self.arg = arg


class ModalStatements:
    """Handlers of the statements that do not move the tool."""

    def _feed_mm_per_min(self, value: float, unit: str | None, line: int) -> float:
        if value < 0 or not math.isfinite(value):
            raise LineError("the feed must be a non-negative number", line, 0)
        if unit is None:
            return value * self.scale
        label_inch = unit.startswith("I")
        if self.units_explicit and label_inch != (self.units == "inch"):
            self._warn_once("feed-units", f"FEDRAT unit {unit} contradicts UNITS "
                            f"({'INCHES' if self.units == 'inch' else 'MM'}): the feed is "
                            f"taken in the file's units ({'in' if self.units == 'inch' else 'mm'}"
                            f"/{'rev' if unit.endswith('PR') else 'min'})", line)
            length = self.scale
        else:
            length = INCH if label_inch else 1.0
        if unit.endswith("PR"):
            if not self.rpm or not self.spindle_on:
                raise LineError(f"feed per revolution ({unit}) needs an active spindle "
                                "speed (SPINDL/RPM) before it", line)
            return value * length * self.rpm
        return value * length

    def fedrat(self, s: st.Fedrat) -> None:
        self.pending_pr = None
        if s.unit is not None and s.unit.endswith("PR") and not (self.rpm and self.spindle_on):
            # CATIA writes FEDRAT/..,MMPR before SPINDL: resolved at the first move
            if s.value < 0 or not math.isfinite(s.value):
                raise LineError("the feed must be a non-negative number", s.line, 0)
            self.pending_pr = s
            self.feed = math.nan
            return
        self.feed = self._feed_mm_per_min(s.value, s.unit, s.line)

    def _resolve_feed(self) -> None:
        """A per-revolution feed given before the spindle speed: convert it with the
        speed in force now, at the first move after it (an error without one)."""
        s = self.pending_pr
        self.pending_pr = None
        if not self.rpm or not self.spindle_on:
            raise LineError(f"feed per revolution ({s.unit}) needs an active spindle speed "
                            "(SPINDL/RPM) before the first move after it", s.line)
        self.feed = self._feed_mm_per_min(s.value, s.unit, s.line)

    def spindl(self, s: st.Spindl) -> None:
        if s.direction == "OFF":
            self.spindle_on = False
            self._event(rec.Spindle, s.line, rpm=None, direction="OFF")
            return
        if s.direction in ("CW", "CCW"):
            self.spindle_dir = s.direction
        rpm = self.rpm
        if s.speed is not None:
            if s.mode == "RPM":
                rpm = s.speed
            else:
                d = self.geometry.get("diameter")
                if not d:
                    raise LineError(f"SPINDL/{s.mode} (surface speed) needs the tool diameter "
                                    "(CUTTER/TLDATA) before it", s.line)
                per = 304.8 if s.mode == "SFM" else 1000.0
                rpm = s.speed * per / (math.pi * d)
        self.rpm = rpm
        self.spindle_on = True
        d = self.geometry.get("diameter")
        if rpm and d and self.units == "inch":
            speed = math.pi * d * rpm / 1000.0  # m/min
            if speed > (self.fast_cut[0] if self.fast_cut else 0.0):
                self.fast_cut = (speed, d / self.scale, rpm, s.line)
        self._event(rec.Spindle, s.line, rpm=rpm, direction=self.spindle_dir)

    def load_tool(self, s: st.LoadTool) -> None:
        length = self.geometry.get("length")
        if s.major == "LOADTL" and self.cam_system == "autodesk" and len(s.extra) >= 2:
            length = s.extra[1] * self.scale
        k = self.last_toolchange
        if k is not None and self.events[k].index == self.count and self.events[k].tool == s.tool:
            # the tool in force loaded again before any move (LOADTL/2 then LOADTL/2,1):
            # one tool change, completed with what the repeat adds
            ev = self.events[k]
            self.events[k] = replace(
                ev, name=self.tool_name or ev.name,
                diameter=self.geometry.get("diameter") or ev.diameter,
                corner_radius=(ev.corner_radius if self.geometry.get("corner_radius") is None
                               else self.geometry["corner_radius"]),
                length=ev.length if length is None else length)
            return
        self._event(rec.ToolChange, s.line, tool=s.tool, name=self.tool_name,
                    diameter=self.geometry.get("diameter"),
                    corner_radius=self.geometry.get("corner_radius"), length=length)
        self.last_toolchange = len(self.events) - 1

    def tool_geometry(self, s: st.ToolGeometry) -> None:
        v = [x * self.scale for x in s.values]
        geo: dict[str, float | None] = {
            "diameter": v[0] if v and math.isfinite(v[0]) else None,
            "corner_radius": v[1] if len(v) > 1 and math.isfinite(v[1]) else None,
            "length": v[2] if s.major == "TLDATA" and len(v) > 2 else None,
        }
        self.geometry = geo
        k = self.last_toolchange
        if k is not None and self.events[k].index == self.count:
            ev = self.events[k]
            self.events[k] = replace(ev, diameter=geo["diameter"],
                                     corner_radius=geo["corner_radius"],
                                     length=ev.length if geo["length"] is None else geo["length"])

    def tlaxis(self, s: st.Tlaxis) -> None:
        a = self._check_axes(np.array([s.vector]), np.array([s.line]), 0)
        self.axis = self._to_world_vectors(a)[0]

    def coolnt(self, s: st.Coolnt) -> None:
        if s.mode in ("ON", "OFF", "FLOOD", "MIST", "THRU"):
            self._event(rec.Coolant, s.line, mode=s.mode)
        else:
            self.unknown(st.Generic(s.line, "COOLNT", f"COOLNT/{s.mode}"), known=True)

    def cycle_(self, s: st.Cycle) -> None:
        if s.kind == "OFF":
            if self.cycle is not None:
                self._event(rec.CycleEnd, s.line)
            self.cycle = None
            self.cycle_feed = math.nan
            return
        if s.kind in ("ON", "INIT"):
            return
        params: dict[str, float] = {}
        feed = math.nan
        for word, value in s.params:
            if word in CYCLE_LENGTHS:
                params[word] = value * self.scale
            elif word in CYCLE_FEEDS:
                feed = self._feed_mm_per_min(value, word, s.line)
                params[word] = feed
            else:
                params[word] = value
        positional = tuple(v * self.scale for v in s.positional)
        ev = rec.CycleStart(index=self.count, line=s.line, kind=s.kind, params=params,
                            positional=positional, words=s.words)
        self.events.append(ev)
        self.cycle = ev
        self.cycle_feed = feed

    def units_(self, s: st.Units) -> None:
        if s.unit != self.units and self.count:
            self._warn_once("units-change", f"units change to {s.unit} after motion", s.line)
        self.units = s.unit
        self.scale = INCH if s.unit == "inch" else 1.0
        self.units_explicit = True

    def msys(self, s: st.Msys) -> None:
        """NX machine coordinate system: the GOTOs that follow are in this MCS.

        ``msys="first"`` (default): the first MSYS of the file is the program frame (the
        work offset on the machine) and its coordinates are taken as they are; a later
        MSYS that differs from the first is applied, i.e. its coordinates are mapped into
        the first MCS, so every TOOL PATH lands in one program frame.
        ``msys="absolute"``: every MSYS is applied, coordinates end in NX's absolute
        frame. The Frame event holds the MCS in the absolute frame; ``applied`` tells
        whether coordinates were mapped."""
        o = np.array(s.values[:3])
        x = np.array(s.values[3:6])
        y = np.array(s.values[6:9])
        if (abs(np.linalg.norm(x) - 1) > 1e-5 or abs(np.linalg.norm(y) - 1) > 1e-5
                or abs(x @ y) > 1e-5):
            raise LineError("MSYS X and Y axes are not orthonormal", s.line, 3)
        x0, x1, x2 = s.values[3:6]
        y0, y1, y2 = s.values[6:9]
        r = np.empty((3, 3))
        r[:, 0] = x
        r[:, 1] = y
        # np.cross's products and differences, on the same floats: the same bits (a
        # tenth of the time for one vector)
        r[:, 2] = (x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0)
        if self.msys_first is None:
            self.msys_first = (r, o) if self.msys_mode == "first" else (np.eye(3), np.zeros(3))
        r1, o1 = self.msys_first
        rel_r = r1.T @ r
        rel_o = r1.T @ (o - o1)
        # np.allclose(a, b, rtol=0, atol=1e-12) for finite b, without its overhead
        identity = bool((np.abs(rel_r - _EYE3) <= 1e-12).all()
                        and (np.abs(rel_o) <= 1e-12).all())
        self.msys_r = None if identity else rel_r
        self.msys_o = np.zeros(3) if identity else rel_o * self.scale
        self.axis = rel_r[:, 2].copy()
        m = np.eye(4)
        m[:3, :3] = r
        m[:3, 3] = o * self.scale
        self._event(rec.Frame, s.line, kind="MSYS", matrix=_rows(m), applied=not identity)

    def csys(self, s: st.Csys, creo: bool = False) -> None:
        m = np.eye(4)
        m[:3, :] = np.array(s.values).reshape(3, 4)
        m[:3, 3] *= self.scale
        if not creo:
            z = m[:3, 2]
            if abs(np.linalg.norm(z) - 1.0) < 1e-5:
                self.axis = z / np.linalg.norm(z)
        self._event(rec.Frame, s.line, kind="CSYS", matrix=_rows(m), applied=False)

    def text(self, s: st.Text) -> None:
        if s.major in ("OPFEATSTART", "OPFEATEND"):
            return
        if s.major == "PARTNO" and self.part_name is None:
            self.part_name = s.text
        self._event(rec.Comment, s.line, text=s.text, source=s.major)

    def tool_path(self, s: st.ToolPathStart) -> None:
        self.tool_name = s.tool
        self._event(rec.Comment, s.line, text=s.operation, source="TOOL PATH")

    def comment(self, s: st.CommentStmt) -> None:
        if self.catia_rows is not None:
            row = _numbers_of(s.text)
            if row is not None and len(row) == 4:
                self.catia_rows.append(row)
                if len(self.catia_rows) == 3:
                    m = np.eye(4)
                    m[:3, :] = np.array(self.catia_rows)
                    m[:3, 3] *= self.scale
                    self.catia_rows = None
                    self._catia_frame(m)
                return
            if not self.catia_rows and not self.catia_label:
                # CATIA writes the program name (or `MSYS/`) between marker and rows
                self.catia_label = True
                self._event(rec.Comment, s.line, text=s.text, source=s.source)
                return
            self.catia_rows = None
        if s.source == "$$" and s.text.upper().startswith("*CATIA0"):
            self.catia_rows = []
            self.catia_label = False
            self.catia_line = s.line
        self._event(rec.Comment, s.line, text=s.text, source=s.source)

    def _catia_frame(self, m: np.ndarray) -> None:
        """A complete ``$$*CATIA0`` block: the machining axis system of the part operation
        in the part's absolute frame. The GOTOs are written in that axis system, which is
        what the work offset is set to (as the first NX MSYS): recorded, not applied; a
        later block that differs from the first is refused (it needs another offset)."""
        line = self.catia_line
        if self.catia_first is not None:
            if not np.allclose(m, self.catia_first, rtol=0, atol=1e-9):
                self._hazard("CATIA0", line, "this $$*CATIA0 axis system differs from the "
                             "first one of the file: the program would need a second work "
                             "offset, which is not supported")
            return
        self.catia_first = m
        self._event(rec.Frame, line, kind="CATIA0", matrix=_rows(m), applied=False)
        if not np.allclose(m, np.eye(4), rtol=0, atol=1e-9):
            t = ", ".join(f"{v:g}" for v in m[:3, 3])
            turned = "" if np.allclose(m[:3, :3], np.eye(3), rtol=0, atol=1e-9) else " and rotated"
            self._warn_once("catia0", f"$$*CATIA0 axis system at ({t}) mm{turned} in the part "
                            "frame: not applied; the coordinates are taken as written, in that "
                            "machining axis system (set the work offset to it)", line)

    def structured(self, s: st.Structured) -> None:
        inner = s.stmt
        if isinstance(inner, st.Csys):
            self.csys(inner, creo=True)
        elif isinstance(inner, st.ToolGeometry):
            self.tool_geometry(inner)
        elif isinstance(inner, st.Generic) and inner.major in ("MFGNO", "FEATNO"):
            self._event(rec.Comment, s.line, text=inner.raw, source="$$->")
        # END, CUTCOM_GEOMETRY_TYPE and the rest: Creo bookkeeping

    def unknown(self, s: st.Generic, known: bool = False) -> None:
        majors = s.major.split(",")
        for m in majors:
            if m in HAZARDOUS:
                reason = HAZARDOUS[m] if len(majors) == 1 else f"{HAZARDOUS[m]} ({s.major})"
                self._hazard(m, s.line, reason)
                return
        major = majors[0]
        if major in INERT or major.startswith("CSI_"):
            return
        if major in TURNING and (TURNING[major] is None
                                 or TURNING[major] & {a for a in s.args if isinstance(a, str)}):
            raise LineError(f"turning is not supported ({major}: a lathe program); this "
                            "post-processor writes milling programs", s.line)
        if not known and major not in KNOWN_PASSTHROUGH:
            if self.policy == "strict":
                raise LineError(f"unknown statement {major} (--strict)", s.line)
            self._warn_once(f"unknown:{major}", f"unknown statement {major}: passed through "
                            "as a comment", s.line)
        elif major == "CUTCOM":
            self._warn_once("cutcom", "CUTCOM is passed through as a comment: the CL points "
                            "are used as tool-centre positions", s.line)
        self._event(rec.Passthrough, s.line, major=major, raw=s.raw)

    # --- small statements ---------------------------------------------------------
    def _delay(self, s: st.Delay) -> None:
        self._event(rec.Dwell, s.line, seconds=s.seconds)

    def _stop(self, s: st.Stop) -> None:
        self._event(rec.Stop, s.line, optional=s.optional, message=s.message)

    def _multax(self, s: st.Multax) -> None:
        self.multax = s.on

    def _select(self, s: st.SelectTool) -> None:
        self._event(rec.ToolPreselect, s.line, tool=s.tool)

    def _rotabl(self, s: st.Rotabl) -> None:
        # A zero ROTABL (CATIA, CAMWorks' -0.000000 before the first index) with the table
        # still at zero changes nothing. Any other is a rotated set-up frame for the GOTOs
        # after it: skipping it cuts a different part, so it is refused in every mode
        # (issue 8 finding 9; CAMWorks writes the angle in radians, CATIA in degrees).
        if abs(s.angle) < 1e-9:
            return
        raise LineError(HAZARDOUS["ROTABL"] + " (the GOTOs that follow are in the rotated "
                        "set-up frame: skipping it would cut a different part, so not even "
                        "--lenient does)", s.line, 0)

    def _bare(self, s: st.Bare) -> None:
        if self.pending_arc is not None and s.major in ("END-OF-PATH", "END", "FINI"):
            self._before_motion(s.line, s.major)


def _numbers_of(text: str) -> list[float] | None:
    """The numbers of a blank- or comma-separated row of numbers, else None."""
    parts = text.replace(",", " ").split()
    if not parts or not all(NUMBER_RE.fullmatch(p) for p in parts):
        return None
    return [float(p) for p in parts]


_EYE3 = np.eye(3)


def _rows(m: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in row) for row in m)
