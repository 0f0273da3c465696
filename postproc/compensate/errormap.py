"""The error map in memory: component tables (interpolation) and constants, by name.

Reading and writing the file format is ``mapfile.py`` (see docs/error-map.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from postproc.compensate.names import ErrorName, machine_error_names
from postproc.diagnostics import Diagnostics, Location

TWO_PI = 2.0 * math.pi


@dataclass(eq=False)
class ComponentTable:
    """One component-error block: errors of axis ``axis`` at measured positions.

    positions: (m,) mm or rad (internal units), strictly increasing
    values:    (m, n) mm (translations) / rad (rotations), columns as ``names``
    periodic:  rotary table wrapped over 360 degrees; otherwise clamped outside
               [positions[0], positions[-1]]
    """

    axis: str
    rotary: bool
    names: tuple[str, ...]
    positions: np.ndarray
    values: np.ndarray
    periodic: bool
    method: str
    line: int = 0
    clamped: int = 0  # evaluations outside the range so far
    last_piece: tuple | None = field(default=None, repr=False)
    _breaks: np.ndarray = field(init=False, repr=False)
    _coeffs: np.ndarray = field(init=False, repr=False)  # (4, pieces, n), highest first
    _flat: np.ndarray = field(init=False, repr=False)  # (pieces, 4 n)
    _flatT: np.ndarray = field(init=False, repr=False)  # (4 n, pieces)

    def __post_init__(self) -> None:
        self._build()

    def _build(self) -> None:
        from scipy.interpolate import PchipInterpolator

        x = np.asarray(self.positions, dtype=float)
        y = np.asarray(self.values, dtype=float)
        n = y.shape[1]
        if x.size == 1:
            self._breaks = np.array([x[0], x[0] + 1.0])
            c = np.zeros((4, 1, n))
            c[3, 0] = y[0]
            self._coeffs = c
            self._flat = np.ascontiguousarray(np.concatenate(list(c), axis=1))
            self._flatT = np.ascontiguousarray(self._flat.T)
            return
        if self.periodic:
            if x[-1] - x[0] >= TWO_PI - 1e-9:  # the table closes the turn: drop the copy
                x, y = x[:-1], y[:-1]
            k = min(3, x.size)
            x = np.concatenate([x[-k:] - TWO_PI, x, x[:k] + TWO_PI])
            y = np.concatenate([y[-k:], y, y[:k]])
        if self.method == "linear" or x.size == 2:
            slope = np.diff(y, axis=0) / np.diff(x)[:, None]
            c = np.zeros((4, x.size - 1, n))
            c[2] = slope
            c[3] = y[:-1]
        else:
            c = PchipInterpolator(x, y, axis=0).c
        self._breaks = x
        self._coeffs = c
        self._flat = np.ascontiguousarray(np.concatenate(list(c), axis=1))
        self._flatT = np.ascontiguousarray(self._flat.T)

    @property
    def lo(self) -> float:
        return float(self.positions[0])

    @property
    def hi(self) -> float:
        return float(self.positions[-1])

    def evaluate(self, x: np.ndarray, derivative: bool = False):
        """Values (N, n) at axis positions ``x`` (N,) mm / rad; with ``derivative`` the
        tuple ``(values, d1, d2, d3)`` of the value and its first three derivatives (per
        mm / rad), which reproduce the cubic piece exactly (a Taylor expansion of degree
        3). Clamped outside the range (derivatives 0 there)."""
        x = np.asarray(x, dtype=float)
        x_in = x
        inside = None
        if self.periodic:
            x = self.positions[0] + np.mod(x - self.positions[0], TWO_PI)
        else:
            lo, hi = self.lo, self.hi
            outside = (x < lo - 1e-12) | (x > hi + 1e-12)
            count = int(np.count_nonzero(outside))
            if count:
                self.clamped += count
                inside = ~outside
                x = np.clip(x, lo, hi)
        b = self._breaks
        idx = np.searchsorted(b, x, side="right") - 1
        np.clip(idx, 0, b.size - 2, out=idx)
        dx = (x - b[idx])[:, None]
        c = self._flat[idx]  # (N, 4n): c0 | c1 | c2 | c3
        n = self.values.shape[1]
        c0, c1, c2, c3 = c[:, :n], c[:, n:2 * n], c[:, 2 * n:3 * n], c[:, 3 * n:]
        val = ((c0 * dx + c1) * dx + c2) * dx + c3
        if not derivative:
            return val
        d1 = (3.0 * c0 * dx + 2.0 * c1) * dx + c2
        d2 = 6.0 * c0 * dx + 2.0 * c1
        d3 = 6.0 * c0
        # how far x may move and stay on this cubic piece
        lo_off = -dx[:, 0]
        hi_off = b[idx + 1] - x
        if self.positions.size == 1:
            lo_off = np.full(x.size, -np.inf)
            hi_off = np.full(x.size, np.inf)
        if inside is not None:
            m = inside[:, None]
            d1, d2, d3 = d1 * m, d2 * m, d3 * m
            below, above = x_in < self.lo, x_in > self.hi
            lo_off = np.where(below, -np.inf, np.where(above, self.hi - x_in, lo_off))
            hi_off = np.where(below, self.lo - x_in, np.where(above, np.inf, hi_off))
        self.last_piece = (lo_off, hi_off)
        return val, d1, d2, d3


    def pieces_T(self, x: np.ndarray):
        """The cubic piece at each x (N,), transposed: ``(c0, c1, c2, c3)`` each (n, N)
        (value = ((c0 u + c1) u + c2) u + c3 at offset u into the piece), the offset u0
        (N,) of x and the piece length h (N,); x may move by dq and stay on the piece
        while 0 <= u0 + dq <= h. Clamped rows get a constant piece of length 0, so any
        move re-evaluates them. Same values as :meth:`evaluate` (Newton's fast path)."""
        x = np.asarray(x, dtype=float)
        outside = None
        if self.periodic:
            x = self.positions[0] + np.mod(x - self.positions[0], TWO_PI)
        else:
            outside = (x < self.lo - 1e-12) | (x > self.hi + 1e-12)
            if np.any(outside):
                self.clamped += int(np.count_nonzero(outside))
                x = np.clip(x, self.lo, self.hi)
            else:
                outside = None
        b = self._breaks
        idx = np.searchsorted(b, x, side="right") - 1
        np.clip(idx, 0, b.size - 2, out=idx)
        u0 = x - b[idx]
        c = np.take(self._flatT, idx, axis=1)  # (4n, N)
        n = self.values.shape[1]
        c0, c1, c2, c3 = c[:n], c[n:2 * n], c[2 * n:3 * n], c[3 * n:]
        h = b[idx + 1] - b[idx]
        if self.positions.size == 1:
            h = np.full(x.size, np.inf)
            u0 = np.zeros(x.size)
        if outside is not None:  # clamped: a constant piece that any move leaves
            value = ((c0 * u0 + c1) * u0 + c2) * u0 + c3
            keep = ~outside
            c0, c1, c2 = c0 * keep, c1 * keep, c2 * keep
            c3 = np.where(keep, c3, value)
            u0 = np.where(keep, u0, 0.0)
            h = np.where(keep, h, 0.0)
        return c0, c1, c2, c3, u0, h


@dataclass(eq=False)
class ErrorMap:
    """A machine's geometric errors: constants and component tables, keyed by name.

    constants: name -> value (mm or rad) for location, squareness, zero-angle and
               spindle errors
    tables:    component-error tables (each name in at most one table)
    names:     every error name of the machine (valid or not given; a missing one is 0)
    """

    machine: str
    source: str
    names: tuple[ErrorName, ...]
    constants: dict[str, float]
    tables: tuple[ComponentTable, ...]
    method: str = "pchip"
    meta: dict[str, str] = field(default_factory=dict)

    def by_name(self) -> dict[str, ErrorName]:
        return {n.name: n for n in self.names}

    def given(self) -> tuple[str, ...]:
        """Names with a value in the file."""
        out = list(self.constants)
        for t in self.tables:
            out.extend(t.names)
        return tuple(out)

    def constant(self, name: str) -> float:
        return float(self.constants.get(name, 0.0))

    def component_twists(self, letter: str, x: np.ndarray, derivative: bool = False):
        """(N, 6) component errors of axis ``letter`` at positions ``x`` (N,), in slot
        order (EX, EY, EZ, EA, EB, EC of that axis); with ``derivative`` the tuple of
        (N, 6) value and first three derivatives and the (N,) offsets (lo, hi) within
        which the expansion is exact. ``None`` when the map gives no component error of
        that axis."""
        tables = [t for t in self.tables if t.axis == letter]
        if not tables:
            return None
        x = np.asarray(x, dtype=float)
        parts = [np.zeros((x.size, 6)) for _ in range(4 if derivative else 1)]
        lo = np.full(x.size, -np.inf)
        hi = np.full(x.size, np.inf)
        by = self.by_name()
        for t in tables:
            slots = [by[n].slot for n in t.names]
            got = t.evaluate(x, derivative=derivative)
            if not derivative:
                got = (got,)
            else:
                lo = np.maximum(lo, t.last_piece[0])
                hi = np.minimum(hi, t.last_piece[1])
            for acc, v in zip(parts, got, strict=True):
                acc[:, slots] += v
        return (*parts, lo, hi) if derivative else parts[0]

    def component_pieces_T(self, letter: str, x: np.ndarray):
        """Per table of axis ``letter``: (slots, pieces_T(x)); ``None`` without one."""
        tables = [t for t in self.tables if t.axis == letter]
        if not tables:
            return None
        by = self.by_name()
        return [([by[n].slot for n in t.names], t.pieces_T(x)) for t in tables]

    def clamped_poses(self, letters: tuple[str, ...], q: np.ndarray) -> np.ndarray:
        """(N, T) bool: pose i puts the axis of table t (``letters`` the columns of the
        joints ``q`` (N, k), mm / rad) outside the table's measured range, where its values
        at the ends are used (periodic tables are never outside)."""
        out = np.zeros((q.shape[0], len(self.tables)), dtype=bool)
        for t, table in enumerate(self.tables):
            if table.periodic or table.axis not in letters:
                continue
            x = q[:, letters.index(table.axis)]
            out[:, t] = (x < table.lo - 1e-12) | (x > table.hi + 1e-12)
        return out

    def warn_clamped(self, diag: Diagnostics | None, counts: np.ndarray) -> None:
        """One warning per table with corrected poses outside its measured range
        (``counts`` (T,): how many, :meth:`clamped_poses` summed)."""
        for table in self.tables:
            table.clamped = 0  # (the solver's count of evaluations, for its tests)
        if diag is None:
            return
        for t, count in zip(self.tables, counts, strict=True):
            if count:
                unit, scale = ("deg", 180.0 / math.pi) if t.rotary else ("mm", 1.0)
                diag.warn_once(
                    f"errormap-clamp:{self.source}:{t.line}",
                    f"{int(count)} corrected pose(s) put the {t.axis} axis outside the "
                    f"measured range [{t.lo * scale:g}, {t.hi * scale:g}] {unit} of its "
                    "table; the values at the ends are used (clamped)",
                    Location(self.source, t.line),
                )

    def is_zero(self) -> bool:
        return not any(self.constants.values()) and all(
            not np.any(t.values) for t in self.tables)


def empty_map(machine, method: str = "pchip") -> ErrorMap:
    """A map with every error zero (the nominal machine)."""
    return ErrorMap(machine.name, "<none>", machine_error_names(machine), {}, (), method)


def _axis_periodic(axis) -> bool:
    if not axis.rotary:
        return False
    if axis.modulo or axis.limits is None:
        return True
    return axis.limits[1] - axis.limits[0] >= 360.0 - 1e-9
