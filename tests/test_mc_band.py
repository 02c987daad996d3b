"""Monte Carlo with band-limited numerical spectra (power laws, tables): the sampler's FFT lag
autocovariance and its slow/fast split (linkacq.spectra.lattice) keep the statistics — against
the whole-scan reference and against the old path (Filon lags, one lattice), two-sample
intervals at 95 % from the trial counts."""

import math

import pytest

from linkacq import mc
from linkacq.mc import plan as mc_plan
from linkacq import reference
from linkacq.noise import sampler as noise_sampler
from linkacq.scenario import Scenario
from linkacq.spectra import lattice

SMALL = dict(sigma_uc=450.0, track_pitch=300.0)
Z95 = 1.96


def _table(n=60, lo=0.01, hi=1.0, peak=0.08):
    """A 1/f floor from lo to hi with one resonance (Q ≈ 10): a jump at lo (slow/fast split)."""
    out = []
    for i in range(n):
        f = lo * (hi / lo) ** (i / (n - 1))
        out.append([f, 1.0 / f + 30.0 / peak / (1.0 + (10.0 * (f / peak - peak / f)) ** 2)])
    return out


CASES = {
    "hsm-1dof-pl1": dict(model="hsm", dof=1, psd_shape="powerlaw", powerlaw_exponent=1.0,
                         f_low=0.01, f_high=1.0, level_kind="rms", rms=60.0),
    "nlpm-2dof-table": dict(model="nlpm", dof=2, psd_shape="table", psd_table=_table(),
                            level_kind="rms", rms=50.0),
}


def _agree(a, b):
    p = (a.failures + b.failures) / (a.inside + b.inside)
    tol = Z95 * math.sqrt(max(p * (1 - p), 1e-12) * (1 / a.inside + 1 / b.inside))
    return abs(a.p_fail - b.p_fail) <= tol, (a.p_fail, b.p_fail, tol)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_band_engine_agrees_with_reference(name):
    sc = Scenario(**SMALL, **CASES[name])
    js = mc.plan_for(sc).sampler
    assert js.lag_table.methods == ["fft"] and js.covariance_error <= 1e-3
    assert bool(js.slow_parts) is (name == "nlpm-2dof-table")
    n = 1500
    fast = mc.run(sc, 3 * n, 11, executor="serial")
    ref = reference.run_reference(sc, n, 12)
    ok, why = _agree(fast, ref)
    assert ok, why
    assert 0.01 < ref.p_fail < 0.6


@pytest.mark.slow
def test_fft_lags_and_split_agree_with_the_old_path(monkeypatch):
    """Same scenario with the old sampler (Filon lags, no slow part) and the new one."""
    sc = Scenario(**SMALL, **CASES["nlpm-2dof-table"])
    n = 4000
    new = mc.run(sc, n, 21, executor="serial")
    mc_plan.plan_cache.cache_clear()
    monkeypatch.setattr(lattice, "FFT_MAX", 0)              # -> the spectrum's Filon sum
    monkeypatch.setattr(noise_sampler, "split_low_jump", lambda c: None)
    js = mc.plan_for(sc).sampler
    assert js.lag_table.methods == ["filon"] and not js.slow_parts
    old = mc.run(sc, n, 22, executor="serial")
    mc_plan.plan_cache.cache_clear()
    ok, why = _agree(new, old)
    assert ok, why
