"""Time to the dashboard's first Monte Carlo point after a change, over the parameter space
(issue #14 target 5: ≤ 3 s in every cell of benchmarks/bench_matrix.py).

    python benchmarks/bench_first_points.py [--only SUBSTR ...] [--all-cells]

The dashboard's own scheduler (app.scheduler.Scheduler, its process pool, the real engine
``linkacq.mc:run``), as a slider change starts it: one session, the view's sweep points and the
operating point, first batches of ``FIRST_BATCH`` trials.  The pool is started and warmed once
(as a running server's is); each cell is then one "change": the time from ``start`` to the
first point with counts (the browser's redraw of that point, ~0.1 s, is not included — see
benchmarks/bench_dashboard.py).  Default cells: every spectrum × model at M1 and M2 (dof 2,
RMS 0.3 R_d), the high-jitter row and the issue's Lorentzian NLPM scenario; ``--all-cells``
takes the whole matrix.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_matrix  # noqa: E402  (the cells)

from app import scheduler  # noqa: E402
from linkacq.scenario import preset  # noqa: E402

TARGET_S = 3.0


def first_point(sched, spec, timeout=60.0):
    s = sched.open_session(None)
    try:
        t0 = time.perf_counter()
        s.start([(float("nan"), spec)], 4000, seed=1, labels=["op"])
        while time.perf_counter() - t0 < timeout:
            res = s.results()
            if res and res[0]["trials"] > 0:
                return time.perf_counter() - t0, res[0]["trials"], s.errors
            if s.errors:
                return None, 0, s.errors
            time.sleep(0.005)
        return None, 0, ["no point within %.0f s" % timeout]
    finally:
        s.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--all-cells", action="store_true")
    args = ap.parse_args()
    sched = scheduler.Scheduler(run="linkacq.mc:run")
    print(f"bench_first_points: {sched.max_workers} MC worker(s), first batch "
          f"{scheduler.FIRST_BATCH} trials, load {os.getloadavg()[0]:.2f}")
    warm = preset("M1").to_spec()
    first_point(sched, warm)  # start and warm the pool
    times, misses = [], []
    for name, (geometry, kw) in bench_matrix.cells():
        if not args.all_cells and "/dof1" in name:
            continue
        if args.only and not any(s in name for s in args.only):
            continue
        spec = preset(geometry, **kw).to_spec()
        dt, n, errs = first_point(sched, spec)
        if dt is None:
            print(f"{name:34s}   —      ({'; '.join(errs)[:160]})", flush=True)
            misses.append(name)
            continue
        times.append(dt)
        flag = "" if dt <= TARGET_S else "  MISS"
        if dt > TARGET_S:
            misses.append(name)
        print(f"{name:34s} {dt:6.2f} s  ({n} trials){flag}", flush=True)
    sched.shutdown()
    if times:
        print(f"first point: median {statistics.median(times):.2f} s, max {max(times):.2f} s "
              f"over {len(times)} cells; over {TARGET_S:g} s or failed: {len(misses)}"
              + (f" ({', '.join(misses)})" if misses else ""))


if __name__ == "__main__":
    main()
