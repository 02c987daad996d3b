"""Run one benchmark script and record what it printed, for README's generated table.

    python scripts/bench_record.py bench_mc -- --trials 20000
    python scripts/bench_record.py container-check      # docs/deploy.md's timing table (root)
    python scripts/gen_docs.py          # README's "benchmarks" block from benchmarks/results/

The record (``benchmarks/results/<script>.json``) holds the command, the commit, the date, the
machine (CPUs, load average before and after) and the script's output verbatim, so every
benchmark figure in README.md comes from a run that can be repeated (issue 13 part 3).
"""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Scripts outside benchmarks/ that can be recorded: name → path (docs/deploy.md's timings).
SCRIPTS = {"container-check": "scripts/container-check"}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0].startswith("-"):
        print(__doc__, file=sys.stderr)
        return 2
    name = argv[0].removesuffix(".py")
    args = argv[2:] if len(argv) > 1 and argv[1] == "--" else argv[1:]
    if name in SCRIPTS:  # a check script outside benchmarks/ whose output docs quote
        script, cmd = os.path.join(ROOT, SCRIPTS[name]), [os.path.join(ROOT, SCRIPTS[name])]
    else:
        script = os.path.join(ROOT, "benchmarks", f"{name}.py")
        cmd = [sys.executable, script]
    if not os.path.isfile(script):
        print(f"bench_record: no benchmarks/{name}.py (nor one of {', '.join(SCRIPTS)})",
              file=sys.stderr)
        return 2
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                cwd=ROOT, capture_output=True, text=True).stdout.strip())
    load0 = os.getloadavg()[0]
    t0 = time.monotonic()
    proc = subprocess.run([*cmd, *args], cwd=ROOT, capture_output=True, text=True)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout + proc.stderr)
        print(f"bench_record: {name} exited {proc.returncode}; nothing recorded", file=sys.stderr)
        return proc.returncode
    record = {"script": os.path.relpath(script, ROOT), "args": args, "commit": commit + ("+" if dirty else ""),
              "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
              "cpus": os.cpu_count(), "load_before": round(load0, 2),
              "load_after": round(os.getloadavg()[0], 2), "wall_s": round(wall, 1),
              "output": proc.stdout.rstrip("\n").splitlines()}
    out = os.path.join(ROOT, "benchmarks", "results", f"{name}.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w", encoding="utf-8") as fh:
        json.dump(record, fh, indent=1, ensure_ascii=False)
        fh.write("\n")
    print(f"recorded {out} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
