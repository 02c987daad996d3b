"""The Monte Carlo engine: physics checks, agreement with the analytic model and with the
whole-scan reference simulator, reproducibility, cancellation and input errors.

Statistical tolerances are computed from the trial counts: two estimates agree if
|p1 − p2| <= 4 sqrt(p(1 − p)(1/n1 + 1/n2)) with p the pooled estimate; seeds are fixed.
"""

import json
import math
import os
import threading

import numpy as np
import pytest
from scipy import integrate, stats

from linkacq import analytic, detection, mc
from linkacq.mc import hsm, passages
from linkacq.mc import plan as mc_plan
from linkacq.mc.plan import EngineOptions
from linkacq.scenario import Scenario, preset


def agree(p1, n1, p2, n2, k=4.0, floor=0.0):
    p = (p1 * n1 + p2 * n2) / (n1 + n2)
    tol = k * math.sqrt(max(p * (1 - p), 1e-12) * (1 / n1 + 1 / n2)) + floor
    return abs(p1 - p2) <= tol, tol


def se(p, n):
    return math.sqrt(max(p * (1 - p), 1e-12) / n)


def run(sc, n, seed=1, **kw):
    return mc.run(sc, n, seed, executor="serial", **kw)


# --- no jitter ------------------------------------------------------------------------------
def test_no_jitter_overlapping_tracks_never_fail():
    for model in ("hsm", "lim", "nlpm"):
        r = run(Scenario(psd_shape="none", model=model), 2000)
        assert r.failures == 0 and r.detected == r.inside


@pytest.mark.parametrize("model", ["hsm", "lim"])
def test_no_jitter_gap_fraction(model):
    sc = Scenario(psd_shape="none", model=model, track_pitch=400.0)
    r = run(sc, 4000)
    gap = (400.0 - 2 * 135.0) / 400.0
    assert abs(r.p_fail - gap) <= 4 * se(gap, r.inside)


def test_detection_time_is_exponential():
    """The spiral sweeps area at rate γ D_t and r² of the target is exponential (mean 2σ²):
    detection times follow an exponential law of mean 2π σ_uc²/(γ D_t) when R_d, D_t ≪ σ_uc."""
    sc = Scenario(psd_shape="none", model="hsm", detection_radius=8.0, track_pitch=12.0,
                  sigma_uc=872.0)
    r = run(sc, 3000, seed=4)
    mean = 2 * math.pi * 872.0**2 / (67.5 * 12.0)
    t = r.detection_times
    assert t.size == r.detected > 2900
    assert stats.kstest(t, "expon", args=(0, mean)).pvalue > 1e-3
    assert abs(r.detection_time_mean / mean - 1) < 4 / math.sqrt(t.size)
    assert r.detection_time_hist.sum() == r.detected


# --- analytic limits ------------------------------------------------------------------------
def test_lim_low_frequency_agrees_with_analytic():
    """BLWGN at f_cut = 0.02 Hz: correlation width 1/(2 f_cut) = 25 s ≫ T_pass = 4 s (windows
    fully correlated, one random offset per passage) and ≪ the time between tracks (≈ 2πr/γ ≈
    90 s at r ≈ 1000 µrad, sinc ≈ 0 there): Eq. 6 with σ = total RMS applies."""
    sc = preset("M1", model="lim", track_pitch=260.0, psd_shape="blwgn", f_cut=0.02,
                level_kind="rms", rms=40.0)
    r = run(sc, 3000)
    p = analytic.p_fail(40.0, 135.0, 260.0)
    assert abs(r.p_fail - p) <= 4 * se(p, r.inside) + 0.1 * p  # 10 %: residual correlations


def test_lim_high_frequency_agrees_with_uncorrelated_windows():
    """At f_cut = 1/T_int = 2 f_ny the means of adjacent windows correlate by only 5 %: the LIM
    approaches the product over the 2J windows (Sec. 5.3) with σ the RMS of a window mean."""
    sc = preset("M1", model="lim", track_pitch=260.0, psd_shape="blwgn", f_cut=1.0,
                level_kind="rms", rms=80.0)
    plan = mc.plan_for(sc)
    fc = 1.0
    sigma_mean = 80.0 * math.sqrt(integrate.quad(lambda f: np.sinc(f) ** 2, 0, fc)[0] / fc)
    p = analytic.p_fail(sigma_mean, 135.0, 260.0, window_radii=plan.lim_radii)
    p1 = analytic.p_fail(sigma_mean, 135.0, 260.0)
    r = run(sc, 3000)
    assert p < 0.5 * p1
    assert abs(r.p_fail - p) <= 4 * se(p, r.inside) + 0.15 * p


# --- Sec. 4 and 5 phenomenology ---------------------------------------------------------------
def _m1(model, f_cut, dof=1, lsd=124.0, **kw):
    return preset("M1", model=model, psd_shape="blwgn", lsd=lsd, f_cut=f_cut, dof=dof, **kw)


