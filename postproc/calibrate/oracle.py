"""The best location-only map for a known true machine on given poses (the "oracle").

A probe identifies constants: rotary offsets and tilts, squareness, spindle squareness.
When the true machine also has component errors, no set of constants describes it, and the
question is how much of the tool-tip error *any* location-only map can remove. The oracle
answers it for a set of commanded poses (a sample part's joints): the constants of every
constant error of the machine (location, squareness, spindle and zero-angle errors, also
the ones a sphere measurement cannot separate) fitted by least squares to the true
machine's tool-tip positions at those poses,

    min_e  sum_i |p_e(q_i) - p_true(q_i)|^2          (as measured)
    min_e,t  sum_i |p_e(q_i) + t - p_true(q_i)|^2    (datum set: t a free translation)

p_e being the FK of the machine with the constants e alone. To first order the tool-tip
error after compensating with a map is p_true - p_map at the commanded poses (the
compensation makes p_map reach the target; orientation errors enter only at second
order), so the fitted map is the best location-only compensation for these poses. It is
an upper bound that no calibration reaches: it knows the truth where the part is cut.
The fit is Levenberg-Marquardt (scipy ``least_squares``) with the angles scaled by
``LEVER_MM``; the residual is checked by compensating with the map (acceptance.py).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from postproc.calibrate.identify import LEVER_MM
from postproc.compensate.errormap import ErrorMap
from postproc.compensate.model import actual_tool_pose


def constant_names(emap: ErrorMap) -> list:
    """Every error of the map's machine that a location-only map can hold."""
    return [n for n in emap.names if n.kind != "component"]


def oracle_map(machine, truth: ErrorMap, joints: list[np.ndarray],
               tool_lengths: list[float], datum: bool = False) -> ErrorMap:
    """The location-only map (no tables) that best reproduces ``truth``'s tool-tip
    positions at the poses ``joints`` (a list of (N_s, k) arrays, mm / rad, one per part,
    each with its tool length). ``datum``: each part gets a free translation (its work
    offset set by probing the part), which the map then need not hold."""
    names = constant_names(truth)
    keys = [n.name for n in names]
    scale = np.array([1.0 / LEVER_MM if n.angular else 1.0 for n in names])
    targets = [actual_tool_pose(machine, truth, q, t)[0]
               for q, t in zip(joints, tool_lengths, strict=True)]
    n = len(names)

    def as_map(values: np.ndarray) -> ErrorMap:
        return ErrorMap(truth.machine, "<oracle>", truth.names,
                        dict(zip(keys, values, strict=True)), (), truth.method,
                        {"machine": machine.name})

    def residual(x: np.ndarray) -> np.ndarray:
        emap = as_map(x[:n] * scale)
        out = []
        for s, (q, t, target) in enumerate(zip(joints, tool_lengths, targets, strict=True)):
            p = actual_tool_pose(machine, emap, q, t)[0] - target
            if datum:
                p = p + x[n + 3 * s:n + 3 * s + 3]
            out.append(p.ravel())
        return np.concatenate(out) * 1e3  # um

    x0 = np.zeros(n + (3 * len(joints) if datum else 0))
    fit = least_squares(residual, x0, method="lm", x_scale=1e-3, diff_step=1e-6)
    return as_map(fit.x[:n] * scale)


__all__ = ["constant_names", "oracle_map"]
