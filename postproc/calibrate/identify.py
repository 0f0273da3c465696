"""From touch points to location errors: sphere centres by least squares, then the errors
by Gauss-Newton on the erroneous-machine model (postproc/compensate/model.py).

Stage 1: at each rotary position p the touches' nominal stylus-ball centres x_i (the
nominal FK of the joints the control recorded) are fitted by a sphere (centre c_p and
radius rho_p free). It checks each position (at least 5 touches, not coplanar) and gives
the per-position figures of the report; the identification does not use its centres.

Stage 2: Gauss-Newton on the touches themselves. With the location errors e, the true
sphere centre c and the contact radius rho (sphere radius plus stylus-ball radius, one
per setup: the same sphere and stylus at every position), each touch's residual is
``|FK_e(q_i) - c| - rho``, FK_e the erroneous machine's stylus-ball centre at the
recorded joints; the sum of their squares is minimised. A wrong stylus diameter or a
control that does or does not subtract the ball radius only changes rho. One rho for
all positions, not one each, is what the touches of one hemisphere per position cannot
separate from the centre along the tool axis: it makes the uncertainties 15-45 %
smaller on the same positions (docs/calibration.md). The standard uncertainties come
from the residuals (the variance of one touch, from N - n - 4S degrees of freedom).

Several setups (result files) can be fitted together: each has its own probe length and
its own sphere centre (a second stylus length, the sphere raised or moved between the
programs); the location errors are common. Two probe lengths separate the spindle
squareness from the head's offsets, two sphere heights the XY squareness from a head
axis's tilt (docs/calibration.md).

Errors the design cannot separate are found before the fit from the scaled Jacobian
(a greedy rank test in a fixed priority order: offsets and tilts of the rotary axes, then
squareness, spindle squareness, zero-angle errors); each is reported with the combination
of identified errors that absorbs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from postproc.calibrate.geometry import joints_for_tip, rotary_index, tip_axis
from postproc.compensate.errormap import ErrorMap, empty_map
from postproc.compensate.model import ErroneousMachine
from postproc.compensate.names import machine_error_names
from postproc.diagnostics import Location, UserError

LEVER_MM = 100.0  # angle columns are scaled by 1/LEVER_MM for the condition number
RANK_TOL = 1e-4  # relative singular value below which a direction is unobservable
PRIORITY = {"location": 0, "squareness": 1, "spindle": 2, "zero": 3}
MIN_TOUCHES = 5


@dataclass(frozen=True)
class Touches:
    """Recorded touches: joints (N, k) mm / rad as the control wrote them, the rotary
    position group of each (N,), and the source lines (N,)."""

    joints: np.ndarray
    position: np.ndarray
    line: np.ndarray
    source: str = "<touches>"

    def __len__(self) -> int:
        return int(self.joints.shape[0])


def group_positions(joints: np.ndarray, rotary: np.ndarray, tol: float = 1e-5
                    ) -> np.ndarray:
    """(N,) position index: consecutive touches with the same rotary values (rad, within
    ``tol``) form one position."""
    rot = joints[:, rotary]
    change = np.any(np.abs(np.diff(rot, axis=0)) > tol, axis=1)
    return np.concatenate([[0], np.cumsum(change)]).astype(int)


@dataclass(frozen=True)
class SphereFits:
    centres: np.ndarray  # (P, 3) mm
    radii: np.ndarray  # (P,) mm
    residuals: np.ndarray  # (N,) mm, distance to the fitted sphere minus its radius
    shapes: np.ndarray  # (P, 3, 3) (J^T J)^-1 of the centre: covariance / sigma^2
    rotary: np.ndarray  # (P, r) rad
    count: np.ndarray  # (P,) touches
    setup: np.ndarray | None = None  # (P,) setup (result file) of each position


def join_fits(fits: list[SphereFits]) -> SphereFits:
    """The positions of several setups, in order, with their setup index."""
    if len(fits) == 1:
        f = fits[0]
        return SphereFits(f.centres, f.radii, f.residuals, f.shapes, f.rotary, f.count,
                          np.zeros(f.centres.shape[0], dtype=int))
    return SphereFits(*(np.concatenate([getattr(f, a) for f in fits]) for a in (
        "centres", "radii", "residuals", "shapes", "rotary", "count")),
        np.concatenate([np.full(f.centres.shape[0], s) for s, f in enumerate(fits)]))


def fit_sphere(points: np.ndarray, iterations: int = 8):
    """Least-squares sphere through points (m, 3), m >= 4: centre (3,), radius, geometric
    residuals (m,), and (J^T J)^-1 (4, 4) of (centre, radius)."""
    a = np.hstack([2.0 * points, np.ones((len(points), 1))])
    b = np.sum(points * points, axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c = sol[:3]
    r = math.sqrt(max(sol[3] + c @ c, 1e-12))
    for _ in range(iterations):
        d = points - c
        dist = np.linalg.norm(d, axis=1)
        res = dist - r
        jac = np.hstack([-d / dist[:, None], -np.ones((len(points), 1))])
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        c = c + step[:3]
        r = r + step[3]
        if np.max(np.abs(step)) < 1e-12:
            break
    d = points - c
    dist = np.linalg.norm(d, axis=1)
    jac = np.hstack([-d / dist[:, None], -np.ones((len(points), 1))])
    return c, r, dist - r, np.linalg.inv(jac.T @ jac)


def fit_spheres(machine, touches: Touches, probe_length: float) -> SphereFits:
    """Stage 1 over every position of ``touches`` (each needs >= 5 touches)."""
    pts, _ = tip_axis(machine, touches.joints, probe_length)
    rot_idx = rotary_index(machine)
    count = int(touches.position.max()) + 1 if len(touches) else 0
    centres, radii, shapes, rotary, counts = [], [], [], [], []
    residuals = np.zeros(len(touches))
    for p in range(count):
        rows = np.flatnonzero(touches.position == p)
        if rows.size < MIN_TOUCHES:
            line = int(touches.line[rows[0]]) if rows.size else 0
            raise UserError(f"rotary position {p + 1} has {rows.size} touch(es); a sphere"
                            f" centre needs at least {MIN_TOUCHES} (4 unknowns and one"
                            " check)", Location(touches.source, line))
        c, r, res, cov = fit_sphere(pts[rows])
        if np.linalg.cond(cov) > 1e10:
            raise UserError(f"the touches of rotary position {p + 1} do not determine a"
                            " sphere (coplanar or repeated points)",
                            Location(touches.source, int(touches.line[rows[0]])))
        centres.append(c)
        radii.append(r)
        shapes.append(cov[:3, :3])
        rotary.append(touches.joints[rows[0], rot_idx])
        counts.append(rows.size)
        residuals[rows] = res
    return SphereFits(np.array(centres), np.array(radii), residuals, np.array(shapes),
                      np.array(rotary), np.array(counts))


def candidate_names(machine) -> list:
    """The constant errors to identify, in priority order (ErrorName list)."""
    names = [n for n in machine_error_names(machine) if n.kind in PRIORITY]
    return sorted(names, key=lambda n: PRIORITY[n.kind])


def _map_with(machine, base: ErrorMap, values: dict[str, float]) -> ErrorMap:
    constants = dict(base.constants)
    constants.update(values)
    return ErrorMap(machine.name, "<calibration>", base.names, constants, base.tables,
                    base.method, dict(base.meta))


def apparent_centres(machine, base: ErrorMap, values: dict[str, float], rotary: np.ndarray,
                     centre: np.ndarray, probe_length: float) -> np.ndarray:
    """(P, 3) where the nominal FK sees the sphere centre ``centre`` (3,) at the rotary
    positions (P, r) of the machine with ``base`` plus the constants ``values``."""
    model = ErroneousMachine(machine, _map_with(machine, base, values))
    target = np.broadcast_to(centre, (rotary.shape[0], 3))
    q = joints_for_tip(machine, rotary, target, probe_length, model=model)
    p, _ = tip_axis(machine, q, probe_length)
    return p


def model_centres(machine, base: ErrorMap, values: dict[str, float], touches: Touches,
                  probe_length: float, count: int) -> np.ndarray:
    """(P, 3) centres of the spheres fitted to the touches pushed through the erroneous
    machine (``base`` plus ``values``): where the model puts the sphere at each
    position. All equal the true centre when the model is the truth (exact, no
    linearisation)."""
    model = ErroneousMachine(machine, _map_with(machine, base, values))
    pts, _ = tip_axis(machine, touches.joints, probe_length, model)
    return np.array([fit_sphere(pts[touches.position == p], iterations=3)[0]
                     for p in range(count)])


def touch_residuals(machine, base: ErrorMap, values: dict[str, float], setups: list,
                    centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(N,) mm: each touch's stylus-ball centre through the erroneous machine (``base``
    plus ``values``) minus its setup's sphere centre, as a distance, minus the setup's
    contact radius. All zero for exact touches when the model is the truth."""
    model = ErroneousMachine(machine, _map_with(machine, base, values))
    out = []
    for s, (t, length) in enumerate(setups):
        pts, _ = tip_axis(machine, t.joints, length, model)
        out.append(np.linalg.norm(pts - centres[s], axis=1) - radii[s])
    return np.concatenate(out)


