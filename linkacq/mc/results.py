"""Results of a Monte Carlo run: per-block counts, the run's summary, the Wilson interval."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..runtime import BLOCK_TRIALS

__all__ = ["BLOCK_TRIALS", "HIST_BINS", "RAW_TIMES_MAX_TRIALS", "BlockCounts", "MCResult",
           "wilson_interval"]

#: Bins of the detection-time histogram over [0, t_end].
HIST_BINS = 100
#: Raw detection times are kept only up to this many trials.
RAW_TIMES_MAX_TRIALS = 100_000
_Z95 = 1.959963984540054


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
    #: bound [σ²] on |covariance of the sampled jitter − exact covariance| at any two sample
    #: times of the block (0: exact sampling; see ``Plan.covariance_error``)
    covariance_error: float = 0.0


@dataclass
class MCResult:
    """Outcome of a Monte Carlo run.

    ``p_fail = failures / (trials − outside_scan)``: targets outside the scan are counted apart
    and never mixed into the jitter failure probability.  ``ci95`` is the Wilson 95 % interval.
    Detection times [s] are summarised in bounded memory: count, mean, a histogram with
    ``HIST_BINS`` bins over [0, t_end] and, up to ``RAW_TIMES_MAX_TRIALS`` trials, the raw times.
    ``covariance_error`` [σ²] bounds, over every block, how far the covariance of the jitter
    the engine sampled is from the spectrum's exact covariance at any two sample times of a
    trial (0 where the sampling is exact; approximations are used only within 1e-3 σ²).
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
    covariance_error: float = 0.0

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

    def add(self, c: BlockCounts, keep_times: bool) -> None:
        """Add one block's counts (in block order); ``keep_times``: append its raw times."""
        self.trials += c.trials
        self.failures += c.failures
        self.outside_scan += c.outside_scan
        self.detected += c.detected
        self.detection_time_sum += c.time_sum
        self.detection_time_hist = self.detection_time_hist + c.time_hist
        self.covariance_error = max(self.covariance_error, c.covariance_error)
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
            "covariance_error": self.covariance_error,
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
