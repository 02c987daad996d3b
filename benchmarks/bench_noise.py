"""Throughput of linkacq.noise.JitterSampler on Monte-Carlo-like requests.

Prints samples/s and the share of time spent in the coarse-lattice FFT (circulant embedding)
versus the interpolation, plus the sampler's recorded error figures.

    python benchmarks/bench_noise.py
"""

import time

import numpy as np

from linkacq import noise
from linkacq.spectra import BLWGN, Lorentzian


def _times(rng, rows, blocks, per_block, dt, gap):
    base = np.concatenate([b * gap + np.arange(per_block) * dt for b in range(blocks)])
    return base + rng.uniform(0.0, 1000.0, (rows, 1))


def run(name, spectrum, rows, blocks, per_block, dt, gap, repeats=3):
    rng = np.random.default_rng(0)
    sampler = noise.JitterSampler(spectrum, dt_hint=dt)
    times = _times(rng, rows, blocks, per_block, dt, gap)
    sampler.sample(times[:8], rng)                      # build and cache the embedding
    best, timing_best = np.inf, {}
    for _ in range(repeats):
        timing = {}
        t0 = time.perf_counter()
        sampler.sample(times, rng, timing=timing)
        el = time.perf_counter() - t0
        if el < best:
            best, timing_best = el, timing
    n = times.size
    print(f"{name}: {rows} rows x {blocks} blocks x {per_block} samples, dt {dt} s, "
          f"blocks {gap} s apart")
    print(f"  {n / best:,.0f} samples/s  ({best * 1e3:.1f} ms per call, "
          f"{best / rows * 1e6:.1f} µs per row)")
    if timing_best:
        fft = timing_best.get("fft", 0.0)
        interp = timing_best.get("interpolation", 0.0)
        print(f"  FFT (lattice) {fft / best:.0%}, interpolation {interp / best:.0%}, "
              f"other (OU, checks) {(best - fft - interp) / best:.0%}")
    if sampler.step is not None:
        print(f"  lattice step {sampler.step:g} s, K = {sampler.half_width}, "
              f"interpolation error bound {sampler.interpolation_error:.1e}, "
              f"embedding error {sampler.embedding_error:.1e}")


if __name__ == "__main__":
    run("BM1-like BLWGN (124 µrad/√Hz two-sided, f_cut 0.25 Hz)", BLWGN(124.0, 0.25),
        rows=1000, blocks=6, per_block=230, dt=0.1, gap=100.0)
    run("M2-like Lorentzian (f_r = 1 Hz)", Lorentzian(160.0 ** 0.5, 1.0),
        rows=1000, blocks=4, per_block=100, dt=0.001, gap=0.13)