def touch_rows(jac: np.ndarray, normals: np.ndarray, s: int = 0, S: int = 1
               ) -> np.ndarray:
    """(P m, n + 4S) the design's d touch residual / d (errors, every setup's sphere
    centre, every setup's contact radius) for setup ``s`` of ``S``, from its apparent-
    centre Jacobian ``jac`` (3P, n + 3) and touch normals (P, m, 3): a touch along n at
    p sees the apparent centre's shift along n, and the radius (common to the setup)."""
    P, m, _ = normals.shape
    n = jac.shape[1] - 3
    rows = -np.einsum("pmi,pia->pma", normals, jac.reshape(P, 3, n + 3))
    out = np.zeros((P, m, n + 4 * S))
    out[..., :n] = rows[..., :n]
    out[..., n + 3 * s:n + 3 * s + 3] = rows[..., n:]
    out[..., n + 3 * S + s] = -1.0
    return out.reshape(P * m, n + 4 * S)


def _steps(names: list) -> np.ndarray:
    return np.array([1e-6 if n.angular else 1e-4 for n in names])


def centre_jacobian(machine, base: ErrorMap, names: list, values: np.ndarray,
                    rotary: np.ndarray, centre: np.ndarray, probe_length: float
                    ) -> np.ndarray:
    """(3P, n + 3) d apparent centres / d (errors ``names`` at ``values``, sphere centre)
    by central differences (steps 1e-4 mm, 1e-6 rad; the model is smooth)."""
    cols = []
    steps = _steps(names)
    for j, h in enumerate(steps):
        plus = values.copy()
        minus = values.copy()
        plus[j] += h
        minus[j] -= h
        gp = apparent_centres(machine, base, dict(zip([n.name for n in names], plus,
                                                      strict=True)), rotary, centre,
                              probe_length)
        gm = apparent_centres(machine, base, dict(zip([n.name for n in names], minus,
                                                      strict=True)), rotary, centre,
                              probe_length)
        cols.append(((gp - gm) / (2 * h)).ravel())
    current = dict(zip([n.name for n in names], values, strict=True))
    for i in range(3):
        d = np.zeros(3)
        d[i] = 1e-3
        gp = apparent_centres(machine, base, current, rotary, centre + d, probe_length)
        gm = apparent_centres(machine, base, current, rotary, centre - d, probe_length)
        cols.append(((gp - gm) / 2e-3).ravel())
    return np.array(cols).T


