"""Typed statement records from parsed arguments: one builder per modelled major word.

Used by the grammar's transformer (``grammar.py``). A builder gets the statement's line,
major word, the major's column and its arguments (:class:`Arg`), and returns a
:mod:`statements` record or raises :class:`StatementError` at the offending column.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from postproc.parse import statements as st

NUMBER_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")

FEED_UNITS = {"MMPM", "IPM", "MMPR", "IPR"}
UNIT_WORDS = {"MM": "mm", "MILLIMETERS": "mm", "MILLIMETRES": "mm", "METRIC": "mm",
              "INCHES": "inch", "INCH": "inch", "IN": "inch"}
#: cycle minor words that never take a value (others take the number that follows them)
CYCLE_FLAGS = {"G98", "G99", "ON", "OFF", "INIT", "NODRAG", "DRAG", "CLW", "CCLW"}


class StatementError(Exception):
    """A statement that the grammar or its transformer rejects, at logical column ``col``."""

    def __init__(self, message: str, col: int = 0):
        super().__init__(message)
        self.message = message
        self.col = col


@dataclass(frozen=True)
class Arg:
    """One argument: kind is "num", "word", "str", "empty" or "group"."""

    kind: str
    value: object
    col: int
    raw: str = ""


def new_arg(kind: str, value: object, col: int, raw: str) -> Arg:
    """``Arg(kind, value, col, raw)`` without the frozen dataclass's ``__init__`` (the
    same fields; a third of the time, for the reader's plain statements)."""
    arg = object.__new__(Arg)
    object.__setattr__(arg, "__dict__", {"kind": kind, "value": value, "col": col, "raw": raw})
    return arg



MAX_CIRCLE_TURNS = 1000  # CIRCLE ... TIMES,n: n above this is refused at its column

def _plain(args: list[Arg]) -> list:
    return [a.value if a.kind in ("num", "word", "str") else None for a in args]


# --- builders: one per modelled major word -------------------------------------------

def _numbers(major: str, args: list[Arg]) -> list[float]:
    out = []
    prev = None
    for a in args:
        if a.kind != "num":
            if a.kind == "empty":
                where = "after ','" if prev is not None else "after '/'"
                raise StatementError(f"expected a number {where} in {major}", a.col)
            raise StatementError(f"expected a number, found {a.raw or a.value!r} in {major}", a.col)
        out.append(a.value)
        prev = a
    return out


def _goto(line, major, col, args):
    if not args:
        raise StatementError(f"{major} needs x,y,z", col)
    vals = _numbers(major, args)
    if len(vals) % 3:
        raise StatementError(
            f"{major} needs 3 or 6 numbers (x,y,z[,i,j,k]), found {len(vals)}", col)
    return st.Goto(line, tuple(vals), tuple(a.col for a in args))


def _from(line, major, col, args):
    vals = _numbers(major, args)
    if len(vals) not in (3, 6):
        raise StatementError(f"{major} needs 3 or 6 numbers, found {len(vals)}", col)
    return st.From(line, tuple(vals))


def _gohome(line, major, col, args):
    vals = _numbers(major, args)
    if len(vals) not in (0, 3, 6):
        raise StatementError(f"GOHOME needs 0, 3 or 6 numbers, found {len(vals)}", col)
    return st.GoHome(line, tuple(vals))


def _rapid(line, major, col, args):
    if args:
        raise StatementError("RAPID takes no arguments", args[0].col)
    return st.Rapid(line)


def _fedrat(line, major, col, args):
    value = None
    unit = None
    for a in args:
        if a.kind == "num" and value is None:
            value = a.value
        elif a.kind == "word" and a.value in FEED_UNITS and unit is None:
            unit = a.value
        elif a.kind == "empty":
            continue
        else:
            raise StatementError(
                f"unexpected {a.raw or a.value!r} in FEDRAT (expected a feed and "
                "MMPM/IPM/MMPR/IPR)", a.col)
    if value is None:
        raise StatementError("FEDRAT needs a feed value", col)
    return st.Fedrat(line, value, unit)


