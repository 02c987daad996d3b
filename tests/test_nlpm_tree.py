"""NLPM with OU (Lorentzian) jitter by bounded bridge refinement (linkacq.mc.nlpm_tree, issue 14).

Three kinds of checks:

* completion: every node the tree left undrawn is drawn afterwards from the exact OU bridge of
  its drawn neighbours, giving a dense path with the dense path's law; the dense NLPM on it
  (every Simpson node, ``detection.window_energies``) must give the tree's hit flags and
  detection times exactly — the screening changed no decision;
* the interval bound itself, at a small z where it must fail often: the measured rate of
  violations must not exceed the claimed 2 dof exp(−2 z²) (plus 4 binomial standard errors);
* statistics: tree vs the dense path (`NLPM_TREE` off) and vs the whole-scan reference, within
  4 standard errors of the difference (test_montecarlo.agree), 1 and 2 dof, long (M1-like) and
  short (M2) windows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from linkacq import detection, mc
from linkacq.mc import nlpm_tree
from linkacq.mc.hsm import ou_bridge_constants
from linkacq.mc.passages import relative, theta_at
from linkacq.scenario import Scenario, preset

from test_montecarlo import agree

SMALL = dict(sigma_uc=450.0, track_pitch=300.0)
LORENTZ = dict(model="nlpm", psd_shape="lorentz", f_rolloff=0.05, level_kind="rms", rms=60.0)
CASES = {
    "small-2dof": lambda: Scenario(**SMALL, **LORENTZ, dof=2),
    "small-1dof": lambda: Scenario(**SMALL, **LORENTZ, dof=1),
    "small-2dof-velocity": lambda: Scenario(**SMALL, **LORENTZ, dof=2, target_velocity_x=0.4,
                                            target_velocity_y=-0.3),
    # rough path, long windows (m = 192): the refinement goes down to single node steps
    "small-2dof-rough": lambda: Scenario(**SMALL, **dict(LORENTZ, rms=100.0, f_rolloff=0.1),
                                         dof=2),
    # M2: T_int = 40 µs, a coarse interval spans many windows
    "M2-2dof": lambda: preset("M2", model="nlpm", dof=2, psd_shape="lorentz", f_rolloff=1.0,
                              level_kind="rms", rms=7.5),
}


def _bridge_fill(y, known, sigma, rate, dt):
    """Fill the unknown columns of rows ``y`` (known: bool mask, first and last column known)
    from the exact OU law given the known values: column by column, each from its left
    neighbour and the next known value (Markov)."""
    n = y.shape[1]
    idx = np.where(known, np.arange(n), n)
    nxt = np.minimum.accumulate(idx[:, ::-1], axis=1)[:, ::-1]    # next known column (>= j)
    rng = np.random.default_rng(5)
    for j in range(1, n):
        todo = ~known[:, j]
        if not todo.any():
            continue
        r = np.flatnonzero(todo)
        d = (nxt[r, j] - j) * dt
        r1, r2 = math.exp(-rate * dt), np.exp(-rate * d)
        den = 1.0 - r1 * r1 * r2 * r2
        mean = (r1 * (1.0 - r2 * r2) * y[r, j - 1] + r2 * (1.0 - r1 * r1) * y[r, nxt[r, j]]) / den
        var = sigma * sigma * (1.0 - r1 * r1) * (1.0 - r2 * r2) / den
        y[r, j] = mean + np.sqrt(var) * rng.standard_normal(r.size)
    return y


def _dense_on_recorded_nodes(plan, rec):
    """(hit, first detection time) of the dense NLPM on the recorded chunk's completed path."""
    m, g, n_top = rec["m"], rec["g"], rec["n_top"]
    start = rec["start"]
    b, k = start.shape
    t_int = plan.thresholds.integration_time
    dt = t_int / m
    sigma, rate = plan.sampler.ou_components[0]
    n_f = n_top * g + 1
    ys, known = [], np.zeros((b * k, n_f), bool)
    known[:, ::g] = True
    for ax in (0, 1):
        y = np.zeros((b * k, n_f))
        y[:, ::g] = rec["coarse"][ax].reshape(b * k, -1)
        ys.append(y)
    for bs, am, yrm, ytm in rec["mids"]:
        assert not known[bs, am].any()                      # every node drawn once
        ys[0][bs, am], ys[1][bs, am] = yrm, ytm
        known[bs, am] = True
    if plan.dof == 1:                                       # no tangential jitter at all
        assert np.all(ys[1] == 0.0)
    ys = [_bridge_fill(y, known, sigma, rate, dt) for y in ys[:plan.dof]] + [ys[1]]
    times = start[..., None] + dt * np.arange(n_f)
    theta = theta_at(plan, times, start).reshape(b, -1)
    rx, ry = relative(plan, theta, ys[0].reshape(b, -1), ys[1].reshape(b, -1), rec["p0"],
                          rec["vel"], times.reshape(b, -1))
    inten = detection.gaussian_intensity(rx * rx + ry * ry, plan.thresholds.waist)
    n_win = rec["w_ok"].shape[2]
    inten = inten.reshape(b, k, n_f)[..., :n_win * m + 1]
    energy = detection.window_energies(inten, m, t_int)
    det = (energy >= plan.thresholds.e_crit) & rec["w_ok"]
    t_first = np.where(det, rec["w_end"].reshape(det.shape), np.inf).reshape(b, -1).min(axis=1)
    return np.isfinite(t_first), t_first, known.sum() / known.size