def column_scale(names: list) -> np.ndarray:
    """(n + 3,) scale of the Jacobian columns for the condition number: angles per
    LEVER_MM (a tilt of 1/LEVER_MM rad moves a point LEVER_MM away by 1 mm)."""
    return np.array([1.0 / LEVER_MM if n.angular else 1.0 for n in names] + [1.0] * 3)


@dataclass(frozen=True)
class Observability:
    identified: list  # ErrorName, in priority order
    unobservable: list  # (ErrorName, [(name, coefficient), ...]) the combination
    condition: float  # of the scaled, whitened Jacobian of identified + sphere centre


def observability(jac: np.ndarray, names: list, whiten: np.ndarray | None = None,
                  spheres: int = 1, radii: int = 0) -> Observability:
    """Greedy rank test on the columns of ``jac`` (rows, n + 3S + R): the sphere centres
    (S of them) and the contact radii (R: 0, or one per setup), the last columns, first,
    then ``names`` in order; a column that adds no independent direction (relative
    singular value < RANK_TOL) is unobservable and is expressed in the kept ones."""
    extra = 3 * spheres + radii
    scale = np.concatenate([column_scale(names)[:-3], np.ones(extra)])
    js = jac * scale
    if whiten is not None:
        js = whiten @ js
    n = len(names)
    cen = list(range(n, n + extra))
    keep = list(cen)
    for j in range(n):
        trial = js[:, keep + [j]]
        s = np.linalg.svd(trial / np.linalg.norm(trial, axis=0), compute_uv=False)
        if s[-1] / s[0] > RANK_TOL:
            keep.append(j)
    ident = sorted(j for j in keep if j < n)
    unobs = []
    basis = js[:, ident + cen]
    labels = [names[j].name for j in ident] + [
        f"sphere{'' if spheres == 1 else f' {s + 1}'} {c}" for s in range(spheres)
        for c in "XYZ"] + [f"radius{'' if radii == 1 else f' {s + 1}'}"
                           for s in range(radii)]
    lab_scale = np.concatenate([scale[ident], np.ones(extra)])
    for j in range(n):
        if j in ident:
            continue
        beta, *_ = np.linalg.lstsq(basis, js[:, j], rcond=None)
        beta = beta * lab_scale / scale[j]  # back to physical units
        combo = [(labels[i], float(b)) for i, b in enumerate(beta) if abs(b) > 1e-6]
        unobs.append((names[j], combo))
    s = np.linalg.svd(basis, compute_uv=False)
    return Observability([names[j] for j in ident], unobs, float(s[0] / s[-1]))