def _spindl(line, major, col, args):
    speed = None
    mode = "RPM"
    direction = None
    words = []
    skip_next_number = False
    for a in args:
        if a.kind == "num":
            if skip_next_number:
                words.append(a.raw)
                skip_next_number = False
            elif speed is None:
                speed = a.value
            else:
                words.append(a.raw)
        elif a.kind == "word":
            w = a.value
            if w in ("RPM", "SFM", "SMM"):
                mode = w
            elif w in ("CLW", "CW"):
                direction = "CW"
            elif w in ("CCLW", "CCW"):
                direction = "CCW"
            elif w in ("OFF", "ON"):
                direction = w
            elif w in ("MAXRPM", "RANGE"):
                words.append(w)
                skip_next_number = True
            else:
                words.append(w)
        elif a.kind != "empty":
            raise StatementError("unexpected argument in SPINDL", a.col)
    if speed is None and direction is None:
        raise StatementError("SPINDL needs a speed or ON/OFF/CLW/CCLW", col)
    return st.Spindl(line, speed, mode, direction, tuple(words))


def _tool_number(a: Arg, major: str) -> int:
    if a.kind != "num" or a.value != int(a.value) or a.value < 0:
        raise StatementError(f"expected a tool number in {major}", a.col)
    return int(a.value)


def _loadtl(line, major, col, args):
    if not args:
        raise StatementError("LOADTL needs a tool number", col)
    tool = _tool_number(args[0], major)
    extra = tuple(a.value for a in args[1:] if a.kind == "num")
    return st.LoadTool(line, tool, "LOADTL", extra)


def _load(line, major, col, args):
    if not args or args[0].kind != "word" or args[0].value != "TOOL":
        return st.Generic(line, major, "", tuple(_plain(args)))
    if len(args) < 2:
        raise StatementError("LOAD/TOOL needs a tool number", col)
    tool = _tool_number(args[1], "LOAD/TOOL")
    adjust = None
    for k, a in enumerate(args[2:], start=2):
        if a.kind == "word" and a.value == "ADJUST" and k + 1 < len(args):
            adjust = _tool_number(args[k + 1], "LOAD/TOOL ADJUST")
    return st.LoadTool(line, tool, "LOAD", (), adjust)


def _select(line, major, col, args):
    if not args or args[0].kind != "word" or args[0].value != "TOOL":
        return st.Generic(line, major, "", tuple(_plain(args)))
    if len(args) < 2:
        raise StatementError("SELECT/TOOL needs a tool number", col)
    return st.SelectTool(line, _tool_number(args[1], "SELECT/TOOL"))


def _geometry(line, major, col, args):
    while args and args[-1].kind == "empty":
        args = args[:-1]
    vals = []
    words = []
    for a in args:
        if a.kind == "num":
            vals.append(a.value)
        elif a.kind == "empty":
            vals.append(math.nan)
        elif a.kind == "word":
            words.append(a.value)
    return st.ToolGeometry(line, major, tuple(vals), tuple(words))


def _tlaxis(line, major, col, args):
    if len(args) == 3 and all(a.kind == "num" for a in args):
        return st.Tlaxis(line, (args[0].value, args[1].value, args[2].value))
    return st.Generic(line, major, "", tuple(_plain(args)))


def _multax(line, major, col, args):
    if not args:
        return st.Multax(line, True)
    if len(args) == 1 and args[0].kind == "word" and args[0].value in ("ON", "OFF"):
        return st.Multax(line, args[0].value == "ON")
    raise StatementError("expected ON or OFF in MULTAX", args[0].col)


def _coolnt(line, major, col, args):
    words = [a.value for a in args if a.kind == "word"]
    if not words:
        raise StatementError("COOLNT needs ON, OFF, FLOOD, MIST or THRU", col)
    return st.Coolnt(line, words[0])


def _circle(line, major, col, args):
    vals = []
    words = []
    times = None
    k = 0
    while k < len(args):
        a = args[k]
        if a.kind == "num":
            if words:
                bad = next(w for w in args[:k] if w.kind == "word" and w.value == words[-1])
                raise StatementError(f"expected a number, found {bad.raw!r} in CIRCLE", bad.col)
            vals.append(a.value)
        elif a.kind == "word" and a.value == "TIMES":
            if k + 1 >= len(args) or args[k + 1].kind != "num":
                raise StatementError("expected a number after TIMES in CIRCLE", a.col)
            t = args[k + 1].value
            if t != int(t) or t < 0:
                raise StatementError("TIMES needs a whole number of turns", args[k + 1].col)
            if t > MAX_CIRCLE_TURNS:  # a thread or a helix has tens of turns, not thousands
                raise StatementError(f"TIMES {t:g}: more than {MAX_CIRCLE_TURNS} full turns "
                                     "in one CIRCLE is surely a mistake", args[k + 1].col)
            times = int(t)
            k += 1
        elif a.kind == "word":
            words.append(a.value)
        else:
            _numbers(major, [a])
        k += 1
    return st.Circle(line, tuple(vals), tuple(words), times)


