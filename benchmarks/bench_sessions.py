"""Stale Monte Carlo batches after an input change: how long until they stop (target ≤ 0.5 s).

The dashboard's scheduler (app.scheduler, real process pool, ``linkacq.mc:run``) runs
one session's work; once its jobs are inside a Monte Carlo block, the session is restarted (what
an input change does) and the time until no job of the old generation is left in a worker is
printed, for preset M1 and for M2 with LIM (the slow case). Prints, asserts nothing.

    python benchmarks/bench_sessions.py [--repeat 3] [--first-batch N] [--trials N]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def stale_stop(sched, spec, other, trials, first_batch, settle=0.3):
    from app import scheduler as S

    s = sched.open_session(None)
    try:
        s.start([(math.nan, spec)], trials, seed=1, first_batch=first_batch)
        t = time.monotonic()
        while sched.stats()["in_flight"] == 0 and time.monotonic() - t < 30:
            time.sleep(0.005)
        time.sleep(settle)  # inside a block by now
        old = s.generation
        t0 = time.monotonic()
        s.start([(math.nan, other)], trials, seed=1, first_batch=first_batch)
        while True:
            with sched._lock:
                stale = [j for j in sched._in_flight.values() if j.session is s
                         and j.generation <= old]
            if not stale:
                return time.monotonic() - t0
            if time.monotonic() - t0 > 600:
                return float("inf")
            time.sleep(0.002)
    finally:
        s.close()
        while sched.stats()["in_flight"]:
            time.sleep(0.01)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--first-batch", type=int, default=None)
    ap.add_argument("--trials", type=int, default=4000)
    a = ap.parse_args()
    from app import scheduler as S
    from linkacq.scenario import preset

    first = a.first_batch or S.FIRST_BATCH
    sched = S.Scheduler(run="linkacq.mc:run")
    sched.warm_up()
    cases = {"M1": preset("M1"), "M2 + LIM": preset("M2", model="lim")}
    print(f"{sched.max_workers} MC workers, first batch {first} trials, then {a.trials}; "
          f"load {os.getloadavg()[0]:.1f}")
    for name, sc in cases.items():
        spec = sc.to_spec()
        other = sc.replace(track_pitch=sc.track_pitch * 0.97).to_spec()
        ts = [stale_stop(sched, spec, other, a.trials, first) for _ in range(a.repeat)]
        print(f"  {name}: stale batch stopped after " + ", ".join(f"{t:.2f} s" for t in ts)
              + f" (median {statistics.median(ts):.2f} s; target ≤ 0.5 s)")
    sched.shutdown()


if __name__ == "__main__":
    main()
