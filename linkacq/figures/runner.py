"""Runs a reproduction: configuration, the Monte Carlo runner and its point store, the exact
correlated-window LIM values, and :func:`run_all` (build every figure's CSV)."""

from __future__ import annotations

import json
import math
import os
import platform
import time
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from .. import analytic, runtime
from ..scenario import Scenario

__all__ = ["DEFAULT_TRIALS", "POINTS_FILE", "QUICK_TRIALS", "QUICK_TRIALS_FIG10", "Config",
           "MCRunner", "PointStore", "exact_lim", "run_all"]

#: Trials per Monte Carlo point: default (the seed's 6E4 to 12E4) and --quick.
DEFAULT_TRIALS = 60_000
QUICK_TRIALS = 1_500
#: --quick trials of the costly high-jitter points of Fig. 10.
QUICK_TRIALS_FIG10 = 500


@dataclass
class Config:
    """How a reproduction run is made.

    Attributes
    ----------
    quick : bool
        Fewer points and trials (CI); verdicts that the statistics cannot decide are labelled
        "inconclusive".
    seed : int
        Run seed (non-negative).
    trials : int or None
        Trials per Monte Carlo point; default :data:`DEFAULT_TRIALS` (quick:
        :data:`QUICK_TRIALS`).
    executor : str or object
        An executor object for :func:`linkacq.mc.run`, or a spec of
        :func:`linkacq.runtime.make_executor`: "process" (default), "serial", "local" (a
        Dask LocalCluster) or "tcp://host:port" (a Dask scheduler); a spec's executor is made
        once per run and closed at its end.
    workers : int or None
        Worker processes for the "process" and "local" executors.
    progress : callable or None
        ``progress(message)`` after each Monte Carlo point.
    """

    quick: bool = False
    seed: int = 0
    trials: int | None = None
    executor: object = "process"
    workers: int | None = None
    progress: Callable[[str], None] | None = None

    @property
    def n_trials(self) -> int:
        if self.trials:
            return int(self.trials)
        return QUICK_TRIALS if self.quick else DEFAULT_TRIALS

    def rng(self, key: str) -> np.random.Generator:
        """A generator derived from the run seed and a stable key (``SeedSequence([seed,
        crc32(key)])``: :func:`linkacq.runtime.generator` with ``mix="entropy"``)."""
        return runtime.generator(int(self.seed), key, mix=runtime.ENTROPY)


#: Results of finished points, one JSON object a line, kept in the output directory so that an
#: interrupted (or figure-by-figure) full run resumes where it stopped.
POINTS_FILE = "points.jsonl"


class PointStore:
    """Append-only record of finished Monte Carlo points and exact-LIM values of a run.

    A record is keyed by everything that determines its numbers: the scenario spec, the trial
    count, the run seed and :data:`linkacq.mc.STREAM_VERSION` (the engine's random-
    stream layout) — so a resumed run gives the numbers a fresh one would.  Points that failed
    are not recorded (they are retried).  ``path=None``: in memory only.
    """

    def __init__(self, path: str | None = None):
        self.path = path
        self.records: dict[str, dict] = {}
        self.loaded = 0
        if path and os.path.exists(path):
            with open(path, encoding="utf-8") as fh:
                for line in fh:
                    try:
                        rec = json.loads(line)
                        self.records[rec["key"]] = rec["value"]
                    except (ValueError, KeyError, TypeError):
                        continue  # a line cut by an interruption: recomputed
            self.loaded = len(self.records)

    def get(self, key: str):
        return self.records.get(key)

    def put(self, key: str, value: dict) -> None:
        self.records[key] = value
        if self.path:
            with open(self.path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps({"key": key, "value": value}, default=float) + "\n")