@pytest.mark.parametrize("key", sorted(CASES))
def test_tree_decisions_equal_the_dense_path_through_its_nodes(key, monkeypatch):
    sc = CASES[key]()
    plan = mc.plan_for(sc)
    assert nlpm_tree.tree_bridge(plan) is not None
    assert plan.tail_bound < 1e-6
    record = []
    monkeypatch.setattr(nlpm_tree, "_RECORD", record)
    trials = 150 if key in ("M2-2dof", "small-2dof-rough") else 400
    out = mc.simulate_block(sc, 0, trials, 3)
    assert record
    hits = drawn = 0
    for rec in record:
        hit, t_first, share = _dense_on_recorded_nodes(plan, rec)
        assert np.array_equal(hit, rec["hit"])
        assert np.array_equal(t_first[hit], rec["t_best"][hit])
        hits += int(hit.sum())
        drawn += share * hit.size
    assert hits > 0 and out.detected == hits
    assert drawn / sum(r["hit"].size for r in record) < 0.5       # the tree did skip nodes


@pytest.mark.parametrize("level", [1, 3, 5])
@pytest.mark.parametrize("dof", [1, 2])
def test_interval_bound_is_violated_no_more_often_than_claimed(level, dof):
    """At z = 1.5 the claim is 2 dof exp(−4.5) (2.2 % per axis): intervals whose distance
    variation is dominated by the jitter (target 3σ off the chord's middle, short steps),
    bridges drawn exactly at every node step; a violation is an interior node outside
    [d_min, d_max].  (A margin half as large would be violated ~30 % of the time at 1 dof.)"""
    sc = Scenario(**SMALL, **dict(LORENTZ, rms=80.0, f_rolloff=0.2), dof=dof)
    plan = mc.plan_for(sc)
    sigma, rate = plan.sampler.ou_components[0]
    dt = plan.thresholds.integration_time / plan.steps_per_window
    z = 1.5
    br = ou_bridge_constants(sigma, rate, dt, 6, z)
    rng = np.random.default_rng(11)
    n, steps = 20000, 1 << level
    sp = plan.spiral
    t_a = rng.uniform(200.0, plan.t_end - 200.0, n)
    t = t_a[:, None] + dt * np.arange(steps + 1)
    rho = math.exp(-rate * dt)
    kick = sigma * math.sqrt(1.0 - rho * rho)
    ys = []
    for _ in range(dof):
        y = np.empty((n, steps + 1))
        y[:, 0] = sigma * rng.standard_normal(n)
        for j in range(1, steps + 1):
            y[:, j] = rho * y[:, j - 1] + kick * rng.standard_normal(n)
        ys.append(y)
    yr, yt = ys[0], (ys[1] if dof == 2 else np.zeros_like(ys[0]))
    th = sp.theta_at(t)
    bx = (sp.a * th + yr) * np.cos(th) - yt * np.sin(th)
    by = (sp.a * th + yr) * np.sin(th) + yt * np.cos(th)
    # target 3σ from the chord's midpoint along the jitter (1 dof: radial, either side; 2 dof:
    # any direction): a violation of d_min is then a bridge excursion towards the target
    # beyond the margin, P ~ exp(−2 dof z²) for the continuous path
    mid = steps // 2
    ang = th[:, mid] + (np.where(rng.random(n) < 0.5, 0.0, np.pi) if dof == 1
                        else rng.uniform(0.0, 2.0 * np.pi, n))
    px = 0.5 * (bx[:, 0] + bx[:, -1]) + 3.0 * sigma * np.cos(ang)
    py = 0.5 * (by[:, 0] + by[:, -1]) + 3.0 * sigma * np.sin(ang)
    dx, dy = bx - px[:, None], by - py[:, None]
    d = np.hypot(dx, dy)
    dmin, dmax = nlpm_tree.interval_bounds(
        plan, br, np.full(n, level), th[:, 0], dx[:, 0], dy[:, 0], dx[:, -1], dy[:, -1],
        yr[:, 0], yt[:, 0], yr[:, -1], yt[:, -1])
    inner = d[:, 1:-1]
    bad = np.any((inner < dmin[:, None] - 1e-9) | (inner > dmax[:, None] + 1e-9), axis=1)
    claim = 2.0 * dof * math.exp(-2.0 * z * z)
    rate_bad = bad.mean()
    assert rate_bad <= claim + 4.0 * math.sqrt(claim * (1.0 - claim) / n), (rate_bad, claim)
    if dof == 1 and level >= 3:    # the case stresses the bound: excursions do reach it
        assert rate_bad > 0.02 * claim, (rate_bad, claim)


