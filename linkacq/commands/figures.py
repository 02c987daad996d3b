"""Sub-command ``figures``: reproduce the seed's figures, quoted numbers and claims.

    linkacq figures --out DIR [--quick] [--seed S] [--trials N] [--workers W]
                    [--executor SPEC | --dask ADDR]

writes ``figN.csv`` (tidy plotted data), ``figN.png``, ``report.md``, ``meta.json`` and
``claims.json`` into DIR, and exits with status 1 (naming them) when Monte Carlo points,
exact-LIM values, claim evaluations or the rendering failed.  The data and the claims come from :mod:`linkacq.figures`; the PNGs
are drawn by ``python -m app.figures_render DIR`` in a subprocess, so that the core package
never imports a plotting library.  ``--quick`` uses few points and trials (a few minutes on two
cores); the default uses 6E4 trials per Monte Carlo point, as the seed.  The Monte Carlo runs
on the executor of :func:`linkacq.runtime.make_executor` named by ``--executor`` (or
``--dask``): a local process pool by default, a Dask LocalCluster or a remote scheduler; the
counts do not depend on it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from ..cli import CLIError, int_arg

__all__ = ["register"]

#: Seconds the PNG rendering subprocess may take.
RENDER_TIMEOUT_S = 600


def _figure_list(text):
    try:
        nums = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"figures = {text!r}: give numbers like 1,2,8") from None
    from ..figures import FIGURES

    bad = [n for n in nums if n not in FIGURES]
    if bad or not nums:
        raise argparse.ArgumentTypeError(
            f"figures = {text!r}: choose from {', '.join(map(str, FIGURES))}")
    return nums


def register(sub) -> None:
    p = sub.add_parser("figures", help="reproduce the paper's figures, numbers and claims",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    from ..figures import DEFAULT_TRIALS, POINTS_FILE, QUICK_TRIALS

    p.add_argument("--quick", action="store_true",
                   help=f"few points and {QUICK_TRIALS} trials per Monte Carlo point (CI; a few "
                        "minutes)")
    p.add_argument("--seed", type=int_arg("seed", 0), default=0,
                   help="non-negative integer run seed (default 0)")
    p.add_argument("--trials", type=int_arg("trials", 0), default=0,
                   help=f"trials per Monte Carlo point (default {DEFAULT_TRIALS}, quick "
                        f"{QUICK_TRIALS})")
    p.add_argument("--workers", type=int_arg("workers", 0), default=0,
                   help="local worker processes (default: all CPU cores)")
    p.add_argument("--executor", metavar="SPEC", default=None,
                   help="where the Monte Carlo runs: 'process' (default, local pool), "
                        "'serial', 'local' (a Dask LocalCluster of --workers processes) or "
                        "'tcp://host:port' (a Dask scheduler)")
    p.add_argument("--dask", metavar="ADDR", default=None,
                   help="run the Monte Carlo on Dask: ADDR = tcp://host:port of a scheduler, "
                        "or 'local' for a LocalCluster (same as --executor ADDR)")
    p.add_argument("--figures", type=_figure_list, default=None, metavar="LIST",
                   help="only these figures, e.g. 1,2,8 (default all)")
    p.add_argument("--no-render", action="store_true", help="skip the PNG rendering")
    p.add_argument("--no-resume", action="store_true",
                   help=f"recompute every point (default: reuse the finished points recorded in "
                        f"DIR/{POINTS_FILE} by an earlier run with the same seed and trials)")
    from .. import cost

    cost.add_arguments(p)
    p.set_defaults(func=_run)


def _executor_spec(args) -> str:
    """The executor spec of --executor / --dask (one of them), validated without connecting."""
    from ..distributed import parse_spec

    if args.dask and args.executor:
        raise CLIError(f"--dask {args.dask} and --executor {args.executor}: give one of them")
    if args.dask:
        kind, _ = parse_spec_or_error(parse_spec, args.dask, "--dask")
        if kind not in ("local", "remote"):
            raise CLIError(f"--dask {args.dask}: give tcp://host:port of a Dask scheduler or "
                           "'local' (for 'serial'/'process' use --executor)")
        return args.dask
    spec = args.executor or "process"
    parse_spec_or_error(parse_spec, spec, "--executor")
    return spec


def parse_spec_or_error(parse, spec, flag):
    try:
        return parse(spec)
    except ValueError as exc:
        raise CLIError(f"{flag} {spec}: {exc}") from None


def _open_executor(spec, workers, flag):
    """make_executor(spec) with connection/installation problems as one-line CLI errors."""
    from ..runtime import make_executor

    try:
        return make_executor(spec, workers)
    except ValueError as exc:
        raise CLIError(f"{flag} {spec}: {exc}") from None


def _render(out_dir) -> str:
    """Run the PNG renderer in a subprocess; return a one-line status for the report."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("MPLBACKEND", "Agg")
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "app.figures_render", os.path.abspath(out_dir)],
                           capture_output=True, text=True, env=env, timeout=RENDER_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"failed: timed out after {RENDER_TIMEOUT_S} s"
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["?"]
        return f"failed (exit {r.returncode}): {tail[0][:200]}"
    return f"python -m app.figures_render, {dt:.1f} s"


def _run(args) -> int:
    from .. import cost, figures

    if not args.out.strip():
        raise CLIError(f"--out = {args.out!r} is empty: give the output directory")
    cost.apply_arguments(args)
    spec = _executor_spec(args)
    flag = "--dask" if args.dask else "--executor"
    t0 = time.perf_counter()
    workers = args.workers or os.cpu_count() or 1
    if spec == "process" and workers <= 1:
        spec = "serial"
    with _open_executor(spec, workers, flag) as executor:
        cfg = figures.Config(quick=args.quick, seed=args.seed, trials=args.trials or None,
                             executor=executor, workers=args.workers or None,
                             progress=lambda m: print(f"[figures] {m}", file=sys.stderr,
                                                      flush=True))
        try:
            meta = figures.run_all(args.out, cfg, args.figures, resume=not args.no_resume)
        except OSError as exc:
            raise CLIError(f"--out {args.out}: {exc.strerror or exc}") from None
    meta["executor"] = spec
    meta["render"] = "skipped (--no-render)" if args.no_render else _render(args.out)
    meta["elapsed_s"] = time.perf_counter() - t0
    text, summary = figures.finish(args.out, meta)
    drawn = meta.get("mc_trials_drawn")
    print(f"wrote {args.out}/report.md: {len(meta['figures'])} figures; "
          f"{meta['elapsed_s']:.1f} s (Monte Carlo {meta['mc_elapsed_s']:.1f} s, "
          f"{meta['mc_points']} points, {drawn:,} trials drawn, {meta['mc_trials']:,} inside the "
          f"scan); rendering: {meta['render']}")
    for line in figures.headline(summary["counts"]):
        print(line)
    if summary["failures"]:
        print(f"linkacq figures: {len(summary['failures'])} failure(s), the report is "
              "incomplete:", file=sys.stderr)
        for line in summary["failures"]:
            print(f"  {line[:300]}", file=sys.stderr)
        return 1
    return 0
