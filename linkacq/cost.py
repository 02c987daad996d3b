"""The cost model: memory and work of each computation, estimated before it runs.

Every computation of linkacq whose size the user controls (the analytic P_fail and its solvers,
:func:`linkacq.analytic.scales`, the Monte Carlo engines, sweeps, the dashboard's views) asks this
module first.  An :class:`Estimate` gives the peak bytes of the arrays the computation allocates
and its *work*, counted in element operations of its inner loop (erfc evaluations for the
analytic offset integral, samples / lattice points / covariance entries for the Monte Carlo).
Above the limits (:func:`limits`) the computation is refused *before* anything is allocated
with a :class:`CostError` that names the parameters driving the cost and the values at which
it would fit, solved from the same estimate (:func:`fitting_value`).

Limits
------
Defaults fit a 2-core, 2 GB container: :data:`DEFAULT_MAX_MEMORY_MB` of arrays per process and
:data:`DEFAULT_MAX_WORK` element operations per computation (a few seconds on one core).  For
the Monte Carlo the memory is that of one block of :data:`linkacq.montecarlo.BLOCK_TRIALS`
trials (computed at once by one worker) and the work that of one trial: a run is as long as its
trial count, which is explicit, shown by progress and cancellable.  Override them with the environment variables
``LINKACQ_MAX_MEMORY_MB`` and ``LINKACQ_MAX_WORK`` (read at every check, inherited by worker
processes), the CLI's ``--max-memory-mb`` / ``--max-work``, or :func:`override` in Python.

The model is an upper bound of the real allocations on ordinary scenarios
(``tests/test_cost.py`` measures them with :mod:`tracemalloc`); it is deliberately simple:
sizes of the arrays that scale with the scenario, times the number of such arrays alive at once.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

from .scenario import Scenario, ScenarioError

__all__ = [
    "DEFAULT_MAX_MEMORY_MB",
    "DEFAULT_MAX_WORK",
    "ENV_MAX_MEMORY",
    "ENV_MAX_WORK",
    "CostError",
    "Estimate",
    "Limits",
    "add_arguments",
    "analytic_estimate",
    "apply_arguments",
    "check",
    "check_analytic",
    "check_mc",
    "check_p_fail",
    "check_points",
    "check_scales",
    "check_sweep",
    "check_view",
    "fitting_value",
    "limits",
    "mc_estimate",
    "override",
    "p_fail_estimate",
    "scales_estimate",
    "view_estimate",
    "window_radii_estimate",
]

#: Default limit on the arrays of one computation [MB]: fits a 2 GB container.  The paper's
#: figures fit except the top of Fig. 10 (300 µrad/√Hz: NLPM at f_cut >= 1.4 Hz, HSM from
#: ~1.4 Hz; the NLPM 2-dof point at 2 Hz measured 0.85 GB peak RSS per block of 1000 trials,
#: estimated 1.24 GB), which need a raised limit (``LINKACQ_MAX_MEMORY_MB``).
DEFAULT_MAX_MEMORY_MB = 1200.0
#: Default limit on the work of one computation [element operations]: ~3 s on one core where
#: an estimate is tight (~30 ns per unit in the offset integral). Most estimates are looser:
#: `linkacq scales` measured 0.5–2 ns per estimated unit on the presets and on M1 / M2 variants
#: up to ~500 windows per passage (M2 with R_d = 135 µrad is refused at 1.5e8 units although it
#: takes 0.07 s); a higher default let a LIM power-law case through, so the cure is a tighter
#: estimate per regime, not a larger limit.
DEFAULT_MAX_WORK = 1e8
ENV_MAX_MEMORY = "LINKACQ_MAX_MEMORY_MB"
ENV_MAX_WORK = "LINKACQ_MAX_WORK"

_F8 = 8  # bytes per float64


class CostError(ScenarioError):
    """A computation refused because its estimated memory or work exceeds the limits."""


@dataclass(frozen=True)
class Limits:
    """Limits of one computation: arrays [MB] and work [element operations]."""

    max_memory_mb: float = DEFAULT_MAX_MEMORY_MB
    max_work: float = DEFAULT_MAX_WORK

    @property
    def max_bytes(self) -> float:
        return self.max_memory_mb * 1e6


_local = threading.local()


def _env_number(name: str, default: float) -> float:
    text = os.environ.get(name)
    if text is None or not text.strip():
        return default
    try:
        v = float(text)
    except ValueError:
        raise CostError(f"environment {name} = {text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise CostError(f"environment {name} = {text!r} is out of range: must be > 0")
    return v


def limits() -> Limits:
    """The limits in force: :func:`override` if active, else the environment, else defaults."""
    stack = getattr(_local, "stack", None)
    if stack:
        return stack[-1]
    return Limits(_env_number(ENV_MAX_MEMORY, DEFAULT_MAX_MEMORY_MB),
                  _env_number(ENV_MAX_WORK, DEFAULT_MAX_WORK))


@contextlib.contextmanager
def override(max_memory_mb: float | None = None, max_work: float | None = None) -> Iterator[Limits]:
    """Use other limits in this thread (None keeps the current one); ``math.inf`` = no limit."""
    cur = limits()
    new = Limits(cur.max_memory_mb if max_memory_mb is None else float(max_memory_mb),
                 cur.max_work if max_work is None else float(max_work))
    stack = getattr(_local, "stack", None)
    if stack is None:
        stack = _local.stack = []
    stack.append(new)
    try:
        yield new
    finally:
        stack.pop()


# --------------------------------------------------------------------------------------------
# estimates
# --------------------------------------------------------------------------------------------
@dataclass
class Estimate:
    """Estimated peak memory and work of one computation.

    ``sizes``: the counts that drive the cost, most important first, e.g.
    ``{"windows per passage": 40000, "tracks": 6}``; they are quoted in a refusal.
    """

    what: str
    bytes: float
    work: float
    sizes: dict = field(default_factory=dict)

    def fits(self, lim: Limits | None = None) -> bool:
        lim = lim or limits()
        return self.bytes <= lim.max_bytes and self.work <= lim.max_work

    def __add__(self, other: "Estimate") -> "Estimate":
        sizes = dict(self.sizes)
        for k, v in other.sizes.items():
            sizes[k] = max(v, sizes.get(k, v))
        return Estimate(other.what, max(self.bytes, other.bytes), self.work + other.work, sizes)

    def describe(self) -> str:
        return ", ".join(f"{_count(v)} {k}" for k, v in list(self.sizes.items())[:2])


def _count(v) -> str:
    v = float(v)
    if v < 1e7:
        return f"{v:,.0f}"
    return f"{v:.3g}"


def _big(x: float) -> float:
    """A float for sizes that may overflow an int (inf stays inf)."""
    try:
        return float(x)
    except OverflowError:
        return math.inf


# --- analytic P_fail (Eq. 6 with 2N tracks and several windows) ------------------------------
def _edge_count(distinct_radii: Sequence[float] | None, n_distinct: float, pitch: float,
                n_tracks: int) -> float:
    """Number of σ→0 edges |R − kD| inside (0, D/2) (analytic.pfail._feature_points): exact for few
    radii, else the bound 2 per distinct radius (at most one k puts kD − R, one kD + R there)."""
    if distinct_radii is not None and len(distinct_radii) * n_tracks <= 200_000:
        import numpy as np

        half = 0.5 * pitch
        r = np.asarray(distinct_radii, float)[:, None]
        kd = (np.arange(-(n_tracks // 2) + 1, n_tracks // 2 + 1) * pitch)[None, :]
        e = np.concatenate([(kd - r).ravel(), (kd + r).ravel()])
        return float(np.unique(e[(e > 0.0) & (e < half)]).size)
    return 2.0 * n_distinct


def detecting_windows(detection_radius: float, waist: float, scan_speed: float,
                      integration_time: float, e_crit: float | None = None,
                      n_max: float = math.inf) -> float:
    """Number of windows n = 1, 2, … (from closest approach, Eq. 2) with R_d(n) > 0, at most
    ``n_max``: the on-track energy of window n decreases with n, so the count is found by
    bisection on scalar energies (nothing allocated)."""
    from . import analytic

    if e_crit is None:
        e_crit = analytic.critical_energy(detection_radius, waist, scan_speed, integration_time)
    y_int = scan_speed * integration_time

    def detects(n):
        return analytic.accumulated_energy(0.0, (n - 1.0) * y_int, n * y_int, waist,
                                           scan_speed) > e_crit

    if not detects(1.0):
        return 0.0
    lo, hi = 1.0, 2.0
    while hi < n_max and detects(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e300:
            return n_max
    if hi >= n_max and detects(min(hi, n_max)):
        return n_max
    while hi - lo > 1.0:
        mid = math.floor(0.5 * (lo + hi))
        if not lo < mid < hi:  # beyond 2^53 the halves are no longer whole numbers
            break
        if detects(mid):
            lo = mid
        else:
            hi = mid
    return min(lo, n_max)


def p_fail_estimate(n_sigma: float, n_windows: float, n_distinct: float, n_tracks: float,
                    pitch: float = 1.0, distinct_radii=None, what="analytic P_fail (Eq. 6)",
                    n_positive: float | None = None) -> Estimate:
    """Cost of :func:`linkacq.analytic.p_fail` for ``n_sigma`` σ values, ``n_windows`` window
    radii (``n_distinct`` of them distinct), ``2N = n_tracks`` tracks.

    Offset nodes per σ (``analytic.pfail._offset_nodes``): F feature points (the ends, the edges
    and at most one vertex per piece: F <= 2(2 + E) − 1) give 7F − 6 points and
    M = GL_ORDER·(7F − 7) nodes.  Work: one pair of erfc per (distinct radius, track, σ, node)
    (``analytic.pfail._integrand``) plus the (windows × tracks) feature scan per piece.  Memory: ~10
    arrays of σ × nodes alive at once, 6 of windows × tracks, 4 of the radii.
    """
    from . import analytic

    s, w, u, k = (_big(max(1.0, x)) for x in (n_sigma, n_windows, n_distinct, n_tracks))
    wp = w if n_positive is None else _big(max(1.0, min(n_positive, w)))
    edges = _edge_count(distinct_radii, u, pitch, int(min(k, 1e9)))
    f = 2.0 * (2.0 + edges) - 1.0
    m = analytic.GL_ORDER * (7.0 * f - 7.0)
    work = u * k * s * m + f * wp * k + 20.0 * s * m
    # + the automatic track count (σ × candidate counts) and a fixed working set (Poisson form)
    n_half = getattr(analytic, "EXPLICIT_MAX_TRACKS", analytic.MAX_TRACKS) / 2.0
    mem = _F8 * (10.0 * s * m + 6.0 * wp * k + 4.0 * w + 12.0 * s * f + 5.0 * s * n_half) + 1e6
    return Estimate(what, mem, work, {"σ values": s, "windows": w, "tracks": k,
                                      "offset nodes per σ": m})


def _scenario_windows(sc: Scenario) -> tuple[float, float]:
    """(windows per passage 2J, operating R_d) of a scenario, without allocating."""
    from . import analytic

    rd = float(analytic.operating_radius(sc))
    if not rd > 0:
        return 2.0, rd
    return 2.0 * analytic.windows_per_side(rd, sc.scan_speed, sc.integration_time), rd


def window_radii_estimate(n_one_side: float) -> Estimate:
    """:func:`linkacq.analytic.window_radii` of n radii: ~12 arrays of n alive at once (index,
    erf/erfc both evaluated in np.where, ratio, log …)."""
    n = _big(max(1.0, n_one_side))
    return Estimate("window radii (Eq. 2)", 12.0 * _F8 * n, 30.0 * n,
                    {"windows per passage": 2.0 * n})


def _tracks_for(sigma_max: float, rd: float, pitch: float, n_tracks) -> int:
    from . import analytic

    if n_tracks:
        return int(n_tracks)
    return int(analytic.auto_tracks(max(sigma_max, 0.0), rd, pitch))


def analytic_estimate(sc: Scenario, n_sigma: int = 1, sigma_max: float | None = None,
                      n_windows: int = 1) -> Estimate:
    """Cost of :func:`linkacq.analytic.scenario_p_fail` at ``n_sigma`` σ values (largest
    ``sigma_max`` [µrad], default the jitter RMS) with ``n_windows`` uncorrelated windows."""
    rd = max(float(_scenario_windows(sc)[1]), 1e-300)
    s_max = sc.jitter_rms() if sigma_max is None else float(sigma_max)
    k = _tracks_for(s_max, rd, sc.effective_pitch, sc.analytic_tracks)
    n_w = _big(max(1, n_windows))
    n_u = _scenario_detecting(sc, math.ceil(n_w / 2.0)) if n_w > 1 else 1.0
    est = p_fail_estimate(n_sigma, n_w, n_u, k, sc.effective_pitch,
                          what="analytic P_fail (Eq. 6)", n_positive=2.0 * n_u)
    if n_w > 1:
        est = window_radii_estimate(math.ceil(n_w / 2.0)) + est
    est.sizes = {"windows per passage" if n_w > 1 else "windows": n_w, **{
        k_: v for k_, v in est.sizes.items() if k_ not in ("windows", "windows per passage")}}
    return est


def _scenario_detecting(sc: Scenario, n_one_side: float) -> float:
    """Distinct detecting window radii among the first ``n_one_side`` of a scenario."""
    from . import analytic

    return max(1.0, detecting_windows(sc.detection_radius, sc.waist, sc.scan_speed,
                                      sc.integration_time, analytic.scenario_e_crit(sc),
                                      n_one_side))


#: Evaluations of P_fail by the solvers of :func:`linkacq.analytic.scales` (bracketing + Brent,
#: three solvers), an upper bound of what they take on ordinary scenarios (~40 each).
SOLVER_EVALUATIONS = 240


def scales_estimate(sc: Scenario) -> Estimate:
    """Cost of :func:`linkacq.analytic.scales`: the window radii (n_w/2 of them), Eq. 6 at σ up
    to f_crit, the uncorrelated-window product over n_w windows and the three solvers."""
    from . import analytic

    n_w, rd = _scenario_windows(sc)
    rd = max(rd, 1e-300)
    est = window_radii_estimate(max(2.0, n_w // 2 if math.isfinite(n_w) else n_w))
    sigma = sc.jitter_rms()
    k = _tracks_for(sigma, rd, sc.effective_pitch, sc.analytic_tracks)
    one = p_fail_estimate(1, 1, 1, k, sc.effective_pitch)
    # solvers: σ up to 1e6 R_d and pitches down to 1e-3 R_d reach the track cap
    solver = p_fail_estimate(1, 1, 1, analytic.MAX_TRACKS, sc.effective_pitch)
    est = est + one + Estimate("solvers", solver.bytes, SOLVER_EVALUATIONS * solver.work)
    if n_w > 1:
        u = _scenario_detecting(sc, math.ceil(n_w / 2.0))
        est = est + p_fail_estimate(1, n_w, u, k, sc.effective_pitch, n_positive=2.0 * u)
    est.what = "linkacq scales"
    est.sizes = {"windows per passage": n_w, "tracks": k}
    return est


# --- Monte Carlo ------------------------------------------------------------------------------
#: Bytes alive at once per unit of a Monte Carlo trial (float64 arrays, upper bounds measured
#: with tracemalloc on the presets, see tests/test_cost.py): per HSM sample, per NLPM Simpson
#: node (unscreened; screened windows cost one float per node-equivalent), per jitter lattice
#: point and axis, per LIM covariance entry; plus per trial and track and a fixed base.
_BYTES_SAMPLE = 2 * _F8
_BYTES_NODE = 3 * _F8
_BYTES_NODE_SCREENED = 0.25  # screened in chunks of 64k lattice points; few windows survive
_BYTES_LATTICE = 1.5 * _F8
_BYTES_COV = 5 * _F8
_BYTES_TRACK = 40 * _F8
_BYTES_BASE = 16e6
#: Nyquist plans and tail factors cached by the BLWGN sampler (noise.JitterSampler), per lattice
#: point of the longest row: the bucket sizes (8 per octave) up to it sum to ~12 rows, at
#: ~100 B per lattice point (measured: 360 after one block of Fig. 10's HSM point; 840–1900
#: after three blocks of M1 / Sec. 5.4, whose other terms are overestimated more than that).
_BYTES_NYQUIST_CACHE = 1200.0
#: Work per unit [element operations, ~30 ns each], so that MAX_WORK bounds one trial.
_WORK_UNIT = 4.0
#: Cholesky flops (n³/3 of them) per work unit: BLAS runs ~300 flops in the time of one
#: element operation of numpy (~30 ns).
_FLOPS_PER_UNIT = 3.0 * 300.0


def _windows_per_side(sc: Scenario) -> float:
    from . import analytic

    return float(analytic.scenario_windows_per_side(sc))


def mc_estimate(sc: Scenario, trials: int = 1000, estimator: str = "plain") -> Estimate:
    """Cost of a Monte Carlo run in one process: memory of one block
    (``min(trials, BLOCK_TRIALS)`` trials, computed at once), work of one *trial* (the runs
    themselves are as long as asked for: trials are counted, shown and cancellable).

    Windows per passage 2J come first (the plan tabulates R_d(n) for 2J LIM windows); then,
    from the plan of :mod:`linkacq.montecarlo` (reach, K tracks, sample step, Simpson steps,
    jitter lattice step), per trial: HSM samples K·(passage/dt + 2), NLPM Simpson nodes
    K·(passage/T_int + 3)·(m + 1), LIM windows n = 2J·K (an n × n covariance per trial), and
    the band-limited jitter lattice over the trial's span (K − 1)·T_rev(r) / Δ at the mean
    target radius (Eq. 8; the rows of one block add up) and at R_max (the longest row).
    """
    from . import montecarlo

    b = float(min(max(int(trials), 1), montecarlo.BLOCK_TRIALS))
    j = _windows_per_side(sc)
    head = Estimate("Monte Carlo plan", 10.0 * _F8 * _big(2.0 * j), 20.0 * _big(2.0 * j),
                    {"windows per passage": 2.0 * j})
    if not head.fits():
        return head
    if estimator == "conditional":
        est = head + _rare_estimate(sc, b, j)
        est.what = f"conditional Monte Carlo (blocks of {int(b)} draws)"
        return est
    plan = montecarlo._plan(sc)
    gamma, t_int = sc.scan_speed, sc.integration_time
    k = float(plan.n_tracks)
    r_mean = min(math.sqrt(math.pi / 2.0) * sc.sigma_uc, sc.r_max)
    t_rev_mean = 2.0 * math.pi * r_mean / gamma
    t_rev_max = 2.0 * math.pi * sc.r_max / gamma
    passage = min(2.0 * (plan.disk + sc.track_pitch) / gamma, t_rev_max + 2.0 * plan.disk / gamma)
    sizes: dict = {}
    trial_bytes = _BYTES_TRACK * k
    trial_work = 10.0 * k
    chunk_bytes = 0.0
    if plan.model == "hsm":
        n = k * (passage / plan.dt + 2.0)
        sizes["samples per trial"] = n
        # on the BLWGN lattice the samples are lattice points, screened in groups (few kept)
        lattice = plan.hsm_lattice and montecarlo.HSM_LATTICE and montecarlo.HSM_SCREEN
        trial_bytes += (_BYTES_NODE_SCREENED if lattice else _BYTES_SAMPLE) * n
        trial_work += _WORK_UNIT * n
    elif plan.model == "nlpm":
        n = k * (passage / t_int + 3.0) * (plan.steps_per_window + 1)
        sizes["Simpson nodes per trial"] = n
        trial_bytes += (_BYTES_NODE_SCREENED if plan.screen is not None else _BYTES_NODE) * n
        trial_work += _WORK_UNIT * n
    else:
        n = 2.0 * j * k
        sizes["windows per trial"] = n
        trial_bytes += 20.0 * _F8 * n
        trial_work += _WORK_UNIT * n
        if plan.spectrum is not None:  # one n × n covariance and its factor per trial
            rows = max(1.0, math.floor(montecarlo.LIM_COV_BYTES / (3.0 * _F8 * n * n)))
            chunk_bytes = min(b, rows) * _BYTES_COV * n * n
            # each entry needs C(τ) at a few lags: one piece sum each for a numerical ACF
            trial_work += (n ** 3 / _FLOPS_PER_UNIT
                           + 10.0 * n * n * plan.spectrum.autocovariance_cost())
    sampler = plan.sampler if plan.model != "lim" else None
    if sampler is not None and sampler.step is not None:
        axes = 2.0 if plan.dof == 2 else 1.0
        lat_mean = ((k - 1.0) * t_rev_mean + passage) / sampler.step
        lat_max = ((k - 1.0) * t_rev_max + passage) / sampler.step
        # circulant embedding (non-BLWGN): a complex FFT of up to 8 lattice spans per row
        embed = 0.0 if sampler._nyq is not None else 2.0 * sampler.max_embedding_factor
        sizes["jitter lattice points per trial"] = lat_mean
        trial_bytes += axes * _BYTES_LATTICE * lat_mean
        trial_work += axes * _WORK_UNIT * lat_max * (1.0 + embed)
        if embed and plan.spectrum is not None:
            # the embedding's autocovariance at up to (factor/2)·lattice-span lags, once per
            # process (cached across sizes), each lag one sum over the ACF's pieces: a
            # 20,000-row table at f up to 20 Hz ran for minutes. Counted as if per trial, at
            # half a unit per piece-lag: measured 6–15 ns each (M1 power law 1 s for 1.6e8;
            # 1,000- and 5,000-row tables 0.6 s for 4.1e7 and 11.6 s for 1.0e9)
            lags = 0.5 * sampler.max_embedding_factor * lat_max
            acf = float(plan.spectrum.autocovariance_cost())
            if acf > 1.0:
                sizes["autocovariance pieces × lags"] = lags * acf
                trial_work += 0.5 * lags * acf
        chunk_bytes = max(chunk_bytes, axes * _F8 * lat_max * (2.0 + embed))
        if embed:  # noise.JitterSampler._coarse: ~128 MB of complex FFT work space per pass
            chunk_bytes += 2.0 * (1 << 23) * 16
        else:  # the sampler keeps a Nyquist plan and tail factor per lattice bucket size
            chunk_bytes += _BYTES_NYQUIST_CACHE * lat_max
    sizes = {"tracks": k, **sizes}
    mem = _BYTES_BASE + b * trial_bytes + chunk_bytes
    return head + Estimate(f"Monte Carlo (blocks of {int(b)} trials, {plan.model})", mem,
                           trial_work, sizes)


def _rare_estimate(sc: Scenario, b: float, j: float) -> Estimate:
    """:func:`linkacq.rare.simulate_block`: every revolution of the scan is a track, n = 2J·K
    window means per angle, A = B/DRAWS_PER_ANGLE angles, ~6 arrays of A·n² (covariance,
    factor), work A·n³/3 (Cholesky)."""
    from . import rare

    k = math.floor(sc.r_max / sc.track_pitch) + 1.0
    n = 2.0 * j * k
    a = math.ceil(b / rare.DRAWS_PER_ANGLE)
    return Estimate(f"conditional Monte Carlo block of {int(b)} draws", _BYTES_BASE
                    + 6.0 * _F8 * a * n * n + 8.0 * _F8 * b * n,
                    (a * (n ** 3 / _FLOPS_PER_UNIT + 10.0 * n * n) + 10.0 * b * n) / b,
                    {"windows per passage": 2.0 * j, "tracks (revolutions)": k,
                     "window means per draw": n})


# --- dashboard views ---------------------------------------------------------------------------
#: Points of the dashboard's curves (app/curves.py N_GRID) and of its window asymptote grid.
VIEW_GRID = 160
_ASYM_SIGMA, _ASYM_X, _EXACT_WINDOWS_MAX = 48, 201, 8


#: The dashboard's design view searches a coarser grid than ``linkacq design``.
DESIGN_VIEW_GRID = 5
DESIGN_VIEW_REFINEMENTS = 1


def view_estimate(view: str, sc: Scenario) -> Estimate:
    """Cost of one dashboard view (app/curves.py), including the card's :func:`scales`."""
    est = scales_estimate(sc)
    rd = max(float(_scenario_windows(sc)[1]), 1e-300)
    sigma = sc.jitter_rms()
    if view == "rms":
        s_max = max(0.8 * rd, 1.3 * sigma)
        k = _tracks_for(s_max, rd, sc.effective_pitch + abs(sc.drift_per_rev or rd / 4),
                        sc.analytic_tracks)
        one = p_fail_estimate(VIEW_GRID, 1, 1, k, sc.track_pitch)
        est = est + Estimate("rms view", one.bytes, 4.0 * one.work, {"tracks": k})
    elif view in ("fcut", "gamma"):
        k = _tracks_for(3.0 * rd, rd, sc.effective_pitch, sc.analytic_tracks)
        est = est + p_fail_estimate(VIEW_GRID, 1, 1, k, sc.effective_pitch)
        if view == "fcut":
            n_w, _ = _scenario_windows(sc)
            u = _scenario_detecting(sc, math.ceil(n_w / 2.0))
            if n_w <= _EXACT_WINDOWS_MAX:
                est = est + p_fail_estimate(VIEW_GRID, n_w, u, k, sc.effective_pitch)
            else:
                cells = _ASYM_SIGMA * _ASYM_X * float(k)
                est = est + Estimate("window asymptote", 8.0 * _F8 * cells + 4.0 * _F8 * n_w,
                                     u * cells * 3.0, {"windows per passage": n_w})
    elif view == "design":
        from .acqtime import time_estimate
        from .design import SEARCH_QUADRATURE, evaluations

        n = evaluations(sc, n_grid=DESIGN_VIEW_GRID, refinements=DESIGN_VIEW_REFINEMENTS)
        one = time_estimate(sc, n_targets=SEARCH_QUADRATURE[0] * SEARCH_QUADRATURE[1])
        est = est + Estimate("design search", one.bytes, n * (one.work + 2e5),
                             {"designs evaluated": n, **one.sizes})
    elif view == "time":
        from .acqtime import time_estimate

        one = time_estimate(sc)
        est = est + Estimate("acquisition time", one.bytes, 2.0 * one.work, one.sizes)
    est.what = f"dashboard view {view!r}"
    return est


