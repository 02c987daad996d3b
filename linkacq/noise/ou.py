"""Ornstein–Uhlenbeck paths: exact joint samples of a Lorentzian jitter component.

A Lorentzian component is an Ornstein–Uhlenbeck process (``C(τ) = σ² exp(−2π f_r|τ|)``,
Eq. 10), which is Markov: along the sorted times ``x₀ ~ N(0, σ²)``,
``x_{i+1} = ρ_i x_i + sqrt(1 − ρ_i²) σ z_i`` with ``ρ_i = exp(−2π f_r (t_{i+1} − t_i))`` is
exact for any steps, gaps included.  Cost O(n).  Units: time s, jitter µrad.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ou_path"]


def ou_path(t: np.ndarray, sigma: float, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Joint samples [µrad] of the OU process ``C(τ) = σ² e^{−rate |τ|}`` at the times ``t``
    (shape (batch, n) [s], rows sorted ascending; rows independent), ``sigma`` [µrad],
    ``rate = 2π f_r`` [1/s]."""
    z = rng.standard_normal(t.shape)
    step = np.diff(t, axis=1)
    out = np.empty_like(t)
    out[:, 0] = sigma * z[:, 0]
    if t.shape[1] == 1:
        return out
    # Columns whose step is the same in every row (the Monte Carlo's blocks of constant
    # dt) form runs of a time-invariant AR(1) recursion: scipy.signal.lfilter does each run
    # in C for all rows at once; the few other columns (gaps between blocks) take one
    # explicit step each.  Steps equal to the run's step up to the round-off of the times
    # themselves (start + i dt at |t| up to ~1e4 s) count as equal: the covariance error of
    # one step is <= rate · |δh| · σ², ~1e-10 σ² in the worst case (below the sampler's tol).
    h0 = step[0, 0]
    slack = max(1e-9 * abs(h0), 16.0 * np.finfo(float).eps * float(np.max(np.abs(t))))
    regular = np.all(np.abs(step - h0) <= slack, axis=0) if h0 > 0 else \
        np.zeros(step.shape[1], bool)
    if regular.sum() < 8:
        rho = np.exp(-rate * step)
        kick = sigma * np.sqrt(-np.expm1(-2.0 * rate * step)) * z[:, 1:]
        for i in range(1, t.shape[1]):
            out[:, i] = rho[:, i - 1] * out[:, i - 1] + kick[:, i - 1]
        return out
    from scipy.signal import lfilter

    rho0 = math.exp(-rate * h0)
    kick0 = sigma * math.sqrt(-math.expm1(-2.0 * rate * h0))

    def one(c):                                         # explicit step over column c
        rho = np.exp(-rate * step[:, c])
        kick = sigma * np.sqrt(-np.expm1(-2.0 * rate * step[:, c])) * z[:, c + 1]
        out[:, c + 1] = rho * out[:, c] + kick

    edges = np.flatnonzero(np.diff(np.concatenate([[False], regular, [False]]).astype(np.int8)))
    i = 0                                               # last computed column of out
    for a, b in zip(edges[::2], edges[1::2]):           # regular step columns [a, b)
        for c in range(i, a):
            one(c)
        out[:, a + 1:b + 1] = lfilter([1.0], [1.0, -rho0], kick0 * z[:, a + 1:b + 1], axis=1,
                                      zi=(rho0 * out[:, a])[:, None])[0]
        i = b
    for c in range(i, step.shape[1]):
        one(c)
    return out
