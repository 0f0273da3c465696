"""The machine profile as pydantic models (strict, frozen, unknown fields forbidden).

Profiles are TOML files (``machines/*.toml``); see ``docs/machines.md`` for the schema and
``docs/conventions.md`` for what directions, points and joint values mean.

Units in the profile: mm, mm/min, degrees, deg/min. The models keep those units as
written; the ``*_rad`` helpers give radians for the kinematics.
"""

from __future__ import annotations

import functools
import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from postproc.machine.controller import ControllerProfile

# Largest magnitude of a length (mm) or angle (degrees) in a profile: 100 m. Anything
# beyond is a typo, and values like 1e300 overflow the formatter downstream.
MAX_COORDINATE = 1e5


def _no_text(value: object) -> object:
    """Numbers must be TOML numbers, not strings or booleans, finite and within
    +-MAX_COORDINATE (nan, inf and 1e300 are typos that crash later stages)."""
    if isinstance(value, bool) or isinstance(value, str):
        raise ValueError(f"expected a number, got {value!r}")
    if isinstance(value, int | float) and not (
        math.isfinite(value) and abs(value) <= MAX_COORDINATE
    ):
        raise ValueError(f"{value!r} is not a finite number within +-{MAX_COORDINATE:g}")
    return value


def _no_text_vector(value: object) -> object:
    if isinstance(value, str) or not hasattr(value, "__len__"):
        raise ValueError(f"expected an array of 3 numbers, got {value!r}")
    for item in value:  # type: ignore[union-attr]
        _no_text(item)
    return value


Num = Annotated[float, BeforeValidator(_no_text)]
Vec3 = Annotated[tuple[float, float, float], BeforeValidator(_no_text_vector)]

UNIT_TOLERANCE = 1e-6  # |norm - 1| allowed for a direction before it is an error


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _unit(vector: tuple[float, float, float], what: str) -> tuple[float, float, float]:
    norm = math.sqrt(sum(c * c for c in vector))
    if norm < 1e-12:
        raise ValueError(f"{what}: the zero vector; give a unit vector such as [0, 0, 1]")
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise ValueError(
            f"{what}: {list(vector)} is not a unit vector (length {norm:.9g}); give it to at"
            " least 7 significant digits, e.g. [0, 0.70710678, 0.70710678]"
        )
    return tuple(c / norm for c in vector)  # type: ignore[return-value]


class Axis(_Strict):
    """One machine axis (joint).

    ``direction`` is the axis direction in the base frame with all joints at zero, signed
    so that a positive value moves the *tool relative to the workpiece* in the positive
    sense (ISO 841); for a workpiece-side axis the table therefore moves the other way
    (the paper's eqn 1, ``exp(xi * -theta)``). ``point`` is any point on a rotary axis
    (base frame, mm). ``limits`` in mm (linear) or degrees (rotary); None = unlimited.
    """

    letter: str = Field(pattern=r"^[XYZABCUVW]$",
                        description="G-code address letter: X Y Z A B C U V W (ISO 6983)")
    kind: Literal["linear", "rotary"]
    chain: Literal["tool", "workpiece"]
    direction: Vec3
    point: Vec3 | None = None
    limits: tuple[Num, Num] | None = None
    home: Num = 0.0
    modulo: bool = False
    max_speed: Num | None = Field(default=None, gt=0, le=1e6)
    decimals: int | None = Field(default=None, ge=0, le=9)
    prefer: Literal["positive", "negative"] | None = None

    @model_validator(mode="after")
    def _check(self) -> Axis:
        object.__setattr__(self, "direction", _unit(self.direction, "direction"))
        if self.kind == "rotary" and self.point is None:
            object.__setattr__(self, "point", (0.0, 0.0, 0.0))
        if self.kind == "linear":
            if self.point is not None:
                raise ValueError("point: only a rotary axis has a point (its axis line)")
            if self.modulo:
                raise ValueError("modulo: only a rotary axis can be modulo")
        if self.limits is not None:
            low, high = self.limits
            if not (math.isfinite(low) and math.isfinite(high)):
                raise ValueError("limits: must be finite numbers (omit limits for unlimited)")
            if low >= high:
                raise ValueError(f"limits: reversed or empty range [{low}, {high}] (min >= max)")
            if not low <= self.home <= high:
                raise ValueError(f"home: {self.home} lies outside limits [{low}, {high}]")
            if self.modulo and high - low > 360.0 + 1e-9:
                raise ValueError("limits: a modulo axis range spans at most 360 degrees")
        return self

    @property
    def rotary(self) -> bool:
        return self.kind == "rotary"

    @property
    def scale(self) -> float:
        """Factor from profile units (mm or degrees) to internal units (mm or rad)."""
        return math.pi / 180.0 if self.rotary else 1.0

    @property
    def limits_internal(self) -> tuple[float, float]:
        """(min, max) in mm or rad; (-inf, inf) when unlimited."""
        if self.limits is None:
            return (-math.inf, math.inf)
        return (self.limits[0] * self.scale, self.limits[1] * self.scale)

    @property
    def home_internal(self) -> float:
        return self.home * self.scale

    @property
    def twist(self) -> np.ndarray:
        """(6,) twist ``(v, w)``: ``(q x w, w)`` rotary, ``(w, 0)`` linear."""
        w = np.array(self.direction, dtype=float)
        if self.rotary:
            q = np.array(self.point, dtype=float)
            return np.concatenate([np.cross(q, w), w])
        return np.concatenate([w, np.zeros(3)])


