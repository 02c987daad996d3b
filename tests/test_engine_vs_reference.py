"""The fast engine against the whole-scan reference on every spectrum and model (issue #14, target 6).

The reference (:mod:`linkacq.reference`) shares nothing with the engine's samplers, passages or
detection paths: it draws the whole scan's jitter by Timmer–König on a fine grid and applies the
detection semantics of docs/conventions.md directly.  Both run small scenarios (σ_uc of a few
track pitches, so a reference trial costs milliseconds) with independent seeds; they agree when
their failure fractions (among targets inside the scan) differ by at most 4 standard errors of
the difference, computed from the trial counts (test_montecarlo.agree).  The BLWGN and Lorentzian
HSM / NLPM cells are in tests/test_montecarlo.py; these cover power laws (α = 1, 2), a tabulated
spectrum with resonances on a 1/f floor, a sum of two shapes (as a table), and the Lorentzian LIM.
(A fast-scan geometry such as M2 costs the reference ~0.1 s per trial even at σ_uc = 70 µrad:
too slow for the suite; the engine's M2 paths are checked against each other in test_montecarlo.)
"""

from __future__ import annotations

import pytest

from linkacq import mc
from linkacq import reference
from linkacq.scenario import Scenario

from test_montecarlo import agree

SMALL = dict(sigma_uc=450.0, track_pitch=300.0)


def resonances_on_one_over_f(lo, hi, peaks, n=60):
    """[[f, PSD]]: a 1/f floor on [lo, hi] with two resonances (Q ≈ 10, 30× the floor)."""
    rows = []
    for i in range(n):
        f = lo * (hi / lo) ** (i / (n - 1))
        s = 1.0 / f + sum(30.0 / fp / (1.0 + (10.0 * (f / fp - fp / f)) ** 2) for fp in peaks)
        rows.append([f, s])
    return rows


def lorentzian_plus_power_law(lo, hi, f_r, n=60):
    """[[f, PSD]]: a Lorentzian (corner f_r) plus a 1/f power law on [lo, hi], tabulated."""
    rows = []
    for i in range(n):
        f = lo * (hi / lo) ** (i / (n - 1))
        rows.append([f, 1.0 / (1.0 + (f / f_r) ** 2) + 0.5 * f_r / f])
    return rows


PL1 = dict(psd_shape="powerlaw", powerlaw_exponent=1.0, f_low=0.01, f_high=0.5)
PL2 = dict(psd_shape="powerlaw", powerlaw_exponent=2.0, f_low=0.01, f_high=0.5)
TABLE = dict(psd_shape="table", psd_table=resonances_on_one_over_f(0.01, 0.5, (0.05, 0.2)))
SUM = dict(psd_shape="table", psd_table=lorentzian_plus_power_law(0.005, 0.5, 0.05))

CASES = {
    "pl1-hsm-2dof": (SMALL, dict(PL1, model="hsm", dof=2, level_kind="rms", rms=60.0)),
    "pl1-lim-1dof": (SMALL, dict(PL1, model="lim", dof=1, level_kind="rms", rms=60.0)),
    "pl2-nlpm-1dof": (SMALL, dict(PL2, model="nlpm", dof=1, level_kind="rms", rms=60.0)),
    "pl2-hsm-1dof": (SMALL, dict(PL2, model="hsm", dof=1, level_kind="rms", rms=60.0)),
    "table-lim-2dof": (SMALL, dict(TABLE, model="lim", dof=2, level_kind="rms", rms=60.0)),
    "table-nlpm-2dof": (SMALL, dict(TABLE, model="nlpm", dof=2, level_kind="rms", rms=60.0)),
    "sum-hsm-1dof": (SMALL, dict(SUM, model="hsm", dof=1, level_kind="rms", rms=60.0)),
    "sum-lim-2dof": (SMALL, dict(SUM, model="lim", dof=2, level_kind="rms", rms=60.0)),
    "lorentz-lim-1dof": (SMALL, dict(psd_shape="lorentz", f_rolloff=0.05, model="lim", dof=1,
                                     level_kind="rms", rms=50.0)),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_engine_agrees_with_whole_scan_reference(name):
    geometry, kw = CASES[name]
    sc = Scenario(**geometry, **kw)
    fast = mc.run(sc, 3000, 21, executor="serial")
    # the reference resolves a Lorentzian up to 637 f_r (a fine grid): fewer trials there
    ref = reference.run_reference(sc, 500 if kw["psd_shape"] == "lorentz" else 1000, 22)
    ok, tol = agree(fast.p_fail, fast.inside, ref.p_fail, ref.inside)
    assert ok, (name, fast.p_fail, ref.p_fail, tol)
    # a test that can fail: the scenario must neither always detect nor always miss
    assert 0.01 < ref.p_fail < 0.7, (name, ref.p_fail)
