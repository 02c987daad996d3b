"""``linkacq mc`` as a subprocess: JSON keys, reproducibility, one-line errors (exit 2)."""

import json
import subprocess
import sys

import numpy as np
import pytest


def mc(*args):
    return subprocess.run([sys.executable, "-m", "linkacq.cli", "mc", *args],
                          capture_output=True, text=True, timeout=300)


def test_json_output_keys_and_reproducible():
    args = ["--preset", "M1", "--model", "lim", "--psd", "blwgn", "--lsd", "124", "--sided",
            "two", "--f-cut", "0.25", "--trials", "2000", "--seed", "1", "--json"]
    p = mc(*args)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for key in ("trials", "failures", "p_fail", "ci95", "outside_scan", "seed", "model",
                "elapsed_s"):
        assert key in d
    assert d["trials"] == 2000 and d["seed"] == 1 and d["model"] == "lim"
    lo, hi = d["ci95"]
    assert lo <= d["p_fail"] <= hi
    q = mc(*args, "--executor", "serial")
    assert json.loads(q.stdout)["failures"] == d["failures"]


def test_text_output_and_progress():
    p = mc("--psd", "none", "--dt", "400", "--trials", "1500", "--progress")
    assert p.returncode == 0
    assert "P_fail" in p.stdout and "1500/1500" in p.stderr


@pytest.mark.parametrize("args", [
    ["--trials", "0"], ["--trials", "abc"], ["--seed", "-1"], ["--workers", "0"],
    ["--rd", "-5"], ["--model", "xyz"], ["--executor", "gpu"], ["--psd-file", "/nonexistent.csv"],
])
def test_bad_input_one_line_exit_2(args):
    p = mc(*args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr


COND = ["--preset", "M1", "--model", "lim", "--dt", "135", "--level", "rms", "--rms", "50",
        "--estimator", "conditional", "--trials", "1000", "--seed", "4", "--json"]


def test_plain_estimator_is_labelled():
    p = mc("--psd", "none", "--dt", "400", "--trials", "1000", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["estimator"] == "plain"


def test_conditional_estimator_json_and_reproducible():
    p = mc(*COND)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["estimator"] == "conditional" and d["model"] == "lim" and d["trials"] == 1000
    for key in ("p_fail", "ci95", "std_error", "variance_reduction", "rel_half_width", "seed"):
        assert key in d
    lo, hi = d["ci95"]
    assert 0 < lo <= d["p_fail"] <= hi
    assert d["variance_reduction"] > 1
    q = mc(*COND, "--executor", "serial")
    assert json.loads(q.stdout)["p_fail"] == d["p_fail"]
    t = mc(*COND[:-1])
    assert t.returncode == 0 and "variance reduction" in t.stdout


def test_conditional_on_dask_local_cluster_matches_serial():
    import distributed  # noqa: F401  a declared test dependency (the test extra): missing = failure

    p = mc(*COND, "--dask", "local", "--workers", "1")
    assert p.returncode == 0, p.stderr
    q = mc(*COND, "--executor", "serial")
    assert json.loads(p.stdout)["p_fail"] == json.loads(q.stdout)["p_fail"]


@pytest.mark.parametrize("args", [
    ["--estimator", "conditional", "--model", "nlpm"],
    ["--estimator", "conditional", "--model", "lim", "--dof", "2"],
    ["--estimator", "conditional", "--model", "lim", "--drift-per-rev", "5"],
    ["--estimator", "conditional", "--model", "lim", "--times"],
    ["--estimator", "bogus"],
    ["--dask", "not-an-address", "--trials", "1000"],
])
def test_conditional_and_dask_bad_input_one_line_exit_2(args):
    p = mc(*args)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr


def test_psd_file_gives_the_same_statistics_as_the_closed_form(tmp_path):
    """A tabulated BLWGN (two-sided 124 µrad/√Hz up to 0.05 Hz) read with --psd-file gives
    the LIM P_fail of --psd blwgn within statistics."""
    csv = tmp_path / "blwgn.csv"
    f = np.geomspace(1e-5, 0.05, 40)
    csv.write_text("f_Hz,psd_urad2_per_Hz\n" + "".join(f"{x:.10g},{124.0**2:.10g}\n" for x in f))
    common = ["--preset", "M1", "--model", "lim", "--trials", "6000", "--seed", "8", "--json",
              "--sided", "two"]
    t, c = mc(*common, "--psd-file", str(csv)), mc(*common, "--psd", "blwgn", "--lsd", "124",
                                                  "--f-cut", "0.05")
    assert t.returncode == 0 and c.returncode == 0, (t.stderr, c.stderr)
    table, closed = json.loads(t.stdout), json.loads(c.stdout)
    n = table["trials"] - table["outside_scan"]
    p = 0.5 * (table["p_fail"] + closed["p_fail"])
    assert abs(table["p_fail"] - closed["p_fail"]) <= 4 * np.sqrt(2 * p * (1 - p) / n) + 1e-9
    assert table["scenario"]["psd_shape"] == "table"
