"""Conditional (radius-integrated) Monte Carlo of the LIM: exactness, validation, reproducibility."""

import concurrent.futures as cf
import math

import numpy as np
import pytest

from linkacq import mc, noise, rare
from linkacq.scenario import Scenario


def lim(**kw):
    base = dict(track_pitch=135.0, model="lim", dof=1, psd_shape="blwgn", f_cut=0.05,
                level_kind="rms", rms=50.0)
    base.update(kw)
    return Scenario(**base)


@pytest.mark.parametrize("kw, name", [
    (dict(model="nlpm"), "model"), (dict(model="hsm"), "model"), (dict(dof=2), "dof"),
    (dict(drift_per_rev=10.0), "drift_per_rev"), (dict(target_velocity_x=0.1), "velocity"),
    (dict(target_velocity_y=-0.1), "velocity"),
])
def test_unsupported_scenarios_raise_naming_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        rare.conditional_lim(lim(**kw), 100, 0, executor="serial")


@pytest.mark.parametrize("kw", [dict(trials=0), dict(trials=1.5), dict(seed=-1)])
def test_bad_run_arguments(kw):
    args = dict(trials=100, seed=0)
    args.update(kw)
    with pytest.raises(ValueError, match=next(iter(kw))):
        rare.conditional_lim(lim(), args["trials"], args["seed"], executor="serial")


def test_layout_matches_engine_plan():
    for sc in (lim(), lim(integration_time=0.5), lim(scan_speed=20.0)):
        lay = rare.passage_layout(sc)
        plan = mc.plan_for(sc)
        assert lay.j_side == plan.lim_side
        np.testing.assert_allclose(lay.radii, plan.lim_radii)
        assert lay.t_end == pytest.approx(plan.t_end)
        # every track that passes inside the scan is in the vector
        assert 2 * math.pi * (lay.n_tracks - 1) <= lay.spiral.theta_end < 2 * math.pi * lay.n_tracks


def test_factors_reproduce_the_joint_window_mean_covariance():
    sc = lim()
    lay = rare.passage_layout(sc)
    phi = np.array([0.3, 5.9])
    theta = phi[:, None] + 2 * math.pi * np.arange(lay.n_tracks)
    ok = theta <= lay.spiral.theta_end
    t_k = lay.spiral.time_at(np.minimum(theta, lay.spiral.theta_end))
    fac = rare._factors(lay, t_k, ok)
    for a in range(2):
        starts = (t_k[a][:, None] + lay.offsets).ravel()
        okw = np.repeat(ok[a], lay.offsets.size)
        direct = noise.window_mean_covariance(lay.spectrum, lay.t_int,
                                              starts[:, None] - starts[None, :])
        got = fac[a] @ fac[a].T
        np.testing.assert_allclose(got[np.ix_(okw, okw)], direct[np.ix_(okw, okw)],
                                   rtol=1e-9, atol=1e-9 * direct[0, 0])


def test_conditional_fail_matches_brute_force_radius_grid():
    sc = lim(sigma_uc=300.0, track_pitch=400.0)
    lay = rare.passage_layout(sc)
    rng = np.random.default_rng(5)
    b, k = 6, lay.n_tracks
    rho = lay.spiral.a * (rng.random(b)[:, None] * 2 * math.pi + 2 * math.pi * np.arange(k))
    means = rng.normal(0, 60.0, (b, k, lay.offsets.size))
    ok = rng.random((b, k, lay.offsets.size)) < 0.8
    y = rare._conditional_fail(lay, rho, means, ok)
    r = np.linspace(0, lay.r_max, 400_001)
    f = r / lay.sigma_uc**2 * np.exp(-0.5 * (r / lay.sigma_uc) ** 2)
    norm = 1 - math.exp(-0.5 * (lay.r_max / lay.sigma_uc) ** 2)
    for i in range(b):
        c = rho[i][:, None] + means[i]
        lo, hi = (c - lay.radii)[ok[i]], (c + lay.radii)[ok[i]]
        cov = np.zeros(r.size, bool)
        for a_, b_ in zip(lo, hi):
            cov |= (r > a_) & (r < b_)
        ref = np.trapezoid(np.where(cov, 0.0, f), r) / norm
        assert y[i] == pytest.approx(ref, abs=2e-5)
    assert np.all(y > 0)


