"""Peak memory of a streaming Monte Carlo run versus trial count (1e5, 1e6, 1e7 trials).

    python benchmarks/bench_memory.py [--trials 1e5 1e6 1e7] [--scenario lim|hsm|bm2] [--workers N]

Each trial count runs in a fresh subprocess (so peaks do not carry over) through
``mc.run`` with its process pool; results stream in blocks of ``BLOCK_TRIALS`` and only
integer counts, a fixed histogram and (up to ``RAW_TIMES_MAX_TRIALS``) raw detection times are
kept, so the peak RSS must be flat in the trial count.  Printed: peak RSS of the parent
(``resource.getrusage``) and of the largest worker (psutil, polled every 0.1 s) and the elapsed time.

The default scenario is cheap on purpose (1e7 trials of a jittered scenario take hours on two
cores): the no-jitter HSM of the defaults, which exercises the same streaming path.  Never run
from the test suite.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time

SCENARIOS = {
    "hsm": dict(psd_shape="none", model="hsm"),
    "lim": dict(psd_shape="none", model="lim", track_pitch=300.0),
    "bm2": dict(name="M2", model="hsm", dof=2, psd_shape="lorentz", lsd=math.sqrt(160.0),
                sided="two", f_rolloff=1.0),
}

CHILD = r"""
import json, resource, sys, threading, time
import psutil
from linkacq import mc
from linkacq.scenario import Scenario, preset
kw = json.loads(sys.argv[1]); trials = int(sys.argv[2]); workers = int(sys.argv[3])
name = kw.pop("name", None)
sc = preset(name, **kw) if name else Scenario(**kw)
peak = {}
done = threading.Event()

def watch():
    # pool workers are grandchildren (fork server): poll the RSS of every descendant
    me = psutil.Process()
    while not done.wait(0.1):
        for p in me.children(recursive=True):
            try:
                peak[p.pid] = max(peak.get(p.pid, 0), p.memory_info().rss)
            except psutil.Error:
                pass

th = threading.Thread(target=watch, daemon=True)
th.start()
t = time.perf_counter()
r = mc.run(sc, trials, 1, executor="process", workers=workers)
el = time.perf_counter() - t
done.set(); th.join()
me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
kids = max(peak.values(), default=0) / 2**20
print(json.dumps(dict(trials=r.trials, failures=r.failures, elapsed=el, rss_self_mb=me,
                      rss_worker_mb=kids)))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=float, nargs="+", default=[1e5, 1e6, 1e7])
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), default="hsm")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    kw = SCENARIOS[args.scenario]
    print(f"scenario {args.scenario}: {kw}, {args.workers} workers")
    for n in args.trials:
        n = int(n)
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(kw), str(n), str(args.workers)],
                             capture_output=True, text=True, check=True)
        d = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"  {n:>10,d} trials: peak RSS parent {d['rss_self_mb']:7.1f} MB, largest worker "
              f"{d['rss_worker_mb']:7.1f} MB, {d['elapsed']:8.1f} s "
              f"({d['trials'] / d['elapsed']:,.0f} trials/s; {time.perf_counter() - t:.1f} s with start-up)",
              flush=True)


if __name__ == "__main__":
    main()
