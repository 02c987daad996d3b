"""Acquisition time (linkacq.acqtime): limits derived by hand, Eq. 6, a brute-force simulation
of targets, passages and jitter, and the Monte Carlo engine's detection times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from linkacq import acqtime, analytic, mc
from linkacq.scan import Spiral
from linkacq.scenario import PRESETS, Scenario, ScenarioError


def test_no_jitter_mean_is_the_swept_area_law_plus_the_spread_of_the_detecting_track():
    """D_t = 2R_d, no jitter: exactly one track has |ρ − r| < R_d, so the detecting track's
    radius is ρ = r + e with e uniform on (−R_d, R_d); t = πρ²/(γ D_t) (area swept at γ D_t)
    gives E[t] = π (2σ_uc² + R_d²/3)/(γ D_t).  R_max large enough that the cut is negligible.
    The arc length differs from πρ²/D_t by a·asinh(θ)/2 ≈ a (ln 2θ)/2, i.e. < 1e-3 relative;
    the centre (targets within R_d of it, found at t = 0) by ~R_d²/(2σ_uc²) ≈ 1e-3."""
    sc = Scenario(detection_radius=50.0, track_pitch=100.0, sigma_uc=1500.0, scan_speed=200.0,
                  psd_shape="none", scan_radius=1500.0 * 6.0, max_scans=1)
    a = acqtime.acquisition_time(sc)
    expected = math.pi * (2 * 1500.0**2 + 50.0**2 / 3) / (200.0 * 100.0)
    assert a.mean_s == pytest.approx(expected, rel=3e-3)
    assert a.ideal_mean_s == pytest.approx(2 * math.pi * 1500.0**2 / (200.0 * 100.0))
    assert a.p_miss_per_scan == 0.0  # D_t <= 2R_d: full coverage
    # the quoted idealised means: M1 348.7 s, M2 0.792 s
    assert acqtime.acquisition_time(Scenario(**PRESETS["M1"])).ideal_mean_s == \
        pytest.approx(348.7, abs=0.05)
    assert acqtime.acquisition_time(Scenario(**PRESETS["M2"])).ideal_mean_s == \
        pytest.approx(0.792, abs=5e-4)


def test_no_jitter_time_is_exponential_in_the_area_law():
    """Without jitter, t ≈ π r²/(γ D_t) with r² ~ 2σ_uc² Exp(1): the median is ln 2 times the
    mean and the 95th percentile ln 20 times (up to the track spread, R_d²/3 of 2σ_uc²)."""
    sc = Scenario(detection_radius=50.0, track_pitch=100.0, sigma_uc=1500.0, scan_speed=200.0,
                  psd_shape="none", scan_radius=9000.0, max_scans=1)
    a = acqtime.acquisition_time(sc)
    assert a.median_s == pytest.approx(math.log(2) * a.ideal_mean_s, rel=5e-3)
    assert a.p95_s == pytest.approx(math.log(20) * a.ideal_mean_s, rel=5e-3)


def test_one_scan_misses_with_eq6_away_from_the_centre():
    """Targets far from the centre see tracks on both sides: the product of Eq. 4 over the
    passages averaged over the offset is Eq. 6's P_fail (σ, R_d of analytic.scales)."""
    sc = Scenario(**PRESETS["M1"], max_scans=1)
    sigma, rd = acqtime.analytic_jitter(sc)
    assert sigma == pytest.approx(analytic.scales(sc)["sigma_f_crit"])
    r = 2000.0 + np.linspace(0.0, sc.track_pitch, 4000, endpoint=False)
    _, q = acqtime.passages(sc, r, np.ones_like(r), sigma, rd, 8)
    assert np.prod(q, axis=1).mean() == pytest.approx(
        float(analytic.p_fail(sigma, rd, sc.track_pitch)), rel=1e-4)


def _brute_force(sc, n, seed):
    """Targets drawn at random, each passage's radial jitter drawn, re-scans played out."""
    rng = np.random.default_rng(seed)
    sp = Spiral.from_scenario(sc)
    sigma, rd = acqtime.analytic_jitter(sc)
    out = np.full(n, np.inf)
    x, y = rng.normal(0.0, sc.sigma_uc, (2, n))
    r, phi = np.hypot(x, y), np.mod(np.arctan2(y, x), 2 * math.pi)
    n_tracks = int(sp.theta_end / (2 * math.pi)) + 2
    for i in range(n):
        if r[i] > sc.r_max:
            continue
        theta = phi[i] + 2 * math.pi * np.arange(n_tracks)
        theta = theta[theta <= sp.theta_end]
        t_pass = np.concatenate([[0.0], sp.time_at(theta)])
        rho = np.concatenate([[0.0], sp.radius(theta)])
        for n_scan in range(sc.max_scans):
            hit = np.abs(r[i] - rho + rng.normal(0.0, sigma, rho.size)) < rd
            if sc.rescan_policy == "continue" and n_scan % 2:
                hit, times = hit[::-1], ((n_scan + 1) * sp.t_end - t_pass)[::-1]
            else:
                step = sp.t_end + (sc.reset_time if sc.rescan_policy == "restart" else 0.0)
                times = t_pass + n_scan * (step if sc.rescan_policy == "restart" else sp.t_end)
            if hit.any():
                out[i] = times[np.argmax(hit)]
                break
    return out


