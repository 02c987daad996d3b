"""The design optimiser (linkacq.design): against an exhaustive grid search, the Monte Carlo
check that moves a rejected design back inside the constraint, the Pareto front, the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from linkacq import design
from linkacq.scenario import PRESETS, Scenario, ScenarioError

#: M1 geometry with wide-band white jitter: σ up to f_crit grows like sqrt(γ), so a faster scan
#: needs a denser spiral — pitch and speed trade against each other.
WIDEBAND = dict(PRESETS["M1"], f_cut=100.0, lsd=42.0)


def _exhaustive(sc, target, n, free=("track_pitch", "scan_speed"), objective="mean"):
    """Every design of an n-point log grid per free parameter over the default bounds."""
    b = design.default_bounds(sc)
    axes = {k: (np.geomspace(*b[k], n) if k in free else [getattr(sc, k)]) for k in design.FREE}
    best = None
    for d in axes["track_pitch"]:
        for g in axes["scan_speed"]:
            for t in axes["integration_time"]:
                try:
                    x = design.evaluate(sc.replace(track_pitch=float(d), scan_speed=float(g),
                                                   integration_time=float(t),
                                                   target_p_fail=target),
                                        design.SEARCH_QUADRATURE)
                except ScenarioError:
                    continue
                if x.feasible and (best is None or x.objective(objective) < best.objective(objective)):
                    best = x
    return best


@pytest.mark.parametrize("objective", ["mean", "p95"])
def test_optimum_is_at_least_as_good_as_an_exhaustive_grid(objective):
    """Pitch × speed on a 20 × 20 log grid: the optimiser's design meets the target and is not
    slower than the grid's best (the grid's pitch step is 16 %, so the optimiser, which solves
    for the largest feasible pitch, should be faster by up to that)."""
    sc = Scenario(**WIDEBAND)
    target = 0.0027
    r = design.optimise(sc, target=target, free=("track_pitch", "scan_speed"),
                        objective=objective)
    grid = _exhaustive(sc, target, 20, objective=objective)
    assert r.best is not None and grid is not None
    assert r.best.p_fail <= target * (1 + 1e-9)
    # the optimiser's answer uses the fine quadrature; compare both on the same quadrature
    mine = design.evaluate(Scenario(**r.scenario), design.SEARCH_QUADRATURE)
    assert mine.objective(objective) <= grid.objective(objective) * (1 + 1e-3)


def test_fixed_ecrit_optimum_beats_a_three_dimensional_grid():
    """Fixed E_crit: R_d follows T_int (Eq. 1), so T_int is searched too; 9³ grid."""
    sc = Scenario(**{**WIDEBAND, "detection_mode": "fixed_ecrit"})
    target = 0.0027
    r = design.optimise(sc, target=target)
    assert not any("not searched" in n for n in r.notes)
    grid = _exhaustive(sc.replace(reference_integration_time=sc.integration_time), target, 9,
                       free=design.FREE)
    mine = design.evaluate(Scenario(**r.scenario), design.SEARCH_QUADRATURE)
    assert r.best.p_fail <= target * (1 + 1e-9)
    assert mine.mean_s <= grid.mean_s * (1 + 1e-3)
    assert Scenario(**r.scenario).reference_integration_time == sc.integration_time  # E_crit kept


def test_fixed_rd_does_not_search_integration_time_and_says_why():
    r = design.optimise(Scenario(**PRESETS["M1"]), target=0.01)
    assert any("integration_time is not searched" in n for n in r.notes)
    assert r.best.integration_time == PRESETS["M1"]["integration_time"]


def test_a_design_the_monte_carlo_rejects_is_moved_back_inside_the_constraint():
    """A Monte Carlo that finds P_fail twice the analytic value at the first optimum: the next
    round lowers the analytic target by that ratio; the second design passes."""
    calls = []

    def fake_mc(sc, trials, seed):
        p = float(design.evaluate(sc).p_fail)
        calls.append(p)
        mc = 2.0 * p if len(calls) == 1 else 0.5 * p
        half = 0.1 * mc
        return SimpleNamespace(p_fail=mc, ci95=(mc - half, mc + half))

    sc = Scenario(**WIDEBAND)
    r = design.optimise(sc, target=0.0027, free=("track_pitch",), mc_trials=1000, mc_run=fake_mc)
    assert len(r.mc) == 2
    first, second = r.mc
    assert first["ci95"][0] > 0.0027 and second["ci95"][1] <= 0.0027
    assert second["analytic_target"] == pytest.approx(0.0027 * 0.0027 / first["p_fail_mc"])
    assert r.best.p_fail <= second["analytic_target"] * (1 + 1e-9)
    assert "Monte Carlo confirms" in r.verdict
    assert second["design"]["track_pitch"] < first["design"]["track_pitch"]


def test_pareto_front_has_no_dominated_design():
    r = design.optimise(Scenario(**WIDEBAND), target=0.0027, free=("track_pitch", "scan_speed"))
    f = r.front
    assert len(f) >= 3
    for a in f:
        for b in f:
            if a is not b:
                assert not (b.mean_s <= a.mean_s and b.p_fail <= a.p_fail
                            and (b.mean_s < a.mean_s or b.p_fail < a.p_fail))
    assert [d.mean_s for d in f] == sorted(d.mean_s for d in f)


def test_no_design_in_the_bounds_is_reported_not_invented():
    sc = Scenario(**PRESETS["M1"])
    r = design.optimise(sc, target=1e-9, free=("track_pitch",),
                        bounds={"track_pitch": (250.0, 270.0)})
    assert r.best is None and "no design within the bounds" in r.verdict


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "linkacq", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_design_json_front_and_errors(tmp_path):
    front = tmp_path / "front.csv"
    out = _cli("design", "--preset", "M2", "--target", "0.01", "--free",
               "track_pitch,scan_speed", "--mc-trials", "500", "--front-csv", str(front),
               "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["best"]["p_fail"] <= 0.01 * (1 + 1e-9) and d["monte_carlo"][0]["trials"] == 500
    assert Scenario(**d["scenario"]).track_pitch == pytest.approx(d["best"]["track_pitch"])
    rows = front.read_text().splitlines()
    assert rows[0].startswith("track_pitch,scan_speed") and len(rows) == len(d["front"]) + 1
    for bad, msg in [(["--free", "pitch"], "--free = 'pitch': choose one or more of"),
                     (["--range", "scan_speed=10"], "expected NAME=LOW:HIGH"),
                     (["--range", "scan_speed=100:10"], "need 0 < LOW < HIGH")]:
        e = _cli("design", "--preset", "M2", *bad)
        assert e.returncode == 2 and msg in e.stderr and "Traceback" not in e.stderr, e.stderr
    assert math.isfinite(d["best"]["mean_s"])
