"""The control models of :mod:`postproc.emit.simulate`, one reader per dialect family.

Each reader walks the program line by line and drives a ``_Program`` (the modal state and
the motion end points). What each construct does is documented in docs/verify.md.
"""

from __future__ import annotations

import re

import numpy as np

from postproc.emit.simulate import (
    _HH_BLOCK,
    _ISO_BLOCK,
    _MODULO,
    _NUMBER,
    _PAREN,
    _Q,
    _REFUSED_ISO,
    _WORD,
    CONTROL,
    FEED,
    PROBE,
    RAPID,
    arc_words,
    frame_from_vectors,
    rotation_spatial,
)

HH_DRILL_CYCLES = {200, 201, 202, 203, 204, 205, 207, 208, 209, 240, 241}
HH_REFUSED_CYCLES = {7, 8, 10, 11, 19, 26, 247}


def _axis_words(prog, words, number, raw):
    """{index: value (mm, rad)} of the axis words of a block."""
    out = {}
    index = {c: j for j, c in enumerate(prog.mach.letters)}
    for letter, value in words:
        if letter in index:
            j = index[letter]
            out[j] = np.radians(float(value)) if prog.mach.rotary[j] else float(value)
    return out


def _modulo(current: float, value: float, kind: str) -> float:
    """Target (rad) of a rotary move to ``value`` from ``current``: "DC" the shorter way,
    "ACP" in the positive, "ACN" in the negative direction (modulo 360 degrees). An axis
    at ``value`` already (to round-off, 1e-9 rad) does not move: the control compares
    positions, not the ulp a sum of angles leaves (a whole turn for ACP otherwise)."""
    d = (value - current) % (2 * np.pi)
    if d < 1e-9 or d > 2 * np.pi - 1e-9:
        return current
    if kind == "DC":
        return current + (d - 2 * np.pi if d > np.pi else d)
    if kind == "ACN":
        return current + (d - 2 * np.pi if d > 0 else 0.0)
    return current + d


def _machine_target(prog, axes: dict, offset: bool) -> np.ndarray:
    """Machine joints with ``axes`` {index: value} in machine coordinates (the gauge
    point; ``offset``: plus the active length offset on Z, Sinumerik SUPA)."""
    q = prog.current_q().copy()
    for j, v in axes.items():
        q[j] = v
        if offset and j == prog.mach.zi:
            q[j] += prog.comp_length()
    return q


# --- Heidenhain ---------------------------------------------------------------------------


def _hh_blocks(text: str):
    """(line number, block text) with CYCL DEF continuation lines (``~``) joined and
    ``;`` comments removed."""
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        number = i + 1
        parts = []
        while True:
            physical = lines[i]
            cont = physical.rstrip().endswith("~")
            body = physical.rstrip()
            if cont:
                body = body[:-1]
            body = body.split(";", 1)[0]
            parts.append(body)
            i += 1
            if not cont or i >= len(lines):
                break
        yield number, lines[number - 1].strip(), " ".join(parts)


