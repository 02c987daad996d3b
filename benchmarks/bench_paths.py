"""Cost per trial of the lattice fast paths against the engine's general path, same scenarios.

    python benchmarks/bench_paths.py [--trials N]

The costliest Monte Carlo points of the seed's Fig. 10 (LSD 150 / 300 µrad/√Hz, BLWGN up to
2 Hz: σ up to 600 µrad, ~40 tracks in reach) and BM1:
- NLPM: the screened path (each trial's jitter on its exact lattice, refined p times so that
  T_int is a whole number of steps; only windows that can detect get Simpson nodes) against
  the general path (`JitterSampler.sample` at every node of every window);
- HSM: the lattice path (samples = lattice points, groups of steps that provably miss R_d
  skipped) against the dense path (`JitterSampler.sample` on the dt grid, interpolation
  kernel), at the same dt.
Cost is CPU time of this process per trial (serial, after a warm-up block that fills the
plan and lattice caches); on a shared machine it is the figure other load disturbs least.
"""

from __future__ import annotations

import argparse
import time

from linkacq import mc
from linkacq.scenario import preset

from bench_mc import BENCHMARKS

POINTS = [
    ("Fig. 10(b) NLPM 2 dof, 1.4 Hz, T_int 1 s", "sec5.4-300", dict(model="nlpm", dof=2, f_cut=1.4)),
    ("Fig. 10(b) NLPM 1 dof, 1.4 Hz, T_int 2 s", "sec5.4-300",
     dict(model="nlpm", dof=1, f_cut=1.4, integration_time=2.0)),
    ("Fig. 10(b) NLPM 2 dof, 0.8 Hz, T_int 2 s", "sec5.4-300",
     dict(model="nlpm", dof=2, f_cut=0.8, integration_time=2.0)),
    ("Fig. 10(a) HSM 1 dof, 2 Hz", "sec5.4-150", dict(model="hsm", dof=1, f_cut=2.0)),
    ("Fig. 10(b) HSM 1 dof, 2 Hz", "sec5.4-300", dict(model="hsm", dof=1, f_cut=2.0)),
    ("Fig. 10(b) HSM 1 dof, 1 Hz", "sec5.4-300", dict(model="hsm", dof=1, f_cut=1.0)),
]


def cost(sc, trials, general=False):
    # the general path: HSM on the dense dt grid, NLPM with JitterSampler.sample at every node
    opts = mc.EngineOptions(hsm_lattice=False, nlpm_lattice=False) if general else None
    mc.simulate_block(sc, 10**6, max(10, trials // 4), 0, opts)   # warm caches
    c = time.process_time()
    r = mc.simulate_block(sc, 1, trials, 1, opts)
    return (time.process_time() - c) / trials, r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=60, help="trials per timing (default 60)")
    args = ap.parse_args()
    kw = dict(BENCHMARKS["BM1"])
    points = [("BM1 (NLPM 2 dof, 0.25 Hz)", kw.pop("name"), kw)] + POINTS
    print(f"{'point':44s} {'fast':>10s} {'general':>10s} {'speed-up':>9s}   lattice")
    for label, name, kw in points:
        sc = preset(name, **kw)
        n = args.trials * (20 if label.startswith("BM1") else 1)
        fast, _ = cost(sc, n)
        slow, _ = cost(sc, n, general=True)
        plan = mc.plan_for(sc)
        print(f"{label:44s} {fast * 1e3:8.2f} ms {slow * 1e3:8.2f} ms {slow / fast:8.1f}×   "
              f"p = {plan.sampler.lattice_phases}, step {plan.sampler.step:.4g} s", flush=True)


if __name__ == "__main__":
    main()