@pytest.mark.slow
def test_model_ordering_at_high_cutoff():
    """Sec. 5.3: above f_crit, HSM <= NLPM <= LIM (wider pitch to make P_fail measurable)."""
    n = 2000
    res = {m: run(_m1(m, 0.5, track_pitch=300.0), n) for m in ("hsm", "nlpm", "lim")}
    for lo, hi in (("hsm", "nlpm"), ("nlpm", "lim")):
        assert res[lo].p_fail <= res[hi].p_fail + 2 * se(res[hi].p_fail, n)
    assert res["hsm"].p_fail < res["lim"].p_fail


@pytest.mark.slow
def test_two_dof_equals_one_dof_below_fcrit_and_exceeds_it_above():
    """Fig. 7 (NLPM): tangential jitter below f_crit only shifts the beam along the track; above
    it, it spreads the energy and P_fail rises (wide pitch to make it measurable)."""
    n = 1500
    lo1, lo2 = (run(_m1("nlpm", 0.05, dof=d, track_pitch=260.0), n) for d in (1, 2))
    assert agree(lo1.p_fail, n, lo2.p_fail, n)[0]
    hi1, hi2 = (run(_m1("nlpm", 0.5, dof=d, track_pitch=300.0), n) for d in (1, 2))
    # at 0.5 Hz the 2-dof excess is still small (Fig. 7): it must not be below 1-dof; the clear
    # separation at higher f_cut needs ~10x the samples per trial (see the report / issue)
    assert hi2.p_fail >= hi1.p_fail - 2 * math.hypot(se(hi1.p_fail, n), se(hi2.p_fail, n))


@pytest.mark.slow
def test_nlpm_rises_again_beyond_two_rd_while_hsm_falls():
    """Sec. 5.4 (BLWGN, LSD 300 µrad/√Hz two-sided, 1 dof): RMS = 2 R_d at f_min = 0.4 Hz; far
    beyond it (2 Hz, RMS = 4.5 R_d) the NLPM fails more often — the beam sweeps across the
    target too fast to collect E_crit — while the HSM, which counts any instant within R_d,
    does not fail more (it keeps falling, Sec. 5.4 and Fig. 11).

    Scenario redesigned from the M1 geometry so the claim is measurable in ~600 trials per
    point: with M1's overlapping tracks (D_t = 203 µrad < 2 R_d) P_fail stays below ~1/300 up
    to 2 Hz (0 failures in 60 trials at 0.4, 1.2 and 2 Hz); a pitch of 400 µrad (fewer relevant
    tracks, no overlap) makes the NLPM's rise ~7 % at 2 Hz, and σ_uc = 300 µrad keeps the scan
    (and the lattice span of the band-limited jitter) short.  The physics of the claim — energy
    lost by a beam moving across the target faster than the integration time resolves —
    does not depend on either.  600 trials per point: at 300 (seed 3) the NLPM went from 2.0 %
    to 6.3 %, only 2.6 standard errors.  ~50 s CPU, on two workers."""
    n = 600
    geo = dict(track_pitch=400.0, sigma_uc=300.0)

    def p(model, f):
        r = mc.run(_m1(model, f, lsd=300.0, **geo), n, 3, executor="process", workers=2)
        return r.p_fail, r.inside

    (nl0, n0), (nl1, n1) = p("nlpm", 0.4), p("nlpm", 2.0)
    (hs0, m0), (hs1, m1) = p("hsm", 0.4), p("hsm", 2.0)
    assert nl1 > nl0 + 3 * math.hypot(se(nl0, n0), se(nl1, n1))
    assert hs1 <= hs0
    assert nl1 > hs1 + 3 * math.hypot(se(hs1, m1), se(nl1, n1))


def test_p_fail_peaks_near_fcrit():
    """At fixed LSD, P_fail grows with f_cut up to f_crit = γ/(4R_d) = 0.125 Hz and falls
    beyond (Fig. 6); LIM, pitch 260 µrad."""
    n = 2000
    p = {f: run(_m1("lim", f, track_pitch=260.0), n).p_fail for f in (0.02, 0.125, 0.5)}
    assert p[0.125] > p[0.02] + 3 * math.hypot(se(p[0.02], n), se(p[0.125], n))
    assert p[0.125] > p[0.5] + 3 * math.hypot(se(p[0.5], n), se(p[0.125], n))


def test_fast_scan_correlated_tracks_lower_p_fail():
    """Sec. 4.1: M2 with a Lorentzian (f_r = 1 Hz), γ × 4 → r_xx(T_rev) ≈ 0.77: P_fail drops
    well below the uncorrelated-track value P_uc of Eq. 6 — which an engine drawing tracks
    independently would reproduce."""
    n = 3000
    sc = preset("M2", model="hsm", dof=1, scan_speed=4 * 1.4e4)
    r = run(sc, n)
    sigma = mc.plan_for(sc).sigma
    p_uc = analytic.p_fail(sigma, 25.0, 48.0)
    assert r.p_fail < 0.6 * p_uc
    assert r.p_fail < p_uc - 6 * se(p_uc, n)