# --------------------------------------------------------------------------------------------
# checks and the value that would fit
# --------------------------------------------------------------------------------------------
def _unit(name: str) -> str:
    p = Scenario.param[name]
    return getattr(p, "unit", "")


def _label(name: str) -> str:
    p = Scenario.param[name]
    sym = getattr(p, "symbol", "")
    return f"{name} ({sym})" if sym else name


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def fitting_value(estimator: Callable[[Scenario], Estimate], sc: Scenario, name: str,
                  lim: Limits | None = None, steps: int = 16,
                  deadline: float | None = None, scan_deadline: float | None = None
                  ) -> tuple[str, float] | None:
    """``(">=" or "<=", value)``: the value of scenario parameter ``name`` from which on (all
    other parameters kept) ``estimator(scenario)`` fits the limits; None where no valid value
    within the parameter's declared bounds fits.

    Solved on the estimate itself: from the current value, steps of ×10 (then ÷10) until a
    valid scenario fits, then bisection in log space between the last value that does not fit
    and the first that does.  The value is rounded (4 significant digits) towards the fitting
    side.  Past ``deadline`` (a :func:`time.monotonic` value) the bisection stops early: the
    value returned still fits, it is only less tight; past ``scan_deadline`` the search for a
    fitting value gives up (None).
    """
    import time

    lim = lim or limits()
    p = Scenario.param[name]
    lo, hi = p.bounds
    x0 = getattr(sc, name)
    if x0 is None or isinstance(x0, bool) or not float(x0) > 0:
        return None
    x0 = float(x0)

    def ok(x):
        try:
            return estimator(sc.replace(**{name: x})).fits(lim)
        except (ScenarioError, ValueError, ZeroDivisionError, OverflowError):
            return False  # a value the scenario refuses

    for factor, end, sign in ((10.0, hi, ">="), (0.1, lo, "<=")):
        if end is None or not end > 0:
            continue
        prev, x = x0, x0
        found = False
        while (x < end) if factor > 1 else (x > end):
            x = min(x * factor, end) if factor > 1 else max(x * factor, end)
            if scan_deadline is not None and time.monotonic() > scan_deadline:
                return None
            if ok(x):
                found = True
                break
            prev = x
        if not found:
            continue
        a, b = math.log(prev), math.log(x)  # a: does not fit, b: fits
        for _ in range(steps):
            if deadline is not None and time.monotonic() > deadline:
                break
            mid = 0.5 * (a + b)
            if ok(math.exp(mid)):
                b = mid
            else:
                a = mid
        v = _round_towards(math.exp(b), up=sign == ">=")
        if lo is not None:
            v = max(v, lo)
        if hi is not None:
            v = min(v, hi)
        return sign, v
    return None


