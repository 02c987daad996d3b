"""Cost per trial of the Monte Carlo engine at σ_uc and at 4 σ_uc (BM1, BM2).

    python benchmarks/bench_scaling.py [--trials N]

The passage-local engine simulates a fixed number of tracks around each target, so its cost per
trial should hardly depend on the size of the uncertainty region (target: ratio <= 1.5).  What
does grow with σ_uc is the span of the lattice the band-limited jitter is drawn on (the tracks
of a target at radius r are 2π r/γ apart): it shows up in BM1 (BLWGN), not in BM2 (Lorentzian,
exact Markov recursion).  Cost is CPU time of this process (serial executor), which is robust
against other load on a shared machine; wall time is printed too.
"""

from __future__ import annotations

import argparse
import time

from linkacq import mc
from linkacq.scenario import preset

from bench_mc import BENCHMARKS


def cost(sc, trials):
    mc.simulate_block(sc, 10**6, 1000, 0)     # warm the plan and lattice-size caches (steady state)
    c, w = time.process_time(), time.perf_counter()
    r = mc.run(sc, trials, 1, executor="serial")
    return (time.process_time() - c) / trials, (time.perf_counter() - w) / trials, r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--only", choices=sorted(BENCHMARKS))
    args = ap.parse_args()
    for key, kw in BENCHMARKS.items():
        if args.only and key != args.only:
            continue
        kw = dict(kw)
        base = preset(kw.pop("name"), **kw)
        wide = base.replace(sigma_uc=4 * base.sigma_uc)
        c1, w1, r1 = cost(base, args.trials)
        c4, w4, r4 = cost(wide, args.trials)
        print(f"{key}: σ_uc {base.sigma_uc:g} µrad: {c1 * 1e6:8.1f} µs CPU/trial "
              f"({w1 * 1e6:.1f} µs wall, P_fail {r1.p_fail:.3g}, {r1.trials} trials)")
        print(f"{key}: σ_uc {wide.sigma_uc:g} µrad: {c4 * 1e6:8.1f} µs CPU/trial "
              f"({w4 * 1e6:.1f} µs wall, P_fail {r4.p_fail:.3g}, {r4.trials} trials)")
        print(f"  cost ratio (4 σ_uc / σ_uc): {c4 / c1:.2f} CPU, {w4 / w1:.2f} wall  (target <= 1.5)")


if __name__ == "__main__":
    main()
