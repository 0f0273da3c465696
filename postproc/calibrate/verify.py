"""``postproc calibrate verify``: a probing program judged block by block against its sphere.

``postproc verify`` judges a part program against the CL file it came from: every move
the control makes (``postproc.emit.simulate``, one control model per dialect) is sampled
and may go below the CL's safe envelope only on the CL's own moves. A probing program has
no CL file; its reference is the sphere it measures. The same simulation runs the
program (the probing moves are ``simulate.PROBE`` moves: LinuxCNC ``G38.2``..``G38.5``,
Fanuc ``G31``, Sinumerik ``MEAS=`` / ``MEAW=``, Heidenhain ``TCH PROBE 4``), each probing
move stops where the nominal stylus ball touches the nominal sphere (the trigger; what
follows starts there), and every move is sampled (``simulate.sample_moves``, <= 0.5 mm
apart) and judged against the obstacle the sphere stands for:

- **the contact zone**: the ball of radius rho = (sphere + stylus diameter) / 2 around
  the sphere centre, where the stylus ball touches the sphere. A probing move may enter
  it only along its touch direction: it starts outside, moves straight (rotary axes
  held), its direction is within ``ANGLE_TOL`` of the sphere normal where it touches, and
  its programmed end lies at most ``max_overtravel`` inside the contact distance (what
  the stylus must absorb if the probe does not trip; a Fanuc ``G31`` runs to its end
  then). A probing move that never reaches the zone is reported (the control stops with
  a probing error, or a ``G31`` runs on). No other move may come nearer the sphere than
  rho - ``DEPTH_TOL``.
- **from above along the tool axis** (the safe-envelope idea of ``verify``, which judges
  along machine +Z: the stylus and the probe body are on the tool axis above the ball):
  the ray from the ball centre along the tool axis must not pass through the contact zone
  (the probe under or behind the sphere) or through the stem, a cylinder of radius
  (stem + stylus diameter) / 2 from the sphere centre along -up down to the table;
- **the table** around the stem's foot: the disc perpendicular to up ``table`` mm below
  the sphere centre, of radius ``table_radius`` about the stem. No sample may be below it
  (by more than ``DEPTH_TOL``), nor may the ray along the tool axis meet it. The profile
  has no table geometry, so the table farther out is not judged (as ``verify`` judges
  only what the CL file shows).

Depths are mm: how far the ball is inside the zone, how far the probe would have to rise
along its axis to clear the obstacle, how far below the table it is.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field

import numpy as np

DEPTH_TOL = 0.01  # mm: as verify's envelope; round-off of the axis words is ~1e-3 mm
ANGLE_TOL = math.radians(1.0)  # a probing move's direction against the sphere normal
MAX_OVERTRAVEL = 3.0  # mm: default largest programmed travel inside the contact distance
STEM_RATIO = 0.4  # default stem diameter / sphere diameter
TABLE_RATIO = 2.0  # default stem length (centre to table) / sphere diameter
TABLE_RADIUS_RATIO = 2.0  # default radius of the judged table disc / sphere diameter
SAMPLE_SPACING = 0.5  # mm between tip samples, as verify


@dataclass(frozen=True)
class SphereReference:
    """The reference of a probing program (workpiece frame, mm): the sphere centre, the
    contact distance rho, the unit direction stem -> centre, the stem's radius plus the
    stylus radius, the table's distance below the centre along ``up``, the radius of
    the judged table disc about the stem, and the largest allowed overtravel of a
    probing move."""

    centre: np.ndarray
    rho: float
    up: np.ndarray
    stem_radius: float
    table: float
    table_radius: float
    max_overtravel: float = MAX_OVERTRAVEL


def reference(machine, sphere, sphere_diameter: float, stylus_diameter: float, up=None,
              stem_diameter: float | None = None, table: float | None = None,
              table_radius: float | None = None, max_overtravel: float = MAX_OVERTRAVEL
              ) -> SphereReference:
    """The reference with the defaults: ``up`` along the table axis
    (``geometry.table_up``), a stem of ``STEM_RATIO`` times the sphere diameter, the
    table ``TABLE_RATIO`` sphere diameters below the centre, judged within
    ``TABLE_RADIUS_RATIO`` sphere diameters of the stem."""
    from postproc.calibrate.geometry import table_up
    from postproc.diagnostics import UserError

    c = np.asarray(sphere, dtype=float)
    u = table_up(machine) if up is None else np.asarray(up, dtype=float)
    u = u / np.linalg.norm(u)
    stem = STEM_RATIO * sphere_diameter if stem_diameter is None else float(stem_diameter)
    height = TABLE_RATIO * sphere_diameter if table is None else float(table)
    radius = TABLE_RADIUS_RATIO * sphere_diameter if table_radius is None else float(
        table_radius)
    if not height > 0.5 * sphere_diameter:
        raise UserError(f"--table {height:g}: the table must be below the sphere (more than"
                        " its radius below the centre)")
    if not (stem > 0 and radius >= 0 and max_overtravel >= 0):
        raise UserError("--stem-diameter must be positive, --table-radius and"
                        " --max-overtravel not negative")
    return SphereReference(c, 0.5 * (sphere_diameter + stylus_diameter), u,
                           0.5 * (stem + stylus_diameter), height, radius,
                           float(max_overtravel))


@dataclass
class Finding:
    line: int
    text: str
    kind: str
    what: str
    depth: float  # mm (0 for a probing move's geometry)


@dataclass
class ProbeSafety:
    blocks: int
    moves: int
    samples: int
    probes: int
    findings: list[Finding] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.findings


def dialect_machine(machine, dialect: str | None):
    """The profile in joint output with ``dialect`` (default: its own): how the probing
    program is written (program.probe_setup) and how the control model reads it."""
    ctrl = machine.controller
    update = {"output_mode": "joint"} | ({"dialect": dialect} if dialect else {})
    return machine.model_copy(update={"controller": ctrl.model_copy(update=update)})


def _ray_cylinder(p, k, c, axis, length, radius):
    """(N,) distance along the rays p + t k (t >= 0) to the far end of their passage
    through the cylinder of ``radius`` around the segment c .. c + length * axis (open
    ends), 0 where they miss it."""
    w = p - c
    wa = w @ axis
    ka = k @ axis
    wp = w - wa[:, None] * axis
    kp = k - ka[:, None] * axis
    a = np.einsum("ni,ni->n", kp, kp)
    b = 2.0 * np.einsum("ni,ni->n", wp, kp)
    cc = np.einsum("ni,ni->n", wp, wp) - radius * radius
    disc = b * b - 4.0 * a * cc
    par = a < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.clip(disc, 0.0, None))
        t1 = np.where(par, np.where(cc < 0, -np.inf, np.inf), (-b - root) / (2 * a))
        t2 = np.where(par, np.where(cc < 0, np.inf, -np.inf), (-b + root) / (2 * a))
        miss = ~par & (disc <= 0)
        # axial coordinate s(t) = wa + t ka inside [0, length]
        s1 = np.where(np.abs(ka) > 1e-12, (0.0 - wa) / ka, np.where(
            (wa >= 0) & (wa <= length), -np.inf, np.inf))
        s2 = np.where(np.abs(ka) > 1e-12, (length - wa) / ka, np.where(
            (wa >= 0) & (wa <= length), np.inf, -np.inf))
    lo = np.maximum.reduce([np.minimum(s1, s2), t1, np.zeros_like(t1)])
    hi = np.minimum(np.maximum(s1, s2), t2)
    hit = ~miss & (hi > lo)
    return np.where(hit, hi, 0.0)


def table_depths(rel: np.ndarray, axes: np.ndarray, up: np.ndarray, table: float,
                 radius: float) -> tuple[np.ndarray, np.ndarray]:
    """For ball centres ``rel`` (N, 3) relative to the sphere centre with tool axes
    ``axes`` (N, 3): how far each is below the table disc (``table`` mm below the centre
    along ``up``, ``radius`` about the stem; 0 elsewhere), and the distance along the
    tool axis at which its ray meets the disc from above (0: it does not)."""
    level = rel @ up + table  # height above the table plane
    radial = np.linalg.norm(rel - (rel @ up)[:, None] * up, axis=1)
    below = np.where(radial <= radius, -level, 0.0)
    ku = axes @ up
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ku < -1e-12, level / -ku, np.inf)
    hit = rel + np.where(np.isfinite(t), t, 0.0)[:, None] * axes
    hit_radial = np.linalg.norm(hit - (hit @ up)[:, None] * up, axis=1)
    meets = np.where((level >= 0) & np.isfinite(t) & (hit_radial <= radius), t, 0.0)
    return below, meets


def judge_probing(machine, sim, ref: SphereReference, pose=None,
                  spacing: float = SAMPLE_SPACING) -> ProbeSafety:
    """Judge the simulated probing program ``sim`` (``simulate.simulate_program``)
    against ``ref`` (module docstring). ``pose(machine, joints, length)``: the FK
    (default ``simulate.tip_pose``, the nominal machine)."""
    from dataclasses import replace

    from postproc.emit.simulate import KIND_NAMES, PROBE, sample_moves, tip_pose

    pose = pose or tip_pose
    c, rho = ref.centre, ref.rho
    rot = np.asarray(machine.rotary_mask, dtype=bool)
    q = sim.q.copy()
    findings: list[Finding] = []

    def add(i: int, what: str, depth: float = 0.0) -> None:
        line = int(sim.line[i])
        findings.append(Finding(line, sim.texts.get(line, ""),
                                KIND_NAMES[int(sim.kind[i])], what, float(depth)))

    probes = np.flatnonzero(sim.kind == PROBE)
    for i in probes:
        q0, q1 = q[i - 1], sim.q[i]
        length = float(sim.length[i])
        if np.any(np.abs(q1[rot] - q0[rot]) > 1e-9):
            add(i, "probing move turns a rotary axis (not a straight probing path)")
            continue
        (p0, p1), _ = pose(machine, np.array([q0, q1]), length)
        d = p1 - p0
        span = float(np.linalg.norm(d))
        w = p0 - c
        if np.linalg.norm(w) < rho - DEPTH_TOL:
            add(i, f"probing move starts {rho - np.linalg.norm(w):.3f} mm inside the"
                " sphere's contact distance", rho - np.linalg.norm(w))
            continue
        if span < 1e-9:
            add(i, "probing move of zero length")
            continue
        u = d / span
        bq = float(w @ u)
        disc = bq * bq - (float(w @ w) - rho * rho)
        t = (-bq - math.sqrt(disc)) / span if disc > 0 else math.inf
        if not (0.0 <= t <= 1.0):
            add(i, "probing move never reaches the sphere (no trigger: the control stops"
                " with a probing error, a G31 runs to its end)")
            continue
        contact = p0 + t * d
        normal = (contact - c) / np.linalg.norm(contact - c)
        angle = math.acos(min(1.0, max(-1.0, float(-u @ normal))))
        if angle > ANGLE_TOL:
            add(i, f"probing move enters the contact zone {math.degrees(angle):.2f} deg"
                " off the sphere normal (not along its touch direction)")
        over = rho - float(np.linalg.norm(p1 - c))
        if over > ref.max_overtravel + 1e-3:
            add(i, f"probing move ends {over:.3f} mm inside the contact distance (more"
                f" than the overtravel {ref.max_overtravel:g} mm)", over)
        q[i] = q0 + t * (q1 - q0)  # the trigger: what follows starts at the contact
    touched = replace(sim, q=q)
    seg, tips, _up, qs = sample_moves(machine, touched, spacing, pose=pose)
    if len(seg):
        axes = np.empty_like(tips)
        lengths = touched.length[seg]
        for length in np.unique(lengths):
            rows = lengths == length
            axes[rows] = pose(machine, qs[rows], float(length))[1]
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        rel = tips - c
        dist = np.linalg.norm(rel, axis=1)
        height = np.einsum("ni,ni->n", rel, axes)
        lateral2 = np.clip(dist * dist - height * height, 0.0, None)
        inside = rho - dist
        under = np.where((height < 0) & (lateral2 < rho * rho),
                         -height + np.sqrt(np.clip(rho * rho - lateral2, 0.0, None)), 0.0)
        stem = _ray_cylinder(tips, axes, c, -ref.up, ref.table, ref.stem_radius)
        below, meets = table_depths(rel, axes, ref.up, ref.table, ref.table_radius)
        probing = touched.kind[seg] == PROBE
        checks = (
            (np.where(probing, -np.inf, inside), "comes {:.3f} mm inside the sphere's"
             " contact distance"),
            (under, "passes under the sphere: the probe would rise {:.3f} mm along its"
             " axis through it"),
            (stem, "passes under the stem: the probe would rise {:.3f} mm along its axis"
             " through it"),
            (below, "goes {:.3f} mm below the table"),
            (meets, "points the probe into the table: its axis meets the table {:.3f} mm"
             " above the ball"),
        )
        for depth, what in checks:
            bad = np.flatnonzero(depth > DEPTH_TOL)
            seen: set[int] = set()
            for j in bad[np.argsort(-depth[bad], kind="stable")]:
                line = int(touched.line[seg[j]])
                if line in seen:
                    continue
                seen.add(line)
                add(int(seg[j]), what.format(depth[j]), depth[j])
    findings.sort(key=lambda f: f.line)
    return ProbeSafety(sim.blocks, len(sim) - 1, len(seg), int(probes.size), findings)


def verify_probing(machine, text: str, ref: SphereReference, probe_length: float,
                   dialect: str | None = None, source: str = "<program>") -> ProbeSafety:
    """Simulate ``text`` (a probing program in ``dialect``, default the profile's) with
    the control model of ``postproc verify`` and judge it against ``ref``."""
    from postproc.emit.simulate import simulate_program

    mach = dialect_machine(machine, dialect)
    offsets = None
    if mach.controller.dialect == "heidenhain" and machine.has_tool_rotary:
        # TOOL CALL applies the tool table's length; the axis values carry the probe's
        # length here, so its table length is 0 (docs/calibration.md)
        offsets = {int(t): 0.0 for t in re.findall(r"\bTOOL CALL\s+(\d+)", text)}
    sim = simulate_program(text, mach, source=source, default_length=probe_length,
                           offset_lengths=offsets)
    return judge_probing(mach, sim, ref)


def report_probing(safety: ProbeSafety, ref: SphereReference, *, top: int = 10,
                   out=None) -> bool:
    """Print the report; True when nothing is unsafe."""
    w = (out or sys.stdout).write
    c = ref.centre
    w(f"simulated: {safety.blocks} motion blocks, {safety.moves} moves, {safety.probes}"
      f" probing moves, {safety.samples} tool-tip samples (<= {SAMPLE_SPACING} mm apart)\n")
    w(f"reference: sphere at {c[0]:.3f} {c[1]:.3f} {c[2]:.3f} (workpiece frame, mm),"
      f" contact distance {ref.rho:.3f}, stem radius + stylus radius {ref.stem_radius:.3f},"
      f" table {ref.table:.3f} below the centre along up (judged within"
      f" {ref.table_radius:.3f} of the stem)"
      f" ({ref.up[0]:.4f} {ref.up[1]:.4f} {ref.up[2]:.4f}), overtravel <="
      f" {ref.max_overtravel:g}; judged along the tool axis\n")
    if safety.ok:
        w("unsafe moves: 0\nresult: OK\n")
        return True
    w(f"unsafe moves: {len(safety.findings)}\n")
    for f in sorted(safety.findings, key=lambda f: -f.depth)[:top]:
        w(f"  line {f.line} ({f.kind}): {f.what}: {f.text}\n")
    w("result: FAIL\n")
    return False