def _round_towards(v: float, up: bool) -> float:
    if v == 0 or not math.isfinite(v):
        return v
    e = math.floor(math.log10(abs(v))) - 3
    q = 10.0 ** e
    return (math.ceil(v / q) if up else math.floor(v / q)) * q


def _limits_text(est: Estimate, lim: Limits) -> str:
    parts = []
    if est.bytes > lim.max_bytes:
        parts.append(f"{_mb(est.bytes)} of arrays (limit {_mb(lim.max_bytes)}, "
                     f"{ENV_MAX_MEMORY} or --max-memory-mb)")
    if est.work > lim.max_work:
        parts.append(f"{est.work:.3g} element operations (limit {lim.max_work:.3g}, "
                     f"{ENV_MAX_WORK} or --max-work)")
    return " and ".join(parts)


def _mb(b: float) -> str:
    if not math.isfinite(b):
        return "unbounded memory"
    if b >= 1e12:
        return f"{b / 1e12:.3g} TB"
    if b >= 1e9:
        return f"{b / 1e9:.3g} GB"
    return f"{b / 1e6:.4g} MB"


#: Time spent solving for the values that fit before a refusal is raised [s] (past it the
#: values are less tight, still fitting; further drivers are skipped).
SOLVE_SECONDS = 1.5