class MCRunner:
    """Runs (and caches, per scenario) Monte Carlo points with derived seeds.

    ``store``: a :class:`PointStore`; points found there are reused (``resumed`` counts them,
    ``elapsed_total_s`` adds the compute time they took when they were made).
    """

    def __init__(self, cfg: Config, store: PointStore | None = None):
        self.cfg = cfg
        self.store = store or PointStore()
        self.cache: dict[str, dict] = {}
        self.errors: list[str] = []
        self.elapsed_s = 0.0
        self.elapsed_total_s = 0.0
        self.resumed = 0
        self.total_trials = 0  # trials whose target lies inside the scan (the P_fail denominator)
        self.drawn_trials = 0  # trials drawn (inside and outside the scan)
        self.failed_points: list[str] = []  # one line per point that failed (its error)
        self.exact_s = 0.0  # seconds spent in the exact correlated-window LIM
        self._executor = None

    def _exec(self):
        """The executor object: ``cfg.executor`` itself, or one made (once) from its spec string
        by :func:`linkacq.runtime.make_executor` and closed by :meth:`close`."""
        ex = self.cfg.executor
        if not isinstance(ex, str):
            return ex
        if self._executor is None:
            workers = self.cfg.workers or os.cpu_count() or 1
            spec = "serial" if ex == "process" and workers <= 1 else ex
            self._executor = runtime.make_executor(spec, workers)
        return self._executor

    def close(self):
        if self._executor is not None and hasattr(self._executor, "close"):
            self._executor.close()
        self._executor = None

    def run(self, sc: Scenario, trials: int | None = None) -> dict:
        """``{"p", "lo", "hi", "trials", "failures", "elapsed_s", "seed", "error"}`` of a point."""
        from ..mc import engine

        trials = int(trials or self.cfg.n_trials)
        spec = json.dumps(sc.to_spec(), sort_keys=True)
        key = f"{spec}|{trials}"
        if key in self.cache:
            return self.cache[key]
        # SeedSequence([seed, crc32(spec)]), one uint32 word: the points' stored seeds
        seed = runtime.derived_seed(int(self.cfg.seed), spec, mix=runtime.ENTROPY, form="32")
        store_key = f"mc|{engine.STREAM_VERSION}|{self.cfg.seed}|{key}"
        stored = self.store.get(store_key)
        if stored is not None:
            self.resumed += 1
            self.elapsed_total_s += stored["elapsed_s"]
            self.total_trials += stored["trials"]
            # records made before "drawn" was stored: the drawn count is the requested one
            self.drawn_trials += int(stored.get("drawn", trials))
            self.cache[key] = stored
            return stored
        t0 = time.perf_counter()
        try:
            r = engine.run(sc, trials, seed, executor=self._exec(), workers=self.cfg.workers)
            lo, hi = r.ci95
            out = dict(p=float(r.p_fail), lo=float(lo), hi=float(hi), trials=int(r.inside),
                       drawn=int(r.trials),
                       failures=int(r.failures), seed=seed, error="")
        except Exception as exc:  # a broken point must not lose the whole run; it is reported
            msg = f"{type(exc).__name__}: {exc}"
            self.errors.append(f"{sc.model} {spec}: {msg}")
            self.failed_points.append(f"{sc.model} {spec}")
            out = dict(p=math.nan, lo=math.nan, hi=math.nan, trials=0, drawn=0, failures=0,
                       seed=seed, error=msg)
        out["elapsed_s"] = time.perf_counter() - t0
        self.elapsed_s += out["elapsed_s"]
        self.elapsed_total_s += out["elapsed_s"]
        self.total_trials += out["trials"]
        self.drawn_trials += out["drawn"]
        self.cache[key] = out
        if not out["error"]:
            self.store.put(store_key, out)
        if self.cfg.progress:
            self.cfg.progress(f"MC {sc.model} dof={sc.dof} T={sc.integration_time:g} "
                              f"-> P={out['p']:.4g} ({out['trials']} trials, "
                              f"{out['elapsed_s']:.1f} s){' ERROR ' + msg if out['error'] else ''}")
        return out


#: 4 windows) at a third of the cost (≈ 10–20 s per point on 2 loaded cores).
_EXACT_FAST_WINDOWS = 2


