"""Exploratory (not a library model): the HSM with the jitter sampled M times per passage.

The frozen-passage model of linkacq.trackcorr lies above the HSM Monte Carlo (the jitter moves
during a passage).  This probe samples each of the 2N passages at M instants (midpoints of M
equal steps along the track, straight track, 1 dof, half-width sqrt(R_d² − y²) of the detection
disc) and evaluates the union-of-boxes probability in 2N·M dimensions with trackcorr's fixed-seed
QMC, averaged over offset and radius like trackcorr.p_fail.  A sampled beam that is inside the
disc is detected in continuous time, so each M gives an upper bound of the (straight-track,
uniform-lag) HSM; it falls towards the continuous limit as M grows (slowly, ~M^−1/2).

    PYTHONPATH=. python scripts/probe_hsm_sampled.py --factors 1 --samples 4,8,16
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy import interpolate

from linkacq import trackcorr as T
from linkacq.scenario import preset


def sampled_hsm_p_fail(sc, samples, n_tracks=6, table_nodes=9):
    sp = sc.spectrum()
    sm = math.sqrt(float(sp.variance()))
    rd, d, g = sc.detection_radius, sc.effective_pitch, sc.scan_speed
    y = -rd + (np.arange(samples) + 0.5) * 2 * rd / samples
    half_width = np.sqrt(rd**2 - y**2) / sm
    k = T._tracks(n_tracks)
    order = np.argsort(np.abs(y), kind="stable")  # samples near closest approach first
    kk = np.repeat(k, samples)
    tm = np.tile(y[order] / g, k.size)
    rr = np.tile(half_width[order], k.size)
    r, wr = T._radius_nodes(sc.sigma_uc, sc.r_max)
    taus = 2 * math.pi * r / g
    xs, ws = T._offset_nodes(rd, d, n_tracks)
    nodes = np.geomspace(taus.min(), taus.max(), table_nodes)
    vals, errs = [], []
    for tau in nodes:
        lag = (kk[:, None] - kk[None, :]) * tau + (tm[:, None] - tm[None, :])
        corr = np.asarray(sp.autocorrelation(np.abs(lag)))
        v, e = T._qmc_offset_average(xs / sm, ws, kk, d / sm, rr, corr, T.QMC_LOG2)
        vals.append(v)
        errs.append(e)
    p = float(interpolate.PchipInterpolator(np.log(nodes), vals)(np.log(taus)) @ wr)
    return p, max(errs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--factors", default="1", help="γ / γ_M2, comma-separated")
    ap.add_argument("--samples", default="4,8,16", help="M, comma-separated")
    a = ap.parse_args()
    m2 = preset("M2")
    print("gamma[µrad/s] M P_fail(sampled, upper bound) qmc_err")
    for f in (float(x) for x in a.factors.split(",")):
        sc = m2.replace(scan_speed=m2.scan_speed * f)
        for m in (int(x) for x in a.samples.split(",")):
            p, e = sampled_hsm_p_fail(sc, m)
            print(f"{sc.scan_speed:.4g} {m} {p:.4g} {e:.1g}", flush=True)


if __name__ == "__main__":
    main()