def test_no_jitter_gives_the_exact_gap_fraction():
    # pitch 400 > 2 R_d: gaps of 130 µrad between tracks; without jitter Y depends on φ only
    sc = lim(track_pitch=400.0, psd_shape="none")
    lay = rare.passage_layout(sc)
    res = rare.conditional_lim(sc, 20000, 3, executor="serial")
    # exact: average over φ (fine midpoint rule) of the Rayleigh mass of the uncovered radii
    phi = (np.arange(20000) + 0.5) / 20000 * 2 * math.pi
    theta = phi[:, None] + 2 * math.pi * np.arange(lay.n_tracks)
    t_k = lay.spiral.time_at(np.minimum(theta, lay.spiral.theta_end))
    starts = t_k[:, :, None] + lay.offsets
    ok = (theta <= lay.spiral.theta_end)[:, :, None] & (starts >= 0) & (starts + lay.t_int <= lay.t_end)
    exact = rare._conditional_fail(lay, lay.spiral.a * theta, np.zeros(ok.shape), ok).mean()
    # independent closed form (bulk): uncovered [0, ρ_0 − R1] and (ρ_k + R1, ρ_{k+1} − R1)
    r1 = lay.radii.max()
    s = lambda x: np.exp(-0.5 * (np.clip(x, 0, lay.r_max) / lay.sigma_uc) ** 2)
    rho = lay.spiral.a * theta
    inside = theta <= lay.spiral.theta_end
    closed = np.where(inside[:, 1:], np.maximum(s(rho[:, :-1] + r1) - s(rho[:, 1:] - r1), 0), 0)
    closed = closed.sum(axis=1) + (1.0 - s(rho[:, 0] - r1))
    last = np.where(inside, rho, 0.0).max(axis=1)
    closed += np.maximum(s(last + r1) - s(lay.r_max), 0.0)
    assert exact == pytest.approx(closed.mean() / (1 - s(lay.r_max)), rel=1e-6)
    assert 0.2 < exact < 0.4
    lo, hi = res.ci95
    assert lo <= exact <= hi
    assert res.rel_half_width < 0.01


def test_reproducible_across_executors_and_block_splits():
    sc = lim()
    a = rare.conditional_lim(sc, 2500, 9, executor="serial")
    with cf.ThreadPoolExecutor(2) as pool:
        b = rare.conditional_lim(sc, 2500, 9, executor=pool, workers=2)
    c = rare.conditional_lim(sc, 2500, 9, executor="process", workers=2)
    assert a.p_fail == b.p_fail == c.p_fail
    assert a.ci95 == b.ci95 == c.ci95
    # 32 draws per angle; the last block (500 trials) has 16 angles
    assert a.trials == 2500 and a.groups == 2 * 32 + 16
    # a block is a pure function of (scenario, b, n, seed): the same in a longer run
    blk = rare.simulate_block(sc.to_spec(), 1, 1000, 9)
    longer = rare.conditional_lim(sc, 4000, 9, executor="serial")
    np.testing.assert_array_equal(np.concatenate(longer._sums)[32:64], blk.group_sums)
    np.testing.assert_array_equal(np.concatenate(a._sums)[:64],
                                  np.concatenate(longer._sums)[:64])
    d = rare.conditional_lim(sc, 2500, 10, executor="serial")
    assert d.p_fail != a.p_fail


def test_progress_and_cancel():
    seen = []
    res = rare.conditional_lim(lim(), 3000, 1, executor="serial",
                               progress=lambda done, total, part: seen.append((done, total)),
                               cancel=lambda: len(seen) >= 2)
    assert seen == [(1000, 3000), (2000, 3000)]
    assert res.cancelled and res.trials == 2000
    d = res.to_dict()
    assert d["estimator"] == "conditional" and d["variance_reduction"] > 1


def test_agrees_with_plain_monte_carlo_where_affordable():
    # BR geometry at a larger RMS (P ≈ 3e-3): both estimate the same P_fail
    sc = lim(rms=50.0)
    cond = rare.conditional_lim(sc, 10000, 1, executor="process", workers=2)
    plain = mc.run(sc, 100_000, 2, executor="process", workers=2)
    lo_c, hi_c = cond.ci95
    lo_p, hi_p = plain.ci95
    half = 0.5 * (hi_c - lo_c) + 0.5 * (hi_p - lo_p)
    assert abs(cond.p_fail - plain.p_fail) <= half
    assert 1e-3 < plain.p_fail < 1e-2
    # the conditional estimate is far tighter per trial
    assert cond.variance_reduction > 10
    assert (hi_c - lo_c) < (hi_p - lo_p)
