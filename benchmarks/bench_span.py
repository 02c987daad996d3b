"""Where BM1's cost per trial goes at σ_uc and 4 σ_uc, and what that implies for the σ_uc ratio.

    python benchmarks/bench_span.py [--trials N]

BM1's jitter (BLWGN, f_cut 0.25 Hz) is drawn exactly on one lattice per trial and axis that
spans all the tracks in reach of the target (:meth:`linkacq.noise.JitterSampler.lattice_flat`):
i.i.d. Nyquist samples (one normal each) and, for the refined phases, their linear convolution
with the sinc (one real FFT pair per row).  The tracks of a target at radius r are 2π r/γ apart,
so that span grows with σ_uc while everything else (screening, Simpson energies, geometry) does
not.  This script replays the engine's own lattice requests (recorded during a run) with warm
caches and splits the cost per trial into

* the lattice: the engine's ``lattice_flat``, and inside it the normals alone and one
  rfft + irfft pass over the same rows;
* the rest: the trial cost minus the lattice.

It then prints the σ_uc × 4 cost ratio the engine has, and the ratio it would have if the
lattice cost were only (a) its normals plus one FFT pass, (b) one FFT pass, (c) its normals:
(a) is what the engine's construction pays at least, (b) what any construction that convolves
over the whole span pays at least, (c) what any construction that draws every Nyquist sample
pays at least.  CPU time of this process (one BLAS thread, as in the engine's blocks); run it
on a quiet machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.fft as sfft

from linkacq import mc, runtime
from linkacq import noise
from linkacq.noise.sampler import bucket_array
from linkacq.scenario import preset

from bench_mc import BENCHMARKS


def recorded_requests(sc, trials):
    """(cost per trial [s], the lattice_flat row-length arrays the engine asked for)."""
    calls = []
    original = noise.JitterSampler.lattice_flat

    def record(self, n, rng, **kw):
        calls.append(np.asarray(n).copy())
        return original(self, n, rng, **kw)

    mc.simulate_block(sc, 10**6, 1000, 0)          # warm the plan and lattice caches
    noise.JitterSampler.lattice_flat = record
    try:
        t = time.process_time()
        mc.run(sc, trials, 1, executor="serial")
        t = time.process_time() - t
    finally:
        noise.JitterSampler.lattice_flat = original
    return t / trials, calls


def groups(js, calls):
    """(rows, n_c) of every group the sampler draws (one row length each)."""
    out = []
    for n in calls:
        sizes = bucket_array(n)
        for n_c in np.unique(sizes):
            out.append((int(np.count_nonzero(sizes == n_c)), int(n_c)))
    return out


@runtime.deterministic_blas                   # one BLAS thread, as in the engine's blocks
def replay(js, calls, reps=2):
    """CPU time [s] of the lattice, of its normals alone and of one FFT pass, all calls."""
    rng = np.random.default_rng(1)
    for n in calls:                                   # fill the remaining size caches
        js.lattice_flat(n, rng)
    t_lat = t_norm = t_fft = 0.0
    for _ in range(reps):
        t = time.process_time()
        for n in calls:
            js.lattice_flat(n, rng)
        t_lat += time.process_time() - t
        for rows, n_c in groups(js, calls):
            n, length, _, tails = js._nyq.plan(n_c)
            n_src = n + 2 * js._nyq.pad + 1
            t = time.process_time()
            z = rng.standard_normal((rows, n_src + tails.shape[1]))
            t_norm += time.process_time() - t
            chunk = max(1, (1 << 17) // length)        # rows per pass, as NyquistLattice.sample
            t = time.process_time()
            for a in range(0, rows, chunk):
                blk = z[a:a + chunk, :n_src]
                sfft.irfft(sfft.rfft(blk, n=length, axis=-1, workers=1), n=length, axis=-1,
                           workers=1, overwrite_x=True)
            t_fft += time.process_time() - t
    return t_lat / reps, t_norm / reps, t_fft / reps


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=4000)
    args = ap.parse_args()
    kw = dict(BENCHMARKS["BM1"])
    base = preset(kw.pop("name"), **kw)
    rows = {}
    for factor in (1, 4):
        sc = base.replace(sigma_uc=factor * base.sigma_uc)
        per_trial, calls = recorded_requests(sc, args.trials)
        js = mc.plan_for(sc).sampler
        lat, norm, fft = (x / args.trials for x in replay(js, calls))
        sources = np.mean([js._nyq.plan(int(b))[0] for n in calls for b in bucket_array(n)])
        rest = per_trial - lat
        rows[factor] = dict(trial=per_trial, lat=lat, norm=norm, fft=fft, rest=rest)
        print(f"BM1 σ_uc × {factor}: {per_trial * 1e6:6.1f} µs CPU/trial = lattice {lat * 1e6:6.1f} "
              f"(normals {norm * 1e6:5.1f}, one FFT pass {fft * 1e6:5.1f}) + rest {rest * 1e6:5.1f}; "
              f"{sources:.0f} Nyquist samples per row on average")
    one, four = rows[1], rows[4]

    def ratio(part):
        return (four["rest"] + part(four)) / (one["rest"] + part(one))

    print(f"  σ_uc × 4 cost ratio: engine {four['trial'] / one['trial']:.2f} (target <= 1.5)")
    print(f"  with the lattice at its normals + one FFT pass: {ratio(lambda r: r['norm'] + r['fft']):.2f}")
    print(f"  with the lattice at one FFT pass alone:         {ratio(lambda r: r['fft']):.2f}")
    print(f"  with the lattice at its normals alone:          {ratio(lambda r: r['norm']):.2f}")


if __name__ == "__main__":
    main()
