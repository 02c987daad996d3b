"""The analytic, scales and tolerance sub-commands, run as real subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import seed_equations as seed_eq
from linkacq import analytic as A
from linkacq.scenario import preset


# Every invocation the tests make, started concurrently once per module (each is a fresh
# interpreter; run one after another they would dominate the test time).
BAD = [
    ("analytic", "--rd", "-3", "--sigma", "10"),
    ("analytic", "--sigma", "abc"),
    ("analytic", "--sigma", "-1"),
    ("analytic", "--tracks", "3", "--sigma", "10"),
    ("tolerance", "--target", "2"),
    ("scales", "--dt", "abc"),
]
GOOD = [
    ("analytic", "--rd", "135", "--dt", "203", "--sigma", "40", "--json"),
    ("analytic", "--rd", "135", "--dt", "108", "--sigma", "10,20,40", "--tracks", "8",
     "--drift-per-rev", "33.75", "--json"),
    ("analytic", "--preset", "sec5.3", "--windows", "4", "--json"),
    ("scales", "--preset", "M1", "--json"),
    ("tolerance", "--rd", "135", "--dt", "108", "--target", "0.0027", "--drift-per-rev", "33.75",
     "--tracks", "8", "--json"),
    ("tolerance", "--rd", "135", "--dt", "108", "--target", "0.0027", "--tracks", "8", "--sigma",
     "40", "--json"),
    ("tolerance", "--preset", "M1", "--sigma", "60", "--json"),
]


@pytest.fixture(scope="module")
def runs():
    procs = {args: subprocess.Popen([sys.executable, "-m", "linkacq.cli", *args],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for args in BAD + GOOD}
    done = {}
    for args, p in procs.items():
        out, err = p.communicate(timeout=300)
        done[args] = subprocess.CompletedProcess(args, p.returncode, out, err)
    return done


@pytest.fixture
def run_json(runs):
    def get(*args):
        proc = runs[args + ("--json",)]
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)
    return get


def test_analytic_single_sigma_matches_library(run_json):
    out = run_json("analytic", "--rd", "135", "--dt", "203", "--sigma", "40")
    assert out["p_fail"] == pytest.approx(A.p_fail(40.0, 135.0, 203.0), rel=1e-12)
    assert out["sigma"] == 40.0


def test_analytic_sigma_list_tracks_windows_and_drift(run_json):
    out = run_json("analytic", "--rd", "135", "--dt", "108", "--sigma", "10,20,40", "--tracks", "8",
                "--drift-per-rev", "33.75")
    assert out["sigma"] == [10.0, 20.0, 40.0]
    expected = A.p_fail([10.0, 20.0, 40.0], 135.0, 108.0, n_tracks=8, drift_per_rev=33.75)
    assert out["p_fail"] == pytest.approx(list(expected), rel=1e-12)
    assert out["n_tracks"] == 8 and out["effective_pitch"] == pytest.approx(141.75)


def test_analytic_default_sigma_and_windows(run_json):
    out = run_json("analytic", "--preset", "sec5.3", "--windows", "4")
    sc = preset("sec5.3")
    s = float(A.band_limited_sigma(sc.spectrum(), 0.125))
    assert out["sigma"] == pytest.approx(s, rel=1e-12)
    assert out["p_fail"] == pytest.approx(
        A.window_product_p_fail(s, 135.0, 203.0, 67.5, 1.0, n_windows=4), rel=1e-12)
    assert out["n_windows"] == 4 and len(out["window_radii"]) == 4


def test_scales_preset_m1(run_json):
    out = run_json("scales", "--preset", "M1")
    for key in ("T_rev", "T_pass", "f_crit", "f_ny", "gamma_min", "rd2", "sigma_f_crit",
                "tolerable_sigma", "p_fail"):
        assert key in out
    assert out["T_rev"] == pytest.approx(seed_eq.revolution_time_eq8(872.0, 67.5), rel=1e-9)
    assert out["f_crit"] == pytest.approx(seed_eq.f_crit_eq12(67.5, 135.0))
    assert out["rd2"] == pytest.approx(seed_eq.window_radius_eq3(2, 135.0, 135.0, 67.5), rel=1e-9)


def test_tolerance_seed_example(run_json):
    out = run_json("tolerance", "--rd", "135", "--dt", "108", "--target", "0.0027",
                "--drift-per-rev", "33.75", "--tracks", "8")
    # the seed's drift example (erratum 5): Eq. 6 re-derived with scipy at D_t' = 108 + 33.75
    assert out["tolerable_sigma"] == pytest.approx(
        seed_eq.tolerable_sigma_eq6(135.0, 108.0 + 33.75, 0.0027, 8), rel=1e-8)
    out = run_json("tolerance", "--rd", "135", "--dt", "108", "--target", "0.0027", "--tracks", "8",
                "--sigma", "40")
    d = out["tolerable_drift_per_rev"]
    assert d == pytest.approx(A.tolerable_drift(135.0, 108.0, 40.0, 0.0027, n_tracks=8), rel=1e-9)
    assert out["tolerable_pitch"] == pytest.approx(A.tolerable_pitch(135.0, 40.0, 0.0027, n_tracks=8),
                                                   rel=1e-9)


def test_tolerance_impossible_drift_is_null(run_json):
    out = run_json("tolerance", "--preset", "M1", "--sigma", "60")
    assert out["tolerable_drift_per_rev"] is None  # nan → null: not even zero drift suffices


@pytest.mark.parametrize("command", [("tolerance", "--preset", "M1", "--sigma", "60"),
                                     ("scales", "--preset", "M1")])
def test_impossible_drift_is_explained_in_text(command):
    """The text output says why no drift is tolerable instead of printing 'nan µrad/rev'."""
    r = subprocess.run([sys.executable, "-m", "linkacq", *command], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    line = next(ln for ln in r.stdout.splitlines() if "tolerable_drift_per_rev" in ln)
    assert "none: P_fail exceeds the target already without drift" in line
    assert "nan" not in r.stdout


@pytest.mark.parametrize("args", BAD)
def test_bad_values_exit_2_with_one_line(runs, args):
    proc = runs[args]
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert proc.stdout == ""


def test_bad_sigma_message_names_parameter_value_unit_range(runs):
    msg = runs[("analytic", "--sigma", "-1")].stderr
    assert "--sigma" in msg and "-1" in msg and "µrad" in msg and ">= 0" in msg
    msg = runs[("analytic", "--rd", "-3", "--sigma", "10")].stderr
    assert "R_d" in msg and "-3" in msg and "µrad" in msg


def test_help_of_every_sub_command_renders():
    """argparse %-formats help texts: one doc with a literal '%' made every --help crash."""
    from linkacq import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(getattr(a, "choices", None), dict))
    assert set(sub.choices) >= {"analytic", "scales", "tolerance", "mc", "sweep", "figures"}
    for name, p in sub.choices.items():
        assert "usage:" in p.format_help(), name
    r = subprocess.run([sys.executable, "-m", "linkacq", "analytic", "--help"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "0.27 % = 3σ" in r.stdout, r.stderr[-2000:]


def test_flag_help_keeps_the_whole_first_sentence():
    """A flag's help is its parameter's first sentence: the stops in "Sec. 2" and "Eq. 5" do not
    end it (they cut --rd's help to "... closest approach (Sec")."""
    from linkacq import cli

    text = " ".join(cli.build_parser()._subparsers._group_actions[0].choices["mc"].format_help().split())
    assert "starting at closest approach (Sec. 2). [µrad]" in text
    assert "in the product of Eq. 5 (even); 0 = automatic (converged)." in text
    assert cli._first_sentence("One. Two.") == "One"