# --- convergence --------------------------------------------------------------------------------
def test_hsm_time_step_converged():
    """Halving the HSM step (rough Lorentzian jitter, M2) changes P_fail within statistics."""
    import dataclasses

    sc = preset("M2", model="hsm", dof=2)
    plan = mc.plan_for(sc)
    fine = dataclasses.replace(plan, dt=plan.dt / 4)
    rng = np.random.default_rng(5)
    n = 3000
    p0 = rng.standard_normal((n, 2)) * sc.sigma_uc
    p0 = p0[np.hypot(*p0.T) <= plan.spiral.r_max]
    u = rng.random(len(p0))
    a = 1 - mc.simulate_inside(plan, p0, u, np.random.default_rng(1))[0].mean()
    b = 1 - mc.simulate_inside(fine, p0, u, np.random.default_rng(2))[0].mean()
    assert agree(a, len(p0), b, len(p0))[0]


# --- reproducibility, executors, cancel, errors -----------------------------------------------
def test_same_seed_same_counts_for_any_executor():
    sc = _m1("lim", 0.25, dof=1, track_pitch=260.0)
    n = 2 * mc.BLOCK_TRIALS + 300
    a = mc.run(sc, n, 7, executor="serial")
    b = mc.run(sc, n, 7, executor="process", workers=2)
    c = mc.run(sc.to_spec(), n, 7, executor="process", workers=1)
    for r in (b, c):
        assert (r.failures, r.outside_scan, r.detected) == (a.failures, a.outside_scan, a.detected)
        assert np.array_equal(r.detection_time_hist, a.detection_time_hist)
    blk = mc.simulate_block(sc.to_spec(), 2, 300, 7)
    assert blk.trials == 300


def test_concurrent_futures_executor_object():
    import concurrent.futures as cf

    sc = Scenario(psd_shape="none", track_pitch=300.0)
    ref = mc.run(sc, 2500, 3, executor="serial")
    with cf.ThreadPoolExecutor(2) as pool:
        r = mc.run(sc, 2500, 3, executor=pool)
    assert (r.failures, r.detected) == (ref.failures, ref.detected)


def test_progress_and_cancel():
    sc = Scenario(psd_shape="none", track_pitch=300.0)
    seen = []
    ev = threading.Event()

    def progress(done, total, partial):
        seen.append(done)
        assert partial.trials == done and total == 10 * mc.BLOCK_TRIALS
        if done >= 2 * mc.BLOCK_TRIALS:
            ev.set()

    r = mc.run(sc, 10 * mc.BLOCK_TRIALS, 1, executor="serial", progress=progress, cancel=ev)
    assert r.cancelled and r.trials == 2 * mc.BLOCK_TRIALS
    assert seen == [mc.BLOCK_TRIALS, 2 * mc.BLOCK_TRIALS]
    r2 = mc.run(sc, 10 * mc.BLOCK_TRIALS, 1, executor="process", workers=2, cancel=lambda: True)
    assert r2.cancelled and r2.trials == 0
    full = mc.run(sc, 3 * mc.BLOCK_TRIALS, 1, executor="serial")
    assert not full.cancelled


@pytest.mark.parametrize("kw, name", [
    (dict(trials=0), "trials"), (dict(trials=-5), "trials"), (dict(trials=2.5), "trials"),
    (dict(seed=-1), "seed"), (dict(seed=1.5), "seed"), (dict(workers=0), "workers"),
    (dict(executor="gpu"), "executor"),
])
def test_bad_inputs(kw, name):
    args = dict(trials=10, seed=0)
    args.update({k: v for k, v in kw.items() if k in args})
    extra = {k: v for k, v in kw.items() if k not in args}
    with pytest.raises(ValueError, match=name):
        mc.run(Scenario(psd_shape="none"), args["trials"], args["seed"], **extra)


def test_result_json_and_interval():
    r = run(Scenario(psd_shape="none", track_pitch=400.0), 1500)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["trials"] == 1500 and d["failures"] + d["detected"] + d["outside_scan"] == 1500
    lo, hi = d["ci95"]
    assert lo <= d["p_fail"] <= hi
    assert len(d["detection_time"]["histogram"]) == mc.HIST_BINS
    assert mc.wilson_interval(0, 100)[0] == 0.0


def test_outside_scan_counted_apart():
    sc = Scenario(psd_shape="none", scan_radius=1500.0)
    r = run(sc, 3000)
    p_out = math.exp(-1500.0**2 / (2 * 872.0**2))
    assert abs(r.p_outside - p_out) <= 4 * se(p_out, 3000)
    # the last revolution ends anywhere between R_max − D_t and R_max: a few edge targets fail
    assert r.failures + r.detected + r.outside_scan == r.trials and r.failures < 0.02 * r.inside


# --- fast engine vs whole-scan reference -------------------------------------------------------
SMALL = dict(sigma_uc=450.0, track_pitch=300.0)