@dataclass
class Identification:
    """Result of ``identify``: values and standard uncertainties of the identified errors
    (mm / rad), the sphere centre, residuals, condition, unobservable errors."""

    names: list
    values: np.ndarray
    uncertainty: np.ndarray
    centre: np.ndarray  # (3,) the first setup's sphere centre
    centre_uncertainty: np.ndarray
    sigma_touch: float  # mm, estimated repeatability of one touch
    dof: int
    condition: float
    unobservable: list
    spheres: SphereFits
    centre_residuals: np.ndarray  # (P, 3) mm, model centre at p - the sphere centre
    touch_residuals: np.ndarray  # (N,) mm, |FK_e(q) - c| - mean radius
    iterations: int
    error_map: ErrorMap
    notes: list = field(default_factory=list)
    centres: np.ndarray | None = None  # (S, 3) every setup's sphere centre
    centres_uncertainty: np.ndarray | None = None  # (S, 3)
    radii: np.ndarray | None = None  # (S,) mm, contact radius (sphere + stylus ball)

    def value(self, name: str) -> float:
        return float(self.values[[n.name for n in self.names].index(name)])


def _whitening(shapes: np.ndarray) -> np.ndarray:
    """Block-diagonal (3P, 3P) W with W^T W = blockdiag(shape_p^-1)."""
    blocks = [np.linalg.cholesky(np.linalg.inv(s)).T for s in shapes]
    size = 3 * len(blocks)
    out = np.zeros((size, size))
    for p, b in enumerate(blocks):
        out[3 * p:3 * p + 3, 3 * p:3 * p + 3] = b
    return out


MODEL_MISMATCH = 2.5  # touch sigma / probe repeatability above which the fit warns


