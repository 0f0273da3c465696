"""Typed records of a parsed CL file: the contract between the parse stage and the rest.

Units inside: millimetres, mm/min, seconds, radians. Every record carries ``line``, the
1-based physical line where its statement starts in the source file.

A parsed file becomes one :class:`Toolpath`: the motion as numpy arrays, and the
non-motion statements as :class:`Event` records keyed by ``index``, the index of the
move they precede (``index == N`` for events after the last move).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from itertools import chain
from operator import attrgetter

import numpy as np


class MoveKind(IntEnum):
    """What a point of the toolpath is. Stored as ``uint8`` in ``Toolpath.kinds``."""

    RAPID = 0  # positioning move (RAPID before a GOTO, GOHOME)
    FEED = 1  # linear move at the modal feed
    ARC = 2  # point of an arc expanded within the chord tolerance (feed move)
    CYCLE = 3  # hole position while a CYCLE is active (the cycle does the Z moves)


# --- events: non-motion statements, in file order -----------------------------------


@dataclass(frozen=True)
class Event:
    index: int  # index of the move this event precedes
    line: int  # source line (1-based)


@dataclass(frozen=True)
class ToolChange(Event):
    tool: int
    name: str | None = None
    diameter: float | None = None  # mm
    corner_radius: float | None = None  # mm
    length: float | None = None  # mm (gauge length, when the CL file states it)


@dataclass(frozen=True)
class ToolPreselect(Event):
    tool: int


@dataclass(frozen=True)
class Spindle(Event):
    rpm: float | None  # None: keep the last speed
    direction: str  # "CW", "CCW" or "OFF"


@dataclass(frozen=True)
class Coolant(Event):
    mode: str  # "FLOOD", "MIST", "THRU", "ON" (= flood) or "OFF"


@dataclass(frozen=True)
class CycleStart(Event):
    """A drilling cycle; every CYCLE move up to the next CycleEnd is a hole position.

    ``kind``: DRILL, DEEP, BRKCHP, TAP, BORE, REAM, ... ``params``: minor word -> value in
    mm, mm/min or s (DEPTH/FEDTO, RAPTO, RTRCTO, STEP/1STPECK, SUBPECK, DWELL, MMPM ...).
    ``positional``: numbers that did not follow a minor word, in order.
    """

    kind: str
    params: dict[str, float] = field(default_factory=dict)
    positional: tuple[float, ...] = ()
    words: tuple[str, ...] = ()  # minor words without a value (e.g. G98, INCR)


@dataclass(frozen=True)
class CycleEnd(Event):
    pass


@dataclass(frozen=True)
class Comment(Event):
    """Text for the program: PARTNO, PPRINT, TPRINT, TOOL PATH names, INSERT, ``$$``."""

    text: str
    source: str = "PPRINT"  # the major word it came from, or "$$"


@dataclass(frozen=True)
class Passthrough(Event):
    """An unknown non-motion statement, kept raw; emitters write it as a comment."""

    major: str
    raw: str


@dataclass(frozen=True)
class Frame(Event):
    """A coordinate-frame record (MSYS, CSYS, TLAXIS/ROTABL set-up) as a 4x4 transform
    ``matrix`` (from the frame to the CL file's world), and whether the reader applied
    it to the positions that follow (``applied``)."""

    kind: str
    matrix: tuple[tuple[float, ...], ...]
    applied: bool = False

    def as_array(self) -> np.ndarray:
        return np.array(self.matrix, dtype=float)


@dataclass(frozen=True)
class Dwell(Event):
    seconds: float


@dataclass(frozen=True)
class Stop(Event):
    optional: bool = False  # OPSTOP
    message: str | None = None  # the operator's instruction (CATIA STOP/(text))


# --- arcs ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Arc:
    """A circular (possibly helical) move as the CL file gave it, already normalised to the
    right-hand rule about ``axis`` (an NX clockwise arc has its axis negated here).

    The arc runs from the point at ``start_index - 1`` to the point at ``end_index``;
    the points in between (``start_index .. end_index - 1``) are its chord-tolerance
    expansion, of kind ARC.
    """

    line: int
    center: tuple[float, float, float]  # mm
    axis: tuple[float, float, float]  # unit, right-hand rule
    radius: float  # mm
    sweep: float  # rad, > 0 (full turns included)
    start_index: int
    end_index: int


# --- the whole file -------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Toolpath:
    """A CL file as arrays. N moves (points the tool goes to, in order).

    positions: (N, 3) float64, mm, tool tip in the CL (workpiece) frame
    axes:      (N, 3) float64, unit tool axis (tip -> holder)
    feeds:     (N,)   float64, mm/min tool-tip feed; NaN for rapids
    kinds:     (N,)   uint8, MoveKind
    lines:     (N,)   int32, source line of the statement that made each point
    """

    source: str
    positions: np.ndarray
    axes: np.ndarray
    feeds: np.ndarray
    kinds: np.ndarray
    lines: np.ndarray
    events: tuple[Event, ...] = ()
    arcs: tuple[Arc, ...] = ()
    start: tuple[float, ...] | None = None  # FROM point (x, y, z, i, j, k), if any
    part_name: str | None = None
    units: str = "mm"  # the file's own units ("mm" or "inch"); arrays are always mm
    cam_system: str | None = None  # "nx", "creo", "solidworks", "camworks", "autodesk", ...

    def __len__(self) -> int:
        return int(self.positions.shape[0])


# --- the arcs as arrays -------------------------------------------------------------


@dataclass(frozen=True)
class ArcTable:
    """The fields of a tuple of :class:`Arc` records as arrays, one row per arc (m,):
    ``line``, ``start_index`` and ``end_index`` int64, ``center`` and ``axis`` (m, 3)
    and ``radius``, ``sweep`` float64; the same values as the records'."""

    line: np.ndarray
    center: np.ndarray
    axis: np.ndarray
    radius: np.ndarray
    sweep: np.ndarray
    start_index: np.ndarray
    end_index: np.ndarray


_ARC_TABLE: list = []  # [(arcs, table)]: the table of the last tuple asked for


def arc_table(arcs: tuple[Arc, ...]) -> ArcTable:
    """:class:`ArcTable` of ``arcs``, built once per tuple (the checks, the envelope and
    the circular blocks of one run each ask for the same ``Toolpath.arcs``)."""
    if _ARC_TABLE and _ARC_TABLE[0][0] is arcs:
        return _ARC_TABLE[0][1]
    n = len(arcs)

    def column(name: str, dtype) -> np.ndarray:
        return np.fromiter(map(attrgetter(name), arcs), dtype, n)

    def vectors(name: str) -> np.ndarray:
        flat = chain.from_iterable(map(attrgetter(name), arcs))
        return np.fromiter(flat, float, 3 * n).reshape(n, 3)

    table = ArcTable(column("line", np.int64), vectors("center"), vectors("axis"),
                     column("radius", float), column("sweep", float),
                     column("start_index", np.int64), column("end_index", np.int64))
    _ARC_TABLE[:] = [(arcs, table)]
    return table