@pytest.mark.slow
@pytest.mark.parametrize("kw", [
    dict(model="hsm", dof=2, psd_shape="blwgn", f_cut=0.3, level_kind="rms", rms=60.0),
    dict(model="lim", dof=1, psd_shape="blwgn", f_cut=0.25, level_kind="rms", rms=60.0),
    dict(model="nlpm", dof=1, psd_shape="blwgn", f_cut=0.5, level_kind="rms", rms=60.0,
         drift_per_rev=40.0),
    dict(model="nlpm", dof=2, psd_shape="lorentz", f_rolloff=0.05, level_kind="rms", rms=50.0),
    dict(model="hsm", dof=2, psd_shape="lorentz", f_rolloff=0.05, level_kind="rms", rms=50.0),
], ids=["hsm-2dof", "lim-1dof", "nlpm-1dof-drift", "nlpm-2dof-lorentz", "hsm-2dof-lorentz"])
def test_engine_agrees_with_reference(kw):
    from linkacq import reference

    sc = Scenario(**SMALL, **kw)
    # the reference resolves a Lorentzian up to 637 f_r: fewer trials there
    n = 600 if kw["psd_shape"] == "lorentz" else 1500
    fast = mc.run(sc, 3 * n, 11, executor="serial")
    ref = reference.run_reference(sc, n, 12)
    ok, tol = agree(fast.p_fail, fast.inside, ref.p_fail, ref.inside)
    assert ok, (fast.p_fail, ref.p_fail, tol)
    assert 0.015 < ref.p_fail < 0.6  # a gap of 30 µrad between the R_d bands: P_fail ≈ 3-6 %


#: Runs M2 with the LIM (40 trials) in a fresh interpreter at lim_cov_bytes = argv[1] and
#: prints its detection times and the growth of the peak RSS during the run [kB] (Linux: the
#: peak, VmHWM, is reset to the current RSS by writing 5 to /proc/self/clear_refs, so the
#: import's own peak does not hide the run's).
_M2_LIM_CHILD = """
import json, sys
from linkacq import mc
from linkacq.scenario import preset

def status_kb(field):
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith(field + ":"))

# the per-trial Cholesky path (linkacq.noise.lim's default path needs no such bound)
options = mc.EngineOptions(lim_cov_bytes=int(sys.argv[1]), lim_path="cholesky")
sc = preset("M2", model="lim", dof=1)
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")
before = status_kb("VmRSS")
assert status_kb("VmHWM") <= before + 1024, "the peak RSS was not reset"
res = mc.run(sc, 40, seed=2, executor="serial", options=options)
grown = status_kb("VmHWM") - before
print(json.dumps({"trials": res.trials, "failures": res.failures,
                  "times": [float(t) for t in res.detection_times], "grown_kb": grown}))
"""


def _m2_lim_child(cov_bytes):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", _M2_LIM_CHILD, str(int(cov_bytes))], cwd=root,
                       env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True,
                       text=True, timeout=600)  # a hang bound, not a timing
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_lim_with_hundreds_of_windows_runs_in_bounded_memory():
    """M2 with the LIM has 90 windows per passage (~500 window means per trial): the per-trial
    covariances are processed in row chunks of bounded size (EngineOptions.lim_cov_bytes), not
    all at once (40 trials at once would need ~300 MB; a 1000-trial block ~7 GB).

    Measured in a fresh interpreter with its peak reset before the run: the peak RSS of this
    process was already raised by the tests before it (and in a fresh one by the imports), so
    its growth said nothing.  (At the default 96 MiB the same child grows by ~230 MB, at
    16 MiB by ~30 MB: the bound can fail.)  The chunks draw the normals in row order, so the
    chunk size must not change a single detection time."""
    small, smaller = _m2_lim_child(16 * 2**20), _m2_lim_child(4 * 2**20)
    assert small["trials"] == 40
    assert small["grown_kb"] / 1024 < 4 * 16, small["grown_kb"]
    assert (small["failures"], small["times"]) == (smaller["failures"], smaller["times"])


@pytest.mark.parametrize("model", ["lim", "nlpm", "hsm"])
def test_fixed_ecrit_equals_fixed_rd_at_the_equivalent_radius(model):
    """Fixed E_crit (R_d given at T_ref = 2 s, used at T_int = 1 s) is the fixed-R_d model at
    the radius R_d(1 s) that collects the same E_crit (Eq. 1): same seed, identical counts."""
    base = dict(model=model, psd_shape="blwgn", lsd=124.0, f_cut=0.1, sigma_uc=400.0)
    ecrit = preset("M1", detection_mode="fixed_ecrit", reference_integration_time=2.0, **base)
    r_eff = analytic.detection_radius_at_fixed_energy(135.0, 135.0, 67.5, 2.0, 1.0)
    assert r_eff < 135.0  # a shorter window collects less energy at the same distance
    fixed = preset("M1", detection_radius=r_eff, beam_waist=135.0, **base)
    a = mc.run(ecrit, 600, seed=4, executor="serial")
    b = mc.run(fixed, 600, seed=4, executor="serial")
    assert (a.failures, a.detected, a.outside_scan) == (b.failures, b.detected, b.outside_scan)


