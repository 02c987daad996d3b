"""``linkacq mc`` as a subprocess: JSON keys, reproducibility, one-line errors (exit 2)."""

import json
import subprocess
import sys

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