def read_heidenhain(text: str, prog, setup) -> None:
    tcp_on = {t.upper() for t in setup.tcp_on}
    tcp_off = {t.upper() for t in setup.tcp_off}
    pole = np.full(3, np.nan)
    cycle = None
    touch: dict | None = None  # TCH PROBE 4 being defined
    shortest = False  # M126
    axes_by_letter = {a.letter: a for a in prog.mach.m.axes}
    wraps = {j for j, c in enumerate(prog.mach.letters) if prog.mach.rotary[j] and (
        axes_by_letter[c].modulo or axes_by_letter[c].limits is None)}
    for number, raw, joined in _hh_blocks(text):
        line = _HH_BLOCK.sub("", joined.strip(), count=1).strip()
        upper = line.upper()
        if not upper or upper.startswith(("BEGIN PGM", "END PGM", "BLK FORM", "*", "TOOL DEF",
                                          "FN ", "LBL")):
            continue
        if upper.startswith(("CALL ", "CYCL DEF 19", "TRANS")):
            raise prog.error("not modelled by the simulation", number, raw)
        prog.texts[number] = raw
        if re.search(r"\bM126\b", upper):
            shortest = True
        if re.search(r"\bM127\b", upper):
            shortest = False
        if "M128" in upper.split() or upper in tcp_on or upper.startswith("FUNCTION TCPM"):
            prog.set_mode("tcp")
        if "M129" in upper.split() or upper in tcp_off or upper.startswith(
                "FUNCTION RESET TCPM"):
            prog.set_mode("joint")
        if upper.startswith("TOOL CALL"):
            m = re.match(r'TOOL CALL\s+(\d+|"[^"]*")', upper)
            if m:  # a tool change; without a tool number: a new speed only
                tool = int(m.group(1)) if m.group(1).isdigit() else None
                prog.tool_change(number, tool)
                prog.comp_change(number, True, None, immediate=False)
            continue
        if upper.startswith("PLANE"):
            _hh_plane(prog, upper, number, raw)
            continue
        if upper.startswith("CYCL DEF"):
            m = re.match(r"CYCL DEF\s+(\d+)", upper)
            kind = int(m.group(1)) if m else -1
            if kind in HH_REFUSED_CYCLES:
                raise prog.error(f"CYCL DEF {kind} is not modelled by the simulation",
                                 number, raw)
            if kind in HH_DRILL_CYCLES:
                q = {int(k): float(v) for k, v in _Q.findall(upper)}
                cycle = q
            continue
        if upper.startswith("CYCL CALL"):
            _hh_drill(prog, cycle, number, raw)
            continue
        if upper.startswith("TCH PROBE"):
            touch = _hh_touch_probe(prog, touch, upper, number, raw)
            continue
        if upper.startswith("CC"):
            for letter, value in _WORD.findall(upper[2:]):
                if letter in "XYZ":
                    pole["XYZ".index(letter)] = float(value)
            continue
        if upper.startswith("CP "):
            polar = dict(re.findall(rf"\b(IPA|IZ|DR)\s*({_NUMBER}|[+-])", upper))
            if "IPA" not in polar:
                raise prog.error("CP block without IPA", number, raw)
            turn = np.radians(float(polar["IPA"]))
            lin = prog.mach.lin
            end = prog.prog.copy()
            c, s = np.cos(turn), np.sin(turn)
            du, dv = end[lin[0]] - pole[0], end[lin[1]] - pole[1]
            end[lin[0]] = pole[0] + c * du - s * dv
            end[lin[1]] = pole[1] + s * du + c * dv
            end[lin[2]] += float(polar.get("IZ", 0.0))
            prog.blocks += 1
            if abs(turn) >= 2 * np.pi - 1e-9:
                raise prog.error("CP of a full turn or more is not simulated", number, raw)
            for w in arc_words(prog, end, pole.copy(), 2, turn > 0):
                prog.move_program(number, w, FEED)
            continue
        is_arc = upper.startswith("C ")
        if not (upper == "L" or upper.startswith("L ") or is_arc):
            continue
        body = upper[1:]
        rapid = "FMAX" in body
        body = body.replace("FMAX", " ")
        retract = re.search(rf"\bM140\s+MB\s*(MAX|{_NUMBER})", body)
        body = re.sub(rf"\bM140\s+MB\s*(MAX|{_NUMBER})", " ", body)
        machine_coords = bool(re.search(r"\bM9[12]\b", body))
        call = bool(re.search(r"\bM99\b", body))
        direction = re.search(r"\bDR([+-])", body)
        body = re.sub(r"\bDR[+-]", " ", body)
        body = re.sub(r"\bR[0LR]\b", " ", body)
        body = re.sub(r"\bM\d+\b", " ", body)
        if re.search(r"\bI[XYZABC]", body):
            raise prog.error("incremental coordinates are not simulated", number, raw)
        words = _WORD.findall(body)
        axes = _axis_words(prog, words, number, raw)
        if retract is not None:
            prog.blocks += 1
            value = retract.group(1)
            q = prog.mach.retract_along_tool(prog.current_q(), prog.ctl.length,
                                             None if value == "MAX" else float(value))
            prog.move_machine(number, q, RAPID)
        if axes:
            prog.blocks += 1
            kind = RAPID if rapid else FEED
            if machine_coords:
                prog.move_machine(number, _machine_target(prog, axes, False), kind)
            elif is_arc:
                if direction is None:
                    raise prog.error("C block without DR+ / DR-", number, raw)
                end = prog.prog.copy()
                for j, v in axes.items():
                    end[j] = v
                for w in arc_words(prog, end, pole.copy(), 2, direction.group(1) == "+"):
                    prog.move_program(number, w, FEED)
            else:
                end = prog.prog.copy()
                for j, v in axes.items():
                    end[j] = _modulo(end[j], v, "DC") if (shortest and j in wraps) else v
                prog.move_program(number, end, kind)
        if call:
            _hh_drill(prog, cycle, number, raw)


