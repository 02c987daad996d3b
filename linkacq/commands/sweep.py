"""Sub-command ``sweep``: analytic and Monte Carlo P_fail over one or two parameters.

    linkacq sweep --preset M1 --param f_cut --values 0.05,0.1,0.25 \\
                  [--param2 track_pitch --values2 150,203] --trials 20000 --seed 1 \\
                  [--executor process|serial] [--dask local|tcp://host:8786] [--workers W] \\
                  --out sweep.csv [--json]

Values come from ``--values a,b,c``, ``--linspace a:b:n`` or ``--logspace a:b:n`` (n values
from a to b, geometric; a and b are the end points, not exponents), and likewise
``--values2 / --linspace2 / --logspace2`` for the second axis.  ``--param`` takes a scenario
parameter name, its flag without dashes (dt, gamma, t-int…) or sigma (= rms).  ``--out FILE``
writes the CSV; ``--json`` also writes FILE with suffix .json and prints that document on
stdout.  ``--trials 0`` gives the analytic columns only.  Each point's seed derives from
(--seed, its grid indices): see :mod:`linkacq.sweep`.  A progress bar goes to stderr when it
is a terminal or with ``--progress``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from ..cli import CLIError, _jsonable, add_scenario_arguments, int_arg, scenario_from_args

__all__ = ["register"]


def _number(flag, text):
    try:
        return float(text)
    except ValueError:
        raise CLIError(f"{flag} {text!r}: {text.strip()!r} is not a number") from None


def _values_list(flag, text):
    items = [t for t in text.split(",") if t.strip()]
    if not items:
        raise CLIError(f"{flag} {text!r}: give comma-separated numbers, e.g. 0.05,0.1,0.25")
    return [_number(flag, t) for t in items]


def _space(flag, text, geometric):
    parts = text.split(":")
    if len(parts) != 3:
        raise CLIError(f"{flag} {text!r}: expected start:stop:count, e.g. 0.01:1:5")
    a, b = _number(flag, parts[0]), _number(flag, parts[1])
    try:
        n = int(parts[2])
    except ValueError:
        raise CLIError(f"{flag} {text!r}: count {parts[2]!r} is not an integer") from None
    if n < 1:
        raise CLIError(f"{flag} {text!r}: count {n} is out of range: must be >= 1")
    from .. import cost

    cost.check_sweep(n, flag)  # before the values exist
    import numpy as np

    if geometric:
        if not (a > 0 and b > 0):
            raise CLIError(f"{flag} {text!r}: end points must be > 0 for a geometric spacing")
        return [float(v) for v in np.geomspace(a, b, n)]
    return [float(v) for v in np.linspace(a, b, n)]


def _axis_values(args, suffix):
    given = [(f, getattr(args, attr)) for f, attr in (
        (f"--values{suffix}", f"values{suffix}"), (f"--linspace{suffix}", f"linspace{suffix}"),
        (f"--logspace{suffix}", f"logspace{suffix}")) if getattr(args, attr) is not None]
    if len(given) > 1:
        raise CLIError(f"{given[0][0]} and {given[1][0]} both give the values: choose one")
    if not given:
        return None
    flag, text = given[0]
    if flag.startswith("--values"):
        return _values_list(flag, text)
    return _space(flag, text, geometric=flag.startswith("--logspace"))


def register(sub) -> None:
    p = sub.add_parser("sweep", help="analytic and Monte Carlo P_fail over one or two parameters",
                       description=__doc__.split("\n\n")[0])
    add_scenario_arguments(p)
    g = p.add_argument_group("sweep axes")
    for suffix, which in (("", "first"), ("2", "second")):
        g.add_argument(f"--param{suffix}", metavar="NAME", default=None,
                       help=f"{which} swept parameter (scenario name, flag without dashes, or sigma)")
        g.add_argument(f"--values{suffix}", metavar="A,B,...", default=None,
                       help=f"values of the {which} parameter, in its unit (negative first value: "
                            f"--values{suffix}=-1,2)")
        g.add_argument(f"--linspace{suffix}", metavar="A:B:N", default=None,
                       help=f"N evenly spaced values of the {which} parameter from A to B")
        g.add_argument(f"--logspace{suffix}", metavar="A:B:N", default=None,
                       help=f"N geometrically spaced values of the {which} parameter from A to B")
    m = p.add_argument_group("Monte Carlo")
    m.add_argument("--trials", type=int_arg("trials", 0), default=20000,
                   help="trials per point (default 20000; 0 = analytic columns only)")
    m.add_argument("--seed", type=int_arg("seed", 0), default=0,
                   help="non-negative integer sweep seed (default 0)")
    m.add_argument("--executor", choices=["process", "serial"], default=None,
                   help="local process pool (default) or this process only")
    m.add_argument("--dask", metavar="ADDR", default=None,
                   help="run on Dask: 'local' (a LocalCluster of --workers processes) or the "
                        "scheduler address tcp://host:port of an existing cluster")
    m.add_argument("--workers", type=int_arg("workers", 1), default=None,
                   help="local worker processes (default: all CPU cores)")
    m.add_argument("--progress", action="store_true",
                   help="progress bar on stderr even when it is not a terminal")
    p.add_argument("--out", metavar="FILE.csv", default=None, help="write the rows as CSV")
    p.add_argument("--json", action="store_true",
                   help="also write FILE.json (base scenario, axes, rows) and print it on stdout")
    p.set_defaults(func=_run)


class _Bar:
    def __init__(self, stream):
        self.stream = stream
        self.t0 = time.perf_counter()

    def __call__(self, points_done, n_points, trials_done, trials_total):
        width = 30
        frac = trials_done / trials_total if trials_total else points_done / max(n_points, 1)
        n = int(width * frac)
        self.stream.write(f"\r[{'#' * n}{'.' * (width - n)}] point {points_done}/{n_points}  "
                          f"trials {trials_done}/{trials_total}  "
                          f"{time.perf_counter() - self.t0:.1f} s")
        if points_done >= n_points:
            self.stream.write("\n")
        self.stream.flush()


def _executor_spec(args):
    if args.dask is not None and args.executor is not None:
        raise CLIError(f"--dask {args.dask} and --executor {args.executor} both choose the "
                       "executor: give one")
    return args.dask if args.dask is not None else (args.executor or "process")


def _run(args) -> int:
    from .. import sweep

    if args.param is None:
        raise CLIError("--param NAME is required (e.g. --param f_cut --values 0.05,0.1)")
    axes = []
    for suffix in ("", "2"):
        name = getattr(args, f"param{suffix}")
        values = _axis_values(args, suffix)
        if name is None:
            if values is not None:
                raise CLIError(f"values for axis {suffix or '1'} given without --param{suffix}")
            continue
        if values is None:
            raise CLIError(f"--param{suffix} {name}: give --values{suffix}, --linspace{suffix} "
                           f"or --logspace{suffix}")
        try:
            axes.append(sweep.make_axis(name, values))
        except ValueError as exc:
            raise CLIError(f"--param{suffix} {name}: {exc}") from None
    if args.out is not None:
        if not args.out.strip():
            raise CLIError(f"--out = {args.out!r} is empty: give the CSV file to write")
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(out_dir):
            raise CLIError(f"--out {args.out}: directory {out_dir} does not exist")
    spec = _executor_spec(args)
    scenario = scenario_from_args(args)
    show = args.progress or (args.trials > 0 and sys.stderr.isatty())
    ex = None
    if args.trials > 0:
        from ..runtime import make_executor

        try:
            ex = make_executor(spec, args.workers)
        except ValueError as exc:
            flag = "--dask" if args.dask is not None else "--executor"
            raise CLIError(f"{flag} {spec}: {exc}") from None
    try:
        try:
            res = sweep.run(scenario, axes, args.trials, args.seed,
                            executor=ex if ex is not None else "serial", workers=args.workers,
                            progress=_Bar(sys.stderr) if show else None)
        except ValueError as exc:  # ScenarioError is a ValueError: one line either way
            raise CLIError(str(exc)) from None
    finally:
        if ex is not None:
            ex.close()
    res.executor = spec if args.trials > 0 else ""
    json_path = None
    try:
        if args.out is not None:
            res.write_csv(args.out)
            if args.json:
                json_path = os.path.splitext(args.out)[0] + ".json"
                res.write_json(json_path)
    except OSError as exc:
        raise CLIError(f"--out {args.out}: {exc.strerror or exc}") from None
    if args.json:
        json.dump(_jsonable(res.to_dict()), sys.stdout, allow_nan=False, ensure_ascii=False)
        sys.stdout.write("\n")
    else:
        _print_table(res, args.out, json_path)
    return 0


def _print_table(res, csv_path, json_path):
    cols = ["index"] + [a.name for a in res.axes] + ["analytic_p_fail"]
    if res.trials > 0:
        cols += ["p_fail", "ci95_lo", "ci95_hi", "failures", "trials"]

    def fmt(v):
        if v is None:
            return "-"
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    cells = [cols] + [[fmt(r.get(c)) for c in cols] for r in res.rows]
    widths = [max(len(row[k]) for row in cells) for k in range(len(cols))]
    for row in cells:
        print("  ".join(c.rjust(w) for c, w in zip(row, widths)))
    for note in res.notes:
        print(f"note: {note}")
    where = ", ".join(p for p in (csv_path, json_path) if p)
    print(f"{len(res.rows)} points, {res.trials} trials each, seed {res.seed}, "
          f"{res.elapsed_s:.2f} s" + (f"; wrote {where}" if where else ""))
