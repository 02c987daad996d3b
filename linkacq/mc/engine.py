"""The Monte Carlo engine: blocks of trials, and the run that reduces them in block order.

A trial draws the target position (2-D Gaussian, σ_uc per axis) and, for the NLPM, one random
phase u of the integration-window lattice; targets outside the scan (R > R_max) are counted
apart.  For the targets inside, :func:`simulate_inside` finds the K tracks around the target
and the time arcs where the beam can reach it (:mod:`linkacq.mc.passages`) and hands them to
the detection model (:mod:`linkacq.mc.hsm`, :mod:`linkacq.mc.nlpm`, :mod:`linkacq.mc.lim`).

Reproducibility (docs/conventions.md): trials are drawn in blocks of ``BLOCK_TRIALS``; block b
uses :func:`linkacq.runtime.block_rng` ``(seed, b)`` =
``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(b,)))``; integer counts are
summed in block order, so (scenario, trials, seed) gives identical counts for any executor or
number of workers.  :data:`STREAM_VERSION` names the layout of the random streams.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from .. import runtime
from ..runtime import BLOCK_TRIALS, block_rng, check_run_args, deterministic_blas, is_cancelled
from . import hsm, lim, nlpm
from .passages import passages, target_velocity, track_arcs
from .plan import EngineOptions, Plan, check_options, plan_for, scenario_of
from .results import HIST_BINS, RAW_TIMES_MAX_TRIALS, BlockCounts, MCResult

__all__ = ["STREAM_VERSION", "run", "simulate_block", "simulate_inside"]

#: Version of the layout of the random streams (what a seed's numbers are): bumped whenever a
#: change of the engine gives other counts for the same (scenario, trials, seed), so that
#: stored results (``linkacq figures`` resumes from them) are never mixed across layouts.
#: 2: HSM with OU jitter by bridge refinement; BLWGN lattices from Nyquist samples.
#: 3: NLPM Simpson intervals per window rounded up to the BLWGN lattice (screening applies).
#: 4: NLPM with BLWGN on a Nyquist lattice refined p >= 2 times (T_int a multiple of its step);
#:    HSM with BLWGN sampled on that exact lattice (step Δ_N/p <= dt).
#: 5: LIM window means from linkacq.noise.lim: Lorentzian parts by the (x, ∫x) chain,
#:    other band-limited parts by the window-filtered lattice sampler (BLWGN with <= 64
#:    windows per trial keeps the Cholesky and its stream).
#: 6: NLPM with one OU (Lorentzian) component by bridge refinement (mc.nlpm_tree); NLPM with
#:    BLWGN and T_int shorter than the lattice step on a finer lattice, screened (mc.nlpm_lattice).
#: 7: band-limited numerical spectra whose support starts with a jump (tables not starting at
#:    0 Hz): the jump is sampled as a slow part on its own coarse lattice (noise.JitterSampler,
#:    spectra.lattice.split_low_jump / split_window_mean), for every model.
STREAM_VERSION = 7


def simulate_inside(plan: Plan, p0, u, rng):
    """Detection flags and times [s] (NaN: no detection) for B targets inside the scan at
    ``p0`` (B, 2) with window phases ``u`` (B,)."""
    b = p0.shape[0]
    if b == 0:
        return np.zeros(0, bool), np.full(0, np.nan)
    vel = target_velocity(plan, p0)
    theta, r_t = passages(plan, p0, vel)
    if plan.model == "lim":
        return lim.simulate(plan, p0, vel, theta, rng)
    th_lo, th_hi, valid = track_arcs(plan, theta, r_t)
    sp = plan.spiral
    t_lo, t_hi = sp.time_at(th_lo), sp.time_at(th_hi)
    if plan.model == "hsm":
        return hsm.simulate(plan, p0, vel, t_lo, t_hi, valid, rng)
    return nlpm.simulate(plan, p0, vel, u, t_lo, t_hi, valid, rng)


@deterministic_blas
def simulate_block(scenario, block_index: int, n_trials: int, seed: int,
                   options: EngineOptions | None = None) -> BlockCounts:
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
    options : EngineOptions, optional
        The engine's switches (default: the engine); shipped with the block.
    """
    from .. import cost

    cost.check_mc(scenario_of(scenario), n_trials)  # also for callers that skip run()
    plan = plan_for(scenario, options)
    rng = block_rng(seed, block_index)
    sc = plan.scenario
    p0 = rng.standard_normal((n_trials, 2)) * sc.sigma_uc
    u = rng.random(n_trials)
    inside = np.hypot(p0[:, 0], p0[:, 1]) <= plan.spiral.r_max
    idx = np.flatnonzero(inside)
    hit, t_det = simulate_inside(plan, p0[idx], u[idx], rng)
    times = t_det[hit]
    hist = np.histogram(times, bins=HIST_BINS, range=(0.0, plan.t_end))[0].astype(np.int64)
    n_in = int(idx.size)
    n_hit = int(hit.sum())
    return BlockCounts(block_index=int(block_index), trials=int(n_trials),
                       failures=n_in - n_hit, outside_scan=int(n_trials - n_in), detected=n_hit,
                       time_sum=float(times.sum()), time_hist=hist, times=times,
                       covariance_error=plan.covariance_error)


def run(scenario, trials: int, seed: int = 0, *, executor="process", workers=None,
        progress=None, cancel=None, options: EngineOptions | None = None) -> MCResult:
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
        ``imap(fn, tasks)`` (e.g. :class:`~linkacq.runtime.ProcessExecutor`, the executors of
        :func:`linkacq.runtime.make_executor`), or with ``submit`` (a
        :class:`concurrent.futures.Executor`, a Dask ``Client``).
    workers : int, optional
        Worker processes for ``executor="process"``.
    progress : callable, optional
        ``progress(done_trials, total_trials, partial_result)`` after each block, in block order.
    cancel : callable or threading.Event, optional
        Checked between blocks; when it returns True / is set, the run stops and returns the
        partial result with ``cancelled=True``.
    options : EngineOptions, optional
        The engine's switches (default: the engine), shipped with every block task.

    Returns
    -------
    MCResult
    """
    check_run_args(trials, seed)
    trials, seed = int(trials), int(seed)
    options = check_options(options)
    sc = scenario_of(scenario)
    spec = sc.to_spec()
    from .. import cost

    cost.check_mc(sc, trials)  # before the plan: it tabulates the windows of a passage
    plan = plan_for(sc, options)  # validates the scenario and fixes the histogram range here
    keep_times = trials <= RAW_TIMES_MAX_TRIALS
    result = MCResult(trials=0, failures=0, outside_scan=0, detected=0, seed=seed,
                      scenario=spec, model=sc.model, requested_trials=trials,
                      tail_bound=plan.tail_bound,
                      detection_time_bins=np.linspace(0.0, plan.t_end, HIST_BINS + 1),
                      detection_times=np.zeros(0) if keep_times else None)
    n_blocks = -(-trials // BLOCK_TRIALS)

    def task(b):
        return (spec, b, min(BLOCK_TRIALS, trials - b * BLOCK_TRIALS), seed, options)

    blocks = runtime.run_blocks(simulate_block, task, n_blocks, executor=executor,
                                workers=workers, cancel=cancel)
    t0 = time.perf_counter()
    with contextlib.closing(blocks):
        for counts in blocks:
            result.add(counts, keep_times)
            result.elapsed_s = time.perf_counter() - t0
            if progress is not None:
                progress(result.trials, trials, result)
            if is_cancelled(cancel):
                break
    result.elapsed_s = time.perf_counter() - t0
    result.cancelled = result.trials < trials
    return result
