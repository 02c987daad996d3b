"""The dashboard scheduler with its real process pool: a cancelled job that is inside a long
Monte Carlo block is killed with its worker, and the other sessions' work carries on."""

import math
import time

import psutil
import pytest

from app import scheduler
from linkacq.scenario import Scenario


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


def test_stale_running_job_is_killed_and_others_are_requeued(pool_sched):
    sched = pool_sched
    sched.warm_up()  # both workers started and imported: the jobs below begin at once
    wait_until(lambda: len(sched._executor._processes or {}) == 2, timeout=60)
    a, b = sched.open_session(None), sched.open_session(None)
    spec = Scenario().to_spec()
    a.start([(math.nan, spec)], 1000, seed=1, max_batches=1)
    b.start([(math.nan, Scenario(track_pitch=180.0).to_spec())], 1000, seed=1, max_batches=1)
    wait_until(lambda: _running(sched, a) and _running(sched, b), timeout=60)
    workers = list(sched._executor._processes.values())
    assert len(workers) == 2
    # the only sleep: lets a's job get past its first cancel check into its 60 s block (a job
    # cancelled before that returns by itself, and nothing would need killing)
    time.sleep(1.0)
    assert _running(sched, a)

    a.cancel()  # an input change in session a: its running job is stale
    wait_until(lambda: sched.stats()["pool_restarts"] == 1 and not _running(sched, a))
    wait_until(lambda: not any(_alive(p.pid) for p in workers))
    # b's job was not stale: it is queued again on the new pool (same seed, same counts)
    wait_until(lambda: _running(sched, b), timeout=60)
    assert sched.stats()["pool_restarts"] == 1
    a.close()
    b.close()
