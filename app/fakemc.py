"""A stand-in for ``linkacq.montecarlo.run`` with the same signature (tests and development).

Selected with ``LINKACQ_MC=fake``. It does NOT simulate acquisition: failures are drawn as a
binomial of the analytic operating-point P_fail, in blocks of 1000 trials, each block's
generator derived from (seed, block) — so it is deterministic, cancellable between blocks and
as slow as ``LINKACQ_FAKE_BLOCK_S`` seconds per block (default 0.02).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

BLOCK = 1000


@dataclass
class FakeResult:
    p_fail: float
    ci95: tuple
    trials: int
    failures: int
    outside_scan: int = 0
    cancelled: bool = False


def run(scenario, trials, seed, *, executor="serial", workers=None, progress=None, cancel=None,
        block_s=None):
    """``block_s``: seconds per block (default: ``LINKACQ_FAKE_BLOCK_S``)."""
    from linkacq import analytic

    p = float(analytic.scales(scenario)["p_fail"])
    p = min(max(p if math.isfinite(p) else 0.0, 0.0), 1.0)
    delay = float(os.environ.get("LINKACQ_FAKE_BLOCK_S", "0.02")) if block_s is None else block_s
    done = failures = 0
    cancelled = False
    for b in range(math.ceil(trials / BLOCK)):
        if cancel is not None and (cancel.is_set() if hasattr(cancel, "is_set") else cancel()):
            cancelled = True
            break
        n = min(BLOCK, trials - done)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), b]))
        failures += int(rng.binomial(n, p))
        done += n
        if delay:
            time.sleep(delay)
        if progress is not None:
            progress(done, trials, failures / done)
    ph = failures / done if done else float("nan")
    return FakeResult(ph, (ph, ph), done, failures, 0, cancelled)


def run_stuck(scenario, trials, seed, **kw):
    """:func:`run` with 60 s blocks: a job that stays inside one block (scheduler tests).

    A separate entry point rather than ``LINKACQ_FAKE_BLOCK_S``: pool workers come from a fork
    server that keeps the environment of its first start, so a variable set by a test later
    does not reach them.
    """
    return run(scenario, trials, seed, block_s=60.0, **kw)
