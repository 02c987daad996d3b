"""Wall time of the dashboard's scan-speed view (app.curves.gamma_data: the exact correlated-track
curve of ~160 γ values, linkacq.trackcorr resolution 'view') and of the library defaults, per preset.

    PYTHONPATH=. python benchmarks/bench_trackcorr.py
"""

from __future__ import annotations

import time

from app import curves
from linkacq import trackcorr
from linkacq.scenario import PRESETS, preset


def main():
    print("preset psd model gamma_view_s(best of 3) scenario_p_fail_s")
    for name in PRESETS:
        sc = preset(name)
        best = float("inf")
        for _ in range(3):
            curves.scales.cache_clear() if hasattr(curves.scales, "cache_clear") else None
            t = time.perf_counter()
            curves.gamma_data(sc)
            best = min(best, time.perf_counter() - t)
        t = time.perf_counter()
        try:
            trackcorr.scenario_p_fail(sc)
            lib = f"{time.perf_counter() - t:.2f}"
        except ValueError as exc:
            lib = f"refused ({exc})"
        print(f"{name} {sc.psd_shape} {sc.model} {best:.2f} {lib}", flush=True)


if __name__ == "__main__":
    main()
