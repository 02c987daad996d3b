"""NLPM with BLWGN jitter and windows shorter than the lattice step (linkacq.mc.nlpm_lattice).

* same stream, screening off (``EngineOptions(nlpm_screen=False)``: every window of every
  track gets its exact Simpson energy from the same lattice): identical counts and detection
  times — the distance brackets never decided a window wrongly;
* statistics against the dense path (``nlpm_short=False``: ``JitterSampler.sample`` at every
  Simpson node), within 4 standard errors of the difference (test_montecarlo.agree).
"""

from __future__ import annotations

import numpy as np
import pytest

from linkacq import mc
from linkacq.mc import nlpm_lattice
from linkacq.scenario import preset

from test_montecarlo import agree

M2 = dict(model="nlpm", psd_shape="blwgn", f_cut=100.0, level_kind="rms")
CASES = {
    "M2-1dof": dict(M2, dof=1, rms=7.5),
    "M2-2dof": dict(M2, dof=2, rms=7.5),
    "M2-2dof-rms-Rd": dict(M2, dof=2, rms=25.0),
    "M2-2dof-velocity": dict(M2, dof=2, rms=7.5, target_velocity_x=30.0, target_velocity_y=-20.0),
    # f_cut 50 Hz: lattice step 5 ms (T_int/Δ = 0.008)
    "M2-1dof-slow": dict(M2, dof=1, rms=10.0, f_cut=50.0),
}


@pytest.mark.parametrize("key", sorted(CASES))
def test_screening_changes_no_decision_on_the_same_stream(key):
    sc = preset("M2", **CASES[key])
    plan = mc.plan_for(sc)
    assert plan.screen is None and nlpm_lattice.short_screen(plan) is not None
    assert plan.tail_bound < 1e-6
    off = mc.EngineOptions(nlpm_screen=False)
    trials = 100 if key == "M2-2dof-rms-Rd" else 300
    det = 0
    for b in range(2):
        on_c = mc.simulate_block(sc, b, trials, 5)
        off_c = mc.simulate_block(sc, b, trials, 5, off)
        assert (on_c.failures, on_c.detected, on_c.outside_scan) == \
            (off_c.failures, off_c.detected, off_c.outside_scan)
        assert np.array_equal(on_c.times, off_c.times)
        det += on_c.detected
    assert det > 0


@pytest.mark.slow
@pytest.mark.parametrize("key", ["M2-1dof", "M2-2dof-rms-Rd"])
def test_screened_agrees_with_the_dense_path(key):
    sc = preset("M2", **CASES[key])
    n = 3000 if key == "M2-1dof" else 1500
    fast = mc.run(sc, n, 61, executor="serial")
    slow = mc.run(sc, n, 62, executor="serial", options=mc.EngineOptions(nlpm_short=False))
    ok, tol = agree(fast.p_fail, fast.inside, slow.p_fail, slow.inside)
    assert ok, (fast.p_fail, slow.p_fail, tol)
    assert 0.005 < slow.p_fail < 0.95
