"""The benchmark scripts behind the README's figures still run (tiny trial counts; the printed
figures are not checked — tests never assert wall time)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.mark.parametrize("script, args, expect", [
    ("bench_span.py", ["--trials", "300"], ["BM1 σ_uc × 4:", "with the lattice at its normals alone:"]),
    ("bench_scaling.py", ["--trials", "300", "--only", "BM1"], ["cost ratio (4 σ_uc / σ_uc):"]),
])
def test_benchmark_script_runs(script, args, expect):
    r = subprocess.run([sys.executable, str(BENCH / script), *args], capture_output=True,
                       text=True, timeout=300, cwd=BENCH)
    assert r.returncode == 0, r.stderr[-3000:]
    for text in expect:
        assert text in r.stdout, r.stdout