class Motion(_Strict):
    """Motion settings the emitter and linearisation use."""

    # floors: finer tolerances would need billions of inserted poses (memory, hours)
    linearize_tol_mm: Num = Field(default=0.005, ge=1e-4, le=10)
    linearize_tol_deg: Num = Field(default=0.01, ge=1e-4, le=10)
    axis_tol_deg: Num = Field(
        default=0.001, gt=0, le=10,
        description="largest tool-axis mismatch accepted for a pose the machine cannot"
        " orient exactly (3- and 4-axis machines)",
    )
    retract_distance: Num = Field(default=50.0, ge=0, le=10000)
    safe_z: Num | None = None
    safe_plane: tuple[Num, Num, Num, Num] | None = None  # (a, b, c, d): a x + b y + c z = d
    # --- transitions (postproc/emit/transitions.py, docs/machines.md) ---------------
    machine_retract: Literal["auto", "g53", "g28", "supa", "m91", "m140"] = Field(
        default="auto", description="retract to the machine-coordinate safe position:"
        " auto = Heidenhain m140, Sinumerik supa, Fanuc g53, LinuxCNC g53")
    home_z: Num | None = Field(default=None, description="machine-coordinate Z of the safe"
                               " position (G53 / SUPA / M91 Z word); default: the end of"
                               " the Z travel away from the work")
    home_rotaries: bool = Field(default=True, description="rotary axes back to 0 at the end")
    path_tolerance: Num | None = Field(default=None, gt=0, description="LinuxCNC G64 P"
                                       " (mm); default linearize_tol_mm")


class ToolMount(_Strict):
    """Where the tool sits with all joints at zero (base frame).

    ``gauge_point``: spindle gauge point (mm); ``axis``: tool axis, tip -> holder.
    With a tool-side rotary axis the tip is ``gauge_point - tool_length * axis``; without
    one, the tip is the gauge point (the controller's length offset makes it so).
    ``x_axis``: optional tool-frame x direction (default: a fixed perpendicular).
    """

    gauge_point: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    x_axis: Vec3 | None = None

    @model_validator(mode="after")
    def _check(self) -> ToolMount:
        object.__setattr__(self, "axis", _unit(self.axis, "axis"))
        if self.x_axis is not None:
            x = _unit(self.x_axis, "x_axis")
            if abs(float(np.dot(x, self.axis))) > 1e-9:
                raise ValueError("x_axis: must be perpendicular to axis")
            object.__setattr__(self, "x_axis", x)
        return self


class WorkpieceMount(_Strict):
    """The workpiece (CL) frame with all joints at zero: its origin in the base frame (mm)
    and optional x/z directions (default: aligned with the base frame)."""

    origin: Vec3 = (0.0, 0.0, 0.0)
    x_axis: Vec3 = (1.0, 0.0, 0.0)
    z_axis: Vec3 = (0.0, 0.0, 1.0)

    @model_validator(mode="after")
    def _check(self) -> WorkpieceMount:
        x = _unit(self.x_axis, "x_axis")
        z = _unit(self.z_axis, "z_axis")
        if abs(float(np.dot(x, z))) > 1e-9:
            raise ValueError("x_axis: must be perpendicular to z_axis")
        object.__setattr__(self, "x_axis", x)
        object.__setattr__(self, "z_axis", z)
        return self


class Chains(_Strict):
    """Chain order, base outward (eqns 1 and 2): ``workpiece`` base -> workpiece,
    ``tool`` base -> tool. Optional; default: the order of ``axes`` within each chain."""

    workpiece: tuple[str, ...] = ()
    tool: tuple[str, ...] = ()


def _frame(z: np.ndarray, x: np.ndarray | None) -> np.ndarray:
    """(3,3) rotation whose third column is ``z`` (and first ``x`` when given)."""
    # keyed on the bits (a -0.0 and a 0.0 component give differently signed zeros)
    return _frame_of(np.asarray(z, dtype=float).tobytes(),
                     None if x is None else np.asarray(x, dtype=float).tobytes()).copy()


