"""Rare-event benchmark "BR": LIM P_fail ≈ 1e-5 with the conditional estimator vs plain MC.

BR = M1 geometry (R_d 135 µrad, γ 67.5 µrad/s, T_int 1 s, σ_uc 872 µrad, w = R_d) at
D_t = 135 µrad (1.0 R_d), LIM, 1 dof, BLWGN f_cut 0.05 Hz, with the per-axis RMS at which
the analytic (Eq. 6) P_fail is 1e-5.  Prints the level (RMS and two-sided LSD), the analytic
P_fail, the conditional estimate with its 95 % interval and relative half-width, trials,
seconds, the variance-reduction factor, and the plain-MC trials that the same interval would
need, p(1−p)(1.96/(h p))² (h = the target relative half-width), with the plain engine's
measured throughput on the same pool -> the implied plain-MC time.

    python benchmarks/bench_rare.py [--trials 40000] [--workers 2] [--seed 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

from scipy.optimize import brentq  # noqa: E402

from linkacq import analytic, mc, rare, runtime  # noqa: E402
from linkacq.scenario import Scenario  # noqa: E402

R_D, PITCH, F_CUT, TARGET = 135.0, 135.0, 0.05, 1e-5
Z95 = 1.959963984540054


def br_level(target: float = TARGET) -> float:
    """Per-axis RMS [µrad] at which analytic.p_fail(σ, R_d, D_t) = target."""
    return brentq(lambda s: math.log(analytic.p_fail(s, R_D, PITCH)) - math.log(target),
                  5.0, R_D, xtol=1e-10)


def br_scenario(sigma: float) -> Scenario:
    return Scenario(
        detection_radius=R_D, track_pitch=PITCH, scan_speed=67.5, integration_time=1.0,
        sigma_uc=872.0, model="lim", dof=1, psd_shape="blwgn", f_cut=F_CUT,
        level_kind="rms", rms=sigma)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=40000)
    ap.add_argument("--plain-trials", type=int, default=20000,
                    help="trials of the plain engine run that measures its throughput")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--half-width", type=float, default=0.2, help="target relative half-width")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()

    sigma = br_level()
    lsd = sigma / math.sqrt(2.0 * F_CUT)  # σ² = 2 A² f_cut (two-sided A)
    sc = br_scenario(sigma)
    p_an = float(analytic.p_fail(sigma, R_D, PITCH))

    with runtime.ProcessExecutor(a.workers) as ex:
        # warm the workers (imports, plans) on both engines before timing
        rare.conditional_lim(sc, 2 * a.workers * runtime.BLOCK_TRIALS, 10**6, executor=ex)
        mc.run(sc, 2 * a.workers * runtime.BLOCK_TRIALS, 10**6, executor=ex)
        res = rare.conditional_lim(sc, a.trials, a.seed, executor=ex)
        t0 = time.perf_counter()
        plain = mc.run(sc, a.plain_trials, a.seed, executor=ex)
        plain_s = time.perf_counter() - t0
    p = res.p_fail
    lo, hi = res.ci95
    plain_rate = plain.trials / plain_s
    n_plain = p * (1 - p) * (Z95 / (a.half_width * p)) ** 2
    out = {
        "scenario": "BR", "spec": sc.to_spec(),
        "rms_per_axis_urad": sigma, "lsd_two_sided_urad_rtHz": lsd, "f_cut_Hz": F_CUT,
        "p_fail_analytic": p_an,
        "p_fail": p, "ci95": [lo, hi], "rel_half_width": res.rel_half_width,
        "trials": res.trials, "seconds": res.elapsed_s, "workers": a.workers,
        "variance_reduction": res.variance_reduction, "nonzero_fraction": res.nonzero / res.trials,
        "plain_trials_per_s": plain_rate, "plain_failures_in_run": plain.failures,
        "plain_trials_needed": n_plain, "plain_seconds_implied": n_plain / plain_rate,
        "conditional_trials_per_s": res.trials / res.elapsed_s,
    }
    if a.json:
        print(json.dumps(out, indent=1))
        return
    print(f"BR: D_t = {PITCH:g} µrad (1.0 R_d), LIM, 1 dof, BLWGN f_cut {F_CUT:g} Hz")
    print(f"level: RMS {sigma:.4f} µrad per axis = two-sided LSD {lsd:.3f} µrad/√Hz "
          f"(analytic Eq. 6 P_fail = {p_an:.3e})")
    print(f"conditional MC: P_fail = {p:.4e}  95 % CI [{lo:.4e}, {hi:.4e}]  "
          f"±{100 * res.rel_half_width:.1f} %")
    print(f"  {res.trials} trials in {res.elapsed_s:.1f} s on {a.workers} workers "
          f"({res.trials / res.elapsed_s:.0f} trials/s), {res.groups} angles, "
          f"{100 * res.nonzero / res.trials:.1f} % of draws with Y > 0")
    print(f"  variance-reduction factor p(1-p)/Var(Y) = {res.variance_reduction:.4g}")
    print(f"plain MC: {plain_rate:.0f} trials/s measured ({plain.trials} trials, "
          f"{plain.failures} failures); ±{100 * a.half_width:.0f} % needs "
          f"{n_plain:.3g} trials = {n_plain / plain_rate:.3g} s "
          f"({n_plain / plain_rate / 3600:.2f} h)")


if __name__ == "__main__":
    main()