def _hh_touch_probe(prog, touch: dict | None, upper: str, number: int, raw: str
                    ) -> dict | None:
    """Touch probe cycle 4, MEASURING IN 3-D, the only one modelled: 4.0 starts it, 4.1
    names the result parameter, 4.2 gives the probing direction (``IX IY IZ``, the active
    coordinate system), 4.3 the longest path ``DIST``, the feed and the retraction ``MB``.
    At 4.3 the probe moves from where it is along the direction by DIST (PROBE: the
    simulation does not know where it triggers), then back by min(MB, DIST) (CONTROL).
    Returns the cycle's state for the next line."""
    m = re.match(r"TCH PROBE\s+(\d+)\.(\d+)", upper)
    if m is None or m.group(1) != "4":
        raise prog.error("this touch probe cycle is not modelled by the simulation (only"
                         " TCH PROBE 4, MEASURING IN 3-D)", number, raw)
    part = int(m.group(2))
    if part == 0:
        return {}
    if touch is None:
        raise prog.error(f"TCH PROBE 4.{part} without TCH PROBE 4.0", number, raw)
    if part == 2:
        vec = dict(re.findall(rf"\bI([XYZ])\s*({_NUMBER})", upper))
        touch["direction"] = np.array([float(vec.get(c, 0.0)) for c in "XYZ"])
    elif part == 3:
        dist = re.search(rf"\bDIST\s*({_NUMBER})", upper)
        mb = re.search(rf"\bMB\s*({_NUMBER})", upper)
        u = touch.get("direction")
        if dist is None or u is None or not np.linalg.norm(u) > 0:
            raise prog.error("TCH PROBE 4.3 without a direction (4.2) or DIST", number, raw)
        u = u / np.linalg.norm(u)
        path = abs(float(dist.group(1)))
        back = path if mb is None else min(abs(float(mb.group(1))), path)
        lin = prog.mach.lin
        prog.blocks += 1
        end = prog.prog.copy()
        end[lin] = end[lin] + path * u
        prog.move_program(number, end, PROBE)
        ret = end.copy()
        ret[lin] = end[lin] - back * u
        prog.move_program(number, ret, CONTROL)
        return None
    return touch


def _hh_plane(prog, upper: str, number: int, raw: str) -> None:
    """PLANE SPATIAL / VECTOR / RESET with TURN (retract MB, then the rotary turn), MOVE
    (the turn with the tip held) or STAY (the frame only)."""
    retract = None
    m = re.search(rf"\bMB\s*(MAX|{_NUMBER})", upper)
    if m:
        retract = "max" if m.group(1) == "MAX" else float(m.group(1))
    seq = re.search(r"\bSEQ([+-])", upper)
    positive = None if seq is None else seq.group(1) == "+"
    moves = ("TURN" in upper) or ("MOVE" in upper)
    if upper.startswith("PLANE RESET"):
        prog.set_frame(None)
        if moves:
            prog.blocks += 1
            prog.plane_turn(number, retract, positive, tip_fixed="MOVE" in upper, to_zero=True)
        return
    if upper.startswith("PLANE SPATIAL"):
        angles = {k: np.radians(float(v)) for k, v in
                  re.findall(rf"SP([ABC])\s*({_NUMBER})", upper)}
        frame = rotation_spatial(angles.get("A", 0.0), angles.get("B", 0.0), angles.get("C", 0.0))
    elif upper.startswith("PLANE VECTOR"):
        vals = {k: float(v) for k, v in re.findall(rf"\b(B[XYZ]|N[XYZ])\s*({_NUMBER})", upper)}
        frame = frame_from_vectors(np.array([vals.get(f"B{c}", 0.0) for c in "XYZ"]),
                                   np.array([vals.get(f"N{c}", 0.0) for c in "XYZ"]))
    else:
        raise prog.error("this PLANE function is not modelled by the simulation", number, raw)
    prog.set_frame(frame)
    if moves:
        prog.blocks += 1
        prog.plane_turn(number, retract, positive, tip_fixed="MOVE" in upper)
        prog.resync()


def _hh_drill(prog, cycle, number: int, raw: str) -> None:
    """A drilling cycle call at the current X Y: to Q203 + Q200, feed to Q203 + Q201,
    back to Q203 + max(Q200, Q204)."""
    if cycle is None:
        raise prog.error("cycle call without a drilling CYCL DEF", number, raw)
    surface = cycle.get(203, 0.0)
    top = surface + cycle.get(200, 0.0)
    prog.drill(number, top, surface + cycle.get(201, 0.0),
               surface + max(cycle.get(200, 0.0), cycle.get(204, 0.0)))