def _as_setups(touches, probe_length, machine) -> list[tuple[Touches, float]]:
    """[(touches, probe length)] of one Touches or a list of them; ``probe_length`` one
    value (or None: the profile's tool_length) for all, or one per setup."""
    sets = list(touches) if isinstance(touches, (list, tuple)) else [touches]
    if probe_length is None or np.isscalar(probe_length):
        lengths = [machine.tool_length if probe_length is None else float(probe_length)] * len(sets)
    else:
        lengths = [float(v) for v in probe_length]
    if len(lengths) != len(sets):
        raise UserError(f"{len(sets)} result files but {len(lengths)} probe lengths: give"
                        " one --probe-length per result file (or one for all)")
    return list(zip(sets, lengths, strict=True))


def _normals(machine, setups, fits) -> list[np.ndarray]:
    """Per setup (P, m, 3): each touch's unit vector from its position's fitted centre
    (nominal FK), for the design rows of the rank test; positions with different touch
    counts are padded by repeating their last touch (which adds no new direction)."""
    out = []
    for (t, length), f in zip(setups, fits, strict=True):
        pts, _ = tip_axis(machine, t.joints, length)
        m = int(f.count.max())
        block = np.zeros((f.centres.shape[0], m, 3))
        for p in range(f.centres.shape[0]):
            d = pts[t.position == p] - f.centres[p]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            block[p, :len(d)] = d
            block[p, len(d):] = d[-1]
        out.append(block)
    return out


def identify(machine, touches, *, base: ErrorMap | None = None,
             probe_length=None, max_iterations: int = 8,
             repeatability: float = 1e-3) -> Identification:
    """Stage 1 and 2 (module docstring) on ``touches`` (one Touches, or a list: one per
    setup, each with its own probe length from ``probe_length`` and its own sphere
    centre and contact radius); ``base`` gives the component tables (and starting
    constants) of the model; returns an Identification whose ``error_map`` is ``base``
    with the identified constants. ``repeatability`` (mm, 1 sigma) is the probe's:
    touches that scatter much more about the model mean errors the model lacks, and a
    note says so."""
    setups = _as_setups(touches, probe_length, machine)
    base = base if base is not None else empty_map(machine)
    fits = [fit_spheres(machine, t, length) for t, length in setups]
    counts = [f.centres.shape[0] for f in fits]
    spheres = join_fits(fits)
    S = len(setups)
    if min(counts) < 2:
        raise UserError("the result file has touches at only one rotary position; the"
                        " location errors need several",
                        Location(setups[int(np.argmin(counts))][0].source))
    candidates = candidate_names(machine)
    n_c = len(candidates)
    centres = np.array([f.centres.mean(axis=0) for f in fits])
    radii = np.array([float(np.average(f.radii, weights=f.count)) for f in fits])
    # what the design can separate is a property of the nominal geometry (the component
    # errors of a base map are small perturbations that must not make a null direction
    # look weakly observable)
    blocks = []
    for s, ((_, length), f, nrm) in enumerate(zip(setups, fits, _normals(machine, setups,
                                                                         fits), strict=True)):
        jac_s = centre_jacobian(machine, empty_map(machine), candidates, np.zeros(n_c),
                                f.rotary, centres[s], length)
        blocks.append(touch_rows(jac_s, nrm, s, S))
    obs = observability(np.vstack(blocks), candidates, spheres=S, radii=S)
    names = obs.identified
    n = len(names)
    values = np.array([base.constant(x.name) for x in names])
    keys = [x.name for x in names]
    steps = _steps(names)

    def residual(vals, cen, rad):
        return touch_residuals(machine, base, dict(zip(keys, vals, strict=True)), setups,
                               cen, rad)

    def jacobian(vals, cen, rad):
        cols = []
        for j, h in enumerate(steps):
            plus, minus = vals.copy(), vals.copy()
            plus[j] += h
            minus[j] -= h
            cols.append((residual(plus, cen, rad) - residual(minus, cen, rad)) / (2 * h))
        model = ErroneousMachine(machine, _map_with(machine, base, dict(zip(
            keys, vals, strict=True))))
        rest = []
        for s, (t, length) in enumerate(setups):
            pts, _ = tip_axis(machine, t.joints, length, model)
            d = pts - cen[s]
            block = np.zeros((len(t), 4 * S))
            block[:, 3 * s:3 * s + 3] = -d / np.linalg.norm(d, axis=1, keepdims=True)
            block[:, 3 * S + s] = -1.0
            rest.append(block)
        return np.hstack([np.array(cols).T.reshape(-1, n), np.vstack(rest)])

    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007
        jac = jacobian(values, centres, radii)
        step, *_ = np.linalg.lstsq(jac, -residual(values, centres, radii), rcond=None)
        values = values + step[:n]
        centres = centres + step[n:n + 3 * S].reshape(S, 3)
        radii = radii + step[n + 3 * S:]
        if np.all(np.abs(step) < np.concatenate([steps * 1e-4, [1e-9] * 4 * S])):
            break
    current = dict(zip(keys, values, strict=True))
    res = residual(values, centres, radii)
    jac = jacobian(values, centres, radii)
    N = sum(len(t) for t, _ in setups)
    dof = N - n - 4 * S
    notes = []
    if dof <= 0:
        notes.append(f"no redundancy ({dof} degrees of freedom): uncertainties unknown")
        sigma = float("nan")
    else:
        sigma = math.sqrt(float(res @ res) / dof)
        if sigma > MODEL_MISMATCH * repeatability:
            notes.append(
                f"the touches scatter {sigma * 1e3:.2f} um (1 sigma) about the model,"
                f" {sigma / repeatability:.1f} times the probe's repeatability: the machine"
                " has errors the model does not describe (component errors): give their"
                " tables with --base-map; without them the identified values are biased"
                " by more than their uncertainties say")
    cov = sigma ** 2 * np.linalg.inv(jac.T @ jac)
    unc = np.sqrt(np.diag(cov))
    emap = _map_with(machine, base, current)
    emap = ErrorMap(machine.name, "<calibration>", emap.names, emap.constants, emap.tables,
                    emap.method, {**base.meta, "machine": machine.name})
    g = np.vstack([model_centres(machine, base, current, t, length, c)
                   for (t, length), c in zip(setups, counts, strict=True)])
    scale = np.concatenate([column_scale(names)[:-3], np.ones(4 * S)])
    sv = np.linalg.svd(jac * scale, compute_uv=False)
    cu = unc[n:n + 3 * S].reshape(S, 3)
    return Identification(names, values, unc[:n], centres[0], cu[0], sigma, dof,
                          float(sv[0] / sv[-1]), obs.unobservable, spheres,
                          g - centres[spheres.setup], res, iterations, emap,
                          notes, centres, cu, radii)


