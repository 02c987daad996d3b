"""Sweeps: analytic columns = library values, MC column = mc.run at the point seed, files."""

import json
import math
import subprocess
import sys

import pytest

from linkacq import analytic, mc, scenario, sweep

TRIALS, SEED = 2000, 7


@pytest.fixture(scope="module")
def base():
    return scenario.preset("M2")


@pytest.fixture(scope="module")
def result(base):
    return sweep.run(base, [("f_r", [0.5, 2.0]), ("dt", [40.0, 48.0])], trials=TRIALS,
                     seed=SEED, executor="serial")


def test_grid_and_analytic_columns_equal_the_library(base, result):
    assert [(r["i"], r["j"]) for r in result.rows] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    for k, row in enumerate(result.rows):
        sc = base.replace(f_rolloff=row["f_rolloff"], track_pitch=row["track_pitch"])
        assert result.scenario_at(k).to_spec() == sc.to_spec()
        s = analytic.scales(sc)
        f_crit = analytic.critical_frequency(sc.scan_speed, analytic.operating_radius(sc))
        sigma = analytic.band_limited_sigma(sc.spectrum(), f_crit)
        assert row["f_crit"] == f_crit and row["sigma_f_crit"] == sigma
        assert row["analytic_p_fail"] == analytic.scenario_p_fail(sc, sigma)
        assert row["analytic_p_fail_window_asymptote"] == analytic.scenario_p_fail(
            sc, sigma, n_windows=s["n_windows"])
        assert row["rho_T_rev"] == s["rho_T_rev"]
        assert row["analytic_p_fail_track_correlated"] == pytest.approx(
            analytic.correlated_track_p_fail(row["analytic_p_fail"], s["rho_T_rev"]), rel=1e-12)


def test_mc_column_equals_mc_run_at_the_point_seed(result):
    for k, row in enumerate(result.rows):
        assert row["seed"] == sweep.point_seed(SEED, (row["i"], row["j"]))
        res = mc.run(result.scenario_at(k), TRIALS, row["seed"], executor="serial")
        assert (row["trials"], row["failures"], row["outside_scan"]) == \
               (res.trials, res.failures, res.outside_scan)
        assert row["p_fail"] == res.p_fail and (row["ci95_lo"], row["ci95_hi"]) == res.ci95
    assert len({r["seed"] for r in result.rows}) == len(result.rows)


def test_a_point_does_not_depend_on_the_other_points(base, result):
    more = sweep.run(base, [("f_rolloff", [0.5, 2.0, 4.0]), ("track_pitch", [40.0, 48.0, 30.0])],
                     trials=TRIALS, seed=SEED, executor="serial")
    by_grid = {(r["i"], r["j"]): r for r in more.rows}
    for row in result.rows:
        assert by_grid[(row["i"], row["j"])] == {**row, "index": by_grid[(row["i"], row["j"])]["index"]}


def test_reproducible_on_a_process_pool(base, result):
    again = sweep.run(base, [("f_r", [0.5, 2.0]), ("dt", [40.0, 48.0])], trials=TRIALS,
                      seed=SEED, executor="process", workers=2)
    assert again.rows == result.rows


def test_csv_and_json_round_trip(tmp_path, result):
    result.write_csv(tmp_path / "s.csv")
    result.write_json(tmp_path / "s.json")
    assert sweep.read_csv(tmp_path / "s.csv") == result.to_dict()["rows"]
    back = sweep.read_json(tmp_path / "s.json")
    assert back.to_dict() == result.to_dict()
    doc = json.loads((tmp_path / "s.json").read_text(encoding="utf-8"))
    assert doc["base_scenario"] == scenario.preset("M2").to_spec()
    assert [a["name"] for a in doc["axes"]] == ["f_rolloff", "track_pitch"]
    assert doc["axes"][1]["unit"] == "µrad" and doc["axes"][0]["values"] == [0.5, 2.0]


def test_analytic_only_sigma_sweep_sets_level_kind(base):
    res = sweep.run(scenario.preset("M1"), [("sigma", [10.0, 40.0])])
    assert res.base["level_kind"] == "rms" and res.notes
    assert [r["rms"] for r in res.rows] == [10.0, 40.0]
    assert all(r["p_fail"] is None and r["trials"] is None for r in res.rows)
    sc = scenario.preset("M1", level_kind="rms", rms=40.0)
    assert res.rows[1]["analytic_p_fail"] == analytic.scales(sc)["p_fail"]
    none = sweep.run(scenario.preset("M1", psd_shape="none"), [("dt", [150.0])])
    assert none.rows[0]["rho_T_rev"] is None
    assert none.rows[0]["analytic_p_fail_track_correlated"] is None


def test_progress_callback(base):
    seen = []
    sweep.run(base, [("dt", [40.0, 48.0])], trials=1500, seed=1, executor="serial",
              progress=lambda *a: seen.append(a))
    assert seen[-1] == (2, 2, 3000, 3000)
    assert [s[2] for s in seen] == sorted(s[2] for s in seen)


@pytest.mark.parametrize("axes, match", [
    ([("bogus", [1.0])], "unknown"),
    ([("f_cut", [0.1])], "no effect"),  # M2 is Lorentzian
    ([("dt", [])], "empty"),
    ([("dt", [float("nan")])], "finite"),
    ([("dt", [-1.0])], "out of range"),
    ([("dt", [40.0]), ("track_pitch", [48.0])], "both"),
    ([("tracks", [2.5])], "integer"),
])
def test_bad_axes_are_value_errors(base, axes, match):
    with pytest.raises(ValueError, match=match):
        sweep.run(base, axes)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "linkacq.cli", "sweep", *args],
                          capture_output=True, text=True, timeout=300)


def test_cli_writes_csv_and_json_equal_to_the_api(tmp_path, result):
    out = tmp_path / "sweep.csv"
    p = cli("--preset", "M2", "--param", "f_r", "--values", "0.5,2", "--param2", "track_pitch",
            "--linspace2", "40:48:2", "--trials", str(TRIALS), "--seed", str(SEED),
            "--executor", "serial", "--out", str(out), "--json")
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""  # no progress bar when stderr is not a terminal
    assert sweep.read_csv(out) == result.to_dict()["rows"]
    doc = json.loads(p.stdout)
    assert doc["rows"] == result.to_dict()["rows"]
    assert json.loads((tmp_path / "sweep.json").read_text(encoding="utf-8"))["rows"] == doc["rows"]
    q = cli("--preset", "M2", "--param", "dt", "--logspace", "40:48:2", "--trials", "1000",
            "--progress", "--executor", "serial")
    assert q.returncode == 0 and "point 2/2" in q.stderr and "track_pitch" in q.stdout


@pytest.mark.parametrize("args", [
    ["--param", "bogus", "--values", "1"],
    ["--param", "dt", "--values", "1,abc"],
    ["--param", "dt", "--values", "40", "--linspace", "1:2:3"],
    ["--param", "dt"],
    ["--values", "1,2"],
    ["--param", "dt", "--logspace", "0:1:3"],
    ["--param", "dt", "--linspace", "1:2"],
    ["--param", "dt", "--values=-1,2"],
    ["--param", "f_cut", "--values", "0.1"],
    ["--param", "dt", "--values", "40", "--dask", "nowhere"],
    ["--param", "dt", "--values", "40", "--dask", "local", "--executor", "serial"],
    ["--param", "dt", "--values", "40", "--trials", "-1"],
])
def test_cli_errors_are_one_line_exit_2(args):
    p = cli("--preset", "M2", *args)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("linkacq: error:"), p.stderr
    assert p.stdout == ""