# --- ISO: Fanuc, LinuxCNC, Sinumerik -----------------------------------------------------

_CYCLE_CALL = re.compile(r"\b(CYCLE8[1-9])\s*\(([^)]*)\)")


def _sinumerik_cycle(args: str, number: int, raw: str, prog) -> dict:
    """CYCLE81..89(RTP, RFP, SDIS, DP, DPR, ...): retract plane, reference plane, safety
    distance, depth (absolute; else RFP - DPR)."""
    vals = [a.strip() for a in args.split(",")]

    def num(i, default=None):
        return float(vals[i]) if i < len(vals) and vals[i] else default

    rtp, rfp, sdis, dp, dpr = num(0), num(1, 0.0), num(2, 0.0), num(3), num(4)
    if rtp is None or (dp is None and dpr is None):
        raise prog.error("drilling cycle without RTP or depth", number, raw)
    return {"top": rfp + sdis, "bottom": dp if dp is not None else rfp - dpr, "retract": rtp}


def read_iso(text: str, prog, setup) -> None:
    name = setup.dialect.name
    sinumerik, fanuc = name == "sinumerik", name == "fanuc"
    tcp_on = {t.split(" H")[0].strip().upper() for t in setup.tcp_on}
    tcp_off = {t.strip().upper() for t in setup.tcp_off}
    ctl = prog.ctl
    mcall = None  # Sinumerik modal cycle
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("%"):
            continue
        if line[0] in "Nn":
            line = _ISO_BLOCK.sub("", line, count=1)
        line = line.upper()
        mods = {}
        if "=" in line:
            mods = {m.group(1): m.group(2) for m in re.finditer(
                r"([A-Z])\s*=\s*(DC|ACP|ACN)\s*\(", line)}
            line = _MODULO.sub(r"\1\2", line)
        probe = False  # a probing block: G31 (Fanuc), MEAS= / MEAW= (Sinumerik)
        if sinumerik:
            line = re.sub(r'MSG\s*\([^)]*\)', " ", line)
            line = re.sub(r'T\s*=\s*"[^"]*"', " T0 ", line)
            line = re.sub(r'"[^"]*"', " ", line)  # string literals (WRITE, ...): no words
            if re.search(r"\bMEA[SW]\s*=\s*\d", line):
                probe = True
                line = re.sub(r"\bMEA[SW]\s*=\s*\d+", " ", line)
        else:
            line = _PAREN.sub(" ", line)
        line = line.split(";", 1)[0].strip()
        if not line or (line[0] == "O" and not fanuc and not sinumerik) or re.fullmatch(
                r"O\d+", line):
            continue
        if line[0] == "O" and re.match(r"O\d+", line):
            continue
        prog.texts[number] = raw.strip()
        if _REFUSED_ISO.search(line):
            raise prog.error("not modelled by the simulation (coordinate shift or rotation)",
                             number, raw)
        head = line.split()[0]
        # --- Sinumerik specials --------------------------------------------------------
        if sinumerik:
            if line.startswith("CYCLE800"):
                _cycle800(prog, line, number, raw)
                continue
            if line.startswith("MCALL"):
                m = _CYCLE_CALL.search(line)
                mcall = _sinumerik_cycle(m.group(2), number, raw, prog) if m else None
                continue
            m = _CYCLE_CALL.search(line)
            if m:  # a single call at the current position
                c = _sinumerik_cycle(m.group(2), number, raw, prog)
                prog.drill(number, c["top"], c["bottom"], c["retract"])
                continue
            if re.search(r"\bTRAORI\b", line):
                prog.set_mode("tcp")
            if re.search(r"\bTRAFOOF\b", line):
                prog.set_mode("joint")
            line = re.sub(r"\b(TRAORI(\(\d*\))?|TRAFOOF)\b", " ", line)
        if line in tcp_off or head in tcp_off:
            prog.set_mode("joint")
        if line in tcp_on or head in tcp_on:
            prog.set_mode("tcp")
        words = _WORD.findall(line)
        gs = [float(v) for k, v in words if k == "G"]
        ms = [float(v) for k, v in words if k == "M"]
        supa = sinumerik and bool(re.search(r"\bSUPA\b", line))
        machine_coords = 53.0 in gs or supa
        home = 28.0 in gs or 30.0 in gs
        axes_raw = [(k, v) for k, v in words if k in prog.mach.letters]
        has_axes = bool(axes_raw)
        for g in gs:
            if g in (0.0, 1.0, 2.0, 3.0):
                ctl.motion = f"G{int(g)}"
                if ctl.cycle is not None and not sinumerik:
                    ctl.cycle = None
            elif g == 90.0:
                ctl.incremental = False
            elif g == 91.0:
                ctl.incremental = True
            elif g in (17.0, 18.0, 19.0):
                ctl.plane = {17.0: 2, 18.0: 1, 19.0: 0}[g]
            elif g == 80.0:
                ctl.cycle = None
            elif g in (38.2, 38.3, 38.4, 38.5) and not fanuc and not sinumerik:
                ctl.motion = "PROBE"  # LinuxCNC: G38.x is a motion mode
            elif g == 31.0 and fanuc:
                probe = True  # the skip function, this block only
            elif g in (73.0, 74.0, 76.0) or 81.0 <= g <= 89.0:
                ctl.cycle = ctl.cycle or {"initial": None}
                ctl.motion = "CYCLE"
            elif g == 98.0:
                ctl.retract_initial = True
            elif g == 99.0:
                ctl.retract_initial = False
        # --- length compensation and TCP ----------------------------------------------
        hword = [int(float(v)) for k, v in words if k == "H"]
        if 43.4 in gs or 43.5 in gs:
            prog.set_mode("tcp")
        if 43.0 in gs or 43.4 in gs or 43.5 in gs:
            # H0 is the zero offset (LinuxCNC, Fanuc); no H: the loaded tool's length
            value = (None if not hword else 0.0 if hword[0] == 0
                     else prog.register(hword[0]))
            prog.comp_change(number, True, value, immediate=fanuc and not has_axes)
        if 49.0 in gs:
            if ctl.mode == "tcp" and (fanuc or "G49" in tcp_off):
                prog.set_mode("joint")
            prog.comp_change(number, False, None, immediate=fanuc and not has_axes)
        if sinumerik:
            for k, v in words:
                if k == "D":
                    prog.comp_change(number, int(float(v)) != 0, None, immediate=False)
        # --- work planes ----------------------------------------------------------------
        if 68.2 in gs:
            from postproc.emit.workplane import rotation_zxz

            vals = dict(words)
            angles = [np.radians(float(vals.get(c, 0.0))) for c in "IJK"]
            origin = np.array([float(vals.get(c, 0.0)) for c in "XYZ"])
            prog.set_frame(rotation_zxz(*angles), origin)
            continue
        if 53.1 in gs:
            if ctl.frame is None:
                raise prog.error("G53.1 without G68.2", number, raw)
            prog.blocks += 1
            prog.plane_turn(number, None, None)
            prog.resync()
            continue
        if 69.0 in gs:
            prog.set_frame(None)
        # --- tool change ----------------------------------------------------------------
        for k, v in words:
            if k == "T":
                ctl.next_tool = int(float(v))
        if 6.0 in ms:
            prog.tool_change(number, ctl.next_tool)
        if not has_axes or 4.0 in gs:  # G4 X1.5 / P / F: a dwell, not a move
            continue
        # --- motion ---------------------------------------------------------------------
        prog.blocks += 1
        axes = _axis_words(prog, axes_raw, number, raw)
        if machine_coords and not home:
            kind = RAPID if (fanuc or ctl.motion == "G0" or supa) else FEED
            prog.move_machine(number, _machine_target(prog, axes, offset=sinumerik), kind)
            continue
        end = prog.prog.copy()
        for j, v in axes.items():
            letter = prog.mach.letters[j]
            if letter in mods:
                end[j] = _modulo(end[j], v, mods[letter])
            else:
                end[j] = end[j] + v if ctl.incremental else v
        if home:  # G28 / G30: through the intermediate point to each axis's home
            prog.move_program(number, end, RAPID)
            target = {j: prog.mach.home[j] for j in axes}
            prog.move_machine(number, _machine_target(prog, target, False), RAPID)
            continue
        if ctl.motion == "CYCLE" and ctl.cycle is not None and not sinumerik:
            _iso_cycle(prog, words, end, number, raw)
            continue
        if ctl.motion in ("G2", "G3"):
            if any(k == "R" for k, _ in words):
                raise prog.error("arcs in radius form (R) are not simulated", number, raw)
            lin = prog.mach.lin
            center = prog.prog[lin].copy()
            for k, v in words:
                if k in "IJK" and k not in prog.mach.letters:
                    center["IJK".index(k)] += float(v)
            for w in arc_words(prog, end, center, ctl.plane, ctl.motion == "G3"):
                prog.move_program(number, w, FEED)
            continue
        kind = PROBE if (probe or ctl.motion == "PROBE") else (
            RAPID if ctl.motion == "G0" else FEED)
        prog.move_program(number, end, kind)
        if mcall is not None:
            prog.drill(number, mcall["top"], mcall["bottom"], mcall["retract"])


