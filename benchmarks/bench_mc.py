"""Monte Carlo throughput: trials/s of the fast engine (1 core, all cores) and of the
whole-scan reference simulator, in the same run.

    python benchmarks/bench_mc.py [--trials N] [--ref-trials N]

BM1: preset M1, NLPM, 2 dof, BLWGN two-sided 124 µrad/√Hz up to 0.25 Hz.
BM2: preset M2, HSM, 2 dof, Lorentzian two-sided 160 µrad²/Hz (√160 µrad/√Hz), f_r = 1 Hz.
The engine's process pool is started (and warmed) before timing; start-up is printed apart.
Besides wall-clock rates, the single-core CPU rate (trials per CPU second of this process) is
printed: on a shared machine it is the figure that other load disturbs least.  Target of the
issue "Monte Carlo at speed and scale": >= 20,000 trials/s on two cores for BM1 and BM2.
"""

from __future__ import annotations

import argparse
import math
import os
import time

from linkacq import mc, runtime
from linkacq import reference
from linkacq.scenario import preset

BENCHMARKS = {
    "BM1": dict(name="M1", model="nlpm", dof=2, psd_shape="blwgn", lsd=124.0, sided="two",
                f_cut=0.25),
    "BM2": dict(name="M2", model="hsm", dof=2, psd_shape="lorentz", lsd=math.sqrt(160.0),
                sided="two", f_rolloff=1.0),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=4000)
    ap.add_argument("--ref-trials", type=int, default=3)
    ap.add_argument("--only", choices=sorted(BENCHMARKS))
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    for key, kw in BENCHMARKS.items():
        if args.only and key != args.only:
            continue
        kw = dict(kw)
        sc = preset(kw.pop("name"), **kw)
        plan = mc.plan_for(sc)
        mc.simulate_block(sc, 10**6, 50, 0)  # warm the plan and sampler caches
        t, c = time.perf_counter(), time.process_time()
        r1 = mc.run(sc, args.trials, 1, executor="serial")
        serial = r1.trials / (time.perf_counter() - t)
        serial_cpu = r1.trials / (time.process_time() - c)
        t = time.perf_counter()
        pool = runtime.ProcessExecutor(cores)
        spec = sc.to_spec()  # start the workers and warm their plan / sampler caches
        list(pool.imap(mc.simulate_block, [(spec, 10**6 + i, 100, 0) for i in range(4 * cores)]))
        startup = time.perf_counter() - t
        t = time.perf_counter()
        r2 = mc.run(sc, args.trials, 1, executor=pool)
        par = r2.trials / (time.perf_counter() - t)
        pool.close()
        assert (r1.failures, r1.detected) == (r2.failures, r2.detected)
        sim = reference.ReferenceSimulator(sc)
        t = time.perf_counter()
        rr = reference.run_reference(sc, args.ref_trials, 1)
        ref = rr.trials / (time.perf_counter() - t)
        print(f"{key}: K={plan.n_tracks} tracks, HSM dt={plan.dt:.3g} s, "
              f"{plan.steps_per_window} steps/window; scan {plan.t_end:.4g} s, "
              f"reference dt={sim.dt:.3g} s")
        print(f"  engine 1 core : {serial:10.1f} trials/s   (P_fail {r1.p_fail:.4g}, {r1.trials} trials; "
              f"{serial_cpu:.1f} trials per CPU s)")
        print(f"  engine {cores} cores: {par:10.1f} trials/s   (pool start-up {startup:.2f} s)")
        print(f"  reference     : {ref:10.3f} trials/s   ({rr.trials} trials)")
        print(f"  speed ratio engine(1 core)/reference: {serial / ref:.3g}, "
              f"engine({cores} cores)/reference: {par / ref:.3g}")
        print(f"  target 20,000 trials/s on 2 cores: {par / 20000:.1%} reached")


if __name__ == "__main__":
    main()
