"""The dashboard scheduler with its real process pool: a cancelled job that is inside a long
Monte Carlo block is killed with its worker, and the other sessions' work carries on; the real
engine's points equal ``linkacq.mc.run``'s; workers are warm whoever started the fork
server."""

import json
import math
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from app import fakemc, scheduler
from linkacq import mc
from linkacq.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]


def wait_until(cond, timeout=20.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        time.sleep(0.02)
    raise AssertionError(f"condition not met in {timeout} s")


@pytest.fixture
def pool_sched():
    # every fake block sleeps 60 s: a job that is not killed stays in flight for the whole test
    s = scheduler.Scheduler(max_workers=2, run="app.fakemc:run_stuck")
    yield s
    s.shutdown()


def _alive(pid):
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _running(sched, session):
    with sched._lock:
        return [f for f, j in sched._in_flight.items() if j.session is session and f.running()]


def _marker(seed, spec):
    """The file app.fakemc.run_stuck creates once batch 0 of `spec` (MC seed `seed`) runs."""
    key = json.dumps(spec, sort_keys=True)
    return Path(fakemc.started_marker(scheduler.batch_seed(seed, key, 0)))


def test_stale_running_job_is_killed_and_others_are_requeued(pool_sched):
    sched = pool_sched
    sched.warm_up()  # both workers started and imported: the jobs below begin at once
    wait_until(lambda: len(sched._executor._processes or {}) == 2, timeout=60)
    a, b = sched.open_session(None), sched.open_session(None)
    spec_a, spec_b = Scenario().to_spec(), Scenario(track_pitch=180.0).to_spec()
    seed = os.getpid()  # marker files of concurrent test runs on this machine do not collide
    markers = [_marker(seed, spec_a), _marker(seed, spec_b)]
    for m in markers:
        m.unlink(missing_ok=True)
    try:
        a.start([(math.nan, spec_a)], 1000, seed=seed, max_batches=1)
        b.start([(math.nan, spec_b)], 1000, seed=seed, max_batches=1)
        # a pool future counts as running as soon as it is queued for a worker: wait for the
        # jobs' own start markers (written inside their 60 s block, past the cancel checks)
        wait_until(lambda: all(m.exists() for m in markers), timeout=60)
        workers = list(sched._executor._processes.values())
        assert len(workers) == 2
        markers[1].unlink()

        a.cancel()  # an input change in session a: its running job is stale
        wait_until(lambda: sched.stats()["pool_restarts"] == 1 and not _running(sched, a))
        wait_until(lambda: not any(_alive(p.pid) for p in workers))
        # b's job was not stale: it runs again on the new pool (same seed, same counts)
        wait_until(markers[1].exists, timeout=60)
        assert _running(sched, b) and not _running(sched, a)
        assert sched.stats()["pool_restarts"] == 1
        workers = list(sched._executor._processes.values())
    finally:
        a.close()
        b.close()
        for m in markers:
            m.unlink(missing_ok=True)
    sched.shutdown()  # kills its own workers: b's job, 60 s into its block, is not waited for
    wait_until(lambda: not any(_alive(p.pid) for p in workers))


def test_real_engine_points_equal_the_library_with_targets_outside_the_scan():
    """Process pool + linkacq.mc:run: a point is failures / trials inside the scan.

    scan_radius 1500 µrad (σ_uc = 872 µrad: ~23 % of the targets outside), pitch 400, no
    jitter. The point's counts are the sum of its batches, each one library run with the
    batch's seed, so p_fail and its interval must be the library's formula on those counts.
    """
    sc = Scenario(scan_radius=1500.0, track_pitch=400.0, lsd=0.0)
    spec = sc.to_spec()
    sched = scheduler.Scheduler(max_workers=1, run="linkacq.mc:run")
    try:
        s = sched.open_session(None)
        s.start([(math.nan, spec)], 2000, seed=5, max_batches=2, first_batch=2000)
        wait_until(lambda: not s.busy, timeout=120)
        (pt,) = s.results()
    finally:
        sched.shutdown()
    key = json.dumps(spec, sort_keys=True)
    libs = [mc.run(sc, 2000, scheduler.batch_seed(5, key, b), executor="serial")
            for b in range(2)]
    f = sum(r.failures for r in libs)
    n = sum(r.trials for r in libs)
    o = sum(r.outside_scan for r in libs)
    assert (pt["failures"], pt["trials"], pt["outside"], pt["inside"]) == (f, n, o, n - o)
    assert o > 0 and pt["p_fail"] != f / n  # the scenario does discriminate the two estimates
    assert pt["p_fail"] == f / (n - o)
    assert (pt["ci_low"], pt["ci_high"]) == mc.wilson_interval(f, n - o)
    assert pt["p_outside"] == o / n
    # one batch alone is exactly one library run's result
    assert libs[0].p_fail == libs[0].failures / (2000 - libs[0].outside_scan)


def test_workers_are_warm_when_another_pool_started_the_fork_server():
    """A fork server started elsewhere ignores the scheduler's preload list: the workers'
    initializer imports the engine's modules instead, at warm-up, before the first job."""
    names = [*scheduler.WORKER_PRELOAD, "linkacq.detection"]
    script = textwrap.dedent(f"""
        import json, multiprocessing as mp
        from multiprocessing import forkserver
        mp.set_forkserver_preload([])  # someone else's fork server, nothing preloaded
        forkserver.ensure_running()
        from app import fakemc, scheduler
        s = scheduler.Scheduler(max_workers=1, run="linkacq.mc:run")
        s.warm_up()
        print(json.dumps(s._executor.submit(fakemc.imported, {names!r}).result(timeout=60)))
        s.shutdown()
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded == {n: True for n in names}


def test_a_refused_batch_reads_as_the_cost_models_message():
    """A batch the cost model refuses (T_int = 0.1 ms: 40,000 windows per passage, ~35 GB of
    arrays for one block) reaches the session as "Monte Carlo not run: <the message>", without
    an exception class name.  (The default limits: the pool's fork server may predate any
    environment a test sets.)"""
    sched = scheduler.Scheduler(max_workers=1, run="linkacq.mc:run")
    try:
        s = sched.open_session(None)
        s.start([(math.nan, Scenario(integration_time=1e-4).to_spec())], 1000, seed=1,
                max_batches=1)
        wait_until(lambda: s.errors, timeout=120)
    finally:
        sched.shutdown()
    (msg,) = s.errors
    assert msg.startswith("Monte Carlo not run: ") and "windows per passage" in msg, msg
    assert "CostError" not in msg and "Traceback" not in msg