def _iso_cycle(prog, words, end, number: int, raw: str) -> None:
    """G73/G74/G76/G81..G89 at a hole: X Y at the current height (first up to R when
    below it), rapid to R, feed to Z, rapid to R (G99) or the initial height (G98)."""
    ctl = prog.ctl
    zi = prog.mach.zi
    vals = dict(words)
    if ctl.incremental:
        raise prog.error("canned cycles under G91 are not simulated", number, raw)
    cyc = ctl.cycle
    if cyc.get("initial") is None:
        cyc["initial"] = float(prog.prog[zi])
    if "R" in vals:
        cyc["r"] = float(vals["R"])
    if "Z" in vals:
        cyc["z"] = float(vals["Z"])
    if "r" not in cyc or "z" not in cyc:
        raise prog.error("canned cycle without R or Z", number, raw)
    here = prog.prog.copy()
    if here[zi] < cyc["r"]:
        here[zi] = cyc["r"]
        prog.move_program(number, here, RAPID)
    pos = end.copy()
    pos[zi] = here[zi]
    prog.move_program(number, pos, RAPID)
    back = max(cyc["initial"], cyc["r"]) if ctl.retract_initial else cyc["r"]
    prog.drill(number, cyc["r"], cyc["z"], back)


def _cycle800(prog, line: str, number: int, raw: str) -> None:
    """CYCLE800(FR, TC, ST, MODE, X0, Y0, Z0, A, B, C, X1, Y1, Z1, DIR, FR_I, ...):
    MODE axis by axis (bits 7-6 = 0, bit pairs 1-0, 3-2, 5-4 = the axes of the three
    rotations, 01 X 10 Y 11 Z, each about the already rotated axes); FR 0 no retract, 1/2
    machine Z up, 4 along the tool to the limit, 5 by FR_I along the tool; DIR 0: the frame
    only, +-1: swivel the rotary axes (the sign chooses the branch of the first)."""
    args = [a.strip() for a in line[line.index("(") + 1: line.rindex(")")].split(",")]

    def num(i, default=0.0):
        return float(args[i]) if i < len(args) and args[i] and not args[i].startswith('"') \
            else default

    mode = int(num(3))
    if mode >> 6:
        raise prog.error("CYCLE800 is simulated only with MODE axis by axis (bits 7-6 = 0)",
                         number, raw)
    from postproc.emit.workplane import rotation_xy

    def basic(axis, angle):
        if axis == 1:
            return rotation_xy(angle, 0.0)
        if axis == 2:
            return rotation_xy(0.0, angle)
        c, s = np.cos(angle), np.sin(angle)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])

    angles = [np.radians(num(7)), np.radians(num(8)), np.radians(num(9))]
    frame = np.eye(3)
    for r in range(3):
        axis = (mode >> (2 * r)) & 3
        if axis:
            frame = frame @ basic(axis, angles[r])
    origin = np.array([num(4), num(5), num(6)]) + frame @ np.array([num(10), num(11), num(12)])
    fr, direction = int(num(0)), int(num(13))
    zero = np.allclose(frame, np.eye(3)) and not origin.any()
    prog.set_frame(None if zero else frame, None if zero else origin)
    if direction == 0:
        return
    retract = {0: None, 1: "z", 2: "z", 4: "max", 5: num(14)}.get(fr)
    if fr not in (0, 1, 2, 4, 5):
        raise prog.error(f"CYCLE800 retract mode {fr} is not simulated", number, raw)
    prog.blocks += 1
    saved = prog.ctl.frame
    prog.ctl.frame = frame  # the swivel aims at the plane's Z (zero angles: vertical)
    prog.plane_turn(number, retract, direction > 0)
    prog.ctl.frame = saved
    prog.resync()


__all__ = ["read_heidenhain", "read_iso", "CONTROL"]