def check(est: Estimate, sc: Scenario | None = None,
          estimator: Callable[[Scenario], Estimate] | None = None,
          drivers: Sequence[str] = (), sizes_text: str | None = None) -> Estimate:
    """Return ``est`` if it fits the limits, else raise :class:`CostError`.

    With a scenario, an ``estimator(scenario) -> Estimate`` and the names of the scenario
    parameters that drive the cost (``drivers``, most important first), the message names the
    first one's value and quotes the value of each driver at which the computation would fit
    (:func:`fitting_value`), e.g. ``integration_time (T_int) = 0.0001 s gives 40,000 windows
    per passage, ...: fits with integration_time (T_int) >= 0.00213 s``.
    """
    lim = limits()
    if est.fits(lim):
        return est
    import time

    desc = sizes_text or est.describe()
    fits, named = [], None
    deadline = time.monotonic() + SOLVE_SECONDS
    if sc is not None and estimator is not None:
        for name in drivers:
            if fits and time.monotonic() > deadline:
                break
            # the first driver is always solved; the others only while time is left
            v = fitting_value(estimator, sc, name, lim, deadline=deadline,
                              scan_deadline=deadline if fits else None)
            if v is not None:
                named = named or name
                fits.append(f"{_label(name)} {v[0]} {_fmt(v[1])} {_unit(name)}".rstrip())
    named = named or (drivers[0] if sc is not None and drivers else None)
    if named is not None and getattr(sc, named) is not None:
        head = f"{_label(named)} = {_fmt(float(getattr(sc, named)))} {_unit(named)} gives {desc}"
    else:
        head = f"{est.what}: {desc}" if desc else f"{est.what} is too costly"
    msg = f"{head.replace('  ', ' ')}; {est.what} would need {_limits_text(est, lim)}"
    if fits:
        msg += ": fits with " + " or ".join(fits)
    elif sc is not None and drivers:
        msg += ": no single change of " + ", ".join(drivers) + " within its bounds fits"
    raise CostError(msg)