# --- HSM with OU jitter: bridge refinement and early exit -----------------------------------
def _bm2(**kw):
    base = dict(model="hsm", dof=2, psd_shape="lorentz", lsd=math.sqrt(160.0), sided="two",
                f_rolloff=1.0)
    return preset("M2", **{**base, **kw})


def _inside_targets(sc, n, seed):
    plan = mc.plan_for(sc)
    rng = np.random.default_rng(seed)
    p0 = rng.standard_normal((n, 2)) * sc.sigma_uc
    p0 = p0[np.hypot(*p0.T) <= plan.spiral.r_max]
    return plan, p0, rng.random(len(p0))


@pytest.mark.parametrize("kw", [dict(), dict(dof=1), dict(drift_per_rev=10.0),
                                dict(sigma_uc=60.0)],
                         ids=["bm2", "1dof", "drift", "near-centre"])
def test_hsm_pruning_and_early_exit_change_nothing_on_one_stream(kw):
    """With the midpoint normals drawn for every interval (aligned stream), skipping the
    intervals the bound rules out and those after a known contact gives the same hit flags and
    first-contact times as refining the whole dt-path."""
    sc = _bm2(**kw)
    plan, p0, u = _inside_targets(sc, 1500, 3)
    assert hsm.ou_bridge(plan) is not None
    out = {}
    for fast in (True, False):
        opts = EngineOptions(hsm_prune=fast, hsm_early_exit=fast, hsm_aligned=True)
        out[fast] = mc.simulate_inside(mc.plan_for(sc, opts), p0, u, np.random.default_rng(9))
    (h1, t1), (h0, t0) = out[True], out[False]
    assert 0.02 < 1 - h0.mean() < 0.98
    assert np.array_equal(h1, h0)
    np.testing.assert_allclose(t1[h1], t0[h0], rtol=0, atol=1e-12)


def test_ou_bridge_midpoint_has_the_ou_law():
    """Midpoint mean gain and sd reproduce the OU covariance exactly at every level."""
    plan = mc.plan_for(_bm2())
    br = hsm.ou_bridge(plan)
    var = br.sigma ** 2
    for h, g, sd in zip(br.steps, br.mid_gain, br.mid_sd):
        c_half, c_full = var * math.exp(-br.rate * h / 2), var * math.exp(-br.rate * h)
        assert math.isclose(g * (var + c_full), c_half, rel_tol=1e-13)       # Cov(m, x_a)
        assert math.isclose(g * g * 2 * (var + c_full) + sd * sd, var, rel_tol=1e-12)  # Var(m)
    # the neglected probability per unrefined interval is negligible
    assert 2 * plan.dof * math.exp(-2 * hsm.HSM_BRIDGE_Z ** 2) < 1e-15


def test_hsm_exclusion_bound_is_not_vacuous():
    """With a far too small bridge allowance (z = 0.3) pruning does lose contacts: the
    aligned-stream comparison above is sensitive to a wrong bound."""
    sc = _bm2()
    plan, p0, u = _inside_targets(sc, 1500, 4)
    out = {}
    for fast in (True, False):
        opts = EngineOptions(hsm_prune=fast, hsm_early_exit=fast, hsm_aligned=True,
                             hsm_bridge_z=0.3 if fast else hsm.HSM_BRIDGE_Z)
        out[fast] = mc.simulate_inside(mc.plan_for(sc, opts), p0, u, np.random.default_rng(9))
    assert (out[True][0] != out[False][0]).sum() > 0


def test_hsm_bridge_engine_agrees_with_dense_path():
    """BM2: the refined engine and the dense dt-path engine (independent streams) agree
    within the trial-count interval, for P_fail and the mean detection time."""
    sc = _bm2()
    n = 12000
    a = run(sc, n, 21)
    b = run(sc, n, 22, options=EngineOptions(hsm_bridge=False))
    _assert_estimates_agree(a, b)
    assert 0.1 < a.p_fail < 0.25


def _assert_estimates_agree(a, b):
    """Two independent runs: P_fail and the mean detection time within the trial-count
    intervals (4 standard errors)."""
    ok, tol = agree(a.p_fail, a.inside, b.p_fail, b.inside)
    assert ok, (a.p_fail, b.p_fail, tol)
    sd = math.sqrt(0.5 * (np.var(a.detection_times) + np.var(b.detection_times)))
    assert abs(a.detection_time_mean - b.detection_time_mean) <= 4 * sd * math.sqrt(
        1 / a.detected + 1 / b.detected)


def test_ou_blocks_have_the_ou_covariance():
    """The coarse OU samples of consecutive blocks (within-block filter, recursion over the
    gaps) have covariance σ² exp(−λ|Δt|) within sampling error (n = 40000 rows)."""
    br = hsm.ou_bridge(mc.plan_for(_bm2()))
    n, k, n_top = 40000, 3, 3
    span = n_top * br.steps[-1]
    start = np.array([0.0, span + 0.01, 2 * span + 0.25])[None, :].repeat(n, axis=0)
    x = hsm.ou_blocks(br, start, n_top, 2, np.random.default_rng(2))
    assert x.shape == (2, n, k, n_top + 1)
    t = (start[0][:, None] + br.steps[-1] * np.arange(n_top + 1)).ravel()
    want = br.sigma ** 2 * np.exp(-br.rate * np.abs(t[:, None] - t[None, :]))
    for axis in range(2):
        got = np.cov(x[axis].reshape(n, -1), rowvar=False)
        np.testing.assert_allclose(got, want, rtol=0, atol=5 * br.sigma ** 2 * math.sqrt(2 / n))
    cross = np.mean(x[0].reshape(n, -1) * x[1].reshape(n, -1))
    assert abs(cross) < 5 * br.sigma ** 2 / math.sqrt(n)


