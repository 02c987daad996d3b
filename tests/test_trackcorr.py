"""Exact correlated-track model (linkacq.trackcorr): limits, brute force, Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import ndtr

from linkacq import analytic, mc, spectra
from linkacq import trackcorr as T
from linkacq.scenario import preset

S, RD, D = 22.4, 25.0, 48.0  # M2-like: σ ≈ R_d, overlapping tracks


def _nodes(rd, d, n):
    return T._offset_nodes(rd, d, n)


# --- limits ------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 4, 8])
def test_no_correlation_gives_eq6(n):
    ref = float(analytic.p_fail(S, RD, D, n_tracks=n))
    q, qe = T.offset_averaged_p_fail(S, RD, D, n, rho=0.0, method="qmc", return_error=True)
    assert q == pytest.approx(ref, rel=1e-8)  # identity covariance: the SOV integrand is Eq. 5
    m, me = T.offset_averaged_p_fail(S, RD, D, n, rho=0.0, method="markov", return_error=True)
    assert abs(m - ref) <= me and me < 1e-4
    lin = T.offset_averaged_p_fail(S, RD, D, n, rho=0.0, method="linearised")
    assert lin == pytest.approx(ref, rel=1e-8)


def test_long_revolution_time_gives_eq6_after_the_radius_average():
    sp = spectra.Lorentzian(1.0, 1.0).scaled_to_rms(S)
    ref = float(analytic.p_fail(S, RD, D, n_tracks=8))
    p, e = T.p_fail(S, RD, D, sp, 291.0, 1e-3, n_tracks=8, return_error=True)  # ρ ≈ 0
    assert abs(p - ref) <= 2 * e


def _full_reference(x, sigma, rd, d, n):
    """E_z[Π_k 1{|x − kD − σz| ≥ R}] by brute-force quadrature over the one shared jitter."""
    z = np.linspace(-12, 12, 2_400_001)
    k = np.arange(-n // 2 + 1, n // 2 + 1)
    miss = np.ones_like(z)
    for kk in k:
        miss *= np.abs(x - kk * d - sigma * z) >= rd
    return float(np.trapezoid(miss * np.exp(-0.5 * z * z), z) / math.sqrt(2 * math.pi))


@pytest.mark.parametrize("x", [0.0, 9.0, 30.0])
def test_full_correlation_is_the_single_jitter_miss(x):
    rd, d, s, n = 25.0, 60.0, 20.0, 4  # gaps between the tracks: the limit is not 0
    ref = _full_reference(x, s, rd, d, n)
    assert ref > 0.05
    # the reference's own error: 2n indicator edges × step 1e-5 × density <= 0.4 → 3e-5
    assert T.full_correlation_p_miss(x, s, rd, d, n) == pytest.approx(ref, abs=3e-5)
    assert float(T.p_miss_markov(x, s, rd, d, 1.0, n)) == pytest.approx(ref, abs=2e-3)
    corr = np.ones((n, n))
    q, qe = T.p_miss_qmc(x, s, rd, d, corr, n, return_error=True)
    assert abs(q - ref) <= qe + 3e-5 and qe < 1e-3  # singular: the QMC's hardest case
    # the seed's heuristic gives 0 here (erratum 8)
    assert analytic.correlated_track_p_fail(0.3, 1.0) == 0.0


# --- the three evaluations agree -------------------------------------------------------------
@pytest.mark.parametrize("rho", [0.3, 0.7, 0.95])
def test_markov_chain_equals_qmc(rho):
    m, me = T.offset_averaged_p_fail(S, RD, D, 8, rho=rho, method="markov", return_error=True)
    q, qe = T.offset_averaged_p_fail(S, RD, D, 8, rho=rho, method="qmc", return_error=True)
    assert abs(m - q) <= me + qe
    assert qe < 5e-3 * q  # the QMC estimate is sharp enough to tell the two apart


def test_linearised_form_is_first_order():
    p0 = T.offset_averaged_p_fail(S, RD, D, 8, rho=0.0, method="qmc")
    for rho in (0.02, 0.05):
        ex = T.offset_averaged_p_fail(S, RD, D, 8, rho=rho, method="qmc")
        lin = T.offset_averaged_p_fail(S, RD, D, 8, rho=rho, method="linearised")
        # the change is first order; what the linear form misses is second order
        assert abs(lin - ex) < 0.1 * abs(ex - p0)


def test_qmc_against_brute_force_sampling_with_negative_correlations():
    """BLWGN (sinc ACF): correlations of both signs; plain sampling of the same Gaussian model."""
    sp = spectra.BLWGN(1.0, 5.0).scaled_to_rms(S)
    n, t_rev, x = 6, 0.07, 11.0
    corr = T.track_correlation_matrix(sp.autocorrelation, t_rev, n)
    assert corr.min() < -0.1
    p, e = T.p_miss_qmc(x, S, RD, D, corr, n, return_error=True)
    rng = np.random.default_rng(7)
    k = T._tracks(n)
    j = rng.multivariate_normal(np.zeros(n), S * S * corr, size=400_000)
    miss = np.all(np.abs(x - k * D - j) >= RD, axis=1)
    ref, se = miss.mean(), miss.std() / math.sqrt(miss.size)
    assert abs(p - ref) < 4 * se + e


def test_deterministic():
    sp = spectra.BLWGN(1.0, 5.0).scaled_to_rms(S)
    a = T.p_fail(S, RD, D, sp, 291.0, 1.4e4, n_tracks=4, table_nodes=6)
    b = T.p_fail(S, RD, D, sp, 291.0, 1.4e4, n_tracks=4, table_nodes=6)
    assert a == b


def test_radius_average_against_direct_nodes():
    """The T_rev table and its interpolation against the offset average at every radius node."""
    sp = preset("M2").spectrum()
    g, su, rm = 2.8e4, 291.0, 291.0 * math.sqrt(2 * math.log(1e6))
    p = T.p_fail(S, RD, D, sp, su, g, r_max=rm, n_tracks=8)
    r, w = T._radius_nodes(su, rm)
    rho = np.exp(-2 * math.pi * sp.f_rolloff * 2 * math.pi * r / g)
    direct = T.offset_averaged_p_fail(S, RD, D, 8, rho=rho, method="markov") @ w
    assert p == pytest.approx(direct, rel=2e-3)
    # the weights are the truncated Rayleigh law: total 1, mean sqrt(π/2) σ_uc
    assert w.sum() == pytest.approx(1.0, rel=1e-9)
    assert (w * r).sum() == pytest.approx(math.sqrt(math.pi / 2) * su, rel=1e-5)


def test_vs_scan_speed_matches_pointwise():
    sp = preset("M2").spectrum()
    g = np.array([5e3, 2e4, 8e4])
    sig = np.asarray([float(sp.rms(x / (4 * RD))) for x in g])
    curve = T.p_fail_vs_scan_speed(sig, RD, D, sp, 291.0, g, n_tracks=8)
    point = [T.p_fail(s, RD, D, sp, 291.0, x, n_tracks=8) for s, x in zip(sig, g)]
    assert curve == pytest.approx(point, rel=1e-4)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="sigma"):
        T.offset_averaged_p_fail(-1.0, RD, D, 8, rho=0.5)
    with pytest.raises(ValueError, match="n_tracks"):
        T.offset_averaged_p_fail(S, RD, D, 7, rho=0.5)
    with pytest.raises(ValueError, match="method"):
        T.offset_averaged_p_fail(S, RD, D, 8, rho=0.5, method="nope")
    sp = preset("M2").spectrum()
    with pytest.raises(ValueError, match=r"scan_speed = .* µrad/s"):
        T.p_fail(S, RD, D, sp, 291.0, 0.0)
    with pytest.raises(ValueError, match=r"sigma_uc = .* µrad"):
        T.p_fail(S, RD, D, sp, -1.0, 1e4)
    with pytest.raises(ValueError, match=r"r_max = .* µrad"):
        T.p_fail(S, RD, D, sp, 291.0, 1e4, r_max=float("nan"))


# --- against the Monte Carlo engine (M2, Lorentzian jitter) -----------------------------------
def _interval(res, z=3.29):
    """Wilson interval at z (99.9 % for 3.29) from the counts."""
    n, k = res.inside, res.failures
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return c - h, c + h


@pytest.mark.parametrize("factor,dof", [(1.0, 1), (4.0, 2)])
def test_lim_with_correlated_tracks_and_windows_matches_mc(factor, dof):
    m2 = preset("M2")
    g = m2.scan_speed * factor
    # J = 1 window per side (T_int = T_pass/2): tracks correlated (ρ(T_rev) 0.36 / 0.77),
    # windows partly decorrelated — neither limit holds
    sc = m2.replace(scan_speed=g, model="lim", dof=dof, integration_time=m2.detection_radius / g)
    p = T.scenario_p_fail(sc)
    res = mc.run(sc, 20_000, 3, executor="serial")
    lo, hi = _interval(res)
    assert lo <= p <= hi
    # the heuristic and Eq. 6 are outside (why this model exists)
    s = analytic.scales(sc)
    assert not lo <= s["p_fail_track_correlated"] <= hi
    assert not lo <= s["p_fail"] <= hi


@pytest.mark.parametrize("dof", [1, 2])
def test_hsm_frozen_model_bounds_mc_and_meets_it_at_high_speed(dof):
    """Frozen passages with the full RMS: an upper bound of the HSM (a beam within R_d at
    closest approach is detected in continuous time); at 8γ (ρ(T_pass) = 0.997) close to it."""
    m2 = preset("M2")
    sp = m2.spectrum()
    for factor in (1.0, 8.0):
        sc = m2.replace(scan_speed=m2.scan_speed * factor, dof=dof)
        p = T.p_fail(float(sp.rms()), sc.detection_radius, sc.track_pitch, sp, sc.sigma_uc,
                     sc.scan_speed, r_max=sc.r_max)
        res = mc.run(sc, 20_000, 5, executor="serial")
        lo, hi = _interval(res)
        assert lo <= p
        if factor == 8.0:
            assert p <= hi * 1.03


def test_cli_scales_has_the_exact_key_next_to_the_heuristic(capsys):
    import json

    from linkacq import cli

    assert cli.main(["scales", "--preset", "M2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    keys = list(out)
    i = keys.index("p_fail_track_correlated")
    assert keys[i + 1] == "p_fail_track_correlated_exact"
    p, e = T.scenario_p_fail(preset("M2"), return_error=True)
    assert out["p_fail_track_correlated_exact"] == pytest.approx(p, rel=1e-12)
    assert out["p_fail_track_correlated_exact_error"] == pytest.approx(e, rel=1e-12)
    assert "Markov" in out["p_fail_track_correlated_exact_model"]
    # a LIM with more windows than the correlated LIM handles says so instead of failing
    entries = T.scales_entries(preset("M2", model="lim"))
    assert entries["p_fail_track_correlated_exact"] is None
    assert "windows" in entries["p_fail_track_correlated_exact_model"]


def test_dashboard_scan_speed_view_draws_the_exact_model_and_the_heuristic():
    from app import curves

    sc = preset("M2")
    vd = curves.gamma_data(sc)
    g, exact = vd.curves[curves.EXACT_TRACKS]
    _, heur = vd.curves[curves.HEURISTIC_TRACKS]
    assert list(vd.curves)[0] == curves.EXACT_TRACKS  # the main curve
    rd = analytic.operating_radius(sc)
    for i in (40, 100):
        sigma = float(sc.spectrum().rms(g[i] / (4.0 * rd)))  # Eq. 15 at f_crit(γ)
        ref = T.p_fail(sigma, rd, sc.effective_pitch, sc.spectrum(), sc.sigma_uc, g[i],
                       r_max=sc.r_max, n_tracks=T.default_tracks(sigma, rd, sc.effective_pitch))
        assert exact[i] == pytest.approx(ref, rel=0.01)  # the view's coarser nodes
    assert not np.allclose(exact, heur, rtol=0.05)