def check_points(n: int, what: str, flag: str, per_point: Estimate | None = None,
                 bytes_per_point: float = 0.0) -> None:
    """Refuse ``n`` points (sweep values, σ values, windows) whose total cost exceeds the
    limits; the message gives the most points that fit."""
    lim = limits()
    pb = bytes_per_point + (per_point.bytes if per_point is not None else 0.0)
    pw = per_point.work if per_point is not None else 0.0
    total = Estimate(what, n * pb, n * pw, {})
    if total.fits(lim):
        return
    most = math.inf
    if pb > 0:
        most = min(most, lim.max_bytes / pb)
    if pw > 0:
        most = min(most, lim.max_work / pw)
    most = int(max(0, math.floor(most)))
    raise CostError(f"{flag} = {n:,} {what} would need {_limits_text(total, lim)}: at most "
                    f"{most:,} fit")


# --- the checks each entry point calls -------------------------------------------------------
_ANALYTIC_DRIVERS = ("integration_time", "scan_speed", "detection_radius")
_MC_DRIVERS_BY_SIZE = {
    "windows per passage": ("integration_time", "scan_speed", "detection_radius"),
    "jitter lattice points per trial": ("sigma_uc", "scan_radius", "f_cut", "f_high",
                                        "scan_speed"),
    "samples per trial": ("scan_speed", "f_cut", "f_rolloff", "f_high", "detection_radius"),
    "Simpson nodes per trial": ("integration_time", "scan_speed", "f_cut", "f_high"),
    "windows per trial": ("integration_time", "scan_speed"),
    "window means per draw": ("integration_time", "scan_radius", "sigma_uc"),
}