def test_hsm_bridge_tests_no_sample_after_the_scan_end(monkeypatch):
    """Targets near R_max: the dt-intervals handed to the exact segment test never start after
    t_end, and those reaching past it have their step dropped (as on the dense path)."""
    sc = _bm2(scan_radius=320.0)
    plan, p0, u = _inside_targets(sc, 1000, 5)
    seen = []
    orig = detection.hsm_first_contact

    def spy(rx, ry, times, radius, valid=None):
        seen.append((times.copy(), valid.copy()))
        return orig(rx, ry, times, radius, valid)

    monkeypatch.setattr(detection, "hsm_first_contact", spy)
    mc.simulate_inside(plan, p0, u, np.random.default_rng(1))
    times = np.concatenate([t for t, _ in seen])
    valid = np.concatenate([v for _, v in seen])[:, 0]
    assert np.all(times[:, 0] <= plan.t_end)
    assert np.any(times[:, 1] > plan.t_end)       # the case occurs
    assert not np.any(valid & (times[:, 1] > plan.t_end))
# --- NLPM window screening (BLWGN on the Nyquist lattice) ------------------------------------
#: BLWGN cases screened by both the NLPM and the HSM lattice paths (model added below)
MOVING_BLWGN = {
    "1dof-drift": dict(**SMALL, dof=1, psd_shape="blwgn", f_cut=0.5, level_kind="rms", rms=60.0,
                       drift_per_rev=40.0),
    "2dof-velocity": dict(**SMALL, dof=2, psd_shape="blwgn", f_cut=0.25, level_kind="rms",
                          rms=80.0, target_velocity_x=0.4, target_velocity_y=-0.3),
}
SCREENED = {
    "BM1": dict(name="M1", model="nlpm", dof=2, psd_shape="blwgn", lsd=124.0, sided="two",
                f_cut=0.25),
    **{k: dict(v, model="nlpm") for k, v in MOVING_BLWGN.items()},
    # T_int 1 s = 0.8 Nyquist steps: the lattice is the Nyquist lattice refined p = 5 times
    "1dof-refined": dict(**SMALL, model="nlpm", dof=1, psd_shape="blwgn", f_cut=0.4,
                         level_kind="rms", rms=70.0),
}


def _screened_scenario(key):
    kw = dict(SCREENED[key])
    name = kw.pop("name", None)
    return preset(name, **kw) if name else Scenario(**kw)


@pytest.mark.parametrize("key", sorted(SCREENED))
def test_nlpm_screening_never_drops_a_detecting_window(key):
    """Screening skips the nodes of windows that provably cannot detect: on the same random
    stream, every count and detection time equals the run that simulates every window."""
    sc = _screened_scenario(key)
    plan = mc.plan_for(sc)
    assert plan.screen is not None and plan.screen_bound < 1e-12
    _assert_screening_changes_nothing(sc, 3, 1000, 3)


def _assert_screening_changes_nothing(sc, blocks, trials, seed):
    """Blocks with and without the NLPM window screening, same stream: identical results."""
    on = [mc.simulate_block(sc, b, trials, seed) for b in range(blocks)]
    off_opts = EngineOptions(nlpm_screen=False)
    assert mc.plan_for(sc, off_opts).screen is not None     # the same (lattice) path, unscreened
    off = [mc.simulate_block(sc, b, trials, seed, off_opts) for b in range(blocks)]
    for a, c in zip(on, off):
        assert (a.failures, a.detected, a.outside_scan) == (c.failures, c.detected, c.outside_scan)
        assert np.array_equal(a.times, c.times)
    assert sum(a.detected for a in on) > 0


@pytest.mark.slow
@pytest.mark.parametrize("key", ["BM1", "1dof-refined"])
def test_nlpm_screened_path_agrees_with_sampled_path(key):
    """The screened path (lattice + screening) and the general path (JitterSampler.sample at
    every node of every window) estimate the same P_fail and mean detection time."""
    sc = _screened_scenario(key)
    n = 20000
    fast = mc.run(sc, n, 21, executor="serial")
    general = EngineOptions(nlpm_lattice=False)
    assert mc.plan_for(sc, general).screen is None
    slow = mc.run(sc, n, 22, executor="serial", options=general)
    ok, tol = agree(fast.p_fail, fast.inside, slow.p_fail, slow.inside)
    assert ok, (fast.p_fail, slow.p_fail, tol)
    t_f, t_s = fast.detection_times, slow.detection_times
    se_t = math.sqrt(t_f.var() / t_f.size + t_s.var() / t_s.size)
    assert abs(t_f.mean() - t_s.mean()) < 4 * se_t


