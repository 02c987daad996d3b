"""The sampler's interpolation kernel: a windowed sinc with a measured error bound, applied to
the coarse lattice values of each row (:mod:`linkacq.noise.sampler`, method (b)).

``h(u) = sinc(u) · exp(β (sqrt(1 − (u/K)²) − 1))``, ``|u| < K`` (u in units of the lattice step
Δ), 2K taps per sample.  Rows whose times lie on a grid commensurate with Δ take a polyphase
weight table (:func:`interp_polyphase`), others the weights of every sample
(:func:`interp_direct`); both are the same kernel to round-off.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["MAX_GRID_PHASES", "interp_direct", "interp_polyphase", "kernel", "kernel_error"]


def kernel(u: np.ndarray, half_width: int, beta: float) -> np.ndarray:
    """Windowed sinc ``sinc(u) exp(β(sqrt(1 − (u/K)²) − 1))`` for ``|u| < K``, else 0."""
    x2 = (u / half_width) ** 2
    win = np.exp(beta * (np.sqrt(np.maximum(1.0 - x2, 0.0)) - 1.0))
    return np.where(x2 < 1.0, np.sinc(u) * win, 0.0)


#: Most lattice phases a row's polyphase weight table may have beyond its number of samples.
MAX_GRID_PHASES = 4096


@functools.lru_cache(maxsize=4096)  # pure; the same few (K, β, band) recur for every sampler
def kernel_error(half_width: int, beta: float, band: float) -> float:
    """``ε = max |E_t(f)|`` over offsets ``t/Δ ∈ [0, 1)`` and ``|f Δ| <= band`` (grid)."""
    u0 = np.linspace(0.0, 1.0, 33)[:-1]
    fr = np.linspace(0.0, band, 65)
    taps = np.arange(-half_width + 1, half_width + 1)
    d = u0[:, None] - taps[None, :]                              # t/Δ − j
    w = kernel(d, half_width, beta)                              # (offsets, taps)
    ph = np.exp(-2j * np.pi * fr[:, None, None] * d[None, :, :])  # (f, offsets, taps)
    resp = np.einsum("ot,fot->fo", w, ph)
    return float(np.max(np.abs(resp - 1.0)))


def interp_polyphase(coarse: np.ndarray, base0: np.ndarray, u0: np.ndarray, t: np.ndarray,
                     n_ph: int, grid_unit: float, half_width: int, beta: float) -> np.ndarray:
    """Kernel interpolation for grid rows: one weight table of ``n_ph`` phases per row.

    Sample ``i`` of a row is at lattice position ``s_0 + i/n_ph``: phase ``p = i mod n_ph``
    (offset ``frac(u_0 + p/n_ph)``) and lattice step ``m = i // n_ph`` from the first
    sample.  Samples with the same ``m`` share one window of ``2K + 1`` lattice values
    (one more than the taps, for the phases that wrap past the next lattice point), so
    the work is a batched (windows × 2K+1) @ (2K+1 × n_ph) product per row: ~2K
    multiply-adds per sample and only one gathered window per lattice step, with no
    (batch, n, 2K) temporaries.  ``grid_unit`` [s] is the grid step ``Δ/n_ph``, ``half_width``
    and ``beta`` the kernel's ``K`` and ``β``.
    """
    k_half = half_width
    rows, n = t.shape
    g = grid_unit
    i = np.rint((t - t[:, :1]) / g).astype(np.int64)
    p = i % n_ph
    m = i // n_ph
    # phase offsets and whether they wrap past the next lattice point (integers: exact)
    up = u0[:, None] + np.arange(n_ph) / n_ph           # (rows, n_ph) in [0, 2)
    shift = (up >= 1.0).astype(np.int64)
    up = up - shift
    taps = np.arange(-k_half + 1, k_half + 1)
    w = kernel(up[:, :, None] - taps, k_half, beta)          # (rows, n_ph, 2K)
    w_ext = np.zeros((rows, 2 * k_half + 1, n_ph))
    r_idx = np.arange(rows)[:, None, None]
    cols = taps[None, None, :] + k_half - 1 + shift[:, :, None]       # 0 .. 2K
    w_ext[r_idx, cols, np.arange(n_ph)[None, :, None]] = w
    # distinct lattice steps per row -> window slots
    new = np.ones((rows, n), bool)
    new[:, 1:] = m[:, 1:] != m[:, :-1]
    slot = np.cumsum(new, axis=1) - 1
    n_slots = int(slot[:, -1].max()) + 1
    mvals = np.zeros((rows, n_slots), np.int64)
    mvals[:] = m[:, -1:]                                # padding: repeat the last step
    rr, cc = np.nonzero(new)
    mvals[rr, slot[rr, cc]] = m[rr, cc]
    start = base0[:, None] + mvals - k_half + 1         # window start in the row's lattice
    win = np.lib.stride_tricks.sliding_window_view(coarse, 2 * k_half + 1, axis=1)
    out = np.empty((rows, n))
    chunk = max(1, (1 << 20) // max(1, n_slots * (2 * k_half + 1)))   # ≈ 8 MB gathers
    for r0 in range(0, rows, chunk):
        r1 = min(rows, r0 + chunk)
        vals = win[np.arange(r0, r1)[:, None], start[r0:r1]]          # (c, slots, 2K+1)
        y = np.matmul(vals, w_ext[r0:r1])                              # (c, slots, n_ph)
        flat = (slot[r0:r1] * n_ph + p[r0:r1]) + (np.arange(r1 - r0) * (n_slots * n_ph))[:, None]
        out[r0:r1] = y.reshape(-1)[flat]
    return out

def interp_direct(coarse: np.ndarray, base: np.ndarray, u: np.ndarray, half_width: int,
                  beta: float) -> np.ndarray:
    """Kernel interpolation evaluating the 2K weights of every sample (any times)."""
    k_half = half_width
    taps = np.arange(-k_half + 1, k_half + 1)
    sign = 1.0 - 2.0 * (taps & 1)
    out = np.empty(u.shape)
    rows = max(1, (1 << 21) // max(1, u.shape[1] * taps.size))   # ≈ 16 MB per temporary
    for r0 in range(0, u.shape[0], rows):
        r1 = min(u.shape[0], r0 + rows)
        uu = u[r0:r1, :, None]
        d = uu - taps                                # (rows, n, 2K): distance in steps
        win = np.exp(beta * (np.sqrt(np.maximum(1.0 - (d / k_half) ** 2, 0.0)) - 1.0))
        # sinc(u − k) = (−1)^k sin(πu) / (π(u − k)); one sine per sample
        with np.errstate(invalid="ignore", divide="ignore"):
            w = (np.sin(np.pi * uu) * sign) / (np.pi * d)
        w[d == 0.0] = 1.0
        w *= win
        idx = base[r0:r1, :, None] + taps
        vals = np.take_along_axis(coarse[r0:r1], idx.reshape(r1 - r0, -1), axis=1)
        out[r0:r1] = np.einsum("rnk,rnk->rn", w, vals.reshape(w.shape))
    return out