def exact_lim(sc: Scenario, mc: MCRunner) -> float:
    """Exact LIM P_fail of a scenario with correlated windows and uncorrelated tracks (nan on error)."""
    from .. import correlated

    t0 = time.perf_counter()
    kw = {}
    n_w = 2 * analytic.scenario_windows_per_side(sc)  # at the operating R_d (fixed E_crit too)
    if n_w > _EXACT_FAST_WINDOWS:
        kw = dict(nodes=6, abseps=1e-5)
    store_key = f"exact-lim|{json.dumps(sc.to_spec(), sort_keys=True)}|{json.dumps(kw, sort_keys=True)}"
    # the algorithm's version, where linkacq.correlated declares one (values of an earlier
    # algorithm are recomputed, not reused); records made before it was declared have none
    version = getattr(correlated, "EXACT_LIM_VERSION", None)
    if version is not None:
        store_key += f"|v{version}"
    stored = mc.store.get(store_key)
    if stored is not None:  # deterministic: reused as it is
        return float(stored["p"])
    try:
        p = float(correlated.lim_p_fail(sc.spectrum(), analytic.operating_radius(sc),
                                        sc.track_pitch, sc.waist, sc.scan_speed,
                                        sc.integration_time,
                                        e_crit=analytic.scenario_e_crit(sc), **kw))
    except Exception as exc:  # reported like a broken MC point, never hidden
        mc.errors.append(f"exact LIM {json.dumps(sc.to_spec(), sort_keys=True)}: "
                         f"{type(exc).__name__}: {exc}")
        p = math.nan
    mc.exact_s += time.perf_counter() - t0
    if math.isfinite(p):
        mc.store.put(store_key, {"p": p, "elapsed_s": time.perf_counter() - t0})
    if mc.cfg.progress:
        mc.cfg.progress(f"exact LIM T={sc.integration_time:g} ({n_w} windows) -> P={p:.4g} "
                        f"({time.perf_counter() - t0:.1f} s)")
    return p



def run_all(out_dir, cfg: Config, figures: Iterable[int] | None = None, *,
            resume: bool = True) -> dict:
    """Build every figure's CSV, evaluate claims and numbers; return the run's metadata.

    The report itself is written by :func:`finish` (after the PNGs are rendered), from the CSVs.
    Finished points are appended to ``out_dir/points.jsonl``; with ``resume`` (default) the
    points already there are reused, so a long run can be stopped and restarted (or built a few
    figures at a time) without losing work; ``resume=False`` starts that file afresh.
    """
    from .builders import build_figure
    from .defs import FIGURES

    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, POINTS_FILE)
    if not resume and os.path.exists(path):
        os.remove(path)
    mc = MCRunner(cfg, PointStore(path))
    t0 = time.perf_counter()
    fig_s, fig_mc = {}, {}
    try:
        for n in (figures or FIGURES):
            t1 = time.perf_counter()
            before = len(mc.cache)
            if cfg.progress:
                cfg.progress(f"figure {n}: {FIGURES[n].title}")
            table = build_figure(n, cfg, mc)
            table.to_csv(os.path.join(out_dir, f"fig{n}.csv"))
            fig_s[str(n)] = time.perf_counter() - t1
            fig_mc[str(n)] = len(mc.cache) - before
    finally:
        mc.close()
    meta = dict(quick=cfg.quick, seed=cfg.seed, trials_per_point=cfg.n_trials,
                mc_points=len(mc.cache), mc_trials=mc.total_trials,
                mc_trials_drawn=mc.drawn_trials, mc_failed_points=len(mc.failed_points), mc_elapsed_s=mc.elapsed_s,
                mc_resumed=mc.resumed, mc_elapsed_total_s=mc.elapsed_total_s,
                mc_errors=mc.errors, exact_s=mc.exact_s, executor=str(cfg.executor),
                build_s=time.perf_counter() - t0, figure_s=fig_s,
                figure_mc=fig_mc, workers=cfg.workers or os.cpu_count() or 1,
                cpu_count=os.cpu_count() or 1, machine=platform.machine() or "?",
                figures=list(figures or FIGURES))
    with open(os.path.join(out_dir, "meta.json"), "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=1)
    return meta
