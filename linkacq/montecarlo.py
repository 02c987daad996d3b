"""Monte Carlo engine: P_fail of a scenario by simulating only the passages near the target.

A trial draws the target position (2-D Gaussian, σ_uc per axis) and, for the NLPM, one random
phase of the integration-window lattice.  Instead of propagating the beam over the whole scan
(cost ∝ scan length, see :mod:`linkacq.reference`), the engine simulates a fixed number K of
*tracks* around the target:

1. Passages: the nominal beam angle equals the target's polar angle φ at θ_k = φ + 2πk
   (with drift, iterated on the target's position at the passage time).  The K tracks are
   centred on the nearest one; tracks before the scan start or after its end are masked.
2. Relevance: a track matters only if the beam can come within the model's reach d of the
   target: d = R_d (HSM), R_d(1) (LIM), d* = w sqrt(ln(T_int/E_crit)/2) (NLPM).  With jitter
   bounded by ``TAIL_SIGMA`` = z per-axis RMS σ, the nominal beam must be within
   D = d + z σ of the target; for 1-dof jitter the beam also stays on the ray of its polar
   angle, so r_t |sin(θ − φ)| <= d.  Each track contributes the exact arc (in θ) where both
   hold, converted to a time block.  Neglected excursions change P_fail by at most about
   K · 2Φ(−z) per trial (reported as ``tail_bound``).
3. Sampling: the blocks of a trial are laid out in time order without overlap and the jitter
   is drawn at *all* block times of the trial in one call to
   :meth:`linkacq.noise.JitterSampler.sample`, so correlations between tracks (Sec. 4.1) and
   within a passage (Sec. 4.2) are exact.  LIM window means come jointly for all windows of
   all tracks from :func:`linkacq.noise.sample_window_means`.
   NLPM with BLWGN jitter (``_Plan.screen``): each trial's jitter is drawn once on its exact
   Nyquist-based lattice (:meth:`linkacq.noise.JitterSampler.lattice_flat`; refined p times
   so that T_int is a whole number of its steps, `_lattice_commensurate`) and every window
   is screened by a rigorous distance bound (see :func:`_nlpm_screened`); only windows that
   can detect get Simpson nodes, interpolated exactly from the same lattice.
   HSM with BLWGN jitter (`_hsm_on_lattice`): the samples are the points of that lattice
   itself, refined to a step <= dt (`_hsm_lattice_step`); groups of p steps that provably
   stay beyond R_d are skipped (exact bound, no probability neglected).
4. Detection on the samples with :mod:`linkacq.detection`.
5. HSM with Ornstein–Uhlenbeck (Lorentzian) jitter (`_hsm_tree_bucket`): the dense path is
   the dt-sampled one above, but only its samples that matter are drawn.  The jitter is drawn
   every 2^HSM_LEVELS dt; an interval is bisected, its midpoint drawn from the exact OU bridge of
   its ends (Markov property), unless a rigorous bound (`_hsm_excluded`: nominal curvature,
   rotation of the jitter frame, bridge excursion <= HSM_BRIDGE_Z sqrt(S)) shows that the dense
   path cannot come within R_d inside it; intervals of dt get the exact segment test.  After
   the first sample within R_d, later intervals of that trial are dropped (early exit: they
   cannot change the hit flag or the first-contact time).  The law of the result is that of
   the dense path except with probability <= 2 dof exp(−2 z²) (1e-17 at z = 4.5) per interval
   left unrefined (at most twice the trial's dt steps: ~1e-14 per trial for BM2), far below
   ``tail_bound``.  Other spectra (power law, tabulated, sums) keep the dense path
   (`_hsm_bucket`).

Trials with similar block lengths are grouped ("buckets") so arrays stay rectangular; cost per
trial does not grow with the scan length.

Reproducibility (docs/conventions.md): trials are drawn in blocks of ``BLOCK_TRIALS``; block b uses
``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(b,)))``; integer counts are
summed in block order, so (scenario, trials, seed) gives identical counts for any executor or
number of workers.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import json
import math
import multiprocessing
import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator

import numpy as np
import threadpoolctl

from . import analytic, detection
from .scan import Spiral, arc_length, theta_at_arc_length

__all__ = [
    "BLOCK_TRIALS",
    "HIST_BINS",
    "RAW_TIMES_MAX_TRIALS",
    "TAIL_SIGMA",
    "BlockCounts",
    "FuturesExecutor",
    "MCResult",
    "ProcessExecutor",
    "STREAM_VERSION",
    "SerialExecutor",
    "run",
    "simulate_block",
    "wilson_interval",
]

#: Trials per block: the unit of seeding and of work shipped to a worker (part of the
#: reproducibility contract: changing it changes the random streams).
BLOCK_TRIALS = 1000
#: Version of the layout of the random streams (what a seed's numbers are): bumped whenever a
#: change of the engine gives other counts for the same (scenario, trials, seed), so that
#: stored results (``linkacq figures`` resumes from them) are never mixed across layouts.
#: 2: HSM with OU jitter by bridge refinement; BLWGN lattices from Nyquist samples.
#: 3: NLPM Simpson intervals per window rounded up to the BLWGN lattice (screening applies).
#: 4: NLPM with BLWGN on a Nyquist lattice refined p >= 2 times (T_int a multiple of its step);
#:    HSM with BLWGN sampled on that exact lattice (step Δ_N/p <= dt).
STREAM_VERSION = 4
#: Jitter excursions beyond TAIL_SIGMA per-axis RMS are neglected when selecting tracks and
#: time blocks; the neglected probability is at most about K · 2Φ(−z) per trial.
TAIL_SIGMA = 6.0
#: Bins of the detection-time histogram over [0, t_end].
HIST_BINS = 100
#: Memory for the per-trial window-mean covariances of one LIM chunk [bytes].
LIM_COV_BYTES = 96 * 2**20
#: Raw detection times are kept only up to this many trials.
RAW_TIMES_MAX_TRIALS = 100_000
#: Relative RMS error tolerated when the jitter between two samples is linearly interpolated,
#: as a fraction of R_d (HSM) or of the waist (NLPM); sets the sample step (see `_jitter_step`).
INTERP_TOL = 0.03
#: Largest beam motion per sample, as a fraction of R_d (HSM: nominal motion only, the
#: segment minimum is exact for it) or of w (NLPM: nominal motion + RMS jitter increment).
MOTION_TOL = 0.25
#: Fewest Simpson intervals per NLPM window.
MIN_STEPS_PER_WINDOW = 4
#: NLPM window screening (BLWGN jitter, see `_nlpm_screened`): a window's Simpson nodes are
#: simulated only where the beam can come within the reach d* given the jitter's lattice values;
#: the deviation of the jitter from their linear interpolation is bounded at each node except
#: with probability <= SCREEN_NODE_PROB (Gaussian tail), so a screened-out window detects with
#: at most that probability per node (bound per trial: `_Plan.screen_bound`).
SCREEN_NODE_PROB = 1e-16
#: Switch of the screening (off: every window of the screened path is simulated; the tests
#: compare both on the same random stream).
NLPM_SCREEN = True
#: HSM with BLWGN jitter samples the beam at the points of the exact Nyquist lattice
#: (`_hsm_on_lattice`); False: the general path (JitterSampler.sample at the dt grid; tests).
HSM_LATTICE = True
#: ... and skips the groups of lattice steps that provably miss R_d (exact; False: tests).
HSM_SCREEN = True
#: Growth factor of the bucket size ladder (block lengths are rounded up to it).
_BUCKET_RATIO = 2.0 ** (1.0 / 3.0)
_Z95 = 1.959963984540054
_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: glibc malloc settings of the pool workers: arrays of a few MB are allocated and freed for
#: every bucket; with the default (dynamic) mmap threshold many of them were fresh mmaps, so
#: every block paid page faults and kernel page zeroing (BM1: 103k minor faults and 0.22 s system
#: time per 3000 trials -> 7k and 0.05 s; BM2 0.11 -> 0.02 s).  Keeping them on the heap costs
#: a flat, bounded RSS (freed memory above 512 MB is still returned).
_MALLOC_VARS = {"MALLOC_MMAP_THRESHOLD_": str(256 << 20), "MALLOC_TRIM_THRESHOLD_": str(512 << 20),
                "MALLOC_TOP_PAD_": str(64 << 20)}


# ---------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------
def wilson_interval(k: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (95 % by default); (nan, nan) if n = 0."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


@dataclass
class BlockCounts:
    """Integer counts (and detection-time statistics) of one block of trials."""

    block_index: int
    trials: int
    failures: int
    outside_scan: int
    detected: int
    time_sum: float
    time_hist: np.ndarray
    times: np.ndarray  # detection times of the detected trials, in trial order


@dataclass
class MCResult:
    """Outcome of a Monte Carlo run.

    ``p_fail = failures / (trials − outside_scan)``: targets outside the scan are counted apart
    and never mixed into the jitter failure probability.  ``ci95`` is the Wilson 95 % interval.
    Detection times [s] are summarised in bounded memory: count, mean, a histogram with
    ``HIST_BINS`` bins over [0, t_end] and, up to ``RAW_TIMES_MAX_TRIALS`` trials, the raw times.
    """

    trials: int
    failures: int
    outside_scan: int
    detected: int
    seed: int
    scenario: dict
    model: str
    elapsed_s: float = 0.0
    cancelled: bool = False
    requested_trials: int = 0
    block_trials: int = BLOCK_TRIALS
    tail_bound: float = 0.0
    detection_time_sum: float = 0.0
    detection_time_bins: np.ndarray = field(default_factory=lambda: np.zeros(HIST_BINS + 1))
    detection_time_hist: np.ndarray = field(default_factory=lambda: np.zeros(HIST_BINS, np.int64))
    detection_times: np.ndarray | None = None

    @property
    def inside(self) -> int:
        """Trials whose target lies inside the scan."""
        return self.trials - self.outside_scan

    @property
    def p_fail(self) -> float:
        return self.failures / self.inside if self.inside > 0 else math.nan

    @property
    def ci95(self) -> tuple[float, float]:
        return wilson_interval(self.failures, self.inside)

    @property
    def p_outside(self) -> float:
        """Fraction of trials whose target is outside the scan (R > R_max)."""
        return self.outside_scan / self.trials if self.trials else math.nan

    @property
    def detection_time_count(self) -> int:
        return self.detected

    @property
    def detection_time_mean(self) -> float:
        return self.detection_time_sum / self.detected if self.detected else math.nan

    def _add(self, c: BlockCounts, keep_times: bool) -> None:
        self.trials += c.trials
        self.failures += c.failures
        self.outside_scan += c.outside_scan
        self.detected += c.detected
        self.detection_time_sum += c.time_sum
        self.detection_time_hist = self.detection_time_hist + c.time_hist
        if keep_times:
            self.detection_times = np.concatenate([self.detection_times, c.times])

    def to_dict(self) -> dict:
        """JSON-ready summary (finite floats, lists)."""
        lo, hi = self.ci95

        def fin(x):
            return float(x) if math.isfinite(x) else None

        d = {
            "trials": self.trials,
            "failures": self.failures,
            "p_fail": fin(self.p_fail),
            "ci95": [fin(lo), fin(hi)],
            "outside_scan": self.outside_scan,
            "detected": self.detected,
            "seed": self.seed,
            "model": self.model,
            "elapsed_s": self.elapsed_s,
            "cancelled": self.cancelled,
            "requested_trials": self.requested_trials,
            "block_trials": self.block_trials,
            "tail_bound": self.tail_bound,
            "scenario": self.scenario,
            "detection_time": {
                "count": self.detected,
                "mean_s": fin(self.detection_time_mean),
                "bin_edges_s": [float(x) for x in self.detection_time_bins],
                "histogram": [int(x) for x in self.detection_time_hist],
            },
        }
        if self.detection_times is not None:
            d["detection_time"]["times_s"] = [float(x) for x in self.detection_times]
        return d


# ---------------------------------------------------------------------------------------------
# per-scenario plan (cached per process)
# ---------------------------------------------------------------------------------------------
def _jitter_step(spectrum, length: float) -> float:
    """Largest step whose linear-interpolation error of the jitter has RMS <= INTERP_TOL·length.

    Midpoint error of linear interpolation, e = x(t + h/2) − (x(t) + x(t + h))/2, has variance
    1.5 C(0) + 0.5 C(h) − 2 C(h/2) for autocovariance C.
    """
    if spectrum is None:
        return math.inf
    c0 = float(spectrum.autocovariance(0.0))
    target = (INTERP_TOL * length) ** 2
    if c0 <= target / 4.0:
        return math.inf

    def err(h):
        return 1.5 * c0 + 0.5 * float(spectrum.autocovariance(h)) - 2.0 * float(spectrum.autocovariance(h / 2))

    f99 = spectrum.bandwidth(0.99)
    hi = 1.0 / f99
    while err(hi) < target and hi < 1e12:
        hi *= 2.0
    lo = hi / 2.0
    while err(lo) >= target and lo > 1e-15:
        lo /= 2.0
    for _ in range(40):  # geometric bisection
        mid = math.sqrt(lo * hi)
        if err(mid) < target:
            lo = mid
        else:
            hi = mid
    return lo


def _motion_step(spectrum, dof: int, speed: float, length: float) -> float:
    """Largest step over which the beam moves at most MOTION_TOL·length (RMS jitter increment).

    Nominal motion γ h plus the RMS jitter increment sqrt(dof · 2 (C(0) − C(h))) — defined for
    rough (e.g. Lorentzian) as well as smooth jitter.
    """
    limit = MOTION_TOL * length
    if spectrum is None:
        return limit / speed
    c0 = float(spectrum.autocovariance(0.0))

    def move(h):
        return speed * h + math.sqrt(max(dof * 2.0 * (c0 - float(spectrum.autocovariance(h))), 0.0))

    hi = limit / speed
    if move(hi) <= limit:
        return hi
    lo = hi
    while move(lo) > limit and lo > 1e-15 * hi:
        lo /= 2.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if move(mid) <= limit:
            lo = mid
        else:
            hi = mid
    return lo


#: Largest Nyquist-lattice refinement p = Δ_N/Δ the NLPM screening may choose (the lattice
#: costs ~p − 1 convolutions per Nyquist step of a trial's span, gaps between passages included).
LATTICE_P_MAX = 12


def _screen_margin(sampler, spectrum) -> tuple[float, float]:
    """ρ: 2-D bound on the deviation of the jitter from the linear interpolation of its
    lattice values, exceeded at a node with probability ``SCREEN_NODE_PROB`` at most.

    The deviation at offset a ∈ [0, 1) of a lattice step is Σ_j w_j(a) x_j with the kernel
    weights minus the linear-interpolation weights; its variance v(a) = wᵀ C w (C the lattice
    covariance) is evaluated on 401 offsets and padded by 5 % (a smooth function of a);
    χ²₂ tail: P(|e| > ρ) = exp(−ρ²/(2 v)).  Returns ``(ρ, v_max)``.
    """
    k = sampler.half_width
    taps = np.arange(-k + 1, k + 1)
    a = np.linspace(0.0, 1.0, 401)
    w = sampler.kernel_weights(a)                       # (401, 2K)
    w[:, k - 1] -= 1.0 - a                              # minus the linear interpolant
    w[:, k] -= a
    lag = np.abs(taps[:, None] - taps[None, :]) * sampler.step
    cov = np.asarray(spectrum.autocovariance(lag), float)
    v = np.einsum("ai,ij,aj->a", w, cov, w)
    v_max = 1.05 * float(v.max()) + 1e-12 * sampler.variance
    return math.sqrt(2.0 * v_max * math.log(1.0 / SCREEN_NODE_PROB)), v_max


def _nyquist_step(spectrum):
    """Δ_N = 1/(2 f_c) [s] where the jitter is sampled on the exact BLWGN Nyquist lattice
    (:mod:`linkacq.noise`), else None."""
    if spectrum is None:
        return None
    from . import noise

    natural = noise.JitterSampler(spectrum)
    if not natural.lattice_only or natural._nyq is None:
        return None
    return natural.step * natural.lattice_phases


def _lattice_commensurate(spectrum, t_int: float, m: int):
    """``(m, q)``: Simpson intervals per NLPM window and the sampler's oversampling q, chosen
    so that the NLPM window screening applies (``_Plan.screen``).

    For BLWGN jitter the sampler's lattice is the Nyquist lattice refined p times,
    Δ = Δ_N/p (q = 2p, :mod:`linkacq.noise`), and the screening needs T_int = n Δ: p is the
    smallest of 2 … ``LATTICE_P_MAX`` with T_int p/Δ_N a whole number (a finer lattice makes
    the screening margin smaller but costs more than it saves: measured on the Fig. 10 points,
    f_cut 2 Hz, LSD 300 µrad/√Hz, 2 dof: ≈ 40 / 25 / 75 / 90–160 ms per trial at p = 2 / 4 /
    5 / 6).  m is
    rounded up to a multiple of n (and kept even) — more nodes, never fewer, so the accuracy
    is unchanged.  Other jitter, or no such p: ``(m, 4.0)`` (the sampler's default).
    """
    step_n = _nyquist_step(spectrum)
    if step_n is None:
        return m, 4.0
    for p in range(2, LATTICE_P_MAX + 1):
        n = t_int * p / step_n
        if abs(n - round(n)) <= 1e-9 * n and round(n) >= 1:
            n = int(round(n))
            m = -(-m // n) * n
            return (m + n if m % 2 else m), 2.0 * p
    return m, 4.0


#: Largest refinement p of the BLWGN Nyquist lattice for the HSM (its interpolation table has
#: p − 1 rows of ~27 taps: 100,000 is ~22 MB; f_cut ~1e-4 Hz on the M1 geometry).
HSM_LATTICE_P_MAX = 100_000


def _hsm_lattice_step(spectrum, dt: float):
    """``(dt', q)``: the HSM sample step and the sampler's oversampling.

    For BLWGN jitter the HSM samples the beam on the Nyquist lattice refined p times,
    dt' = Δ_N/p <= dt with the smallest such p >= 2 (q = 2p): there the sampler's values are
    the exact lattice values themselves (no interpolation kernel), and a step <= dt keeps the
    accuracy of the piecewise-linear path.  Other jitter: ``(dt, 4.0)``.
    """
    step_n = _nyquist_step(spectrum)
    if step_n is None:
        return dt, 4.0
    p = max(2, math.ceil(step_n / dt * (1.0 - 1e-12)))
    if p > HSM_LATTICE_P_MAX:  # jitter far slower than dt (f_cut 1e-9 Hz: p ~ 1e9): the
        return dt, 4.0         # sampler's tables of p rows would outweigh the general path
    return step_n / p, 2.0 * p


def _ladder(n):
    """Round block sizes up to a geometric ladder (ratio 2^(1/3)) to group similar trials."""
    n = np.maximum(np.asarray(n, dtype=np.int64), 1)
    e = np.ceil(np.log(n) / math.log(_BUCKET_RATIO) - 1e-9)
    v = np.ceil(_BUCKET_RATIO ** e).astype(np.int64)
    return np.maximum(v, n)


@dataclass(frozen=True)
class _Plan:
    scenario: Any
    spiral: Spiral
    thresholds: detection.Thresholds
    spectrum: Any
    sigma: float  # per-axis jitter RMS [µrad]
    dof: int
    model: str
    reach: float  # model reach d [µrad]
    disk: float  # D = d + z σ + margin [µrad]
    ray: float  # ray criterion distance [µrad]
    n_tracks: int
    velocity: tuple[float, float]
    radial_velocity: float
    dt: float  # HSM sample step [s]
    steps_per_window: int  # NLPM Simpson intervals per window
    lim_side: int  # J
    lim_radii: np.ndarray  # R_d(n) of the 2J LIM windows
    t_end: float
    oversampling: float = 4.0  # the sampler's q = 1/(Δ f_max) (NLPM, BLWGN: 2p)

    @property
    def moving(self) -> bool:
        return self.velocity != (0.0, 0.0) or self.radial_velocity != 0.0

    @property
    def tail_bound(self) -> float:
        from scipy.special import ndtr

        if self.sigma == 0:
            return 0.0
        return float(self.n_tracks * 2.0 * ndtr(-TAIL_SIGMA)) + self.screen_bound

    @functools.cached_property
    def screen(self):
        """NLPM window screening parameters, or None where the screened path does not apply.

        Applies to band-limited jitter on the exact Nyquist lattice (BLWGN, see
        :mod:`linkacq.noise`) whose step divides T_int.  ``margin`` ρ bounds the 2-D deviation
        of the jitter from the linear interpolation of its lattice values at a node except with
        probability ``exp(−ρ²/(2 v)) = SCREEN_NODE_PROB``, v the largest variance of that
        deviation per axis (the two axes are independent; χ²₂ tail).
        """
        if self.model != "nlpm" or self.spectrum is None:
            return None
        js = self.sampler
        if not js.lattice_only or js._nyq is None:
            return None
        t_int = self.thresholds.integration_time
        n_t = t_int / js.step
        if abs(n_t - round(n_t)) > 1e-9 * n_t or round(n_t) < 1:
            return None
        margin, v_max = _screen_margin(js, self.spectrum)
        return {"n_t": int(round(n_t)), "margin": margin, "v_max": v_max}

    @functools.cached_property
    def hsm_lattice(self) -> bool:
        """Whether the HSM samples the beam at the points of the exact BLWGN lattice (its step
        is the plan's ``dt``, see `_hsm_lattice_step`)."""
        if self.model != "hsm" or self.spectrum is None:
            return False
        js = self.sampler
        return bool(js.lattice_only and js._nyq is not None
                    and abs(js.step - self.dt) <= 1e-12 * self.dt)

    @property
    def screen_bound(self) -> float:
        """Bound on the change of P_fail per trial by the NLPM window screening."""
        if self.screen is None or not NLPM_SCREEN:
            return 0.0
        t_int = self.thresholds.integration_time
        windows = 2.0 * self.disk / (self.spiral.speed * t_int) + 2.0
        return float(self.n_tracks * windows * (self.steps_per_window + 1) * SCREEN_NODE_PROB)

    @functools.cached_property
    def sampler(self):
        if self.spectrum is None:
            return None
        from . import noise

        hint = self.dt if self.model == "hsm" else (
            self.thresholds.integration_time / self.steps_per_window)
        return noise.JitterSampler(self.spectrum, dt_hint=hint, oversampling=self.oversampling)


def _scenario_of(scenario):
    from .scenario import Scenario

    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (dict, str)):
        return Scenario.from_spec(scenario)
    raise TypeError(f"scenario must be a Scenario or its spec dict, got {type(scenario).__name__}")


@functools.lru_cache(maxsize=16)
def _plan_cached(spec_json: str) -> _Plan:
    return _build_plan(_scenario_of(json.loads(spec_json)))


def _plan(scenario) -> _Plan:
    sc = _scenario_of(scenario)
    return _plan_cached(json.dumps(sc.to_spec(), sort_keys=True))


def _build_plan(sc) -> _Plan:
    spiral = Spiral.from_scenario(sc)
    thr = detection.detection_thresholds(sc)
    spectrum = sc.spectrum()
    sigma = 0.0 if spectrum is None else float(spectrum.rms())
    if sigma == 0.0:
        spectrum = None
    model, dof = sc.model, int(sc.dof)
    gamma, t_int = sc.scan_speed, sc.integration_time

    lim_side = analytic.windows_per_side(thr.detection_radius, gamma, t_int)
    lim_radii = thr.window_radius(detection.lim_window_orders(lim_side))
    if model == "hsm":
        reach = thr.detection_radius
    elif model == "lim":
        reach = float(lim_radii.max())
    else:
        reach = thr.nlpm_reach
    zs = TAIL_SIGMA * sigma
    vx, vy = float(sc.target_velocity_x), float(sc.target_velocity_y)
    v_r = float(sc.radial_velocity)
    speed = math.hypot(vx, vy) + abs(v_r)
    base = reach + zs
    margin = speed * 4.0 * math.pi * (base + sc.track_pitch) / gamma
    disk = base + margin
    ray = reach + margin + (zs if dof == 2 else 0.0)
    spacing = sc.track_pitch - speed * 2.0 * math.pi * (spiral.r_max + disk) / gamma
    if spacing < 0.1 * sc.track_pitch:
        from .scenario import ScenarioError

        raise ScenarioError(
            f"target drift of {speed:.4g} µrad/s moves the target by more than 0.9 track pitch "
            f"per revolution at R_max: the Monte Carlo passage model does not apply")
    half = int(math.ceil((disk + 0.5 * sc.track_pitch) / spacing)) + 1
    n_tracks = 2 * half + 1

    rd = thr.detection_radius
    dt = min(_jitter_step(spectrum, rd), MOTION_TOL * rd / gamma)
    step = min(_jitter_step(spectrum, thr.waist), _motion_step(spectrum, dof, gamma, thr.waist))
    m = max(MIN_STEPS_PER_WINDOW, int(math.ceil(t_int / step)))
    m += m % 2
    q = 4.0
    if model == "nlpm":
        m, q = _lattice_commensurate(spectrum, t_int, m)
    elif model == "hsm":
        dt, q = _hsm_lattice_step(spectrum, dt)
    return _Plan(scenario=sc, spiral=spiral, thresholds=thr, spectrum=spectrum, sigma=sigma,
                 dof=dof, model=model, reach=float(reach), disk=float(disk), ray=float(ray),
                 n_tracks=n_tracks, velocity=(vx, vy), radial_velocity=v_r, dt=float(dt),
                 steps_per_window=m, lim_side=lim_side, lim_radii=np.asarray(lim_radii, float),
                 t_end=spiral.t_end, oversampling=q)


# ---------------------------------------------------------------------------------------------
# geometry of the passages
# ---------------------------------------------------------------------------------------------
def _wrap(x):
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def _target_velocity(plan: _Plan, p0):
    """Per-trial target velocity (v_x, v_y) − v_r ê_r(φ0) [µrad/s], shape (B, 2)."""
    v = np.broadcast_to(np.asarray(plan.velocity, float), p0.shape).copy()
    if plan.radial_velocity:
        r = np.hypot(p0[:, 0], p0[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            er = np.where(r[:, None] > 0, p0 / r[:, None], 0.0)
        v -= plan.radial_velocity * er
    return v


def _passages(plan: _Plan, p0, vel):
    """Passage angles θ_k (B, K) and target position there for the K tracks around the target."""
    sp = plan.spiral
    two_pi = 2.0 * math.pi
    phi0 = np.mod(np.arctan2(p0[:, 1], p0[:, 0]), two_pi)
    r0 = np.hypot(p0[:, 0], p0[:, 1])
    k0 = np.round((r0 - sp.a * phi0) / sp.pitch)
    if plan.moving:
        for _ in range(2):
            th = phi0 + two_pi * k0
            for _ in range(3):
                t = sp.time_at(np.maximum(th, 0.0))
                p = p0 + vel * t[:, None]
                th = th + _wrap(np.arctan2(p[:, 1], p[:, 0]) - th)
            k0 = k0 + np.round((np.hypot(p[:, 0], p[:, 1]) - sp.a * th) / sp.pitch)
    half = plan.n_tracks // 2
    k = k0[:, None] + np.arange(-half, half + 1)
    theta = phi0[:, None] + two_pi * k
    if plan.moving:
        for _ in range(3):
            t = sp.time_at(np.maximum(theta, 0.0))
            px = p0[:, :1] + vel[:, :1] * t
            py = p0[:, 1:] + vel[:, 1:] * t
            theta = theta + _wrap(np.arctan2(py, px) - theta)
        t = sp.time_at(np.maximum(theta, 0.0))
        px = p0[:, :1] + vel[:, :1] * t
        py = p0[:, 1:] + vel[:, 1:] * t
        r_t = np.hypot(px, py)
    else:
        r_t = np.broadcast_to(r0[:, None], theta.shape)
    return theta, r_t


def _track_arcs(plan: _Plan, theta, r_t):
    """θ-interval [lo, hi] of each track where the beam can reach the target, and validity."""
    sp = plan.spiral
    rho = sp.a * theta
    dd = plan.disk + 0.5 * sp.pitch  # the spiral moves D_t/2 off a circle within ±π
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (rho * rho + r_t * r_t - dd * dd) / (2.0 * rho * r_t)
    delta = np.where(c <= -1.0, math.pi, np.arccos(np.clip(c, -1.0, 1.0)))
    reach_disk = (c <= 1.0) | (r_t <= dd)
    inner = rho <= 0.0
    delta = np.where(inner, math.pi, delta)
    reach_disk = np.where(inner, r_t <= dd, reach_disk)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = plan.ray / r_t
    delta_ray = np.where(s >= 1.0, math.pi, np.arcsin(np.clip(s, 0.0, 1.0)))
    # the ray set also contains the opposite side (δ ≈ π); only keep the ray bound when the
    # disk arc does not reach it
    delta = np.where(delta > math.pi - delta_ray, delta, np.minimum(delta, delta_ray))
    lo = np.maximum(theta - delta, 0.0)
    hi = np.minimum(theta + delta, sp.theta_end)
    valid = reach_disk & (hi > lo)
    return lo, hi, valid


def _valid_first(valid, *arrays):
    """Reorder tracks so that valid ones come first (they are contiguous in k, so order stays)."""
    order = np.argsort(~valid, axis=1, kind="stable")
    out = [np.take_along_axis(valid, order, axis=1)]
    out += [np.take_along_axis(a, order, axis=1) for a in arrays]
    return out


def _theta_at(plan: _Plan, times, start_times):
    """Nominal θ(t) at sample times, Newton-started from each block's start (B, K, N)."""
    sp = plan.spiral
    ts = np.clip(start_times, 0.0, plan.t_end)
    th_s = sp.theta_at(ts)
    rate = sp.angular_rate(th_s)
    # second-order Taylor start, dω/dt = −ω² θ/(1 + θ²): one Newton iteration fewer than the
    # linear start (the solution is still Newton-converged to 1e-13)
    accel = -0.5 * rate * rate * th_s / (1.0 + th_s * th_s)
    tc = np.clip(times, 0.0, plan.t_end)
    tau = tc - ts[..., None]
    guess = np.maximum(th_s[..., None] + tau * (rate[..., None] + accel[..., None] * tau), 0.0)
    return theta_at_arc_length(sp.speed * tc, sp.pitch, guess)


def _jitter(plan: _Plan, times, rng):
    """Radial and tangential jitter [µrad] at sample times (B, n) (one process per axis)."""
    if plan.sampler is None:
        z = np.zeros_like(times)
        return z, z
    j_r = plan.sampler.sample(times, rng)
    j_t = plan.sampler.sample(times, rng) if plan.dof == 2 else np.zeros_like(times)
    return j_r, j_t


def _relative(plan: _Plan, theta, j_r, j_t, p0, vel, times):
    """Beam − target (x, y) [µrad]."""
    rad = plan.spiral.a * theta + j_r
    c, s = np.cos(theta), np.sin(theta)
    bx = rad * c - j_t * s
    by = rad * s + j_t * c
    if plan.moving:
        tt = np.clip(times, 0.0, plan.t_end)
        bx = bx - (p0[:, 0, None] + vel[:, 0, None] * tt)
        by = by - (p0[:, 1, None] + vel[:, 1, None] * tt)
    else:
        bx = bx - p0[:, 0, None]
        by = by - p0[:, 1, None]
    return bx, by


# ---------------------------------------------------------------------------------------------
# the three models on one bucket of trials
# ---------------------------------------------------------------------------------------------
def _hsm_bucket(plan, p0, vel, t_lo, t_hi, valid, n_samp, rng):
    br = _ou_bridge(plan)
    if br is not None:
        return _hsm_tree_bucket(plan, br, p0, vel, t_lo, t_hi, valid, n_samp, rng)
    b, k = valid.shape
    dt = plan.dt
    span = n_samp * dt
    idx = np.arange(k)
    lo = np.where(valid, t_lo, -np.inf)
    start = np.maximum.accumulate(lo - idx * span, axis=1) + idx * span
    start = np.where(np.isfinite(start), start, 0.0)
    times = start[:, :, None] + dt * np.arange(n_samp)
    samp_ok = valid[:, :, None] & (times >= 0.0) & (times <= plan.t_end)
    flat_t = times.reshape(b, -1)
    j_r, j_t = _jitter(plan, flat_t, rng)
    theta = _theta_at(plan, times, start).reshape(b, -1)
    rx, ry = _relative(plan, theta, j_r, j_t, p0, vel, flat_t)
    ok = samp_ok.reshape(b, -1)
    step_ok = ok[:, 1:] & ok[:, :-1] & (np.diff(flat_t, axis=1) <= dt * (1 + 1e-9))
    # samples outside the scan are pushed far away so they never count
    rx = np.where(ok, rx, 1e30)
    return detection.hsm_first_contact(rx, ry, flat_t, plan.thresholds.detection_radius, step_ok)


def _hsm_on_lattice(plan, p0, vel, t_lo, t_hi, valid, rng):
    """HSM with BLWGN jitter: the beam sampled at the points of each trial's exact lattice.

    The jitter of a trial (and axis) is drawn on its lattice, step Δ = ``plan.dt`` (the Nyquist
    lattice refined p times, `_hsm_lattice_step`), over the span of its tracks' arcs
    (:meth:`~linkacq.noise.JitterSampler.lattice_flat`: exact joint values, gaps between the
    passages included).  Each track's samples are the lattice points covering its arc
    [t_lo, t_hi], and the hard-sphere test runs on the piecewise-linear path through them
    (`detection.hsm_first_contact`), as on the dense path with step Δ; no interpolation
    kernel is evaluated.

    Screening (exact): the nominal angle θ is converged only at every p-th sample t_j; for a
    sample t_i in [t_j, t_j + pΔ] the beam − target vector D_i is approximated by
    D̃_i = N(θ_j) + R(θ_j) Y_i − T(t_i) (N nominal, R the (ê_r, ê_θ) frame, Y_i the jitter, T the
    target), with |D_i − D̃_i| <= e_i = (γ + |Y_i| ω_j)(t_i − t_j): the spiral's arc length
    bounds |N(θ_i) − N(θ_j)| and ω = dθ/dt decreases along it.  On a step of the piecewise-
    linear path the distance is at least min(|D_i|, |D_{i+1}|) − |D_{i+1} − D_i|/2, bounded
    below through D̃ and e.  Groups of p steps whose bound exceeds R_d cannot detect and are
    skipped; the others are evaluated exactly (θ at every sample).  No probability is
    neglected: the result equals the unscreened path's on the same stream.
    """
    js = plan.sampler
    sp = plan.spiral
    b = valid.shape[0]
    hit = np.zeros(b, bool)
    t_first = np.full(b, np.inf)
    tr, tk = np.nonzero(valid)
    if tr.size == 0:
        return hit, np.full(b, np.nan)
    step = js.step
    rd = plan.thresholds.detection_radius
    lo, hi = t_lo[tr, tk], t_hi[tr, tk]
    origin = np.full(b, np.inf)
    np.minimum.at(origin, tr, lo)
    end = np.full(b, -np.inf)
    np.maximum.at(end, tr, hi)
    origin = np.where(np.isfinite(origin), origin, 0.0)
    end = np.maximum(np.where(np.isfinite(end), end, 0.0), origin)
    n_lat = np.ceil((end - origin) / step).astype(np.int64) + 2
    y_r, st, _ = js.lattice_flat(n_lat, rng, by_phase=False)      # point k: y[st + k]
    y_t = js.lattice_flat(n_lat, rng, by_phase=False)[0] if plan.dof == 2 else None
    p = js.lattice_phases
    a = np.floor((lo - origin[tr]) / step).astype(np.int64)        # first sample of a track
    n = np.minimum(np.ceil((hi - origin[tr]) / step).astype(np.int64) + 1, n_lat[tr]) - a
    n_grp = np.maximum(-(-(n - 1) // p), 1)                        # groups of p steps
    size = _ladder(n_grp)
    for s in np.unique(size):
        g = np.flatnonzero(size == s)
        rows = tr[g]
        n_s = int(s) * p + 1
        pt = a[g, None] + np.arange(n_s)
        ok = pt < (a[g] + n[g])[:, None]
        pt = np.minimum(pt, (n_lat[rows] - 1)[:, None])
        times = origin[rows, None] + pt * step
        ok &= (times >= 0.0) & (times <= plan.t_end)
        tt = np.clip(times, 0.0, plan.t_end)
        flat = st[rows, None] + pt
        j_r = np.take(y_r, flat)
        j_t = np.take(y_t, flat) if y_t is not None else np.zeros_like(j_r)
        t_ref = tt[:, ::p]                                             # (g, s + 1)
        th_ref = _theta_at(plan, t_ref, t_ref[:, 0])
        if HSM_SCREEN:
            cand = _hsm_lattice_screen(plan, rows, int(s), p, tt, t_ref, th_ref, j_r, j_t, ok,
                                       p0, vel)
        else:
            cand = np.ones((g.size, int(s)), bool)
        ci, cj = np.nonzero(cand)
        if ci.size == 0:
            continue
        k = cj[:, None] * p + np.arange(p + 1)                         # the group's samples
        t_c = times[ci[:, None], k]
        ok_c = ok[ci[:, None], k]
        theta = _theta_near(plan, t_c, t_ref[ci, cj][:, None], th_ref[ci, cj][:, None])
        r_c = rows[ci]
        rx, ry = _relative(plan, theta, j_r[ci[:, None], k], j_t[ci[:, None], k], p0[r_c],
                           vel[r_c], t_c)
        rx = np.where(ok_c, rx, 1e30)                 # samples outside the scan never count
        h, t = detection.hsm_first_contact(rx, ry, t_c, rd, ok_c[:, 1:] & ok_c[:, :-1])
        hit[r_c[h]] = True
        np.minimum.at(t_first, r_c[h], t[h])
    return hit, np.where(hit, t_first, np.nan)


def _hsm_lattice_screen(plan, rows, n_grp, p, tt, t_ref, th_ref, j_r, j_t, ok, p0, vel):
    """Which groups of p lattice steps may come within R_d (bound of `_hsm_on_lattice`).

    ``tt`` (g, n_grp p + 1) clipped sample times, ``t_ref``/``th_ref`` (g, n_grp + 1) the times
    and converged θ of every p-th sample; sample i is bounded in the frame of group i // p
    (the last one in its own, exact, frame).  Works on chunks of rows that stay in cache.
    """
    sp = plan.spiral
    rd = plan.thresholds.detection_radius
    g = rows.size
    cand = np.empty((g, n_grp), bool)
    chunk = max(1, (1 << 15) // (n_grp * p + 1))
    for r0 in range(0, g, chunk):
        r1 = min(g, r0 + chunk)
        sl = slice(r0, r1)
        m = r1 - r0
        th = th_ref[sl]
        c, sn = np.cos(th), np.sin(th)
        om = sp.angular_rate(th)
        pr, vr = p0[rows[sl]], vel[rows[sl]]
        tq = tt[sl]
        tx = pr[:, 0, None] + vr[:, 0, None] * tq              # target (g, n)
        ty = pr[:, 1, None] + vr[:, 1, None] * tq
        jr, jt = j_r[sl], j_t[sl]
        # frame of each sample: its group's first sample (the last sample: its own)
        grp = np.minimum(np.arange(tq.shape[1]) // p, n_grp)
        c, sn, om, th, t0 = c[:, grp], sn[:, grp], om[:, grp], th[:, grp], t_ref[sl][:, grp]
        rad = sp.a * th + jr
        dx = rad * c - jt * sn - tx
        dy = rad * sn + jt * c - ty
        err = (sp.speed + np.sqrt(jr * jr + jt * jt) * om) * (tq - t0)
        lb = np.sqrt(dx * dx + dy * dy)
        lb -= err
        lb[~ok[sl]] = 1e30
        ex, ey = np.diff(dx, axis=1), np.diff(dy, axis=1)
        seg = np.sqrt(ex * ex + ey * ey)
        seg += err[:, 1:]
        seg += err[:, :-1]
        seg *= -0.5
        seg += np.minimum(lb[:, 1:], lb[:, :-1])
        cand[sl] = seg.reshape(m, n_grp, p).min(axis=2) <= rd
    return cand


# ---------------------------------------------------------------------------------------------
# HSM with Ornstein–Uhlenbeck jitter: coarse samples, exact bridge refinement where needed
# ---------------------------------------------------------------------------------------------
#: Bisection levels of the HSM bridge refinement: the coarse step is 2**HSM_LEVELS · plan.dt.
HSM_LEVELS = 5
#: An interval is left unrefined only if its bridge stays within HSM_BRIDGE_Z · sqrt(S) per axis
#: (S the Brownian clock of the OU bridge, see `_ou_bridge`): the neglected probability is at
#: most 2 · dof · exp(−2 z²) per unrefined interval (z = 4.5: 1e-17).
HSM_BRIDGE_Z = 4.5


@dataclass(frozen=True)
class _Bridge:
    """Constants of the OU bridge refinement for the HSM (one OU component, both axes alike)."""

    sigma: float  # per-axis RMS [µrad]
    rate: float  # λ = 2π f_r [1/s]
    levels: int
    steps: np.ndarray  # h of level ℓ = 0 … levels: 2^ℓ dt [s]
    mid_gain: np.ndarray  # midpoint mean = gain · (x_a + x_b) on an interval of h_ℓ
    mid_sd: np.ndarray  # midpoint conditional sd [µrad]
    fluct: np.ndarray  # bound on the bridge fluctuation per axis [µrad] (z sqrt(S(h)))
    mean_dev: np.ndarray  # max_s [s − sinh(λ h s)/sinh(λ h)]: bridge mean vs linear interpolation


def _ou_bridge(plan: _Plan, levels: int = HSM_LEVELS, z: float = HSM_BRIDGE_Z):
    """`_Bridge` constants if the plan's jitter is one Ornstein–Uhlenbeck process per axis
    (a Lorentzian spectrum), else None (the HSM then samples the dense dt-path)."""
    s = plan.sampler
    if s is None or s._band_cov is not None or len(s._ou) != 1:
        return None
    return _ou_bridge_constants(*s._ou[0], float(plan.dt), int(levels), float(z))


@functools.lru_cache(maxsize=64)
def _ou_bridge_constants(sigma: float, rate: float, dt: float, levels: int, z: float) -> _Bridge:
    """Constants of the bridge refinement on the levels h = 2^ℓ dt, ℓ = 0 … levels.

    OU: dX = −λX dt + σ sqrt(2λ) dW, i.e. X(t) = e^{−λt} (X(0) + W(τ(t))) with the clock
    τ(t) = σ² (e^{2λt} − 1).  Given both ends of an interval of length h, X − E[X | ends] is
    e^{−λt} times a Brownian bridge on [0, S], S = σ² (e^{2λh} − 1), so
    P(sup |X − E[X | ends]| >= z sqrt(S)) <= 2 exp(−2 z²).  The midpoint given the ends is
    Gaussian with mean ρ_{h/2} (x_a + x_b)/(1 + ρ_h) and variance σ² (1 − 2 ρ_{h/2}² /(1 + ρ_h)),
    ρ_τ = e^{−λτ}; it is independent of everything outside the interval (Markov property).
    """
    h = dt * 2.0 ** np.arange(levels + 1)
    rho_half, rho_full = np.exp(-0.5 * rate * h), np.exp(-rate * h)
    gain = rho_half / (1.0 + rho_full)
    sd = sigma * np.sqrt(np.maximum(1.0 - 2.0 * rho_half * gain, 0.0))
    fluct = z * sigma * np.sqrt(np.expm1(2.0 * rate * h))
    u = np.linspace(0.0, 1.0, 2001)
    x = rate * h[:, None]
    # E[X(a + s h) | ends] = (sinh(x(1 − s)) x_a + sinh(xs) x_b)/sinh(x), x = λh; sinh is convex
    # on x >= 0, so 0 <= s − sinh(xs)/sinh(x); its maximum, sampled densely and padded by the
    # grid step times the slope bound max(1, x coth x − 1), bounds both coefficients' deviation
    slope = np.maximum(1.0, x[:, 0] / np.tanh(x[:, 0]) - 1.0)
    dev = np.max(u - np.sinh(x * u) / np.sinh(x), axis=1) + (u[1] - u[0]) * slope
    return _Bridge(sigma=sigma, rate=rate, levels=levels, steps=h, mid_gain=gain, mid_sd=sd,
                   fluct=fluct, mean_dev=dev)


def _spiral_rates(sp, theta):
    """ω = dθ/dt and the nominal acceleration γ² κ at θ; both decrease along the spiral."""
    t2 = theta * theta
    q = np.sqrt(t2 + 1.0)
    omega = sp.speed / (sp.a * q)
    return omega, (sp.speed ** 2 / sp.a) * (t2 + 2.0) / (q * q * q)


def _hsm_excluded(plan, br, level, t_a, th_a, ax, ay, bx, by, ja, jb, dj, rates=None):
    """Whether the dt-sampled path inside an interval of level ``level`` provably misses R_d.

    Beam − target is c(t) + R(θ(t)) e(t), c(t) = nominal(t) + R(θ(t)) L(t) − target(t) with L
    the linear interpolation of the jitter vector between the ends and e = jitter − L.  The
    piecewise-linear path through the dt samples stays within (h² + dt²)/8 · max|c''| + max|e|
    of the chord [a, b] (interpolation error of a C² curve, for the coarse and the dt chords);
    |c''| <= γ² κ(θ_a) + 2 ω² max|L| + 2 ω |Δj|/h (ω = dθ/dt and the curvature κ decrease along
    the spiral, |d²θ/dt²| <= ω²/2; the target moves linearly), and
    |e| <= mean_dev (|j_a| + |j_b|) + sqrt(dof) · fluct except with probability
    <= 2 dof exp(−2 z²) (`_ou_bridge`).  ``ja``, ``jb``: jitter norms at the ends, ``dj``: norm
    of their difference; ``rates``: (ω, γ² κ) at θ_a or at any earlier θ (default: at θ_a).
    """
    sp = plan.spiral
    h, dt = br.steps[level], br.steps[0]
    qx, qy = bx - ax, by - ay
    qq = qx * qx + qy * qy
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.clip(-(ax * qx + ay * qy) / qq, 0.0, 1.0)
    u[~(qq > 0)] = 0.0
    mx, my = ax + u * qx, ay + u * qy
    omega, nom = _spiral_rates(sp, th_a) if rates is None else rates
    curv = nom + 2.0 * omega * (omega * np.maximum(ja, jb) + dj / h)
    reach = plan.thresholds.detection_radius + (h * h + dt * dt) / 8.0 * curv + \
        br.mean_dev[level] * (ja + jb) + math.sqrt(plan.dof) * br.fluct[level]
    # an interval reaching past the scan end is never excluded (θ(t) stops there: c is not C²)
    return (mx * mx + my * my > reach * reach) & (t_a + h <= plan.t_end)


def _ou_blocks(br, start, n_top, n_dof, rng):
    """OU jitter (n_dof axes) at start + i·H, i = 0 … n_top, of consecutive blocks (B, K).

    The exact Markov recursion x' = ρ x + σ sqrt(1 − ρ²) ξ over every step: within the blocks
    (step H) it runs column by column over all blocks at once, over the gap between blocks
    track by track.  Blocks must not overlap (gaps >= 0).
    """
    sigma, rate, big = br.sigma, br.rate, br.steps[br.levels]
    b, k = start.shape
    z = rng.standard_normal((n_dof, b, k, n_top + 1))
    rho = math.exp(-rate * big)
    kick = sigma * math.sqrt(-math.expm1(-2.0 * rate * big))
    # noise part of the block from a zero start: free_i = ρ free_{i−1} + kick ξ_i
    free = z[..., 1:]
    free *= kick
    for i in range(1, n_top):
        free[..., i] += rho * free[..., i - 1]
    pw = rho ** np.arange(1, n_top + 1)
    gap = start[:, 1:] - (start[:, :-1] + n_top * big)
    rho_g = np.exp(-rate * gap)
    kick_g = sigma * np.sqrt(-np.expm1(-2.0 * rate * gap)) * z[:, :, 1:, 0]
    x0 = z[..., 0]
    x0[:, :, 0] *= sigma
    for j in range(1, k):
        x0[:, :, j] = rho_g[:, j - 1] * (pw[-1] * x0[:, :, j - 1] + free[:, :, j - 1, -1]) + \
            kick_g[:, :, j - 1]
    free += x0[..., None] * pw                 # x_i = ρ^i x_0 + free_i, in place in z
    return z


def _hsm_tree_bucket(plan, br, p0, vel, t_lo, t_hi, valid, n_samp, rng, *, prune=True,
                     early_exit=True, aligned=False):
    """HSM on one bucket with OU jitter: samples every 2^levels dt, bisected where needed.

    The jitter (both axes) is drawn jointly at the coarse times of all tracks, as in
    `_hsm_bucket`.  Each coarse interval that `_hsm_excluded` cannot rule out is bisected: the
    midpoint is drawn from the exact OU bridge of its two ends, and the two halves are tested
    again, down to intervals of dt, where `detection.hsm_first_contact` is applied as on the
    dense path.  The samples drawn are thus a subset of the dense dt-path with its exact law;
    the intervals left out miss R_d except with the probability bound of `_hsm_excluded`.

    Early exit: a sample within R_d at time T proves contact at or before T, so intervals
    starting at or after the earliest such sample of a trial cannot change its hit flag nor its
    first-contact time and are dropped (the interval ending at T is never excluded: its chord
    comes within R_d).

    ``prune=False`` refines every interval (the dense path, still with the early exit);
    ``aligned=True`` draws the midpoint normals of *all* intervals of a level, so that pruned and
    unpruned runs share one random stream (for tests; it costs the dense path's random numbers).
    """
    b, k = valid.shape
    sp = plan.spiral
    lv, dt, t_end = br.levels, plan.dt, plan.t_end
    r2 = plan.thresholds.detection_radius ** 2
    big = br.steps[lv]
    n_top = max(1, -(-(n_samp - 1) // (1 << lv)))
    span = n_top * big + dt
    idx = np.arange(k)
    lo = np.where(valid, t_lo, -np.inf)
    start = np.maximum.accumulate(lo - idx * span, axis=1) + idx * span
    start = np.where(np.isfinite(start), start, idx * span)  # (rows without a valid track)
    times = start[:, :, None] + big * np.arange(n_top + 1)
    flat_t = times.reshape(b, -1)
    jit = _ou_blocks(br, start, n_top, 2 if plan.dof == 2 else 1, rng)
    j_r = jit[0].reshape(b, -1)
    j_t = jit[1].reshape(b, -1) if plan.dof == 2 else np.zeros_like(j_r)
    theta = _theta_at(plan, times, start).reshape(b, -1)
    rx, ry = _relative(plan, theta, j_r, j_t, p0, vel, flat_t)
    shp = (b, k, n_top + 1)
    # state of a sample: t, θ, j_r, j_t, x, y (beam − target)
    st = np.stack([times.reshape(shp), theta.reshape(shp), j_r.reshape(shp), j_t.reshape(shp),
                   rx.reshape(shp), ry.reshape(shp)])
    t_in = valid[:, :, None] & (st[0] <= t_end)
    close = t_in & (st[4] * st[4] + st[5] * st[5] < r2)
    t_star = np.where(close, st[0], np.inf).reshape(b, -1).min(axis=1)
    if not early_exit:
        t_star[:] = np.inf
    act = t_in[..., :-1] & (st[0, ..., :-1] <= t_star[:, None, None])
    if prune:
        jn = np.sqrt(st[2] * st[2] + st[3] * st[3])
        a_, b_ = st[..., :-1], st[..., 1:]
        dr, dtn = b_[2] - a_[2], b_[3] - a_[3]
        om, nom = _spiral_rates(sp, st[1, :, :, 0])    # at each block's start: bounds for it
        act &= ~_hsm_excluded(plan, br, lv, a_[0], a_[1], a_[4], a_[5], b_[4], b_[5],
                              jn[..., :-1], jn[..., 1:], np.sqrt(dr * dr + dtn * dtn),
                              rates=(om[..., None], nom[..., None]))
    lin = np.flatnonzero(act)               # into (b, k, n_top)
    row, rest = np.divmod(lin, k * n_top)
    g = rest                                 # interval index within the row at the top level
    flat = st.reshape(6, -1)
    base = row * (k * (n_top + 1)) + (rest // n_top) * (n_top + 1) + rest % n_top
    sa, sb = flat[:, base], flat[:, base + 1]
    two_dof = plan.dof == 2
    n_dof = 2 if two_dof else 1
    for level in range(lv, 0, -1):
        if aligned:
            zz = rng.standard_normal((n_dof, b, k * n_top << (lv - level)))[:, row, g]
        else:
            zz = rng.standard_normal((n_dof, row.size))
        gain, sd = br.mid_gain[level], br.mid_sd[level]
        sm = np.empty_like(sa)
        tm = sm[0]
        np.add(sa[0], br.steps[level - 1], out=tm)
        tc = np.minimum(tm, t_end)
        thm = theta_at_arc_length(sp.speed * tc, sp.pitch, 0.5 * (sa[1] + sb[1]))
        sm[1] = thm
        jrm, jtm = sm[2], sm[3]
        np.multiply(sa[2] + sb[2], gain, out=jrm)
        jrm += sd * zz[0]
        if two_dof:
            np.multiply(sa[3] + sb[3], gain, out=jtm)
            jtm += sd * zz[1]
        else:
            jtm[:] = 0.0
        c, s = np.cos(thm), np.sin(thm)
        rad = sp.a * thm + jrm
        pr = p0[row]
        if plan.moving:
            vr = vel[row]
            pr = pr + vr * tc[:, None]
        np.subtract(rad * c - jtm * s, pr[:, 0], out=sm[4])
        np.subtract(rad * s + jtm * c, pr[:, 1], out=sm[5])
        hit_m = (tm <= t_end) & (sm[4] * sm[4] + sm[5] * sm[5] < r2)
        if early_exit and hit_m.any():
            np.minimum.at(t_star, row[hit_m], tm[hit_m])
        # children (a, m) then (m, b)
        row = np.concatenate([row, row])
        if aligned:
            g = np.concatenate([2 * g, 2 * g + 1])
        sa, sb = np.concatenate([sa, sm], axis=1), np.concatenate([sm, sb], axis=1)
        keep = (sa[0] <= t_star[row]) & (sa[0] <= t_end)   # (halves after the scan's end)
        if prune and level > 1:
            ja = np.sqrt(sa[2] * sa[2] + sa[3] * sa[3])
            jb = np.sqrt(sb[2] * sb[2] + sb[3] * sb[3])
            dr, dtn = sb[2] - sa[2], sb[3] - sa[3]
            keep &= ~_hsm_excluded(plan, br, level - 1, sa[0], sa[1], sa[4], sa[5], sb[4], sb[5],
                                   ja, jb, np.sqrt(dr * dr + dtn * dtn))
        if not keep.all():
            sel = np.flatnonzero(keep)
            row, sa, sb = row[sel], sa.take(sel, axis=1), sb.take(sel, axis=1)
            if aligned:
                g = g[sel]
    # intervals of dt: the exact segment test of the dense path (a sample past the scan end is
    # moved far away and its step dropped, as in `_hsm_bucket`)
    inside = sb[0] <= t_end
    hit, t_first = detection.hsm_first_contact(
        np.stack([sa[4], np.where(inside, sb[4], 1e30)], axis=1), np.stack([sa[5], sb[5]], axis=1),
        np.stack([sa[0], sb[0]], axis=1), plan.thresholds.detection_radius, inside[:, None])
    t_det = np.full(b, np.inf)
    np.minimum.at(t_det, row[hit], t_first[hit])
    found = np.isfinite(t_det)
    return found, np.where(found, t_det, np.nan)


def _nlpm_bucket(plan, p0, vel, t0, i_lo, valid, i_min, i_max, n_win, rng):
    b, k = valid.shape
    m = plan.steps_per_window
    t_int = plan.thresholds.integration_time
    idx = np.arange(k)
    lo = np.where(valid, i_lo, -(1 << 60))
    q = np.maximum.accumulate(lo - idx * n_win, axis=1) + idx * n_win
    q = np.maximum(q, 0)
    frac = np.arange(n_win * m + 1) / m
    times = t0[:, None, None] + (q[:, :, None] + frac) * t_int
    flat_t = times.reshape(b, -1)
    j_r, j_t = _jitter(plan, flat_t, rng)
    start_t = t0[:, None] + q * t_int
    theta = _theta_at(plan, times, start_t).reshape(b, -1)
    rx, ry = _relative(plan, theta, j_r, j_t, p0, vel, flat_t)
    inten = detection.gaussian_intensity(rx * rx + ry * ry, plan.thresholds.waist)
    energy = detection.window_energies(inten.reshape(b, k, n_win * m + 1), m, t_int)
    win = q[:, :, None] + np.arange(n_win)
    win_ok = valid[:, :, None] & (win >= i_min[:, None, None]) & (win <= i_max[:, None, None])
    det = (energy >= plan.thresholds.e_crit) & win_ok
    hit = det.reshape(b, -1).any(axis=1)
    ends = t0[:, None, None] + (win + 1) * t_int
    t_first = np.where(det, ends, np.inf).reshape(b, -1).min(axis=1)
    return hit, np.where(hit, t_first, np.nan)


def _theta_near(plan: _Plan, times, t_ref, th_ref):
    """Nominal θ at ``times`` Newton-started from a nearby known ``θ(t_ref)`` (broadcast)."""
    sp = plan.spiral
    q = 1.0 + th_ref * th_ref
    rate = sp.angular_rate(th_ref)                     # ω = dθ/dt
    # Taylor start to third order: θ'' = −ω² θ/(1+θ²), θ''' = −ω³ (1 − 3θ²)/(1+θ²)²
    c2 = -0.5 * rate * rate * th_ref / q
    c3 = -(rate * rate * rate) * (1.0 - 3.0 * th_ref * th_ref) / (6.0 * q * q)
    tc = np.clip(times, 0.0, plan.t_end)
    tau = tc - t_ref
    th = np.maximum(th_ref + tau * (rate + tau * (c2 + tau * c3)), 0.0)
    # one Newton step on s(θ)/a = u; from a start within δ it leaves an error <= δ²/4
    # (s''/(2 s') = θ/(2(1+θ²)) <= 1/4): where the step was <= 1e-7 rad that is <= 3e-15 rad,
    # below scan.theta_at_arc_length's own tolerance; elsewhere (near the centre) iterate on
    u = (sp.speed / sp.a) * tc
    q = np.sqrt(1.0 + th * th)
    g = (0.5 * (th * q + np.log(th + q)) - u) / q
    th = np.maximum(th - g, 0.0)
    far = np.abs(g) > 1e-7
    if far.any():
        th[far] = theta_at_arc_length(sp.speed * tc[far], sp.pitch, th[far])
    return th


def _nlpm_screened(plan, p0, vel, t0, i_lo, i_hi, valid, rng):
    """NLPM for all trials (B, K tracks), simulating the Simpson nodes of the windows that can detect only.

    The jitter of each trial (and axis) is drawn on its lattice (step Δ, T_int = n_t Δ) over
    the span of its windows (:meth:`~linkacq.noise.JitterSampler.lattice_flat`): exact
    values of the process at the lattice times t_i.  There the beam is known exactly,
    B_i = N(t_i) + R(θ_i) Y_i (N nominal, R the (ê_r, ê_θ) frame, Y_i the lattice jitter).
    Between t_i and t_{i+1} the beam differs from the segment [B_i, B_{i+1}] (traversed
    linearly) by at most

    * (Δ²/8) γ² κ(θ_i): the nominal path against its chord (speed γ, curvature κ, which
      decreases with θ);
    * max(|Y_i|, |Y_{i+1}|) (θ_{i+1} − θ_i): the rotation of the jitter frame;
    * |e(t)|: the deviation of the jitter from the linear interpolation of its lattice values,
      a Gaussian of variance <= v per axis, so |e| <= ρ = ``plan.screen["margin"]`` at a node
      except with probability ``SCREEN_NODE_PROB`` (χ²₂ tail; 2Φ(−z) for 1 dof).

    The target moves linearly, so its distance to the beam at any node of a window is at
    least the smallest (segment distance − first two terms) over the n_t + 1 lattice intervals
    the window spans, minus ρ.  Where that exceeds the reach d*, every node is farther than
    d* and the window's Simpson energy (positive weights summing to T_int) is below
    T_int exp(−2 d*²/w²) = E_crit: the window is screened out.  Intervals reaching outside
    [0, t_end] (where the engine clamps the nominal path) are never screened.  The other
    windows get the exact kernel interpolation of the same lattice at their nodes (the
    sampler's polyphase weights), so screening changes no result except with probability
    <= ``SCREEN_NODE_PROB`` per screened node (``_Plan.screen_bound`` per trial).
    """
    js = plan.sampler
    scr = plan.screen
    b = valid.shape[0]
    t_int = plan.thresholds.integration_time
    n_t, kh = scr["n_t"], js.half_width
    hit = np.zeros(b, bool)
    t_first = np.full(b, np.inf)
    tr, tk = np.nonzero(valid)                       # the tracks with windows, trial-major
    if tr.size == 0:
        return hit, np.where(hit, t_first, np.nan)
    lo_w, hi_w = i_lo[tr, tk], i_hi[tr, tk]           # window index range of each track
    w_min = np.full(b, np.iinfo(np.int64).max)
    np.minimum.at(w_min, tr, lo_w)
    w_max = np.full(b, -1)
    np.maximum.at(w_max, tr, hi_w)
    w_min = np.where(w_max >= 0, w_min, 0)
    w_max = np.maximum(w_max, w_min)
    # each trial's lattice is aligned with its windows (the process is stationary): lattice
    # point k at origin + kΔ, window w starts on lattice point (w − w_min) n_t + K − 1
    origin = t0 + (w_min * n_t - kh + 1) * js.step
    n_lat = (w_max - w_min + 1) * n_t + 2 * kh
    y_r, st, plane = js.lattice_flat(n_lat, rng)
    y_t = js.lattice_flat(n_lat, rng)[0] if plan.dof == 2 else np.zeros_like(y_r)
    lat = (st, plane, js.lattice_phases)
    start = t0[tr] + lo_w * t_int                   # first window start of each track
    th_start = plan.spiral.theta_at(np.clip(start, 0.0, plan.t_end))
    n_w = hi_w - lo_w + 1
    size = _ladder(n_w)
    parts = []
    for s in np.unique(size):
        g_all = np.flatnonzero(size == s)
        # rows in chunks of ~64k lattice points: the temporaries stay in cache
        rows_per = max(1, (1 << 16) // (int(s) * n_t + 1))
        for c in range(0, g_all.size, rows_per):
            g = g_all[c:c + rows_per]
            parts.append(_screen_tracks(plan, int(s), tr[g], lo_w[g], n_w[g], w_min, origin,
                                        lat, n_lat, start[g], th_start[g], p0, vel, y_r, y_t))
    cr, win_c, a_c, t_ref, th_ref = (np.concatenate(x) for x in zip(*parts))
    if cr.size:
        energy = _screened_energies(plan, p0, vel, cr, a_c, lat, t_ref, th_ref, y_r, y_t)
        det = energy >= plan.thresholds.e_crit
        hit[cr[det]] = True
        np.minimum.at(t_first, cr[det], t0[cr[det]] + (win_c[det] + 1) * t_int)
    return hit, np.where(hit, t_first, np.nan)


def _lattice_index(lat, rows, k):
    """Flat index of lattice point ``k`` of trial ``rows`` (``JitterSampler.lattice_flat``)."""
    st, plane, p = lat
    if p == 2:
        return st[rows] + (k & 1) * plane[rows] + (k >> 1)
    return st[rows] + (k % p) * plane[rows] + k // p


def _screen_tracks(plan, n_win, rows, lo_w, n_w, w_min, origin, lat, n_lat, start, th_start,
                   p0, vel, y_r, y_t):
    """Screening of the windows lo_w … lo_w + n_w − 1 of tracks (of trials ``rows``), laid out
    on ``n_win`` slots: the candidate windows' (trial, window index, lattice offset, start time
    and θ there) — see :func:`_nlpm_screened` for the bound."""
    js = plan.sampler
    scr = plan.screen
    sp = plan.spiral
    n_t, kh = scr["n_t"], js.half_width
    n_pt = n_win * n_t + 1
    a_lo = (lo_w - w_min[rows]) * n_t + kh - 1
    pt = a_lo[:, None] + np.arange(n_pt)                                    # (g, n_pt)
    t_pt = origin[rows, None] + pt * js.step
    th_pt = _theta_near(plan, t_pt, start[:, None], th_start[:, None])
    # slots beyond a track's windows are never used: keep their indices inside the row
    flat = _lattice_index(lat, rows[:, None], np.minimum(pt, (n_lat[rows] - 1)[:, None]))
    g_r = np.take(y_r, flat)
    g_t = np.take(y_t, flat)
    tt = np.clip(t_pt, 0.0, plan.t_end)
    c, s = np.cos(th_pt), np.sin(th_pt)
    rad = sp.a * th_pt + g_r
    dx = rad * c - g_t * s - (p0[rows, 0, None] + vel[rows, 0, None] * tt)
    dy = rad * s + g_t * c - (p0[rows, 1, None] + vel[rows, 1, None] * tt)
    # per lattice interval: distance of the target to the segment between the two beam
    # positions, minus what the rotation of the jitter frame (|Y| Δθ) and the curvature of
    # the nominal path ((Δ²/8) γ² κ(θ), κ decreasing in θ) can add between them
    ex, ey = dx[:, 1:] - dx[:, :-1], dy[:, 1:] - dy[:, :-1]
    den = ex * ex + ey * ey
    f = -(dx[:, :-1] * ex + dy[:, :-1] * ey) / np.where(den > 0.0, den, 1.0)
    np.clip(f, 0.0, 1.0, out=f)
    seg = np.hypot(dx[:, :-1] + f * ex, dy[:, :-1] + f * ey)
    mag = np.hypot(g_r, g_t)
    th0 = th_pt[:, :-1]
    q2 = th0 * th0 + 1.0
    kappa = (q2 + 1.0) / (sp.a * q2 * np.sqrt(q2))
    seg -= np.maximum(mag[:, 1:], mag[:, :-1]) * (th_pt[:, 1:] - th0)
    seg -= (js.step ** 2 / 8.0) * sp.speed ** 2 * kappa
    seg[(t_pt[:, :-1] < 0.0) | (t_pt[:, 1:] > plan.t_end)] = -np.inf
    # window j spans the n_t lattice intervals j n_t … j n_t + n_t − 1
    bound = seg[:, 0:n_win * n_t:n_t].copy()
    for d in range(1, n_t):
        np.minimum(bound, seg[:, d:d + n_win * n_t:n_t], out=bound)
    ok = np.arange(n_win) < n_w[:, None]
    cand = ok & (bound - scr["margin"] <= plan.reach) if NLPM_SCREEN else ok
    ci, cj = np.nonzero(cand)
    return (rows[ci], lo_w[ci] + cj, a_lo[ci] + cj * n_t, t_pt[ci, cj * n_t], th_pt[ci, cj * n_t])


def _screened_energies(plan, p0, vel, cr, a_c, lat, t_ref, th_ref, y_r, y_t):
    """Simpson energies of candidate windows: trials ``cr``, window starts at lattice point
    ``a_c`` of the trials' lattices ``y_r``, ``y_t`` (layout ``lat``), at time ``t_ref`` and angle
    ``th_ref``.  Node i lies i n_t/m lattice steps after the start: one weight table for all."""
    js = plan.sampler
    m = plan.steps_per_window
    t_int = plan.thresholds.integration_time
    n_t, kh = plan.screen["n_t"], js.half_width
    f = np.arange(m + 1) * (n_t / m)
    n_i = np.floor(f + 1e-12).astype(np.int64)
    width = n_t + 2 * kh
    wts = np.zeros((m + 1, width))
    np.put_along_axis(wts, n_i[:, None] + np.arange(2 * kh), js.kernel_weights(np.maximum(f - n_i, 0.0)),
                      axis=1)
    simpson = detection.simpson_weights(m) * (t_int / (3.0 * m))
    offs = np.arange(m + 1) * (t_int / m)
    energy = np.empty(cr.size)
    # in chunks of ~64k nodes: the temporaries stay in cache (high jitter: ~500 windows of
    # ~200 nodes per trial survive the screening)
    chunk = max(1, (1 << 16) // (m + 1))
    for s in range(0, cr.size, chunk):
        c = slice(s, s + chunk)
        rows = cr[c]
        gather = _lattice_index(lat, rows[:, None], (a_c[c] - kh + 1)[:, None] + np.arange(width))
        j_r = np.take(y_r, gather) @ wts.T
        j_t = np.take(y_t, gather) @ wts.T if plan.dof == 2 else np.zeros_like(j_r)
        times = t_ref[c, None] + offs
        theta = _theta_near(plan, times, t_ref[c, None], th_ref[c, None])
        rx, ry = _relative(plan, theta, j_r, j_t, p0[rows], vel[rows], times)
        energy[c] = detection.gaussian_intensity(rx * rx + ry * ry, plan.thresholds.waist) @ simpson
    return energy


def _closest_approach(plan, theta, p0, vel):
    """Nominal closest approach near each passage: θ_ca, t_ca and signed offset x (outward +)."""
    sp = plan.spiral
    a, gamma = sp.a, sp.speed
    th = np.maximum(theta, 0.0)
    px0, py0 = p0[:, :1], p0[:, 1:]
    vx, vy = vel[:, :1], vel[:, 1:]
    for _ in range(6):
        t = sp.time_at(th)
        c, s = np.cos(th), np.sin(th)
        sx = a * th * c - (px0 + vx * t)
        sy = a * th * s - (py0 + vy * t)
        dt_dth = a * np.sqrt(1.0 + th * th) / gamma
        d2t = a * th / (gamma * np.sqrt(1.0 + th * th))
        dx = a * c - a * th * s - vx * dt_dth
        dy = a * s + a * th * c - vy * dt_dth
        ddx = -2 * a * s - a * th * c - vx * d2t
        ddy = 2 * a * c - a * th * s - vy * d2t
        g1 = sx * dx + sy * dy
        g2 = dx * dx + dy * dy + sx * ddx + sy * ddy
        step = np.where(g2 > 0, g1 / np.where(g2 > 0, g2, 1.0), 0.0)
        step = np.clip(step, -0.5, 0.5)
        th = np.maximum(th - step, 0.0)
    t = sp.time_at(th)
    c, s = np.cos(th), np.sin(th)
    sx = (px0 + vx * t) - a * th * c
    sy = (py0 + vy * t) - a * th * s
    x = np.hypot(sx, sy) * np.where(sx * c + sy * s >= 0, 1.0, -1.0)
    return th, t, x


def _lim_chunk(plan, p0, vel, theta, rng):
    b = p0.shape[0]
    th_ca, t_ca, x = _closest_approach(plan, theta, p0, vel)
    t_int = plan.thresholds.integration_time
    j_side = plan.lim_side
    valid = (theta > -math.pi) & (np.abs(x) <= plan.disk) & (th_ca <= plan.spiral.theta_end)
    valid, t_ca, x = _valid_first(valid, t_ca, x)
    n_valid = valid.sum(axis=1)
    kb = max(int(n_valid.max()), 1)
    valid, t_ca, x = valid[:, :kb], t_ca[:, :kb], x[:, :kb]
    # invalid slots repeat the last valid passage (identical means, masked below)
    last = np.take_along_axis(t_ca, np.maximum(n_valid - 1, 0)[:, None], axis=1)
    t_ca = np.where(valid, t_ca, last)
    offs = np.arange(-j_side, j_side) * t_int
    starts = t_ca[:, :, None] + offs
    win_ok = valid[:, :, None] & (starts >= 0.0) & (starts + t_int <= plan.t_end)
    flat = np.maximum(starts.reshape(b, -1), 0.0)
    if plan.spectrum is None:
        means = np.zeros_like(flat)
    else:
        from . import noise

        # one n×n covariance (and its factor) per trial: bound the working set, since a
        # short T_int gives hundreds of windows per trial (M2: 90 per passage)
        n = flat.shape[1]
        rows = max(1, int(LIM_COV_BYTES // (3 * 8 * n * n)))
        means = np.concatenate([noise.sample_window_means(plan.spectrum, t_int, flat[i:i + rows], rng)
                                for i in range(0, b, rows)]) if b else flat
    det = detection.lim_detects(x, means.reshape(starts.shape), plan.lim_radii) & win_ok
    hit = det.reshape(b, -1).any(axis=1)
    t_first = np.where(det, starts + t_int, np.inf).reshape(b, -1).min(axis=1)
    return hit, np.where(hit, t_first, np.nan)


#: Buckets of fewer trials are merged into the next larger size (HSM): a bucket costs a fixed
#: ~1 ms of Python and numpy call overhead, which dominated the few-trial buckets of the tail.
MIN_BUCKET_ROWS = 64


def _merge_small_buckets(size):
    """Raise the sizes of buckets with fewer than MIN_BUCKET_ROWS trials to the next size."""
    size = size.copy()
    vals, counts = np.unique(size, return_counts=True)
    carry = 0
    for i in range(len(vals) - 1):
        carry += counts[i]
        if carry < MIN_BUCKET_ROWS:
            size[size == vals[i]] = vals[i + 1]
        else:
            carry = 0
    return size


def _simulate_inside(plan: _Plan, p0, u, rng):
    """Detection flags and times for targets inside the scan (B trials)."""
    b = p0.shape[0]
    hit = np.zeros(b, bool)
    t_det = np.full(b, np.nan)
    if b == 0:
        return hit, t_det
    vel = _target_velocity(plan, p0)
    theta, r_t = _passages(plan, p0, vel)
    if plan.model == "lim":
        return _lim_chunk(plan, p0, vel, theta, rng)
    th_lo, th_hi, valid = _track_arcs(plan, theta, r_t)
    sp = plan.spiral
    t_lo, t_hi = sp.time_at(th_lo), sp.time_at(th_hi)
    if plan.model == "hsm" and plan.hsm_lattice and HSM_LATTICE:
        return _hsm_on_lattice(plan, p0, vel, t_lo, t_hi, valid, rng)
    if plan.model == "hsm":
        valid, t_lo, t_hi = _valid_first(valid, t_lo, t_hi)
        need = np.where(valid, np.ceil((t_hi - t_lo) / plan.dt).astype(np.int64) + 2, 0).max(axis=1)
    else:
        t_int = plan.thresholds.integration_time
        t0 = -u * t_int
        i_min = np.ceil(-t0 / t_int - 1e-12).astype(np.int64)
        i_max = (np.floor((plan.t_end - t0) / t_int + 1e-12) - 1).astype(np.int64)
        i_lo = np.floor((t_lo - t0[:, None]) / t_int).astype(np.int64)
        i_hi = np.floor((t_hi - t0[:, None]) / t_int).astype(np.int64)
        i_lo = np.maximum(i_lo, i_min[:, None])
        i_hi = np.minimum(i_hi, i_max[:, None])
        valid &= i_hi >= i_lo
        if plan.screen is not None:        # BLWGN: one pass over all trials (no buckets)
            return _nlpm_screened(plan, p0, vel, t0, i_lo, i_hi, valid, rng)
        valid, i_lo, i_hi = _valid_first(valid, i_lo, i_hi)
        need = np.where(valid, i_hi - i_lo + 1, 0).max(axis=1)
    n_valid = valid.sum(axis=1)
    size = _ladder(need)
    if plan.model == "hsm":
        size = _merge_small_buckets(size)
    for s in np.unique(size):
        rows = np.flatnonzero(size == s)
        kb = max(int(n_valid[rows].max()), 1)
        sl = (rows, slice(0, kb))
        if plan.model == "hsm":
            h, t = _hsm_bucket(plan, p0[rows], vel[rows], t_lo[sl], t_hi[sl], valid[sl], int(s), rng)
        else:
            h, t = _nlpm_bucket(plan, p0[rows], vel[rows], t0[rows], i_lo[sl], valid[sl],
                                i_min[rows], i_max[rows], int(s), rng)
        hit[rows] = h
        t_det[rows] = t
    return hit, t_det


def deterministic_blas(fn):
    """Run ``fn`` with one BLAS thread.

    LAPACK's blocked factorisations (the Cholesky of window-mean covariances) round
    differently with different thread counts, so without this a block computed in-process
    (multi-threaded BLAS) and in a worker (one thread) could differ in the last bits —
    docs/conventions.md wants the same numbers whatever runs them.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        _one_blas_thread(+1)
        try:
            return fn(*args, **kwargs)
        finally:
            _one_blas_thread(-1)

    return wrapper


_BLAS_LOCK = threading.Lock()
_BLAS_STATE = {"users": 0, "limiter": None}


def _one_blas_thread(delta: int) -> None:
    """Reference-counted process-wide BLAS limit: blocks running concurrently in threads of
    one process share it, and the first to leave does not lift it under the others."""
    with _BLAS_LOCK:
        if delta > 0 and _BLAS_STATE["users"] == 0:
            _BLAS_STATE["limiter"] = threadpoolctl.threadpool_limits(limits=1, user_api="blas")
        _BLAS_STATE["users"] += delta
        if _BLAS_STATE["users"] == 0:
            _BLAS_STATE["limiter"].restore_original_limits()
            _BLAS_STATE["limiter"] = None


def resolve_executor(executor, workers, n_blocks: int):
    """The executor for a run of ``n_blocks`` blocks, and whether the run owns (closes) it.

    ``executor`` is "serial", "process" (a local pool of ``workers``, serial when one worker
    or one block suffices), an object with ``imap`` (used as is) or with ``submit``
    (a concurrent.futures executor or a Dask client).
    """
    if isinstance(executor, str):
        if executor == "serial":
            return SerialExecutor(), False
        if executor == "process":
            n_work = _check_workers(workers)
            if n_work == 1 or n_blocks == 1:
                return SerialExecutor(), True
            return ProcessExecutor(min(n_work, n_blocks)), True
        raise ValueError(f"executor = {executor!r} is not allowed: choose 'process', "
                         "'serial' or an executor object")
    if hasattr(executor, "imap"):
        return executor, False
    if hasattr(executor, "submit"):
        return FuturesExecutor(executor, window=2 * _check_workers(workers)), False
    raise ValueError(f"executor = {executor!r} is not allowed: choose 'process', 'serial' "
                     "or an object with imap() or submit()")


@deterministic_blas
def simulate_block(scenario, block_index: int, n_trials: int, seed: int) -> BlockCounts:
    """Simulate block ``block_index`` of a run: a pure function of its arguments.

    Parameters
    ----------
    scenario : Scenario or dict
        The scenario, or its :meth:`~linkacq.scenario.Scenario.to_spec` dict (picklable form
        shipped to workers).
    block_index : int
        Index b of the block; its generator is ``default_rng(SeedSequence(seed, spawn_key=(b,)))``.
    n_trials : int
        Trials in this block (``BLOCK_TRIALS`` except for the last block of a run).
    seed : int
        Run seed (non-negative integer).
    """
    from . import cost

    cost.check_mc(_scenario_of(scenario), n_trials)  # also for callers that skip run()
    plan = _plan(scenario)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(block_index),)))
    sc = plan.scenario
    p0 = rng.standard_normal((n_trials, 2)) * sc.sigma_uc
    u = rng.random(n_trials)
    inside = np.hypot(p0[:, 0], p0[:, 1]) <= plan.spiral.r_max
    idx = np.flatnonzero(inside)
    hit, t_det = _simulate_inside(plan, p0[idx], u[idx], rng)
    times = t_det[hit]
    hist = np.histogram(times, bins=HIST_BINS, range=(0.0, plan.t_end))[0].astype(np.int64)
    n_in = int(idx.size)
    n_hit = int(hit.sum())
    return BlockCounts(block_index=int(block_index), trials=int(n_trials),
                       failures=n_in - n_hit, outside_scan=int(n_trials - n_in), detected=n_hit,
                       time_sum=float(times.sum()), time_hist=hist, times=times)


# ---------------------------------------------------------------------------------------------
# executors: map blocks -> results, in block order, lazily
# ---------------------------------------------------------------------------------------------
class SerialExecutor:
    """Runs blocks one after another in this process."""

    def imap(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator:
        for args in tasks:
            yield fn(*args)

    def close(self) -> None:
        pass


class FuturesExecutor:
    """Runs blocks on anything with ``submit(fn, *args) -> future`` (``future.result()``).

    That covers :class:`concurrent.futures.Executor` and ``dask.distributed.Client`` alike.
    At most ``window`` blocks are in flight; results are yielded in block order, so progress
    is ordered and a cancel stops after the block being yielded.

    Parameters
    ----------
    submitter : object with ``submit``
    window : int
        Largest number of blocks submitted but not yet yielded.
    owns : bool
        Whether :meth:`close` shuts the submitter down.
    """

    def __init__(self, submitter, window: int = 4, owns: bool = False):
        self.submitter = submitter
        self.window = max(1, int(window))
        self.owns = owns

    def imap(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator:
        pending: deque = deque()
        it = iter(tasks)
        try:
            for args in it:
                pending.append(self.submitter.submit(fn, *args))
                if len(pending) >= self.window:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for f in pending:
                f.cancel()

    def close(self) -> None:
        if self.owns:
            self.submitter.shutdown(wait=True, cancel_futures=True)


#: Seconds between a pool worker's checks that the process owning the pool still exists.
PARENT_POLL_S = 1.0


def watch_parent(owner_pid: int) -> None:
    """Pool-worker initializer: exit when the process that owns the pool is gone.

    Workers come from a fork server, not from the owner, and a killed owner (SIGKILL, a lost
    terminal) never tells them: they would go on computing blocks nobody collects, for as long
    as their queue lasts (seen: an hour of two cores after a killed ``linkacq figures``).  A
    daemon thread polls the owner's pid every :data:`PARENT_POLL_S` s and ends the worker.
    """

    def poll():
        while True:
            time.sleep(PARENT_POLL_S)
            try:
                os.kill(owner_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pid reused by another user's process: owner is gone
                os._exit(1)

    threading.Thread(target=poll, name="linkacq-watch-parent", daemon=True).start()


class ProcessExecutor(FuturesExecutor):
    """A local process pool (``workers`` processes, default ``os.cpu_count()``).

    Create one and pass it to several :func:`run` calls to keep the workers (and their cached
    scenario plans) alive; ``executor="process"`` makes a fresh pool per run.  Workers come
    from a fork server (safe with the threads of a dashboard) started with one BLAS thread
    per process and heap-allocating malloc settings (``_MALLOC_VARS``), unless the environment
    already says otherwise.
    """

    def __init__(self, workers: int | None = None):
        workers = _check_workers(workers)
        # one BLAS thread per worker: the workers already fill the cores, and oversubscribed
        # BLAS threads halved the throughput of two workers on two cores (benchmarks/bench_mc.py)
        saved = {k: os.environ.get(k) for k in (*_BLAS_THREAD_VARS, *_MALLOC_VARS)}
        for k in _BLAS_THREAD_VARS:
            os.environ.setdefault(k, "1")
        for k, v in _MALLOC_VARS.items():
            os.environ.setdefault(k, v)
        try:
            if "forkserver" in multiprocessing.get_all_start_methods():
                ctx = multiprocessing.get_context("forkserver")
                ctx.set_forkserver_preload(["linkacq.montecarlo"])
                from multiprocessing import forkserver

                forkserver.ensure_running()  # inherits the environment set above
            else:  # pragma: no cover
                ctx = multiprocessing.get_context("spawn")
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.workers = workers
        super().__init__(cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                                initializer=watch_parent,
                                                initargs=(os.getpid(),)),
                         window=2 * workers, owns=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _check_workers(workers):
    if workers is None:
        return os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers <= 0:
        raise ValueError(f"workers = {workers!r} is out of range: must be an integer >= 1 "
                         f"(or None for os.cpu_count())")
    return int(workers)


def _check_run_args(trials, seed):
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials <= 0:
        raise ValueError(f"trials = {trials!r} is out of range: must be an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r} is out of range: must be an integer >= 0")


def _is_cancelled(cancel) -> bool:
    if cancel is None:
        return False
    if isinstance(cancel, threading.Event):
        return cancel.is_set()
    return bool(cancel())


# ---------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------
def run(scenario, trials: int, seed: int = 0, *, executor="process", workers=None,
        progress=None, cancel=None) -> MCResult:
    """Monte Carlo estimate of P_fail for a scenario.

    Parameters
    ----------
    scenario : Scenario or dict
        The scenario (or its spec dict).
    trials : int
        Number of trials, >= 1 (drawn in blocks of ``BLOCK_TRIALS``; the last block partial).
    seed : int
        Non-negative integer; (scenario, trials, seed) fixes the counts for any executor.
    executor : {"process", "serial"} or executor object
        ``"process"``: a local process pool of ``workers`` processes (default
        ``os.cpu_count()``); ``"serial"``: this process; or an object with
        ``imap(fn, tasks)`` (e.g. :class:`ProcessExecutor`, :class:`FuturesExecutor`), or with
        ``submit`` (a :class:`concurrent.futures.Executor`, a Dask ``Client``).
    workers : int, optional
        Worker processes for ``executor="process"``.
    progress : callable, optional
        ``progress(done_trials, total_trials, partial_result)`` after each block, in block order.
    cancel : callable or threading.Event, optional
        Checked between blocks; when it returns True / is set, the run stops and returns the
        partial result with ``cancelled=True``.

    Returns
    -------
    MCResult
    """
    _check_run_args(trials, seed)
    trials, seed = int(trials), int(seed)
    sc = _scenario_of(scenario)
    spec = sc.to_spec()
    from . import cost

    cost.check_mc(sc, trials)  # before the plan: it tabulates the windows of a passage
    plan = _plan(sc)  # validates the scenario and fixes the histogram range here
    keep_times = trials <= RAW_TIMES_MAX_TRIALS
    result = MCResult(trials=0, failures=0, outside_scan=0, detected=0, seed=seed,
                      scenario=spec, model=sc.model, requested_trials=trials,
                      tail_bound=plan.tail_bound,
                      detection_time_bins=np.linspace(0.0, plan.t_end, HIST_BINS + 1),
                      detection_times=np.zeros(0) if keep_times else None)
    n_blocks = -(-trials // BLOCK_TRIALS)

    ex, owned = resolve_executor(executor, workers, n_blocks)

    def tasks():
        for b in range(n_blocks):
            if _is_cancelled(cancel):
                return
            yield (spec, b, min(BLOCK_TRIALS, trials - b * BLOCK_TRIALS), seed)

    t0 = time.perf_counter()
    gen = ex.imap(simulate_block, tasks())
    try:
        for counts in gen:
            result._add(counts, keep_times)
            result.elapsed_s = time.perf_counter() - t0
            if progress is not None:
                progress(result.trials, trials, result)
            if _is_cancelled(cancel):
                break
    finally:
        gen.close()
        if owned:
            ex.close()
    result.elapsed_s = time.perf_counter() - t0
    result.cancelled = result.trials < trials
    return result