def check_p_fail(n_sigma: int, radii_count: int, n_distinct: int | None, n_tracks: int,
                 pitch: float = 1.0, radii=None, n_positive: float | None = None) -> Estimate:
    """Check :func:`linkacq.analytic.p_fail` by its array sizes (no scenario at hand).

    ``radii``: the window radii themselves (their distinct positive values are counted),
    else ``n_distinct`` of ``radii_count`` are distinct."""
    distinct = None
    if radii is not None:
        import numpy as np

        r = np.asarray(radii, float)
        r = r[r > 0.0]
        if r.size <= 1_000_000:
            distinct = np.unique(r)
            n_distinct = distinct.size
        else:
            n_distinct = -(-r.size // 2)
    if distinct is not None:
        n_positive = r.size
    est = p_fail_estimate(n_sigma, radii_count, n_distinct or 1, n_tracks, pitch, distinct,
                          n_positive=n_positive)
    lim = limits()
    if est.fits(lim):
        return est
    raise CostError(f"analytic P_fail with {est.describe()} would need "
                    f"{_limits_text(est, lim)}: use fewer σ values or windows")


def check_analytic(sc: Scenario, n_sigma: int = 1, sigma_max: float | None = None,
                   n_windows: int = 1, windows_flag: str | None = None) -> Estimate:
    """Check :func:`linkacq.analytic.scenario_p_fail` (``n_windows`` from ``--windows``)."""
    est = analytic_estimate(sc, n_sigma, sigma_max, n_windows)
    if est.fits():
        return est
    auto = n_windows > 1 and n_windows == _scenario_windows(sc)[0]
    if n_windows > 1 and not auto:
        # an explicit window count: the most that fit
        lim = limits()
        lo, hi = 1, int(min(n_windows, 2**62))
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if analytic_estimate(sc, n_sigma, sigma_max, mid).fits(lim):
                lo = mid
            else:
                hi = mid
        flag = windows_flag or "n_windows"
        raise CostError(f"{flag} = {n_windows:,} windows would need {_limits_text(est, lim)}: "
                        f"at most {lo:,} windows fit")
    if n_sigma > 1 and analytic_estimate(sc, 1, sigma_max, n_windows).fits():
        check_points(n_sigma, "σ values", "--sigma", analytic_estimate(sc, 1, sigma_max,
                                                                        n_windows))
    return check(est, sc, lambda s: analytic_estimate(s, n_sigma, sigma_max,
                                                      _scenario_windows(s)[0] if auto
                                                      else n_windows),
                 _ANALYTIC_DRIVERS)


def check_scales(sc: Scenario) -> Estimate:
    """Check :func:`linkacq.analytic.scales` (and the tolerance solvers) for a scenario."""
    est = scales_estimate(sc)
    return check(est, sc, scales_estimate, _ANALYTIC_DRIVERS)


def _mc_drivers(sc: Scenario, est: Estimate) -> list[str]:
    """The scenario parameters behind the largest size of a Monte Carlo estimate."""
    order = []
    # the size whose growth matters: the first of these present and not small
    for key in ("windows per passage", "window means per draw", "jitter lattice points per trial",
                "samples per trial", "Simpson nodes per trial", "windows per trial"):
        if key in est.sizes and (key != "windows per passage" or est.what == "Monte Carlo plan"):
            order.append(key)
    names: list[str] = []
    shape = sc.psd_shape
    relevant = {"f_cut": shape == "blwgn", "f_rolloff": shape == "lorentz",
                "f_high": shape == "powerlaw", "scan_radius": True}
    lattice = est.sizes.get("jitter lattice points per trial", 0.0)
    samples = max(est.sizes.get("samples per trial", 0.0),
                  est.sizes.get("Simpson nodes per trial", 0.0))
    if lattice > samples and "jitter lattice points per trial" in order:
        order.remove("jitter lattice points per trial")
        order.insert(0, "jitter lattice points per trial")
    for key in order:
        for n in _MC_DRIVERS_BY_SIZE[key]:
            if relevant.get(n, True) and n not in names:
                if n == "scan_radius" and sc.scan_radius is None:
                    continue
                names.append(n)
    return names[:3]


def check_mc(sc: Scenario, trials: int = 1000, estimator: str = "plain") -> Estimate:
    """Check one Monte Carlo block of ``trials`` (at most BLOCK_TRIALS) of a scenario."""
    est = mc_estimate(sc, trials, estimator)
    if est.fits():
        return est
    acf = est.sizes.get("autocovariance pieces × lags", 0.0)
    if sc.psd_shape == "table" and sc.psd_table and acf > 0.5 * est.work:
        lim = limits()
        rows = len(sc.psd_table)
        most = int(rows * lim.max_work / est.work)
        raise CostError(
            f"psd_table = {rows:,} rows up to {max(r[0] for r in sc.psd_table):g} Hz: the jitter "
            f"sampler's autocovariance needs {_count(acf)} piece-lag sums ({_count(est.work)} element "
            f"operations in all, limit {lim.max_work:.3g}, {ENV_MAX_WORK} or --max-work): at "
            f"this band edge about {most:,} rows fit — resample the table (e.g. log-spaced)")
    drivers = _mc_drivers(sc, est)
    return check(est, sc, lambda s: mc_estimate(s, trials, estimator), drivers)


def check_view(view: str, sc: Scenario) -> Estimate:
    """Check one dashboard view (app/curves.py) before computing it."""
    est = view_estimate(view, sc)
    if est.fits():
        return est
    return check(est, sc, lambda s: view_estimate(view, s), _ANALYTIC_DRIVERS)


#: Memory kept per sweep point while a sweep runs (its scenario and its row) [bytes], measured
#: with tracemalloc on M1 (~25 kB per point) and rounded up.
SWEEP_POINT_BYTES = 40_000.0


def check_sweep(n_points: int, flag: str = "points") -> None:
    """Refuse a sweep of more points than fit the memory limit (before the values exist)."""
    check_points(int(n_points), "sweep points", flag, bytes_per_point=SWEEP_POINT_BYTES)


# --- CLI -----------------------------------------------------------------------------------------
def add_arguments(parser) -> None:
    """``--max-memory-mb`` and ``--max-work`` on a sub-command."""
    g = parser.add_argument_group("cost limits (refuse a computation estimated above them)")
    g.add_argument("--max-memory-mb", type=float, default=None, metavar="MB",
                   help=f"arrays of one computation [MB] (default {ENV_MAX_MEMORY} or "
                        f"{DEFAULT_MAX_MEMORY_MB:g})")
    g.add_argument("--max-work", type=float, default=None, metavar="OPS",
                   help=f"element operations of one computation (default {ENV_MAX_WORK} or "
                        f"{DEFAULT_MAX_WORK:g}; a few seconds)")


def apply_arguments(args) -> None:
    """Put ``--max-memory-mb`` / ``--max-work`` into the environment (worker processes inherit
    it); CostError for a value <= 0 or not finite."""
    for flag, attr, env in (("--max-memory-mb", "max_memory_mb", ENV_MAX_MEMORY),
                            ("--max-work", "max_work", ENV_MAX_WORK)):
        v = getattr(args, attr, None)
        if v is None:
            continue
        if not (math.isfinite(v) and v > 0):
            raise CostError(f"{flag} = {v:g} is out of range: must be a finite number > 0")
        os.environ[env] = repr(float(v))