@pytest.mark.parametrize("policy, reset", [("restart", 0.3), ("continue", 0.0)])
def test_distribution_agrees_with_a_brute_force_simulation(policy, reset):
    """M2-like geometry with strong jitter (one scan misses ~20 %): the quadrature's
    P(acquired), mean and CDF agree with 4000 simulated targets within their sampling errors
    (3 standard errors; the CDF by the Dvoretzky–Kiefer–Wolfowitz bound at 99.9 %)."""
    sc = Scenario(**PRESETS["M2"], rescan_policy=policy, reset_time=reset, max_scans=4)
    a = acqtime.acquisition_time(sc)
    n = 4000
    t = _brute_force(sc, n, seed=7)
    acq = np.isfinite(t)
    p = acq.mean()
    assert abs(p - a.p_acquired) <= 3 * math.sqrt(a.p_acquired * (1 - a.p_acquired) / n) + 1e-9
    m = t[acq]
    assert abs(m.mean() - a.mean_s) <= 3 * m.std() / math.sqrt(m.size)
    eps = math.sqrt(math.log(2 / 1e-3) / (2 * n))  # DKW
    emp = np.searchsorted(np.sort(t), a.cdf_t, side="right") / n
    assert np.max(np.abs(emp - a.cdf)) <= eps
    assert a.p_miss_per_scan > 0.1  # the re-scans matter in this scenario


def test_restart_reset_time_adds_to_each_rescan():
    """Each miss costs one whole scan plus the reset time: the mean grows by
    E[misses] · T_reset, E[misses] = Σ_n P(first n scans miss) over the acquired targets."""
    base = Scenario(**PRESETS["M2"], max_scans=3)
    a0 = acqtime.acquisition_time(base)
    a1 = acqtime.acquisition_time(base.replace(reset_time=2.0))
    assert a1.p_acquired == pytest.approx(a0.p_acquired, abs=1e-12)
    assert a1.mean_s > a0.mean_s + 0.5 * a0.p_miss_per_scan * 2.0
    assert a1.first_scan_mean_s == pytest.approx(a0.first_scan_mean_s, rel=1e-12)


def test_first_scan_mean_agrees_with_the_monte_carlo_detection_times():
    """The engine (HSM, continuous time) records the first instant within R_d; the model the
    passage at the target's angle: they differ by less than one passage time 2R_d/γ. M2 with
    weak Lorentzian jitter, 2000 trials: agreement within 3 standard errors plus that bound."""
    sc = Scenario(**{**PRESETS["M2"], "lsd": 2.0}, max_scans=1)
    res = mc.run(sc, 2000, seed=3, executor="serial")
    a = acqtime.acquisition_time(sc)
    times = np.asarray(res.detection_times)
    bound = 2 * sc.detection_radius / sc.scan_speed
    assert abs(times.mean() - a.first_scan_mean_s) <= 3 * times.std() / math.sqrt(times.size) \
        + bound


def test_inward_drift_beyond_the_pitch_is_refused_with_the_allowed_range():
    """d = −100 µrad/rev at R0 = 1000 µrad is −458 µrad/rev at R_max = 4584 µrad: beyond the
    pitch, the beam no longer sweeps outwards there."""
    sc = Scenario(**PRESETS["M1"], drift_per_rev=-100.0, drift_radius=1000.0)
    with pytest.raises(ScenarioError, match=r"drift_per_rev = -100 .*allowed .*-44.29"):
        acqtime.acquisition_time(sc)


def test_inward_drift_delays_the_acquisition():
    """With the beam drifting inwards (d < 0) the target sees a smaller pitch D_t' = D_t + d:
    the beam's radius grows more slowly, so every target is reached later, and without jitter
    all are still found (D_t' + 2R_d > 0 everywhere)."""
    sc = Scenario(detection_radius=50.0, track_pitch=100.0, sigma_uc=1500.0, scan_speed=200.0,
                  psd_shape="none", scan_radius=9000.0, max_scans=1)
    a0 = acqtime.acquisition_time(sc)
    a1 = acqtime.acquisition_time(sc.replace(drift_per_rev=-20.0, drift_radius=9000.0))
    assert a1.mean_s > a0.mean_s  # beam drifting inwards: reaches the target later
    assert a1.p_acquired > 0.99


def _cli(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "linkacq", *args], capture_output=True,
                          text=True, timeout=120)


def test_cli_time_json_and_refusals():
    """``linkacq time`` as a subprocess: the JSON carries the distribution; a reset time with a
    policy that has none, and the time flags on another command, are errors naming them."""
    import json

    out = _cli("time", "--preset", "M2", "--max-scans", "3", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    lib = acqtime.acquisition_time(Scenario(**PRESETS["M2"], max_scans=3)).to_dict()
    assert d["mean_s"] == pytest.approx(lib["mean_s"], rel=1e-12)
    assert d["max_scans"] == 3 and len(d["cdf"]["t_s"]) == len(d["cdf"]["p"]) > 10
    assert all(a <= b for a, b in zip(d["cdf"]["p"], d["cdf"]["p"][1:]))  # a CDF
    bad = _cli("time", "--preset", "M1", "--rescan", "continue", "--reset-time", "3")
    assert bad.returncode == 2 and "--reset-time = 3 s does not apply" in bad.stderr
    assert "Traceback" not in bad.stderr
    other = _cli("analytic", "--preset", "M1", "--max-scans", "3")
    assert other.returncode == 2 and "--max-scans" in other.stderr