@pytest.mark.slow
@pytest.mark.parametrize("key", ["small-1dof", "small-2dof"])
def test_tree_agrees_with_the_dense_path(key):
    sc = CASES[key]()
    n = 4000
    fast = mc.run(sc, n, 31, executor="serial")
    slow = mc.run(sc, n, 32, executor="serial", options=mc.EngineOptions(nlpm_tree=False))
    ok, tol = agree(fast.p_fail, fast.inside, slow.p_fail, slow.inside)
    assert ok, (fast.p_fail, slow.p_fail, tol)
    assert 0.005 < slow.p_fail < 0.9


@pytest.mark.slow
def test_tree_agrees_with_the_dense_path_on_short_windows():
    """M2 (T_int = 40 µs: 32 windows per coarse interval), 1 dof."""
    sc = preset("M2", model="nlpm", dof=1, psd_shape="lorentz", f_rolloff=1.0,
                level_kind="rms", rms=7.5)
    n = 3000
    fast = mc.run(sc, n, 41, executor="serial")
    slow = mc.run(sc, n, 42, executor="serial", options=mc.EngineOptions(nlpm_tree=False))
    ok, tol = agree(fast.p_fail, fast.inside, slow.p_fail, slow.inside)
    assert ok, (fast.p_fail, slow.p_fail, tol)


@pytest.mark.slow
def test_tree_agrees_with_reference_1dof():
    """The whole-scan reference (Timmer–König, every window) against the tree, 1 dof (2 dof:
    test_montecarlo.test_engine_agrees_with_reference[nlpm-2dof-lorentz])."""
    from linkacq import reference

    sc = CASES["small-1dof"]()
    n = 600
    fast = mc.run(sc, 3 * n, 51, executor="serial")
    ref = reference.run_reference(sc, n, 52)
    ok, tol = agree(fast.p_fail, fast.inside, ref.p_fail, ref.inside)
    assert ok, (fast.p_fail, ref.p_fail, tol)
