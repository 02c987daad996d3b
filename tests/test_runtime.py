"""linkacq.runtime: one seed rule that keeps every caller's numbers, engine options that reach
the workers, one process-pool builder, the block loop's cancel and clean-up."""

import contextlib
import threading
import zlib

import numpy as np
import pytest

from linkacq import mc, runtime, sweep
from linkacq.scenario import Scenario

# --- seeds: the derivations each caller used before issue 14, written out ----------------------
SEEDS = [0, 1, 7, 2**31 + 5, 2**62 + 3]
SPEC = '{"model": "hsm", "sigma_uc": 450.0}'


@pytest.mark.parametrize("seed", SEEDS)
def test_block_rule_is_the_engines(seed):
    for b in (0, 1, 123):
        old = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(b,)))
        assert np.array_equal(runtime.block_rng(seed, b).random(5), old.random(5))


@pytest.mark.parametrize("seed", SEEDS)
def test_sweep_point_seeds_are_kept(seed):
    for idx in [(0,), (3,), (2, 5)]:
        old = int(np.random.SeedSequence(seed, spawn_key=idx).generate_state(1, np.uint64)[0]) >> 1
        assert sweep.point_seed(seed, idx) == old


@pytest.mark.parametrize("seed", SEEDS)
def test_figure_and_dashboard_seeds_are_kept(seed):
    from app import scheduler

    crc = zlib.crc32(SPEC.encode())
    fig = int(np.random.SeedSequence([seed, crc]).generate_state(1)[0])
    assert runtime.derived_seed(seed, SPEC, mix=runtime.ENTROPY, form="32") == fig
    for b in (0, 4):
        a, c = np.random.SeedSequence([seed, crc, b]).generate_state(2, np.uint32)
        assert scheduler.batch_seed(seed, SPEC, b) == (int(a) << 31) ^ int(c)
    g = np.random.default_rng(np.random.SeedSequence([seed, crc]))
    assert np.array_equal(runtime.generator(seed, SPEC, mix=runtime.ENTROPY).random(3),
                          g.random(3))


def test_qmc_scrambles_are_the_spawned_children():
    from scipy.stats import qmc

    from linkacq import correlated

    s = correlated.QMC_SEED
    old = [qmc.Sobol(3, scramble=True, rng=np.random.default_rng(c)).random_base2(3)
           for c in np.random.SeedSequence(s).spawn(correlated.QMC_SCRAMBLES)]
    assert np.array_equal(correlated._sobol_points(3, 3), np.stack(old))


def test_seed_rule_refuses_unknown_variants():
    with pytest.raises(ValueError, match="mix"):
        runtime.seed_sequence(1, 2, mix="xor")
    with pytest.raises(ValueError, match="form"):
        runtime.derived_seed(1, 2, form="64")


# --- engine options travel with the blocks ---------------------------------------------------
NLPM_BLWGN = dict(sigma_uc=450.0, track_pitch=300.0, model="nlpm", dof=1, psd_shape="blwgn",
                  f_cut=0.5, level_kind="rms", rms=60.0)
TRIALS = mc.BLOCK_TRIALS + 200  # two blocks: a pool of two workers computes them


def _counts(r):
    return (r.trials, r.failures, r.outside_scan, r.detected, tuple(r.detection_time_hist))


def test_engine_options_reach_the_pool_workers():
    """The general NLPM path (a different random stream) gives the same counts in this process
    and on a pool; were the option lost on the way to the workers, the pool's counts would be
    the default path's."""
    sc = Scenario(**NLPM_BLWGN)
    general = mc.EngineOptions(nlpm_lattice=False)
    default = mc.run(sc, TRIALS, 3, executor="serial")
    serial = mc.run(sc, TRIALS, 3, executor="serial", options=general)
    assert _counts(serial) != _counts(default)
    with runtime.ProcessExecutor(2) as pool:
        assert _counts(mc.run(sc, TRIALS, 3, executor=pool, options=general)) == _counts(serial)
        assert _counts(mc.run(sc, TRIALS, 3, executor=pool)) == _counts(default)