@dataclass(frozen=True)
class CheckResult:
    centre: np.ndarray  # (3,) fitted sphere centre with the map held (the first setup's)
    deviation: np.ndarray  # (P, 3) mm, where the map puts the sphere at p - its centre
    nominal_deviation: np.ndarray  # (P, 3) mm, the same for the nominal machine
    spheres: SphereFits  # every setup's positions, with their setup index
    centres: np.ndarray | None = None  # (S, 3) every setup's sphere centre, map held


def check(machine, touches, error_map: ErrorMap, probe_length=None) -> CheckResult:
    """Predicted vs measured sphere centres of an independent measurement (one Touches,
    or a list: one per setup, with ``probe_length`` one value or one per setup, as for
    ``identify``): each setup's sphere centre (3 unknowns) is fitted with ``error_map``
    held, and with the nominal machine for comparison."""
    setups = _as_setups(touches, probe_length, machine)
    fits = [fit_spheres(machine, t, length) for t, length in setups]
    spheres = join_fits(fits)
    out = []
    for emap in (error_map, empty_map(machine)):
        cen, dev = [], []
        for (t, length), f in zip(setups, fits, strict=True):
            P = f.centres.shape[0]
            W = _whitening(f.shapes)
            g = model_centres(machine, emap, {}, t, length, P)
            eye = np.tile(np.eye(3), (P, 1))
            c, *_ = np.linalg.lstsq(W @ eye, W @ g.ravel(), rcond=None)
            cen.append(c)
            dev.append(g - c)
        out.append((np.array(cen), np.vstack(dev)))
    return CheckResult(out[0][0][0], out[0][1], out[1][1], spheres, out[0][0])