@functools.lru_cache(maxsize=1024)
def _frame_of(z_bits: bytes, x_bits: bytes | None) -> np.ndarray:
    """``_frame`` of the float64 bytes of ``z`` and ``x``, computed once per distinct
    mount (profiles are frozen; the transition planner and the emitter's per-move FK ask
    for the same frames)."""
    z = np.frombuffer(z_bits, dtype=float).copy()
    x = None if x_bits is None else np.frombuffer(x_bits, dtype=float).copy()
    z = z / np.linalg.norm(z)
    if x is None:
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = helper - z * float(helper @ z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


class Machine(_Strict):
    """A machine profile. ``axes`` are in G-code output order."""

    name: str = Field(min_length=1)
    description: str = ""
    dof: Literal[3, 4, 5] | None = Field(
        default=None, description="claimed degrees of freedom; checked against the chains"
    )
    axes: tuple[Axis, ...] = Field(min_length=1)
    chains: Chains | None = None
    controller: ControllerProfile
    tool_length: Num = Field(default=0.0, ge=0, le=2000, description="mm, default tool length")
    # 5e-6 deg = 87 nrad: holding the first rotary axis inside it moves the tool axis by
    # less than verify's 100 nrad floating-point slack (docs/linearisation.md)
    singular_cone_deg: Num = Field(default=5e-6, ge=0, lt=90)
    motion: Motion = Motion()
    tool: ToolMount = ToolMount()
    workpiece: WorkpieceMount = WorkpieceMount()

    @model_validator(mode="after")
    def _check(self) -> Machine:
        from postproc.machine.validate import check_machine

        check_machine(self)
        return self

    # --- helpers -------------------------------------------------------------------

    @property
    def letters(self) -> tuple[str, ...]:
        return tuple(a.letter for a in self.axes)

    @property
    def rotary_mask(self) -> np.ndarray:
        """(k,) bool, True for rotary axes."""
        return np.array([a.rotary for a in self.axes], dtype=bool)

    @property
    def k(self) -> int:
        return len(self.axes)

    def axis(self, letter: str) -> Axis:
        for a in self.axes:
            if a.letter == letter:
                return a
        raise KeyError(f"machine {self.name!r} has no axis {letter!r}")

    def index(self, letter: str) -> int:
        return self.letters.index(letter)

    def chain(self, which: Literal["tool", "workpiece"]) -> tuple[str, ...]:
        """Letters of one chain, base outward."""
        given = getattr(self.chains, which) if self.chains is not None else ()
        if given:
            return tuple(given)
        return tuple(a.letter for a in self.axes if a.chain == which)

    @property
    def product_order(self) -> tuple[int, ...]:
        """Axis indices in the order of the product of eqn (4):
        the workpiece chain reversed (nearest the workpiece first), then the tool chain."""
        return tuple(self.index(c) for c in reversed(self.chain("workpiece"))) + tuple(
            self.index(c) for c in self.chain("tool")
        )

    @property
    def has_tool_rotary(self) -> bool:
        return any(a.rotary and a.chain == "tool" for a in self.axes)

    def tool_home(self, tool_length: float | None = None) -> np.ndarray:
        """g_bt(0): (4,4) tool-tip frame in the base frame, joints at zero (mm)."""
        length = self.tool_length if tool_length is None else float(tool_length)
        axis = np.array(self.tool.axis)
        x = None if self.tool.x_axis is None else np.array(self.tool.x_axis)
        g = np.eye(4)
        g[:3, :3] = _frame(axis, x)
        tip = np.array(self.tool.gauge_point, dtype=float)
        if self.has_tool_rotary:
            tip = tip - length * axis
        g[:3, 3] = tip
        return g

    def workpiece_home(self) -> np.ndarray:
        """g_bw(0): (4,4) workpiece (CL) frame in the base frame, joints at zero (mm)."""
        g = np.eye(4)
        g[:3, :3] = _frame(np.array(self.workpiece.z_axis), np.array(self.workpiece.x_axis))
        g[:3, 3] = self.workpiece.origin
        return g

    @property
    def limits_internal(self) -> np.ndarray:
        """(k, 2) axis limits in mm / rad; +-inf where unlimited."""
        return np.array([a.limits_internal for a in self.axes], dtype=float)

    @property
    def twists(self) -> np.ndarray:
        """(k, 6) twists ``(v, w)`` in output order (base frame, joints at zero)."""
        key = tuple((a.kind, np.asarray(a.direction, dtype=float).tobytes(),
                     None if a.point is None else np.asarray(a.point, dtype=float).tobytes())
                    for a in self.axes)  # the bits: -0.0 and 0.0 stay apart
        return _twists_of(key, self.axes).copy()


_TWISTS: dict = {}


def _twists_of(key: tuple, axes: tuple[Axis, ...]) -> np.ndarray:
    """``Machine.twists`` of ``axes``, computed once per ``key`` (their kinds, directions
    and points as float64 bytes)."""
    found = _TWISTS.get(key)
    if found is None:
        if len(_TWISTS) > 256:
            _TWISTS.clear()
        found = _TWISTS[key] = np.array([a.twist for a in axes])
    return found