def test_engine_options_are_checked():
    with pytest.raises(ValueError, match="hsm_bridge_z"):
        mc.EngineOptions(hsm_bridge_z=0.0)
    with pytest.raises(ValueError, match="lim_cov_bytes"):
        mc.EngineOptions(lim_cov_bytes=-1)
    with pytest.raises(ValueError, match="nlpm_screen"):
        mc.EngineOptions(nlpm_screen="no")
    with pytest.raises(ValueError, match="options"):
        mc.run(Scenario(**NLPM_BLWGN), 10, 0, executor="serial", options={"hsm_lattice": False})


# --- the block loop ---------------------------------------------------------------------------
class _Recorder(runtime.SerialExecutor):
    closed = 0

    def close(self):
        type(self).closed += 1


def test_run_blocks_stops_submitting_on_cancel_and_closes_what_it_made(monkeypatch):
    made = []

    def resolve(executor, workers, n_blocks):
        ex = _Recorder()
        made.append(ex)
        return ex, True

    monkeypatch.setattr(runtime, "resolve_executor", resolve)
    stop = threading.Event()
    seen = []
    blocks = runtime.run_blocks(lambda b: b, lambda b: (b,), 10, cancel=stop)
    with contextlib.closing(blocks):
        for b in blocks:
            seen.append(b)
            if b == 2:
                stop.set()
    assert seen == [0, 1, 2] and _Recorder.closed == 1
    assert list(runtime.run_blocks(lambda b: b, lambda b: (b,), 3)) == [0, 1, 2]
    assert _Recorder.closed == 2 and len(made) == 2


def test_one_pool_builder_workers_watch_their_owner_and_run_the_initializer():
    with runtime.ProcessExecutor(1) as ex:
        assert "linkacq-watch-parent" in ex.submitter.submit(_state).result()[0]
    pool = runtime.process_pool(1, initializer=_mark, initargs=("set by the initializer",))
    try:
        names, mark = pool.submit(_state).result()
    finally:
        pool.shutdown()
    assert "linkacq-watch-parent" in names and mark == "set by the initializer"


_MARK = None


def _mark(value):
    global _MARK
    _MARK = value


def _state():
    return [t.name for t in threading.enumerate()], _MARK


# --- the dashboard's Dask client comes from the same factory -------------------------------------
@pytest.mark.timeout(180)
def test_dashboard_scheduler_on_dask_gets_its_client_from_make_executor(monkeypatch):
    """LINKACQ_DASK: the scheduler's client is runtime.make_executor's (workers waited for,
    versions checked), its points are the library's, and shutdown closes the client."""
    dd = pytest.importorskip("distributed")
    import json
    import math
    import time

    from app import scheduler

    made = []
    real = runtime.make_executor
    monkeypatch.setattr(runtime, "make_executor", lambda *a, **k: made.append(real(*a, **k))
                        or made[-1])
    sc = Scenario(scan_radius=1500.0, track_pitch=400.0, lsd=0.0)
    spec = sc.to_spec()
    with dd.LocalCluster(n_workers=1, processes=True, threads_per_worker=1,
                         dashboard_address=None) as cluster:
        monkeypatch.setenv("LINKACQ_DASK", cluster.scheduler_address)
        sched = scheduler.Scheduler(max_workers=1, run="linkacq.mc:run")
        try:
            s = sched.open_session(None)
            s.start([(math.nan, spec)], 1000, seed=5, max_batches=1, first_batch=1000)
            deadline = time.monotonic() + 120  # a hang bound, not a timing
            while s.busy and time.monotonic() < deadline:
                time.sleep(0.1)
            (pt,) = s.results()
            assert len(made) == 1 and made[0].client.status == "running"
        finally:
            sched.shutdown()
        assert made[0].client.status == "closed"
    lib = mc.run(sc, 1000, scheduler.batch_seed(5, json.dumps(spec, sort_keys=True), 0),
                 executor="serial")
    assert (pt["failures"], pt["trials"], pt["outside"]) == (lib.failures, lib.trials,
                                                              lib.outside_scan)