def _movarc(line, major, col, args):
    vals = []
    angle = None
    k = 0
    while k < len(args):
        a = args[k]
        if a.kind == "word" and a.value == "ANGLE":
            if k + 1 >= len(args) or args[k + 1].kind != "num":
                raise StatementError("expected a number after ANGLE in MOVARC", a.col)
            angle = args[k + 1].value
            k += 2
            continue
        vals.extend(_numbers(major, [a]))
        k += 1
    if len(vals) != 7 or angle is None:
        raise StatementError("MOVARC needs cx,cy,cz,nx,ny,nz,r,ANGLE,degrees", col)
    return st.Movarc(line, tuple(vals), angle)


def _cycle(line, major, col, args):
    if not args or args[0].kind != "word":
        raise StatementError("expected a cycle kind (DRILL, DEEP, TAP, ..., OFF) in CYCLE",
                             args[0].col if args else col)
    kind = args[0].value
    params: list[tuple[str, float]] = []
    positional: list[float] = []
    words: list[str] = []
    k = 1
    while k < len(args):
        a = args[k]
        if a.kind == "word":
            nxt = args[k + 1] if k + 1 < len(args) else None
            if a.value not in CYCLE_FLAGS and nxt is not None and nxt.kind == "num":
                params.append((a.value, nxt.value))
                k += 2
                continue
            words.append(a.value)
        elif a.kind == "num":
            positional.append(a.value)
        elif a.kind != "empty":
            raise StatementError("unexpected argument in CYCLE", a.col)
        k += 1
    return st.Cycle(line, kind, tuple(params), tuple(positional), tuple(words))


def _units(line, major, col, args):
    if len(args) != 1 or args[0].kind != "word" or args[0].value not in UNIT_WORDS:
        raise StatementError(f"expected MM or INCHES in {major}", args[0].col if args else col)
    return st.Units(line, UNIT_WORDS[args[0].value])


def _fixed_numbers(count: int, record):
    def build(line, major, col, args):
        vals = _numbers(major, args)
        if len(vals) != count:
            raise StatementError(f"{major} needs {count} numbers, found {len(vals)}", col)
        return record(line, tuple(vals))
    return build


def _rotabl(line, major, col, args):
    nums = [a.value for a in args if a.kind == "num"]
    words = tuple(a.value for a in args if a.kind == "word")
    if len(nums) != 1:
        raise StatementError("ROTABL needs one angle", col)
    return st.Rotabl(line, nums[0], words)


def _delay(line, major, col, args):
    nums = [a.value for a in args if a.kind == "num"]
    words = [a.value for a in args if a.kind == "word"]
    if len(nums) != 1 or words:
        return st.Generic(line, major, "", tuple(_plain(args)))
    return st.Delay(line, nums[0])


def _bare(line, major, col, args):
    if args:
        return st.Generic(line, major, "", tuple(_plain(args)))
    return st.Bare(line, major)


_BUILDERS = {
    "GOTO": _goto,
    "FROM": _from,
    "GOHOME": _gohome,
    "RAPID": _rapid,
    "FEDRAT": _fedrat,
    "SPINDL": _spindl,
    "LOADTL": _loadtl,
    "LOAD": _load,
    "SELECT": _select,
    "CUTTER": _geometry,
    "TLDATA": _geometry,
    "TLAXIS": _tlaxis,
    "MULTAX": _multax,
    "COOLNT": _coolnt,
    "CIRCLE": _circle,
    "MOVARC": _movarc,
    "CYCLE": _cycle,
    "UNITS": _units,
    "UNIT": _units,
    "MSYS": _fixed_numbers(9, st.Msys),
    "CSYS": _fixed_numbers(12, st.Csys),
    "ROTABL": _rotabl,
    "DELAY": _delay,
    "DWELL": _delay,
    "END": _bare,
    "FINI": _bare,
    "END-OF-PATH": _bare,
}
