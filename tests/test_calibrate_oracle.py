"""The oracle: the best location-only map for a known truth on a sample's poses
(postproc/calibrate/oracle.py), the bound the acceptance prints beside the identified map."""

from __future__ import annotations

import numpy as np

from postproc.calibrate.acceptance import (
    compensation_rms,
    location_only,
    oracle_reduction,
    sample_joints,
    truth_map,
)
from postproc.calibrate.oracle import constant_names, oracle_map
from postproc.machine import load_machine
from postproc.resources import samples_dir

IMPELLER = "impeller-5axis.cls"


def test_oracle_recovers_a_location_only_truth():
    """With constants alone the truth is a location-only map: the oracle compensates the
    sample to within 0.05 um RMS, whatever the sphere could have separated."""
    m = load_machine("xyzac-trt")
    truth = location_only(truth_map(m, 1, True))
    _, joints = sample_joints(m, samples_dir() / IMPELLER)
    omap = oracle_map(m, truth, [joints.joints], [joints.tool_length])
    assert {n.name for n in constant_names(truth)} == set(omap.constants)
    before, after, _, _ = compensation_rms(m, truth, omap, samples_dir() / IMPELLER)
    assert before > 20.0
    assert after < 0.05, after


def test_oracle_is_at_least_as_good_as_the_true_constants():
    """With raw component errors the true constants are one location-only map among
    others; the oracle (fitted to the true tool tip on the sample) does better, as
    measured and with the datum set (seed 0: 22.8 % and 53.0 % with the true constants)."""
    m = load_machine("xyzac-trt")
    truth = truth_map(m, 0, True)
    path = samples_dir() / IMPELLER
    b, a, bd, ad = compensation_rms(m, truth, location_only(truth), path)
    as_measured, datum_set = oracle_reduction(m, truth, path)
    assert as_measured >= 1.0 - a / b
    assert datum_set >= 1.0 - ad / bd
    assert as_measured >= 0.8 and datum_set >= 0.8, (as_measured, datum_set)
    assert np.isfinite([as_measured, datum_set]).all()
