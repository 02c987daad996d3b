"""Timing of the analytic model: a 200-point P_fail(σ) curve with 8 tracks (goal ≤ 5 ms).

Run: ``python benchmarks/bench_analytic.py`` — prints the median of repeated runs in ms.
Tests never assert time; this script is where the figure lives.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from linkacq import analytic


def _median_ms(fn, repeats: int = 50) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    rd = 135.0
    sigma = np.linspace(1.0, 100.0, 200)
    cases = [
        ("M1 pitch 203 µrad, 8 tracks, 200 σ", lambda: analytic.p_fail(sigma, rd, 203.0, n_tracks=8)),
        ("Fig. 2 pitch 108 µrad, 8 tracks, 200 σ", lambda: analytic.p_fail(sigma, rd, 108.0, n_tracks=8)),
        ("Fig. 2 + drift R_d/4, 8 tracks, 200 σ",
         lambda: analytic.p_fail(sigma, rd, 108.0, n_tracks=8, drift_per_rev=rd / 4)),
        ("pitch 108 µrad, automatic tracks, 200 σ", lambda: analytic.p_fail(sigma, rd, 108.0)),
        ("M1 4-window asymptote, 8 tracks, 200 σ",
         lambda: analytic.window_product_p_fail(sigma, rd, 203.0, 67.5, 1.0, n_tracks=8)),
        ("single σ, 8 tracks", lambda: analytic.p_fail(40.0, rd, 203.0, n_tracks=8)),
        ("tolerable_sigma, 8 tracks", lambda: analytic.tolerable_sigma(rd, 108.0, 0.0027, 8, rd / 4)),
    ]
    for name, fn in cases:
        print(f"{name:45s} {_median_ms(fn, 50 if 'tolerable' not in name else 10):8.3f} ms (median)")


if __name__ == "__main__":
    main()