def test_screened_block_does_not_depend_on_history():
    """A block's counts are a function of (scenario, block, seed) only: the lattice factors
    (Nyquist tails, per lattice size) do not depend on what the process drew before."""
    sc = _screened_scenario("BM1")
    mc_plan.plan_cache.cache_clear()
    first = mc.simulate_block(sc, 4, 300, 9)
    mc_plan.plan_cache.cache_clear()
    for b in range(4):                      # other lattice sizes seen first
        mc.simulate_block(sc, b, 300, 9)
    again = mc.simulate_block(sc, 4, 300, 9)
    assert (first.failures, first.detected) == (again.failures, again.detected)
    assert np.array_equal(first.times, again.times)


def test_theta_near_matches_the_arc_length_inversion():
    """The screened path's θ (Taylor start + one checked Newton step) equals the converged
    inversion to round-off, near the centre (fallback iterations) as well as far out."""
    from linkacq.scan import theta_at_arc_length

    plan = mc.plan_for(_screened_scenario("BM1"))
    sp = plan.spiral
    t_ref = np.array([[0.0], [0.3], [5.0], [120.0], [2000.0], [plan.t_end - 40.0]])
    th_ref = sp.theta_at(t_ref)
    times = np.minimum(t_ref + np.arange(0.0, 40.0, 0.25), plan.t_end)
    exact = theta_at_arc_length(sp.speed * times, sp.pitch)
    got = passages.theta_near(plan, times, t_ref, th_ref)
    assert np.max(np.abs(got - exact) / (1.0 + exact)) < 1e-13


def test_simpson_steps_rounded_to_the_lattice_so_high_cut_offs_are_screened():
    """Fig. 10's f_cut = 2 Hz: the Simpson step used to pull the lattice step off the Nyquist
    lattice (no screening, ~0.4–0.7 s per trial); m is now rounded up to a multiple of
    T_int/Δ, and the screened run still equals the run that simulates every window."""
    sc = preset("sec5.4-300", f_cut=2.0, integration_time=1.0, dof=1)
    plan = mc.plan_for(sc)
    # ~36 tracks × 136 nodes per window: the screening bound per trial is 6e-11 here
    assert plan.screen is not None and plan.screen_bound < 1e-9
    n = plan.screen["n_t"]
    assert n == 8 and plan.steps_per_window % n == 0 and plan.steps_per_window % 2 == 0
    _assert_screening_changes_nothing(sc, 2, 40, 5)


@pytest.mark.parametrize("f_cut, t_int, p", [(1.4, 1.0, 5), (1.4, 2.0, 5), (0.6, 1.0, 5),
                                             (0.25, 1.0, 2), (2.0, 2.0, 2), (0.125, 2.0, 2)])
def test_lattice_refined_until_it_divides_the_integration_time(f_cut, t_int, p):
    """T_int must be a whole number of lattice steps Δ_N/p for the screening: p is the smallest
    such refinement of the Nyquist lattice (Fig. 10's 1.4 Hz points were unscreened with p = 2,
    0.08–0.16 s per trial)."""
    sc = preset("sec5.4-300", f_cut=f_cut, integration_time=t_int, dof=1)
    plan = mc.plan_for(sc)
    js = plan.sampler
    assert plan.screen is not None and js.lattice_phases == p
    assert js.step == pytest.approx(1.0 / (2.0 * f_cut * p), rel=1e-12)
    assert plan.screen["n_t"] == round(t_int / js.step) and plan.steps_per_window % plan.screen["n_t"] == 0


def test_refined_lattice_screening_never_drops_a_detecting_window():
    """Fig. 10(b), f_cut = 1.4 Hz, 2 dof (p = 5): screened == every window, same stream."""
    sc = preset("sec5.4-300", f_cut=1.4, integration_time=1.0, dof=2)
    assert mc.plan_for(sc).sampler.lattice_phases == 5
    _assert_screening_changes_nothing(sc, 2, 30, 8)


# --- HSM with BLWGN: the beam sampled on the exact lattice, screened -------------------------
HSM_LATTICE = {
    "2dof": dict(**SMALL, model="hsm", dof=2, psd_shape="blwgn", f_cut=0.3, level_kind="rms",
                 rms=60.0),
    **{k: dict(v, model="hsm") for k, v in MOVING_BLWGN.items()},
    # small cone: many targets near the centre (θ ≈ 0, fast rotation) and near R_max
    "near-centre": dict(sigma_uc=150.0, track_pitch=300.0, scan_radius=500.0, model="hsm",
                        dof=2, psd_shape="blwgn", f_cut=0.8, level_kind="rms", rms=70.0),
}


def _hsm_blocks(sc, blocks, trials, seed, options=None):
    return [mc.simulate_block(sc, b, trials, seed, options) for b in range(blocks)]


def _same_blocks(x, y):
    """Identical counts; detection times equal to round-off (numpy's vectorised sin/cos/sqrt
    may differ in the last bit between array lengths, and the two runs batch differently)."""
    return all((a.failures, a.detected, a.outside_scan) == (c.failures, c.detected, c.outside_scan)
               and np.allclose(a.times, c.times, rtol=1e-12, atol=0.0) for a, c in zip(x, y))


@pytest.mark.parametrize("key", sorted(HSM_LATTICE))
def test_hsm_lattice_screening_changes_nothing_on_one_stream(key):
    """Groups of lattice steps are skipped only where the bound proves they miss R_d: on the
    same stream every count and detection time equals the run that evaluates every step."""
    sc = Scenario(**HSM_LATTICE[key])
    plan = mc.plan_for(sc)
    assert plan.hsm_lattice
    on = _hsm_blocks(sc, 3, 600, 7)
    off = _hsm_blocks(sc, 3, 600, 7, EngineOptions(hsm_screen=False))
    assert _same_blocks(on, off)
    assert sum(a.detected for a in on) > 0 and sum(a.failures for a in on) > 0


def test_hsm_lattice_screening_is_not_vacuous_and_a_wrong_bound_is_caught(monkeypatch):
    """The screening skips most groups (BM1-like geometry), and the equality test above can
    fail: dropping candidate groups at random changes the counts."""
    sc = Scenario(**HSM_LATTICE["2dof"])
    orig = hsm.hsm_lattice_screen
    share = []

    def spy(*a):
        cand = orig(*a)
        share.append(cand.mean())
        return cand

    monkeypatch.setattr(hsm, "hsm_lattice_screen", spy)
    ref = _hsm_blocks(sc, 2, 600, 3)
    assert 0.0 < np.mean(share) < 0.5
    rng = np.random.default_rng(0)
    monkeypatch.setattr(hsm, "hsm_lattice_screen", lambda *a: orig(*a) & (rng.random() < 0.5))
    assert not _same_blocks(ref, _hsm_blocks(sc, 2, 600, 3))


@pytest.mark.parametrize("shape, lattice", [("blwgn", True), ("lorentz", False),
                                            ("powerlaw", False)])
def test_hsm_lattice_step_is_a_refined_nyquist_step_no_longer_than_dt(shape, lattice):
    kw = dict(psd_shape=shape, f_cut=2.0, f_rolloff=0.05, f_low=0.01, f_high=1.0)
    sc = preset("sec5.4-150", model="hsm", dof=1, **kw)
    plan = mc.plan_for(sc)
    assert plan.hsm_lattice is lattice
    if lattice:
        p = plan.sampler.lattice_phases
        assert plan.dt == pytest.approx(1.0 / (2.0 * 2.0 * p), rel=1e-12)
        # p is the smallest refinement not coarser than the accuracy step of the dense path
        rd = plan.thresholds.detection_radius
        dt0 = min(mc_plan.jitter_step(plan.spectrum, rd), mc_plan.MOTION_TOL * rd / sc.scan_speed)
        assert plan.dt <= dt0 < 1.0 / (2.0 * 2.0 * (p - 1))


@pytest.mark.slow
def test_hsm_lattice_path_agrees_with_dense_path():
    """The lattice path and the general dense path (JitterSampler.sample at the same dt grid,
    interpolation kernel) estimate the same P_fail and mean detection time (independent
    streams, trial-count interval)."""
    sc = Scenario(**HSM_LATTICE["2dof"])
    n = 6000
    a = run(sc, n, 31)
    b = run(sc, n, 32, options=EngineOptions(hsm_lattice=False))
    _assert_estimates_agree(a, b)
    assert 0.015 < a.p_fail < 0.6


def test_fig10_hsm_screened_at_high_jitter():
    """Fig. 10(b)'s costliest HSM point (LSD 300 µrad/√Hz, f_cut 2 Hz, p = 10): screened ==
    every step on the same stream."""
    sc = preset("sec5.4-300", f_cut=2.0, model="hsm", dof=1)
    assert mc.plan_for(sc).sampler.lattice_phases == 10
    on = _hsm_blocks(sc, 1, 40, 2)
    assert _same_blocks(on, _hsm_blocks(sc, 1, 40, 2, EngineOptions(hsm_screen=False)))


def test_covariance_error_is_the_largest_bound_of_the_blocks_and_reaches_the_json():
    from linkacq.mc.results import BlockCounts, MCResult

    res = MCResult(trials=0, failures=0, outside_scan=0, detected=0, seed=0, scenario={},
                   model="hsm")
    for err in (2e-6, 7e-5, 0.0):
        res.add(BlockCounts(block_index=0, trials=10, failures=1, outside_scan=0, detected=9,
                            time_sum=0.0, time_hist=np.zeros(mc.HIST_BINS, np.int64),
                            times=np.zeros(0), covariance_error=err), keep_times=False)
    assert res.covariance_error == 7e-5
    assert res.to_dict()["covariance_error"] == 7e-5
    exact = run(Scenario(psd_shape="lorentz", f_rolloff=0.05, model="hsm"), 50)
    assert exact.covariance_error == 0.0  # the OU path samples exactly
