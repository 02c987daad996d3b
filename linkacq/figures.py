"""Reproduction of the seed paper's figures: data, quoted numbers and computed claims.

``linkacq figures --out DIR`` (see :mod:`linkacq.commands.figures`) calls :func:`run_all`, which

1. builds, for every figure of the seed (numbered by order of appearance, Figs. 1–10, plus
   Fig. 11 for the fixed-E_crit comparison of Sec. 5.3, which the paper states without a
   figure), a tidy :class:`Table` of the plotted data and writes it as ``figN.csv``;
2. evaluates one claim function per figure on that table (:data:`CLAIMS`): each returns
   :class:`Claim` objects whose verdict is *computed from the table* — change the data and the
   verdict changes (``tests/test_figures.py`` does exactly that);
3. evaluates every number the paper quotes (:func:`quoted_numbers`), from the tables where the
   number is read off a figure and from :mod:`linkacq.analytic` otherwise, against the printed
   value with a stated tolerance, naming the erratum of ``docs/conventions.md`` that explains a
   difference;
4. writes ``report.md`` (:func:`write_report`).

The PNGs are drawn by ``python -m app.figures_render DIR`` from the CSVs alone (the core package
never imports a plotting or UI library).

Table columns (:data:`COLUMNS`): ``panel`` (sub-figure), ``series`` (legend name), ``x``, ``y``,
``z`` (image values), ``y_lo``/``y_hi`` (95 % Wilson interval of Monte Carlo points),
``trials`` and ``failures`` (0 for analytic rows).  Units per figure are in :data:`FIGURES`.

Randomness: every Monte Carlo point's seed is derived from the run seed and the point's
scenario (``SeedSequence([seed, crc32(spec)])``), so a point shared by two figures is computed
once and identical in both; the sample paths of Figs. 5–6 use generators derived the same way.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import time
import zlib
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np
from scipy import special

from . import analytic, spectra
from .montecarlo import wilson_interval
from .scenario import Scenario, preset

__all__ = [
    "CLAIMS",
    "COLUMNS",
    "FIGURES",
    "Claim",
    "Config",
    "MCRunner",
    "Quoted",
    "Table",
    "build_figure",
    "correlated_chain_p_fail",
    "evaluate_claims",
    "quoted_numbers",
    "run_all",
    "write_report",
]

COLUMNS = ["panel", "series", "x", "y", "z", "y_lo", "y_hi", "trials", "failures"]
_NUM = COLUMNS[2:]

#: Trials per Monte Carlo point: default (the seed's 6E4 to 12E4) and --quick.
DEFAULT_TRIALS = 60_000
QUICK_TRIALS = 1_500
#: --quick trials of the costly high-jitter points of Fig. 10.
QUICK_TRIALS_FIG10 = 500

#: Legend name of the exact LIM with correlated windows (:mod:`linkacq.correlated`).
EXACT_LIM = "exact LIM (correlated windows)"
#: Paper-vs-linkacq explanation of LIM below Eq. 6 (docs/conventions.md has no erratum for it: it is
#: physics the seed's Eq. 6 leaves out, not a misprint).
DECORRELATION = "window decorrelation within the passage, Sec. 4.2"

RD = 135.0  # M1 R_d [µrad]
GAMMA = 67.5  # M1 γ [µrad/s]
LSD_53 = 124.0  # Sec. 5.3 two-sided LSD [µrad/√Hz]


# =============================================================================================
# the tidy table
# =============================================================================================
class Table:
    """A tidy table of plotted data: one row per point, columns :data:`COLUMNS`."""

    def __init__(self, rows: dict | None = None):
        self.cols = {c: [] for c in COLUMNS}
        if rows:
            for c in COLUMNS:
                self.cols[c] = list(rows[c])

    def __len__(self):
        return len(self.cols["x"])

    def add(self, series, x, y=math.nan, *, panel="", z=math.nan, y_lo=math.nan, y_hi=math.nan,
            trials=0, failures=0):
        """Append rows (scalars broadcast against the array arguments)."""
        arrs = np.broadcast_arrays(np.atleast_1d(np.asarray(x, float)),
                                   np.atleast_1d(np.asarray(y, float)),
                                   np.atleast_1d(np.asarray(z, float)),
                                   np.atleast_1d(np.asarray(y_lo, float)),
                                   np.atleast_1d(np.asarray(y_hi, float)),
                                   np.atleast_1d(np.asarray(trials, float)),
                                   np.atleast_1d(np.asarray(failures, float)))
        n = arrs[0].size
        self.cols["panel"] += [str(panel)] * n
        self.cols["series"] += [str(series)] * n
        for c, a in zip(_NUM, arrs):
            self.cols[c] += [float(v) for v in a.ravel()]
        return self

    def add_mc(self, series, x, res: dict, *, panel=""):
        """Append one Monte Carlo point (a :meth:`MCRunner.run` dict)."""
        return self.add(series, x, res["p"], panel=panel, y_lo=res["lo"], y_hi=res["hi"],
                        trials=res["trials"], failures=res["failures"])

    def series_names(self, panel=None) -> list[str]:
        seen = []
        for p, s in zip(self.cols["panel"], self.cols["series"]):
            if (panel is None or p == panel) and s not in seen:
                seen.append(s)
        return seen

    def panels(self) -> list[str]:
        return list(dict.fromkeys(self.cols["panel"]))

    def get(self, series, panel=None, sort=True) -> dict:
        """Columns of one series (numpy arrays), sorted by x unless ``sort=False``."""
        idx = [i for i, (p, s) in enumerate(zip(self.cols["panel"], self.cols["series"]))
               if s == series and (panel is None or p == panel)]
        out = {c: np.array([self.cols[c][i] for i in idx], float) for c in _NUM}
        if sort and idx:
            o = np.argsort(out["x"], kind="stable")
            out = {c: v[o] for c, v in out.items()}
        return out

    def has(self, series, panel=None) -> bool:
        return any(s == series and (panel is None or p == panel)
                   for p, s in zip(self.cols["panel"], self.cols["series"]))

    def copy(self) -> "Table":
        return Table({c: list(v) for c, v in self.cols.items()})

    def scale(self, series, factor, panel=None, columns=("y", "y_lo", "y_hi")) -> "Table":
        """A copy with ``columns`` of one series multiplied by ``factor`` (for tests/what-ifs)."""
        t = self.copy()
        for i, (p, s) in enumerate(zip(t.cols["panel"], t.cols["series"])):
            if s == series and (panel is None or p == panel):
                for c in columns:
                    t.cols[c][i] = t.cols[c][i] * factor
        return t

    def to_csv(self, path) -> None:
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for i in range(len(self)):
                row = [self.cols["panel"][i], self.cols["series"][i]]
                for c in _NUM:
                    v = self.cols[c][i]
                    row.append("" if not math.isfinite(v) else repr(float(v)))
                w.writerow(row)

    @classmethod
    def from_csv(cls, path) -> "Table":
        t = cls()
        with open(path, newline="", encoding="utf-8") as fh:
            r = csv.DictReader(fh)
            if r.fieldnames != COLUMNS:
                raise ValueError(f"{path}: columns {r.fieldnames} are not {COLUMNS}")
            for row in r:
                t.cols["panel"].append(row["panel"])
                t.cols["series"].append(row["series"])
                for c in _NUM:
                    t.cols[c].append(float(row[c]) if row[c] != "" else math.nan)
        return t


# =============================================================================================
# configuration and the Monte Carlo runner
# =============================================================================================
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
        An executor object for :func:`linkacq.montecarlo.run`, or a spec of
        :func:`linkacq.distributed.make_executor`: "process" (default), "serial", "local" (a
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
        """A generator derived from the run seed and a stable key."""
        return np.random.default_rng(np.random.SeedSequence([int(self.seed), zlib.crc32(key.encode())]))


#: Results of finished points, one JSON object a line, kept in the output directory so that an
#: interrupted (or figure-by-figure) full run resumes where it stopped.
POINTS_FILE = "points.jsonl"


class PointStore:
    """Append-only record of finished Monte Carlo points and exact-LIM values of a run.

    A record is keyed by everything that determines its numbers: the scenario spec, the trial
    count, the run seed and :data:`linkacq.montecarlo.STREAM_VERSION` (the engine's random-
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
        self.total_trials = 0
        self.exact_s = 0.0  # seconds spent in the exact correlated-window LIM
        self._executor = None

    def _exec(self):
        """The executor object: ``cfg.executor`` itself, or one made (once) from its spec string
        by :func:`linkacq.distributed.make_executor` and closed by :meth:`close`."""
        ex = self.cfg.executor
        if not isinstance(ex, str):
            return ex
        if self._executor is None:
            from .distributed import make_executor

            workers = self.cfg.workers or os.cpu_count() or 1
            spec = "serial" if ex == "process" and workers <= 1 else ex
            self._executor = make_executor(spec, workers)
        return self._executor

    def close(self):
        if self._executor is not None and hasattr(self._executor, "close"):
            self._executor.close()
        self._executor = None

    def run(self, sc: Scenario, trials: int | None = None) -> dict:
        """``{"p", "lo", "hi", "trials", "failures", "elapsed_s", "seed", "error"}`` of a point."""
        from . import montecarlo

        trials = int(trials or self.cfg.n_trials)
        spec = json.dumps(sc.to_spec(), sort_keys=True)
        key = f"{spec}|{trials}"
        if key in self.cache:
            return self.cache[key]
        seed = int(np.random.SeedSequence([int(self.cfg.seed), zlib.crc32(spec.encode())])
                   .generate_state(1)[0])
        store_key = f"mc|{montecarlo.STREAM_VERSION}|{self.cfg.seed}|{key}"
        stored = self.store.get(store_key)
        if stored is not None:
            self.resumed += 1
            self.elapsed_total_s += stored["elapsed_s"]
            self.total_trials += stored["trials"]
            self.cache[key] = stored
            return stored
        t0 = time.perf_counter()
        try:
            r = montecarlo.run(sc, trials, seed, executor=self._exec(), workers=self.cfg.workers)
            lo, hi = r.ci95
            out = dict(p=float(r.p_fail), lo=float(lo), hi=float(hi), trials=int(r.inside),
                       failures=int(r.failures), seed=seed, error="")
        except Exception as exc:  # a broken point must not lose the whole run; it is reported
            msg = f"{type(exc).__name__}: {exc}"
            self.errors.append(f"{sc.model} {spec}: {msg}")
            out = dict(p=math.nan, lo=math.nan, hi=math.nan, trials=0, failures=0, seed=seed,
                       error=msg)
        out["elapsed_s"] = time.perf_counter() - t0
        self.elapsed_s += out["elapsed_s"]
        self.elapsed_total_s += out["elapsed_s"]
        self.total_trials += out["trials"]
        self.cache[key] = out
        if not out["error"]:
            self.store.put(store_key, out)
        if self.cfg.progress:
            self.cfg.progress(f"MC {sc.model} dof={sc.dof} T={sc.integration_time:g} "
                              f"-> P={out['p']:.4g} ({out['trials']} trials, "
                              f"{out['elapsed_s']:.1f} s){' ERROR ' + msg if out['error'] else ''}")
        return out


# =============================================================================================
# physics helpers not in linkacq.analytic
# =============================================================================================
def correlated_chain_p_fail(sigma, detection_radius, pitch, rho, n_tracks=8, n_grid=601,
                            n_offsets=32):
    """P_fail with Markov (AR(1)) jitter correlation ρ between successive tracks (Sec. 4.1).

    The exact counterpart of the heuristic ``P_uc [1 − ρ]`` (erratum 8) for a Lorentzian
    spectrum, whose jitter sampled once per track (frozen during each passage) is an AR(1)
    chain ``X_{k+1} = ρ X_k + sqrt(1 − ρ²) σ Z`` (Ornstein–Uhlenbeck, Eq. 10).  The miss
    probability of 2N tracks at offset x_t is propagated with a transfer operator on a grid of
    ``n_grid`` cells over ±8σ (cell-averaged miss indicators), then averaged over x_t uniform in
    [0, D_t/2] (Eq. 6).  ρ = 0 gives Eq. 5–6 (checked in the tests to 1e-3).

    Parameters
    ----------
    sigma : float
        Per-axis jitter RMS σ [µrad].
    detection_radius : float
        R_d [µrad].
    pitch : float
        D_t [µrad].
    rho : float or array_like
        Correlation between successive tracks, in [0, 1).
    n_tracks : int
        2N tracks, k = −N+1 … N.
    """
    rho = np.atleast_1d(np.asarray(rho, float))
    half = int(n_tracks) // 2
    ks = np.arange(-half + 1, half + 1)
    edges = np.linspace(-8 * sigma, 8 * sigma, n_grid + 1)
    xc = 0.5 * (edges[1:] + edges[:-1])
    dx = edges[1] - edges[0]
    g, wg = np.polynomial.legendre.leggauss(n_offsets)
    xt = 0.25 * pitch * (g + 1.0)
    wt = 0.5 * wg  # weights of the mean over [0, D/2]
    # cell-averaged miss indicator of track k at offset x_t: 1 − |cell ∩ [kD − x_t − R, kD − x_t + R]|/dx
    lo = ks[:, None, None] * pitch - xt[None, :, None] - detection_radius
    hi = lo + 2.0 * detection_radius
    cover = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None) / dx
    miss = 1.0 - np.clip(cover, 0.0, 1.0)  # (tracks, offsets, cells)
    p0 = np.diff(special.ndtr(edges / sigma))  # stationary cell masses
    out = np.empty(rho.size)
    for i, r in enumerate(rho):
        s = sigma * math.sqrt(max(1.0 - r * r, 1e-12))
        # transition x_i -> cell j: mass of N(r x_i, s²) in cell j
        cdf = special.ndtr((edges[None, :] - r * xc[:, None]) / s)
        trans = np.diff(cdf, axis=1)
        v = p0[None, :] * miss[0]
        for k in range(1, ks.size):
            v = (v @ trans) * miss[k]
        out[i] = float(np.sum(v.sum(axis=1) * wt))
    return out if out.size > 1 else float(out[0])


def _window_mean_sigma(spectrum, t_int, n=4000):
    """RMS of the mean of the jitter over one window of T_int [µrad]: ∫ S₁ sinc²(f T) df."""
    f_hi = spectrum.f_max if math.isfinite(spectrum.f_max) else 50.0 / t_int
    f = np.linspace(0.0, f_hi, n + 1)
    return math.sqrt(float(np.trapezoid(spectrum.psd(f) * np.sinc(f * t_int) ** 2, f)))


#: Windows per passage above which the exact LIM (:func:`linkacq.correlated.lim_p_fail`, 2^(2J)
#: Genz rectangle terms per offset node) is computed with a coarser quadrature: 6 nodes per
#: sub-interval and abseps 1e-5 change P_fail by < 1e-6 relative to 16 nodes / 1e-9 (M1,
#: 4 windows) at a third of the cost (≈ 10–20 s per point on 2 loaded cores).
_EXACT_FAST_WINDOWS = 2


def _exact_lim(sc: Scenario, mc: "MCRunner") -> float:
    """Exact LIM P_fail of a scenario with correlated windows and uncorrelated tracks (nan on error)."""
    from . import correlated

    t0 = time.perf_counter()
    kw = {}
    n_w = analytic.n_windows_in_passage(sc.detection_radius, sc.scan_speed, sc.integration_time)
    if n_w > _EXACT_FAST_WINDOWS:
        kw = dict(nodes=6, abseps=1e-5)
    store_key = f"exact-lim|{json.dumps(sc.to_spec(), sort_keys=True)}|{json.dumps(kw, sort_keys=True)}"
    stored = mc.store.get(store_key)
    if stored is not None:  # deterministic: reused as it is
        return float(stored["p"])
    try:
        p = float(correlated.lim_p_fail(sc.spectrum(), sc.detection_radius, sc.track_pitch,
                                        sc.waist, sc.scan_speed, sc.integration_time,
                                        **kw))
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


def _empirical_acf(x, max_lag):
    """Mean normalised autocorrelation of rows of x (biased estimator, FFT)."""
    n = x.shape[-1]
    x = x - x.mean(axis=-1, keepdims=True)
    fx = np.fft.rfft(x, 2 * n, axis=-1)
    ac = np.fft.irfft(fx * np.conj(fx), axis=-1)[..., : max_lag + 1]
    ac = ac.mean(axis=0) / np.arange(n, n - max_lag - 1, -1)
    return ac / ac[0]


# =============================================================================================
# verdict helpers
# =============================================================================================
@dataclass
class Claim:
    """One statement of the paper about a figure, with linkacq's verdict and numbers."""

    figure: int
    key: str
    paper: str
    verdict: str  # "agrees", "differs" or "inconclusive"
    numbers: dict = field(default_factory=dict)
    detail: str = ""
    #: Why a "differs" verdict differs (computed, like the verdict, from the table); empty if
    #: the difference is not explained by the data.
    explanation: str = ""

    @property
    def label(self) -> str:
        """The verdict as printed: "differs: explained (…)" where an explanation holds."""
        if self.verdict == "differs" and self.explanation:
            return f"differs: explained ({self.explanation})"
        return self.verdict  # other differences are explained (or not) in the detail text

    def numbers_text(self) -> str:
        return ", ".join(f"{k} = {_fmt(v)}" for k, v in self.numbers.items())


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            return "n/a"
        if v == 0:
            return "0"
        if abs(v) >= 1e4 or abs(v) < 1e-3:
            return f"{v:.3g}"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


_wilson = wilson_interval  # one Wilson interval for the whole project


def _pool(d: dict, mask=None) -> tuple[float, float, float, int]:
    """Pooled (p, lo, hi, trials) of MC points (selected by mask) from their counts.

    Counts are rescaled from the table's y (p = y, failures = y·trials), so a perturbed y
    changes the pooled estimate too.
    """
    if mask is None:
        mask = np.ones(d["x"].size, bool)
    n = d["trials"][mask]
    ok = n > 0
    n = n[ok]
    k = np.round(d["y"][mask][ok] * n)
    if n.sum() <= 0:
        return (math.nan, math.nan, math.nan, 0)
    lo, hi = _wilson(float(k.sum()), float(n.sum()))
    return (float(k.sum() / n.sum()), lo, hi, int(n.sum()))


def _lower(a: tuple, b: tuple) -> str:
    """Is estimate a below estimate b? Each (p, lo, hi, ...) — by separation of 95 % intervals."""
    if not (math.isfinite(a[0]) and math.isfinite(b[0])):
        return "inconclusive"
    if a[2] < b[1]:
        return "agrees"
    if a[1] > b[2]:
        return "differs"
    return "inconclusive"


def _point(d: dict, i: int) -> tuple:
    return (float(d["y"][i]), float(d["y_lo"][i]), float(d["y_hi"][i]), int(d["trials"][i]))


def _mc_valid(d: dict) -> np.ndarray:
    return (d["trials"] > 0) & np.isfinite(d["y"])


def _consistent(mc: dict, ref: np.ndarray, rel=0.25) -> tuple[str, dict]:
    """MC points vs reference values: agree if every point's CI (widened by ``rel``) holds it."""
    ok = _mc_valid(mc)
    if not ok.any():
        return "inconclusive", {"points": 0}
    p, lo, hi = mc["y"][ok], mc["y_lo"][ok], mc["y_hi"][ok]
    r = ref[ok]
    inside = (r >= lo * (1 - rel)) & (r <= hi * (1 + rel))
    ratio = np.where(r > 0, p / np.where(r > 0, r, 1), np.nan)
    nums = {"points": int(ok.sum()), "consistent": int(inside.sum()),
            "MC/ref min": float(np.nanmin(ratio)) if np.isfinite(ratio).any() else math.nan,
            "MC/ref max": float(np.nanmax(ratio)) if np.isfinite(ratio).any() else math.nan}
    if inside.all():
        return "agrees", nums
    # outside: decisive only if the CI is informative (at least a few failures at the point)
    informative = (mc["y"][ok] * mc["trials"][ok] >= 5) | (r * mc["trials"][ok] >= 5)
    if np.any(~inside & informative):
        return "differs", nums
    return "inconclusive", nums


def _interp_log(x, y, xq):
    good = np.isfinite(y) & (y > 0)
    return float(np.exp(np.interp(xq, x[good], np.log(y[good]))))


def _crossing(x, y, level):
    """First x where y (increasing) crosses ``level`` (log-linear interpolation), nan if none."""
    y = np.asarray(y, float)
    above = np.flatnonzero(y >= level)
    if above.size == 0 or above[0] == 0:
        return math.nan
    i = above[0]
    y0, y1 = max(y[i - 1], 1e-300), y[i]
    f = (math.log(level) - math.log(y0)) / (math.log(y1) - math.log(y0))
    return float(x[i - 1] + f * (x[i] - x[i - 1]))


# =============================================================================================
# figure builders
# =============================================================================================
@dataclass
class FigureDef:
    number: int
    title: str
    caption: str  # the paper's caption (abridged) / what the figure shows
    x_label: str
    y_label: str
    logx: bool = False
    logy: bool = True


FIGURES: dict[int, FigureDef] = {
    1: FigureDef(1, "Intensity profile, integration path and R_d(n)",
                 "The laser beam intensity profile in the uncertainty plane; the detector "
                 "integrates from y = 0 to y_int during T_int. R_d(2) = 0.74 R_d for the second "
                 "interval (R_d at the beam waist).",
                 "x or window index n", "y [R_d] or R_d(n)/R_d", logy=False),
    2: FigureDef(2, "P_fail vs jitter RMS at D_t = 0.8 R_d: tracks and drift",
                 "2 (red) and 8 (blue) tracks; dashed: inbound/outbound drift of R_d/4 per "
                 "revolution. The 0.27 % line gives the tolerable jitter 0.31 R_d = 42 µrad.",
                 "jitter RMS σ [µrad]", "P_fail"),
    3: FigureDef(3, "Beam overlap with drift",
                 "Intensity profiles of tracks n−2…n+2 along a radial cut, peak and detection "
                 "radii; the overlap shrinks with drift (middle) and becomes a gap (bottom).",
                 "radial position [µrad]", "I/I₀", logy=False),
    4: FigureDef(4, "P_fail vs scan speed (M2, HSM)",
                 "MC with 1d (black) and 2d (blue) jitter; analytic P_uc[1 − r_xx(T_rev)] (red "
                 "dashed) and the uncorrelated limit (black dashed).",
                 "scan speed γ [µrad/s]", "P_fail", logx=True),
    5: FigureDef(5, "Integration windows during a passage",
                 "(a) Detection in one of 4 windows while the beam passes: low-frequency jitter "
                 "is not detected, added high-frequency jitter is. (b) For oscillations at f_crit "
                 "or higher the SC is always swept.",
                 "t [s] / along-track y [µrad]", "offset [µrad]", logy=False),
    6: FigureDef(6, "Jittered scan patterns, ACF and PSD",
                 "(a) BLWGN and (b) 1/f² scan patterns; (c) ACFs compared with T_pass = 4 s; (d) "
                 "PSD of the 1/f² pattern against theory.",
                 "x [µrad] / τ [s] / f [Hz]", "y [µrad] / ρ / PSD [µrad²/Hz]", logy=False),
    7: FigureDef(7, "P_fail vs RMS, low-frequency jitter (M1)",
                 "D_t = 2.0, 1.5, 1.0 R_d; BLWGN f_cut = 50 mHz: LIM (blue) and NLPM (red); "
                 "analytic (black); NLPM with 1/f² noise, f_r = 50 mHz, D_t = 1.5 R_d (green).",
                 "jitter RMS σ [µrad]", "P_fail"),
    8: FigureDef(8, "P_fail vs f_cut at fixed LSD 124 µrad/√Hz, fixed R_d",
                 "1 s (blue) and 2 s (red): LIM (solid) and NLPM-1dof (dashed); HSM-1dof (dotted) "
                 "and analytic (solid black). Peak at f_crit, LIM asymptote at f_ny.",
                 "f_cut [Hz]", "P_fail", logx=True),
    9: FigureDef(9, "NLPM 1-dof vs 2-dof",
                 "As Fig. 8, NLPM-1dof (dashed) and NLPM-2dof (solid), linear scale; 2-dof equals "
                 "1-dof up to f_crit and lies above beyond.",
                 "f_cut [Hz]", "P_fail", logy=False),
    10: FigureDef(10, "Very high jitter: LSD 150 and 300 µrad/√Hz",
                  "f_cut up to 2 Hz: NLPM-1dof (triangles), NLPM-2dof (diamonds), LIM (dotted), "
                  "HSM (black dotted), analytic. Minimum near f_min = 0.8 Hz (a, 2-dof) and "
                  "0.4 Hz (b, 1-dof), rise beyond; HSM keeps falling.",
                  "f_cut [Hz]", "P_fail"),
    11: FigureDef(11, "Fixed E_crit: 1 s vs 2 s (Sec. 5.3, no figure in the paper)",
                  "With E_crit fixed (R_d = 135 µrad at 2 s, so R_d(1 s) is smaller) the longer "
                  "integration time is better; with fixed R_d (Fig. 8) the shorter.",
                  "f_cut [Hz]", "P_fail", logx=True),
}


def _fig1(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    w, rd = RD, RD
    y_int = GAMMA * 1.0  # M1: y_int = γ T_int = w/2
    xs = np.linspace(-2.0, 2.0, 61) * rd
    ys = np.linspace(-1.5, 3.0, 91) * rd
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    t.add("intensity", X.ravel() / rd, Y.ravel() / rd, panel="a",
          z=np.exp(-2.0 * (X.ravel() ** 2 + Y.ravel() ** 2) / w**2))
    t.add("integration path", [1.0, 1.0], [0.0, y_int / rd], panel="a")
    n = np.arange(1, 7)
    e = analytic.critical_energy(rd, w, GAMMA, 1.0)
    r = analytic.window_detection_radius(n, e, w, GAMMA, y_int / GAMMA)
    t.add("R_d(n), y_int = w/2", n, np.asarray(r) / rd, panel="b")
    # window boundaries x = ±R_d(n) over y ∈ [(n−1) y_int, n y_int] (a staircase in panel a)
    yy = np.repeat(np.arange(0, 6) * y_int, 2)[1:]
    yy = np.append(yy, 6 * y_int)
    t.add("R_d(n) boundary", np.repeat(np.asarray(r) / rd, 2), yy / rd, panel="a")
    # HSM limit: many short windows (y_int = R_d/50) trace the circle of radius R_d
    m = np.arange(1, 51)
    y_s = rd / 50.0
    e_s = analytic.critical_energy(rd, w, GAMMA, y_s / GAMMA)
    r_s = analytic.window_detection_radius(m, e_s, w, GAMMA, y_s / GAMMA)
    t.add("R_d(n), y_int = R_d/50 (T_int → 0)", (m - 0.5) * y_s / rd, np.asarray(r_s) / rd,
          panel="c")
    t.add("circle of radius R_d", (m - 0.5) * y_s / rd,
          np.sqrt(np.clip(1.0 - ((m - 0.5) * y_s / rd) ** 2, 0, None)), panel="c")
    return t


def _fig2(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    pitch = 0.8 * RD
    s = np.linspace(0.02, 0.8, 157) * RD
    t.add("2 tracks", s, analytic.p_fail(s, RD, pitch, n_tracks=2))
    t.add("8 tracks", s, analytic.p_fail(s, RD, pitch, n_tracks=8))
    t.add("drift +R_d/4 (beam outward)", s, analytic.p_fail(s, RD, pitch, n_tracks=8,
                                                             drift_per_rev=RD / 4))
    t.add("drift −R_d/4 (beam inward)", s, analytic.p_fail(s, RD, pitch, n_tracks=8,
                                                            drift_per_rev=-RD / 4))
    t.add("P_req = 0.27 %", s[[0, -1]], 0.0027)
    return t


def _fig3(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    pitch = 203.0  # M1, D_t = 1.5 R_d
    u = np.linspace(-2.0, 2.0, 81) * RD
    for row, drift in (("no drift", 0.0), ("drift +R_d/4", RD / 4), ("drift +3R_d/4", 0.75 * RD)):
        d = pitch + drift  # Eq. 7
        for k in range(-2, 3):
            t.add(f"track {k:+d}", k * d + u, np.exp(-2 * u**2 / RD**2), panel=row)
            t.add("peak", [k * d, k * d], [0.0, 1.0], panel=row)
            t.add("detection radius", [k * d - RD, k * d - RD], [0.0, 1.0], panel=row)
            t.add("detection radius", [k * d + RD, k * d + RD], [0.0, 1.0], panel=row)
    return t


def _fig4(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    m2 = preset("M2")
    sp = m2.spectrum()
    sigma = float(sp.rms())
    g = m2.scan_speed * np.geomspace(0.1, 8.0, 41)
    p_uc = float(analytic.p_fail(sigma, m2.detection_radius, m2.track_pitch))
    rho = np.asarray(analytic.track_correlation(sp, m2.sigma_uc, g))
    t.add("uncorrelated limit P_uc (Eq. 6)", g, p_uc)
    t.add("P_uc [1 − r_xx(T_rev)] (approximation)", g,
          analytic.correlated_track_p_fail(p_uc, rho))
    t.add("r_xx(T_rev)", g, rho, panel="rho")
    # exact frozen-passage AR(1) chain, averaged over the Rayleigh-distributed target radius
    rq = np.linspace(0.0, 1.0, 25)
    rho_grid = np.concatenate([rq[:-1] * 0.98, [0.98]])
    p_grid = correlated_chain_p_fail(sigma, m2.detection_radius, m2.track_pitch, rho_grid)
    gl, wl = np.polynomial.laguerre.laggauss(24)  # r²/(2σ²) = u ~ Exp(1)
    radii = m2.sigma_uc * np.sqrt(2 * gl)
    f_r = m2.f_rolloff
    exact = []
    for gi in g:
        rr = np.exp(-2 * math.pi * f_r * 2 * math.pi * radii / gi)
        exact.append(float(np.sum(wl * np.interp(rr, rho_grid, p_grid))))
    t.add("exact AR(1) track chain (frozen passages)", g, exact)
    factors = [0.25, 1.0, 4.0] if cfg.quick else [0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0]
    for dof, name in ((1, "MC HSM 1 dof"), (2, "MC HSM 2 dof")):
        for fct in factors:
            sc = m2.replace(scan_speed=m2.scan_speed * fct, dof=dof)
            t.add_mc(name, sc.scan_speed, mc.run(sc))
    t.add("γ_min (Eq. 11)", [analytic.gamma_min(f_r, m2.sigma_uc)] * 2, [1e-6, 1.0], panel="mark")
    return t


def _passage_energy(offset_t, t, t_int, w):
    """Per-window energies of a target at lateral offset(t) while the beam passes (γ t along)."""
    d2 = offset_t**2 + (GAMMA * t) ** 2
    inten = np.exp(-2 * d2 / w**2)
    edges = np.arange(-2, 3) * t_int
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t >= a) & (t <= b)
        out.append(float(np.trapezoid(inten[m], t[m])))
    return np.array(out)


def _fig5(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    # (a) the SC jitters (equivalent picture), the beam passes in 4 windows of 1 s (M1)
    tt = np.linspace(-2.0, 2.0, 4001)
    x0 = 1.15 * RD  # nominal lateral offset, just outside R_d
    low = 0.1 * RD * np.sin(2 * math.pi * 0.02 * tt + 0.3)  # far below f_crit
    high = low - 0.55 * RD * np.cos(2 * math.pi * 0.5 * tt)  # adds jitter at f_ny = 4 f_crit
    e_crit = float(analytic.critical_energy(RD, RD, GAMMA, 1.0))
    for name, j in (("low-frequency jitter", low), ("with high-frequency jitter", high)):
        off = x0 + j
        t.add(f"SC offset, {name}", tt, off, panel="a")
        energies = _passage_energy(off, tt, 1.0, RD)
        t.add(f"window energy / E_crit, {name}", np.arange(-1.5, 2.0, 1.0), energies / e_crit,
              panel="a-energy")
    radii = analytic.paired_window_radii(analytic.window_radii(RD, RD, GAMMA, 1.0, 2), 4)
    t.add("R_d(n) of the windows", np.arange(-1.5, 2.0, 1.0), radii[[2, 0, 1, 3]], panel="a")
    # (b) a fluctuation of frequency f in the spatial domain, λ = γ/f, amplitude 1.5 R_d;
    # fraction of phases for which the beam crosses the SC's line within the passage |y| <= R_d
    y = np.linspace(-RD, RD, 401)
    phases = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    f_crit = float(analytic.critical_frequency(GAMMA, RD))
    ratios = np.round(np.linspace(0.1, 2.0, 39), 4)
    frac = []
    for q in ratios:
        k = 2 * math.pi * q * f_crit / GAMMA
        s = np.sin(k * y[None, :] + phases[:, None])
        crosses = (s.max(axis=1) >= 0) & (s.min(axis=1) <= 0)
        frac.append(float(crosses.mean()))
    t.add("fraction of phases sweeping the SC", ratios, frac, panel="b-fraction")
    for q in (0.5, 1.0):
        k = 2 * math.pi * q * f_crit / GAMMA
        t.add(f"beam path, f = {q:g} f_crit", y, 1.5 * RD * np.sin(k * y + 0.5 * math.pi), panel="b")
    return t


def _fig6(cfg: Config, mc: MCRunner) -> Table:
    from . import noise
    from .scan import Spiral

    t = Table()
    rms = 40.0
    blw = spectra.BLWGN(lsd=1.0, f_cut=0.05).scaled_to_rms(rms)
    lor = spectra.Lorentzian(lsd=1.0, f_rolloff=0.05).scaled_to_rms(rms)
    sp = Spiral(203.0, GAMMA, 1500.0)
    dt = 0.5
    n = int(sp.t_end / dt)
    tt = np.arange(n) * dt
    th = sp.theta_at(tt)
    xn, yn = sp.position(tt)
    t.add("nominal spiral", xn, yn, panel="a")
    t.add("nominal spiral", xn, yn, panel="b")
    for panel, name, s in (("a", "BLWGN f_cut = 50 mHz", blw), ("b", "1/f² f_r = 50 mHz", lor)):
        j = noise.timmer_koenig(s, n, dt, cfg.rng(f"fig6-{panel}"))
        from .scan import beam_position

        x, y = beam_position(th, sp.pitch, j)
        t.add(name, x, y, panel=panel)
    # (c) ACFs: Wiener–Khinchin and estimated from generated series
    tau = np.linspace(0, 30, 121)
    t_pass = float(analytic.passage_time(RD, GAMMA))
    dtc = 0.25
    nc = 4096 if cfg.quick else 16384
    reps = 64 if cfg.quick else 256
    for name, s in (("BLWGN", blw), ("1/f²", lor)):
        t.add(f"ACF {name} (Wiener–Khinchin)", tau, s.autocorrelation(tau), panel="c")
        xs = noise.timmer_koenig(s, nc, dtc, cfg.rng(f"fig6-c-{name}"), size=reps)
        lag = int(round(30 / dtc))
        ac = _empirical_acf(xs, lag)
        tl = np.arange(lag + 1) * dtc
        t.add(f"ACF {name} (generated series)", tl[::4], ac[::4], panel="c")
    t.add("T_pass", [t_pass, t_pass], [-0.3, 1.0], panel="c")
    # (d) Welch PSD of a long generated 1/f² pattern
    nd = 2**15 if cfg.quick else 2**17
    xd = noise.timmer_koenig(lor, nd, dtc, cfg.rng("fig6-d"))
    from scipy import signal  # ~0.4 s to import: not at every CLI start (commands/figures.py)

    f, pxx = signal.welch(xd, fs=1 / dtc, nperseg=2048)
    t.add("PSD 1/f² pattern (Welch)", f[1:], pxx[1:], panel="d")
    t.add("PSD theory", f[1:], lor.psd(f[1:]), panel="d")
    return t


def _fig7(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    s_grid = np.linspace(5.0, 110.0, 106)
    mc_grid = {2.0: [20.0, 40.0, 60.0, 80.0], 1.5: [30.0, 45.0, 60.0, 80.0],
               1.0: [45.0, 60.0, 80.0, 100.0]}
    if cfg.quick:
        mc_grid = {2.0: [40.0, 80.0], 1.5: [45.0, 80.0], 1.0: [60.0, 100.0]}
    for ratio, sig in mc_grid.items():
        panel = f"D_t = {ratio:g} R_d"
        pitch = ratio * RD
        t.add("analytic (Eq. 6)", s_grid, analytic.p_fail(s_grid, RD, pitch), panel=panel)
        base = preset("sec5.2-blwgn", track_pitch=pitch)
        for s in sig:
            t.add_mc("LIM BLWGN", s, mc.run(base.replace(rms=s, model="lim")), panel=panel)
            # exact LIM (4 windows of 1 s: 15 s a point at σ = 45 µrad, ~100 s at 80 µrad on 2
            # loaded cores — more tracks in the product): --quick only at σ = 45, D_t = 1.5 R_d
            if not cfg.quick or (ratio == 1.5 and s == 45.0):
                t.add(EXACT_LIM, s, _exact_lim(base.replace(rms=s, model="lim"), mc), panel=panel)
            t.add_mc("NLPM BLWGN", s, mc.run(base.replace(rms=s, model="nlpm")), panel=panel)
            if ratio == 1.5:
                sc = preset("sec5.2-lorentz", rms=s)
                t.add_mc("NLPM 1/f²", s, mc.run(sc), panel=panel)
    return t


def _fcut_grid(cfg, kind):
    if kind == "53":
        return ([0.05, 0.125, 0.25, 0.5, 1.0] if cfg.quick else
                [0.025, 0.05, 0.08, 0.125, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0])
    return ([0.125, 0.4, 0.8] if cfg.quick else
            [0.05, 0.125, 0.25, 0.4, 0.6, 0.8, 1.0, 1.4, 2.0])


def _analytic_fcut(t, lsd, f, panel="", t_ints=(1.0, 2.0), asymptote=True):
    """Analytic (σ up to f_crit, Eq. 15) and the window-product asymptotes vs f_cut."""
    f_crit = float(analytic.critical_frequency(GAMMA, RD))
    sig = np.sqrt(2 * lsd**2 * np.minimum(f, f_crit))  # Eq. 15, two-sided level
    t.add("analytic (σ up to f_crit)", f, analytic.p_fail(sig, RD, 203.0), panel=panel)
    if asymptote:
        for ti in t_ints:
            n_w = analytic.n_windows_in_passage(RD, GAMMA, ti)
            sw = np.array([_window_mean_sigma(spectra.BLWGN(lsd=lsd, f_cut=fc), ti) for fc in f])
            t.add(f"window product, {n_w} windows ({ti:g} s)", f,
                  analytic.window_product_p_fail(sw, RD, 203.0, GAMMA, ti), panel=panel)


def _fig8(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    f = np.geomspace(0.01, 1.0, 61)
    _analytic_fcut(t, LSD_53, f)
    base = preset("sec5.3")
    fs = _fcut_grid(cfg, "53")
    for ti in (1.0, 2.0):
        for fc in fs:
            sc = base.replace(f_cut=fc, integration_time=ti)
            t.add_mc(f"LIM {ti:g} s", fc, mc.run(sc.replace(model="lim")))
            if _nlpm_affordable(cfg, fc, ti):
                t.add_mc(f"NLPM-1dof {ti:g} s", fc, mc.run(sc.replace(model="nlpm")))
    hs = [x for x in fs if x <= 0.25] if cfg.quick else fs
    for fc in hs:
        t.add_mc("HSM-1dof", fc, mc.run(base.replace(f_cut=fc, model="hsm")))
    # exact LIM with correlated windows (Sec. 4.2), up to f_ny: 2 windows (2 s) are cheap, so a
    # fine grid; 4 windows (1 s) take 15–60 s a point: the MC points only (--quick: 50 mHz only)
    for ti in (1.0, 2.0):
        f_ny = float(analytic.nyquist_frequency(ti))
        xs = [x for x in fs if x <= f_ny * (1 + 1e-9)]
        if ti == 2.0:
            xs = sorted(set(xs) | set(np.round(np.geomspace(0.01, f_ny, 9), 6)))
        elif cfg.quick:
            xs = [x for x in xs if x <= 0.05 + 1e-9][:1]
        for fc in xs:
            sc = base.replace(f_cut=float(fc), integration_time=ti, model="lim")
            t.add(f"{EXACT_LIM}, {ti:g} s", fc, _exact_lim(sc, mc))
    _marks(t, [1.0, 2.0])
    return t


def _nlpm_affordable(cfg, f_cut, t_int, dof=1):
    """--quick: the NLPM/HSM cost grows steeply with f_cut; keep the cheap points only."""
    if not cfg.quick:
        return True
    return f_cut <= (0.5 if (t_int == 1.0 and dof == 1) else 0.25)


def _marks(t, t_ints, panel="mark"):
    t.add("f_crit", [float(analytic.critical_frequency(GAMMA, RD))] * 2, [0.0, 1.0], panel=panel)
    for ti in t_ints:
        fn = float(analytic.nyquist_frequency(ti))
        t.add(f"f_ny ({ti:g} s)", [fn, fn], [0.0, 1.0], panel=panel)


def _fig9(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    f = np.geomspace(0.01, 1.0, 61)
    _analytic_fcut(t, LSD_53, f, asymptote=False)
    base = preset("sec5.3")
    fs = _fcut_grid(cfg, "53")
    for ti in ((1.0,) if cfg.quick else (1.0, 2.0)):
        for fc in fs:
            sc = base.replace(f_cut=fc, integration_time=ti, model="nlpm")
            if _nlpm_affordable(cfg, fc, ti):
                t.add_mc(f"NLPM-1dof {ti:g} s", fc, mc.run(sc))
            if _nlpm_affordable(cfg, fc, ti, dof=2):
                t.add_mc(f"NLPM-2dof {ti:g} s", fc, mc.run(sc.replace(dof=2)))
    hs = [x for x in fs if x <= 0.25] if cfg.quick else fs
    for fc in hs:
        t.add_mc("HSM-1dof", fc, mc.run(base.replace(f_cut=fc, model="hsm")))
    _marks(t, [1.0, 2.0])
    return t


def _fig10(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    f = np.linspace(0.02, 2.0, 100)
    fs = _fcut_grid(cfg, "54")
    t_ints = (1.0,) if cfg.quick else (1.0, 2.0)
    # --quick: only the series of the f_min claims (2-dof in a, 1-dof in b), 500 trials
    n_q = QUICK_TRIALS_FIG10 if cfg.quick else None
    for panel, lsd in (("a", 150.0), ("b", 300.0)):
        _analytic_fcut(t, lsd, f, panel=panel, t_ints=t_ints)
        base = preset("sec5.4-150" if lsd == 150 else "sec5.4-300")
        for ti in t_ints:
            for fc in fs:
                sc = base.replace(f_cut=fc, integration_time=ti, model="nlpm")
                for dof in (1, 2):
                    if cfg.quick and dof != (2 if panel == "a" else 1):
                        continue
                    t.add_mc(f"NLPM-{dof}dof {ti:g} s", fc, mc.run(sc.replace(dof=dof), n_q),
                             panel=panel)
                t.add_mc(f"LIM {ti:g} s", fc, mc.run(sc.replace(model="lim", dof=1), n_q),
                         panel=panel)
        hs = [x for x in fs if x <= 0.4] if cfg.quick else fs
        for fc in hs:
            t.add_mc("HSM-1dof", fc, mc.run(base.replace(f_cut=fc, model="hsm", dof=1), n_q),
                     panel=panel)
        for dof in (1, 2):
            fm = analytic.f_min(lsd, 2 * RD, dof=dof)
            t.add(f"f_min ({dof} dof)", [fm, fm], [0.0, 1.0], panel=f"mark-{panel}")
    return t


def _fig11(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    fs = [0.05, 0.25] if cfg.quick else [0.05, 0.125, 0.25, 0.5, 0.7, 1.0]
    for mode in ("fixed_ecrit", "fixed_rd"):
        base = preset("sec5.3", detection_mode=mode, reference_integration_time=2.0)
        for ti in (1.0, 2.0):
            for fc in fs:
                sc = base.replace(f_cut=fc, integration_time=ti)
                if mode == "fixed_rd":
                    sc = sc.replace(reference_integration_time=None)
                t.add_mc(f"NLPM {ti:g} s", fc, mc.run(sc), panel=mode)
    rd1 = analytic.detection_radius_at_fixed_energy(RD, RD, GAMMA, 2.0, 1.0)
    t.add("R_d at 1 s (fixed E_crit)", [0.0], [rd1], panel="radius")
    return t


BUILDERS: dict[int, Callable[[Config, MCRunner], Table]] = {
    1: _fig1, 2: _fig2, 3: _fig3, 4: _fig4, 5: _fig5, 6: _fig6, 7: _fig7, 8: _fig8, 9: _fig9,
    10: _fig10, 11: _fig11,
}


def build_figure(n: int, cfg: Config, mc: MCRunner) -> Table:
    """The data table of figure ``n``."""
    return BUILDERS[n](cfg, mc)


# =============================================================================================
# claims, one function per figure, computed from the table
# =============================================================================================
def _claims1(t: Table) -> list[Claim]:
    b = t.get("R_d(n), y_int = w/2", "b")
    r2 = float(np.interp(2.0, b["x"], b["y"]))
    out = [Claim(1, "rd2", "R_d(2) = 0.74 R_d for the second window (R_d = waist)",
                 "agrees" if abs(r2 - 0.74) <= 0.0125 else "differs", {"R_d(2)/R_d": r2},
                 "Eq. 2 with y_int = γ T_int = w/2 (M1)")]
    dec = bool(np.all(np.diff(b["y"][b["y"] > 0]) < 0))
    out.append(Claim(1, "rd-decreasing", "Later windows have smaller detection radii",
                     "agrees" if dec else "differs",
                     {"R_d(n)/R_d": [float(v) for v in b["y"][:4]]}))
    c = t.get("R_d(n), y_int = R_d/50 (T_int → 0)", "c")
    circ = t.get("circle of radius R_d", "c")
    dev = float(np.max(np.abs(c["y"] - circ["y"])[circ["y"] > 0.3]))
    out.append(Claim(1, "hsm-circle", "For T_int → 0 the R_d(n) approach a circle (HSM)",
                     "agrees" if dev < 0.02 else "differs", {"max |R_d(n) − circle| [R_d]": dev}))
    return out


def _claims2(t: Table) -> list[Claim]:
    two, eight = t.get("2 tracks"), t.get("8 tracks")
    up, dn = t.get("drift +R_d/4 (beam outward)"), t.get("drift −R_d/4 (beam inward)")
    s = eight["x"]
    ratio_lo = float(eight["y"][np.argmin(np.abs(s - 0.15 * RD))] /
                     max(two["y"][np.argmin(np.abs(s - 0.15 * RD))], 1e-300))
    ratio_hi = float(eight["y"][-1] / max(two["y"][-1], 1e-300))
    dev = abs(ratio_hi - 1) > 0.05 and abs(ratio_hi - 1) > abs(ratio_lo - 1)
    out = [Claim(2, "tracks", "2- and 8-track curves deviate with increasing jitter",
                 "agrees" if dev else "differs",
                 {"P8/P2 at 0.15 R_d": ratio_lo, "P8/P2 at 0.8 R_d": ratio_hi})]
    mask = eight["y"] > 1e-8
    up_hi = bool(np.all(up["y"][mask] > eight["y"][mask]))
    dn_lo = bool(np.all(dn["y"][mask] < eight["y"][mask]))
    out.append(Claim(2, "drift", "Outward beam drift raises P_fail, inward drift lowers it",
                     "agrees" if up_hi and dn_lo else "differs",
                     {"P(+)/P(0) at 0.4 R_d": _interp_log(up["x"], up["y"], 0.4 * RD) /
                      _interp_log(s, eight["y"], 0.4 * RD),
                      "P(−)/P(0) at 0.4 R_d": _interp_log(dn["x"], dn["y"], 0.4 * RD) /
                      _interp_log(s, eight["y"], 0.4 * RD)}))
    tol = _crossing(up["x"], up["y"], 0.0027) / RD
    out.append(Claim(2, "tolerable", "Tolerable jitter at 0.27 % with drift +R_d/4: 0.31 R_d = "
                     "42 µrad", "agrees" if abs(tol - 0.31) <= 0.005 else "differs",
                     {"σ_tol/R_d (8 tracks)": tol, "σ_tol [µrad]": tol * RD},
                     "read off the curve; erratum 5: the model gives 0.327 R_d"))
    return out


def _claims3(t: Table) -> list[Claim]:
    ov = {}
    for row in t.panels():
        peaks = np.unique(t.get("peak", row)["x"])
        d = float(np.median(np.diff(np.sort(peaks))))
        edges = np.unique(t.get("detection radius", row)["x"])
        rd = float(edges.max() - peaks.max())  # outermost detection line − outermost peak
        ov[row] = 2 * rd - d
    vals = list(ov.values())
    ok = len(vals) == 3 and vals[0] > vals[1] > 0 > vals[2]
    return [Claim(3, "overlap", "Overlap shrinks with drift (top → middle) and turns into a gap "
                  "(bottom)", "agrees" if ok else "differs",
                  {f"overlap [{k}] µrad": v for k, v in ov.items()}, "OV = 2R_d − D_t' (Eq. 7)")]


def _claims4(t: Table) -> list[Claim]:
    out = []
    uc = t.get("uncorrelated limit P_uc (Eq. 6)")
    heur = t.get("P_uc [1 − r_xx(T_rev)] (approximation)")
    ex = t.get("exact AR(1) track chain (frozen passages)")
    for name in ("MC HSM 1 dof", "MC HSM 2 dof"):
        d = t.get(name)
        ok = _mc_valid(d)
        if ok.sum() < 2:
            out.append(Claim(4, f"falls-{name}", f"{name}: P_fail falls with scan speed",
                             "inconclusive", {"points": int(ok.sum())}, "no MC data"))
            continue
        i0, i1 = np.flatnonzero(ok)[[0, -1]]
        v = _lower(_point(d, i1), _point(d, i0))
        out.append(Claim(4, f"falls-{name}", f"{name}: P_fail falls with scan speed "
                         "(track correlation)", v,
                         {"γ low": d["x"][i0], "P(γ low)": d["y"][i0], "γ high": d["x"][i1],
                          "P(γ high)": d["y"][i1]}))
    d = t.get("MC HSM 1 dof")
    ok = _mc_valid(d)
    if ok.any():
        h = np.interp(d["x"][ok], heur["x"], heur["y"])
        e = np.interp(d["x"][ok], ex["x"], ex["y"])
        v, nums = _consistent({k: a[ok] for k, a in d.items()}, h, rel=0.35)
        nums = {"MC/heuristic": [float(a) for a in d["y"][ok] / h],
                "MC/exact chain": [float(a) for a in d["y"][ok] / e],
                "heuristic/exact at max γ": float(heur["y"][-1] / ex["y"][-1])}
        out.append(Claim(4, "heuristic", "P_uc[1 − r_xx(T_rev)] is in fair agreement with the "
                         "MC (1 dof)", v, nums, "fair = within the 95 % CI widened by 35 %; "
                         "erratum 8: the heuristic falls too fast, the exact chain follows the MC"))
        lowest = _point(d, np.flatnonzero(ok)[0])
        p_uc = float(uc["y"][0])
        out.append(Claim(4, "uncorrelated", "At low scan speed the MC approaches the "
                         "uncorrelated limit P_uc", "agrees" if lowest[1] * 0.8 <= p_uc <=
                         lowest[2] * 1.25 else ("inconclusive" if lowest[3] < 500 else "differs"),
                         {"P_uc": p_uc, "MC at lowest γ": lowest[0]},
                         "HSM with rough (Lorentzian) jitter also profits from jitter within "
                         "a passage"))
    return out


def _claims5(t: Table) -> list[Claim]:
    lo = t.get("window energy / E_crit, low-frequency jitter", "a-energy")
    hi = t.get("window energy / E_crit, with high-frequency jitter", "a-energy")
    n_lo, n_hi = int(np.sum(lo["y"] >= 1)), int(np.sum(hi["y"] >= 1))
    out = [Claim(5, "windows", "Low-frequency jitter is detected in no window; added "
                 "high-frequency jitter is detected in one of the 4 windows",
                 "agrees" if n_lo == 0 and n_hi >= 1 else "differs",
                 {"windows detecting (low)": n_lo, "windows detecting (high)": n_hi,
                  "max E/E_crit (low)": float(lo["y"].max()),
                  "max E/E_crit (high)": float(hi["y"].max())})]
    fr = t.get("fraction of phases sweeping the SC", "b-fraction")
    full = fr["x"][fr["y"] >= 0.999]
    thresh = float(full.min()) if full.size else math.nan
    below = fr["y"][fr["x"] < 0.95]
    ok = math.isfinite(thresh) and abs(thresh - 1.0) <= 0.06 and bool(np.all(below < 0.999))
    out.append(Claim(5, "fcrit", "For oscillations at f_crit or higher the SC is always swept "
                     "(λ/2 = 2R_d gives f_crit = γ/4R_d)", "agrees" if ok else "differs",
                     {"lowest f/f_crit with all phases sweeping": thresh,
                      "fraction at 0.5 f_crit": float(np.interp(0.5, fr["x"], fr["y"]))}))
    return out


def _claims6(t: Table) -> list[Claim]:
    out = []
    tp = float(t.get("T_pass", "c")["x"][0])
    for name in ("BLWGN", "1/f²"):
        wk = t.get(f"ACF {name} (Wiener–Khinchin)", "c")
        gen = t.get(f"ACF {name} (generated series)", "c")
        dev = float(np.max(np.abs(gen["y"] - np.interp(gen["x"], wk["x"], wk["y"]))))
        out.append(Claim(6, f"acf-{name}", f"Generated {name} series have the theoretical ACF",
                         "agrees" if dev < 0.08 else "differs", {"max |ACF diff|": dev}))
    b = t.get("ACF BLWGN (Wiener–Khinchin)", "c")
    rb = float(np.interp(tp, b["x"], b["y"]))
    out.append(Claim(6, "blwgn-wide", "BLWGN (50 mHz): ACF wider than T_pass = 4 s, windows fully "
                     "correlated", "agrees" if rb > 0.5 else "differs", {"ρ_BLWGN(T_pass)": rb}))
    lz = t.get("ACF 1/f² (Wiener–Khinchin)", "c")
    rl = float(np.interp(tp, lz["x"], lz["y"]))
    out.append(Claim(6, "lorentz-60", "1/f² (f_r = 50 mHz): ACF decreases to 60 % during the "
                     "passage", "agrees" if abs(rl - 0.6) <= 0.05 else "differs",
                     {"ρ_1/f²(T_pass)": rl,
                      "τ where ρ = 0.6 [s]": float(np.interp(-0.6, -lz["y"], lz["x"]))},
                     "erratum 7"))
    w, th = t.get("PSD 1/f² pattern (Welch)", "d"), t.get("PSD theory", "d")
    band = (w["x"] >= 0.01) & (w["x"] <= 1.0)
    med = float(np.median(np.abs(np.log10(w["y"][band] / th["y"][band]))))
    out.append(Claim(6, "psd", "PSD of the generated 1/f² pattern agrees with theory",
                     "agrees" if med < 0.1 else "differs",
                     {"median |log10(Welch/theory)| (0.01–1 Hz)": med}))
    return out


def _claims7(t: Table) -> list[Claim]:
    out = []
    lim_v, lim_n = [], {}
    nl_cmp = []
    lim_e = []
    for panel in t.panels():
        a = t.get("analytic (Eq. 6)", panel)
        d = t.get("LIM BLWGN", panel)
        ref = np.exp(np.interp(d["x"], a["x"], np.log(np.maximum(a["y"], 1e-300))))
        v, why, nums = _eq6_and_exact(d, ref, _exact_at(t, EXACT_LIM, d["x"], panel))
        lim_v.append(v)
        lim_e.append(why)
        for k, x in nums.items():
            lim_n[f"{k} [{panel}]"] = x
        nl = t.get("NLPM BLWGN", panel)
        nl_cmp.append((panel, _lower(_pool(nl), _pool(d)), _pool(nl)[0], _pool(d)[0]))
    v7 = _combine(lim_v)
    why = DECORRELATION if v7 == "differs" and all(
        e for v, e in zip(lim_v, lim_e) if v == "differs") else ""
    out.append(Claim(7, "lim-analytic", "LIM results agree very well with the analytic model",
                     v7, lim_n, "where an exact correlated-window LIM is computed and the MC "
                     "agrees with it, it decides (Eq. 6 within 10 %); elsewhere Eq. 6 inside "
                     "each MC point's 95 % CI ±20 %. 'Very well' holds to the accuracy of the "
                     "seed's log-scale plot", why))
    out.append(_exact_claim(7, t, [("LIM BLWGN", EXACT_LIM, p) for p in t.panels()
                                   if t.has(EXACT_LIM, p)]))
    out.append(Claim(7, "nlpm-lim", "NLPM slightly below LIM (pooled over the RMS points)",
                     _combine([c[1] for c in nl_cmp]),
                     {f"NLPM/LIM [{c[0]}]": c[2] / c[3] if c[3] else math.nan for c in nl_cmp}))
    panel = "D_t = 1.5 R_d"
    g = t.get("NLPM 1/f²", panel)
    a = t.get("analytic (Eq. 6)", panel)
    ref = np.exp(np.interp(g["x"], a["x"], np.log(np.maximum(a["y"], 1e-300))))
    ok = _mc_valid(g)
    pooled = _pool(g, ok)
    p_ref = float(np.sum(ref[ok] * g["trials"][ok]) / max(g["trials"][ok].sum(), 1))
    v = "inconclusive" if not ok.any() else ("agrees" if pooled[2] < p_ref else
                                             ("differs" if pooled[1] > p_ref else "inconclusive"))
    out.append(Claim(7, "lorentz-below", "1/f² noise (NLPM) is significantly below the analytic "
                     "prediction", v, {"NLPM 1/f² / analytic": [float(x) for x in g["y"] / ref]}))
    return out


def _eq6_and_exact(mc: dict, eq6: np.ndarray, exact: np.ndarray | None, rel_eq6=0.2,
                   rel_exact=0.1, close=0.1) -> tuple[str, str, dict]:
    """The paper's "LIM ≈ Eq. 6" judged with the exact correlated-window LIM beside it.

    ``exact`` (nan where not computed) is :func:`linkacq.correlated.lim_p_fail` at the MC
    points.  Where the MC agrees with it (each 95 % CI ±``rel_exact`` holds it) the exact value
    stands for the LIM: the claim agrees if it is within ``close`` of Eq. 6 at every point, and
    otherwise differs, explained by the window decorrelation that Eq. 6 (one jitter value per
    passage) leaves out.  Without an exact value, or where the MC disagrees with it, the MC is
    compared with Eq. 6 directly (CI ±``rel_eq6``) and a difference stays unexplained.
    Returns (verdict, explanation, numbers).
    """
    v6, _ = _consistent(mc, eq6, rel=rel_eq6)
    nums = {"MC/Eq. 6": [float(x) for x in mc["y"] / eq6]}
    have = np.isfinite(exact) if exact is not None else np.zeros(mc["x"].size, bool)
    if not have.any():
        return v6, "", nums
    sub = {k: a[have] for k, a in mc.items()}
    vx, _ = _consistent(sub, exact[have], rel=rel_exact)
    ratio = exact[have] / eq6[have]
    nums.update({"exact/Eq. 6": [float(x) for x in ratio],
                 "MC/exact": [float(x) for x in sub["y"] / exact[have]], "MC vs exact": vx})
    if vx == "agrees":
        if np.all(np.abs(ratio - 1.0) <= close):
            return "agrees", "", nums
        return "differs", DECORRELATION, nums
    return ("differs" if vx == "differs" and v6 != "agrees" else v6), "", nums


def _exact_at(t: Table, name, x, panel=None) -> np.ndarray:
    """Exact-LIM values of series ``name`` at the points x (nan where not computed there)."""
    e = t.get(name, panel)
    out = np.full(np.shape(x), np.nan)
    for i, xi in enumerate(np.atleast_1d(x)):
        j = np.flatnonzero(np.isclose(e["x"], xi, rtol=1e-6, atol=0))
        if j.size:
            out[i] = e["y"][j[0]]
    return out


def _exact_claim(fig, t: Table, pairs, rel=0.1) -> Claim:
    """linkacq's own check: LIM MC = exact correlated-window LIM wherever both exist."""
    vs, nums = [], {}
    for mc_name, ex_name, panel in pairs:
        d = t.get(mc_name, panel)
        ex = _exact_at(t, ex_name, d["x"], panel)
        m = np.isfinite(ex) & _mc_valid(d)
        if not m.any():
            continue
        v, _ = _consistent({k: a[m] for k, a in d.items()}, ex[m], rel=rel)
        vs.append(v)
        key = mc_name + (f" [{panel}]" if panel else "")
        nums[f"{key} MC/exact"] = [float(a) for a in d["y"][m] / ex[m]]
    return Claim(fig, "lim-exact", "(linkacq) LIM MC equals the exact LIM with correlated "
                 "windows (linkacq.correlated)", _combine(vs) if vs else "inconclusive", nums,
                 f"each MC point's 95 % CI ±{rel:.0%} holds the exact value")


def _combine(vs: Iterable[str]) -> str:
    vs = list(vs)
    if any(v == "differs" for v in vs):
        return "differs"
    if vs and all(v == "agrees" for v in vs):
        return "agrees"
    return "inconclusive"


def _peak_claim(fig, t, name, f_crit, panel=None):
    d = t.get(name, panel)
    ok = _mc_valid(d)
    if ok.sum() < 3:
        return Claim(fig, f"peak-{name}", f"{name} peaks at f_cut ≈ f_crit", "inconclusive",
                     {"points": int(ok.sum())})
    idx = np.flatnonzero(ok)
    i = idx[np.argmax(d["y"][idx])]
    near = f_crit / 1.6 <= d["x"][i] <= f_crit * 1.6
    sep = [_lower(_point(d, j), _point(d, i)) for j in (idx[0], idx[-1]) if j != i]
    if near:
        v = "agrees" if all(s == "agrees" for s in sep) else "inconclusive"
    else:
        # a peak elsewhere decides only if it stands clearly above the f_crit point
        jc = idx[np.argmin(np.abs(np.log(d["x"][idx] / f_crit)))]
        v = "differs" if _lower(_point(d, jc), _point(d, i)) == "agrees" else "inconclusive"
    return Claim(fig, f"peak-{name}", f"{name} peaks at f_cut ≈ f_crit = {f_crit:g} Hz", v,
                 {"f_cut of the maximum [Hz]": d["x"][i], "P_max": d["y"][i]})


def _claims8(t: Table) -> list[Claim]:
    out = []
    f_crit = float(t.get("f_crit", "mark")["x"][0])
    an = t.get("analytic (σ up to f_crit)")
    # low frequency: LIM ≈ analytic (Eq. 6), judged with the exact correlated-window LIM
    v_lo, e_lo, nums = [], [], {}
    for ti in (1, 2):
        d = t.get(f"LIM {ti} s")
        m = d["x"] <= 0.05 + 1e-9
        dm = {k: a[m] for k, a in d.items()}
        ref = np.exp(np.interp(dm["x"], an["x"], np.log(an["y"])))
        v, why, n = _eq6_and_exact(dm, ref, _exact_at(t, f"{EXACT_LIM}, {ti} s", dm["x"]))
        v_lo.append(v)
        e_lo.append(why)
        for k, x in n.items():
            nums[f"{k} ({ti} s, f_cut ≤ 50 mHz)"] = x
    v8 = _combine(v_lo)
    why = DECORRELATION if v8 == "differs" and all(
        e for v, e in zip(v_lo, e_lo) if v == "differs") else ""
    out.append(Claim(8, "low-f", "MC close to the analytic prediction at low cut-off "
                     "frequencies", v8, nums, "the exact correlated-window LIM decides where "
                     "the MC agrees with it (Eq. 6 within 10 %); Eq. 6 is its full-correlation "
                     "limit. 'Close' holds to the accuracy of the seed's log-scale plot", why))
    out.append(_exact_claim(8, t, [(f"LIM {ti} s", f"{EXACT_LIM}, {ti} s", None)
                                   for ti in (1, 2)]))
    for name in ("LIM 1 s", "LIM 2 s", "NLPM-1dof 1 s", "NLPM-1dof 2 s"):
        out.append(_peak_claim(8, t, name, f_crit))
    # LIM asymptote at f_ny
    v_as, nums = [], {}
    for ti, nw in ((1, 4), (2, 2)):
        d = t.get(f"LIM {ti} s")
        a = t.get(f"window product, {nw} windows ({ti} s)")
        f_ny = 0.5 / ti
        m = d["x"] >= f_ny - 1e-9
        if not _mc_valid({k: x[m] for k, x in d.items()}).any():
            v_as.append("inconclusive")
            continue
        ref = np.exp(np.interp(d["x"][m], a["x"], np.log(a["y"])))
        v, _ = _consistent({k: x[m] for k, x in d.items()}, ref, rel=0.3)
        v_as.append(v)
        nums[f"LIM {ti} s / {nw}-window product (f ≥ f_ny)"] = [float(x) for x in d["y"][m] / ref]
    out.append(Claim(8, "asymptote", "LIM approaches the window-product asymptote (2 windows for "
                     "2 s, 4 for 1 s) from f_ny on", _combine(v_as), nums))
    # NLPM keeps decreasing beyond f_ny while LIM flattens (1 s: f_ny = 0.5 Hz)
    lim, nl = t.get("LIM 1 s"), t.get("NLPM-1dof 1 s")
    ny_l, end_l = np.flatnonzero(np.isclose(lim["x"], 0.5)), np.flatnonzero(np.isclose(lim["x"], 1.0))
    ny_n, end_n = np.flatnonzero(np.isclose(nl["x"], 0.5)), np.flatnonzero(np.isclose(nl["x"], 1.0))
    if ny_l.size and end_l.size and ny_n.size and end_n.size:
        v = _lower(_point(nl, end_n[0]), _point(nl, ny_n[0]))
        nums = {"NLPM(1 Hz)/NLPM(0.5 Hz)": nl["y"][end_n[0]] / max(nl["y"][ny_n[0]], 1e-300),
                "LIM(1 Hz)/LIM(0.5 Hz)": lim["y"][end_l[0]] / max(lim["y"][ny_l[0]], 1e-300)}
    else:
        v, nums = "inconclusive", {"note": "no NLPM point at 1 Hz (quick mode)"}
    out.append(Claim(8, "nlpm-falls", "Beyond f_ny the NLPM keeps decreasing (1 s)", v, nums))
    # 1 s below 2 s above f_crit (NLPM, fixed R_d)
    n1, n2 = t.get("NLPM-1dof 1 s"), t.get("NLPM-1dof 2 s")
    common = np.intersect1d(n1["x"][n1["x"] > f_crit * 1.01], n2["x"])
    p1, p2 = _pool(n1, np.isin(n1["x"], common)), _pool(n2, np.isin(n2["x"], common))
    out.append(Claim(8, "1s-below-2s", "Above f_crit P_fail(1 s) < P_fail(2 s) at fixed R_d",
                     _lower(p1, p2), {"f_cut [Hz]": [float(x) for x in common],
                                      "pooled NLPM 1 s": p1[0], "pooled NLPM 2 s": p2[0]}))
    # NLPM 1 s closer to HSM than NLPM 2 s
    h = t.get("HSM-1dof")
    common = [x for x in h["x"] if x > f_crit * 1.01]
    if common:
        sel = lambda d: np.isin(d["x"], common)  # noqa: E731
        ph, p1, p2 = _pool(h, sel(h)), _pool(n1, sel(n1)), _pool(n2, sel(n2))
        v = _combine([_lower(ph, p1), _lower(p1, p2)])
        nums = {"pooled HSM": ph[0], "pooled NLPM 1 s": p1[0], "pooled NLPM 2 s": p2[0]}
    else:
        v, nums = "inconclusive", {}
    out.append(Claim(8, "hsm-limit", "HSM lies below the NLPM and NLPM 1 s is closer to it than "
                     "NLPM 2 s (f > f_crit)", v, nums))
    return out


def _claims9(t: Table) -> list[Claim]:
    out = []
    f_crit = float(t.get("f_crit", "mark")["x"][0])
    for ti in (1, 2):
        d1, d2 = t.get(f"NLPM-1dof {ti} s"), t.get(f"NLPM-2dof {ti} s")
        xs = np.intersect1d(d1["x"], d2["x"])
        s1, s2 = (lambda m: np.isin(d1["x"], xs) & m(d1["x"])), (lambda m: np.isin(d2["x"], xs) & m(d2["x"]))
        below = lambda x: x <= f_crit * 1.01  # noqa: E731
        above = lambda x: x > f_crit * 1.01  # noqa: E731
        a, b = _pool(d1, s1(below)), _pool(d2, s2(below))
        same = (math.isfinite(a[0]) and math.isfinite(b[0]) and a[1] <= b[2] and b[1] <= a[2])
        v = "agrees" if same else ("inconclusive" if not math.isfinite(a[0]) else "differs")
        out.append(Claim(9, f"equal-{ti}", f"{ti} s: 2-dof equals 1-dof up to f_crit", v,
                         {"pooled 1-dof (f ≤ f_crit)": a[0], "pooled 2-dof (f ≤ f_crit)": b[0]}))
        a, b = _pool(d1, s1(above)), _pool(d2, s2(above))
        out.append(Claim(9, f"above-{ti}", f"{ti} s: 2-dof lies above 1-dof beyond f_crit",
                         _lower(a, b), {"pooled 1-dof (f > f_crit)": a[0],
                                        "pooled 2-dof (f > f_crit)": b[0]}))
    return out


def _min_claim(t, name, panel, f_expect):
    d = t.get(name, panel)
    ok = _mc_valid(d)
    idx = np.flatnonzero(ok & (d["x"] >= 0.2))
    if idx.size < 3:
        return Claim(10, f"min-{panel}-{name}", f"({panel}) {name}: minimum near f_min = "
                     f"{f_expect:.3g} Hz", "inconclusive", {"points": int(idx.size)})
    i = idx[np.argmin(d["y"][idx])]
    rises = _lower(_point(d, i), _point(d, idx[-1])) if i != idx[-1] else "differs"
    near = f_expect / 1.8 <= d["x"][i] <= f_expect * 1.8
    zero_min = d["y"][i] * d["trials"][i] < 1  # no failure at the minimum: location uncertain
    # the grid point nearest f_min, and the points whose 95 % interval overlaps the minimum's
    jf = idx[np.argmin(np.abs(np.log(d["x"][idx] / f_expect)))]
    tied = idx[d["y_lo"][idx] <= d["y_hi"][i]]
    if near and rises == "agrees":
        v = "agrees"
    elif (rises == "differs" or _lower(_point(d, i), _point(d, jf)) == "agrees") and not zero_min:
        v = "differs"          # no rise, or a minimum clearly below the point at f_min
    else:
        v = "inconclusive"
    return Claim(10, f"min-{panel}-{name}", f"({panel}) {name}: minimum near f_min = "
                 f"{f_expect:.3g} Hz, rising beyond", v,
                 {"f_cut of the minimum [Hz]": d["x"][i], "P_min": d["y"][i],
                  "f_cut tied with the minimum (95 % intervals overlap) [Hz]":
                      [float(x) for x in d["x"][tied]],
                  "P at 2 Hz": d["y"][idx[-1]]})


def _claims10(t: Table) -> list[Claim]:
    out = []
    fa = float(t.get("f_min (2 dof)", "mark-a")["x"][0])
    fb = float(t.get("f_min (1 dof)", "mark-b")["x"][0])
    out.append(_min_claim(t, "NLPM-2dof 1 s", "a", fa))
    out.append(_min_claim(t, "NLPM-1dof 1 s", "b", fb))
    for panel in ("a", "b"):
        h = t.get("HSM-1dof", panel)
        ok = _mc_valid(h)
        if ok.sum() >= 2:
            idx = np.flatnonzero(ok)
            v = _lower(_point(h, idx[-1]), _point(h, idx[0]))
            nums = {"HSM first": h["y"][idx[0]], "HSM last": h["y"][idx[-1]],
                    "f first [Hz]": h["x"][idx[0]], "f last [Hz]": h["x"][idx[-1]]}
        else:
            v, nums = "inconclusive", {}
        out.append(Claim(10, f"hsm-{panel}", f"({panel}) HSM keeps decreasing with f_cut", v, nums))
        lim = t.get("LIM 1 s", panel)
        ok = _mc_valid(lim) & (lim["x"] >= 0.8)
        a = t.get("window product, 4 windows (1 s)", panel)
        if ok.any():
            ref = np.exp(np.interp(lim["x"][ok], a["x"], np.log(a["y"])))
            v, _ = _consistent({k: x[ok] for k, x in lim.items()}, ref, rel=0.3)
            nums = {"LIM/asymptote (f ≥ 0.8 Hz)": [float(x) for x in lim["y"][ok] / ref]}
        else:
            v, nums = "inconclusive", {}
        out.append(Claim(10, f"lim-{panel}", f"({panel}) LIM settles at the window-product "
                         "asymptote", v, nums))
    return out


def _claims11(t: Table) -> list[Claim]:
    r1 = float(t.get("R_d at 1 s (fixed E_crit)", "radius")["y"][0])
    out = [Claim(11, "radius", "Fixed E_crit implies a smaller R_d for 1 s than for 2 s "
                 "(135 µrad)", "agrees" if r1 < RD else "differs", {"R_d(1 s) [µrad]": r1})]
    for mode, better, text in (("fixed_ecrit", ("2", "1"), "with fixed E_crit the longer "
                                "integration time (2 s) is better"),
                               ("fixed_rd", ("1", "2"), "with fixed R_d the shorter (1 s) is "
                                "better")):
        a, b = t.get(f"NLPM {better[0]} s", mode), t.get(f"NLPM {better[1]} s", mode)
        m = a["x"] > 0.125 * 1.01
        pa, pb = _pool(a, m), _pool(b, m)
        out.append(Claim(11, mode, f"Above f_crit {text}", _lower(pa, pb),
                         {f"pooled {better[0]} s": pa[0], f"pooled {better[1]} s": pb[0]}))
    return out


CLAIMS: dict[int, Callable[[Table], list[Claim]]] = {
    1: _claims1, 2: _claims2, 3: _claims3, 4: _claims4, 5: _claims5, 6: _claims6, 7: _claims7,
    8: _claims8, 9: _claims9, 10: _claims10, 11: _claims11,
}


def evaluate_claims(n: int, table: Table) -> list[Claim]:
    """Claims of figure ``n`` evaluated on ``table``; a failing claim function is reported."""
    try:
        return CLAIMS[n](table)
    except Exception as exc:  # noqa: BLE001 - surfaced in the report, never hidden
        return [Claim(n, "error", "claim evaluation", "inconclusive", {},
                      f"{type(exc).__name__}: {exc}")]


# =============================================================================================
# quoted numbers
# =============================================================================================
@dataclass
class Quoted:
    """A number the paper prints, linkacq's value, and the verdict."""

    key: str
    quantity: str
    paper: float
    unit: str
    value: float
    source: str
    erratum: int | None = None
    alt: str = ""  # what the erratum's reading gives, when it can be computed
    digits: int = 2  # printed precision: decimals of `paper` (sets the tolerance)

    @property
    def verdict(self) -> str:
        if not math.isfinite(self.value):
            return "inconclusive"
        tol = max(0.02 * abs(self.paper), 0.5 * 10 ** (-self.digits))
        if abs(self.value - self.paper) <= tol:
            return "agrees"
        if self.erratum:
            return f"differs: explained by erratum {self.erratum}"
        return "differs: unexplained"


def quoted_numbers(tables: dict[int, Table]) -> list[Quoted]:
    """Every number the seed quotes, from the figure tables where it is read off a figure."""
    q: list[Quoted] = []
    m1, m2 = preset("M1"), preset("M2")
    lor1 = m2.spectrum()

    def add(*a, **k):
        q.append(Quoted(*a, **k))

    t1 = tables.get(1)
    if t1 is not None:
        b = t1.get("R_d(n), y_int = w/2", "b")
        add("rd2", "R_d(2) / R_d (Sec. 2, Fig. 1)", 0.74, "", float(np.interp(2, b["x"], b["y"])),
            "Fig. 1 data (Eq. 2)", digits=2)
    add("trev-m1", "T_rev, M1 (Eq. 8)", 102.0, "s",
        float(analytic.revolution_time(m1.sigma_uc, m1.scan_speed)), "analytic.revolution_time",
        digits=0)
    add("trev-m2", "T_rev, M2 (Eq. 8)", 0.164, "s",
        float(analytic.revolution_time(m2.sigma_uc, m2.scan_speed)), "analytic.revolution_time",
        digits=3)
    add("fcrit-m1", "f_crit, M1 (Table 1, Eq. 12)", 0.125, "Hz",
        float(analytic.critical_frequency(m1.scan_speed, m1.detection_radius)),
        "analytic.critical_frequency", digits=3)
    add("fcrit-m2", "f_crit, M2 (Table 1, Eq. 12)", 140.0, "Hz",
        float(analytic.critical_frequency(m2.scan_speed, m2.detection_radius)),
        "analytic.critical_frequency", digits=0)
    t4 = tables.get(4)
    if t4 is not None:
        r = t4.get("r_xx(T_rev)", "rho")
        lg = np.log(r["x"])
        add("rxx-m2", "r_xx(T_rev), M2, f_r = 1 Hz (Sec. 4.1)", 36.0, "%",
            100 * float(np.interp(math.log(m2.scan_speed), lg, r["y"])), "Fig. 4 data (Eq. 10)",
            digits=0)
        add("rxx-m2x4", "r_xx(T_rev), M2 with 4γ (Sec. 4.1)", 77.0, "%",
            100 * float(np.interp(math.log(4 * m2.scan_speed), lg, r["y"])),
            "Fig. 4 data (Eq. 10)", digits=0)
    add("rxx-m1", "r_xx(T_rev), M1, f_r = 1 Hz: 'completely negligible'", 0.0, "%",
        100 * float(analytic.track_correlation(lor1, m1.sigma_uc, m1.scan_speed)),
        "analytic.track_correlation", digits=0)
    gm = float(analytic.gamma_min(lor1.f_rolloff, m2.sigma_uc))
    add("gamma-min", "r_xx(T_rev) at γ_min (Eq. 11 requires 1/e = 0.368)", 0.368, "",
        float(analytic.track_correlation(lor1, m2.sigma_uc, gm)),
        f"analytic.gamma_min = {gm:.4g} µrad/s (M2; no number printed)", digits=3)
    t2 = tables.get(2)
    if t2 is not None:
        up = t2.get("drift +R_d/4 (beam outward)")
        tol = _crossing(up["x"], up["y"], 0.0027)
        two = analytic.tolerable_sigma(RD, 0.8 * RD, 0.0027, n_tracks=2, drift_per_rev=RD / 4)
        add("tol-rd", "tolerable jitter, D_t = 0.8 R_d, drift +R_d/4, 0.27 % (Sec. 3.3)", 0.31,
            "R_d", tol / RD, "Fig. 2 data (8 tracks)", erratum=5,
            alt=f"2 tracks: {two / RD:.3f} R_d; the printed 0.31 is read off a plot", digits=2)
        add("tol-urad", "tolerable jitter in µrad (Sec. 3.3)", 42.0, "µrad", tol,
            "Fig. 2 data (8 tracks)", erratum=5, digits=0)
    vr = float(analytic.velocity_from_drift_per_rev(RD / 4, 3000.0, GAMMA))
    vr2 = float(analytic.velocity_from_drift_per_rev(RD / 2, 3000.0, GAMMA))
    add("vr", "v_r = R_d γ/(8π R0), R0 = 3000 µrad (Sec. 3.3)", 0.24, "µrad/s", vr,
        "analytic.velocity_from_drift_per_rev", erratum=3,
        alt=f"drift R_d/2 per revolution gives {vr2:.3f} µrad/s", digits=2)
    add("vr-cm", "relative velocity error at 270 km (Sec. 3.3)", 6.5, "cm/s", vr * 1e-6 * 270e3 * 100,
        "v_r × 270 km", erratum=3, alt=f"drift R_d/2: {vr2 * 1e-6 * 270e5:.2f} cm/s", digits=1)
    t6 = tables.get(6)
    if t6 is not None:
        lz = t6.get("ACF 1/f² (Wiener–Khinchin)", "c")
        tp = float(t6.get("T_pass", "c")["x"][0])
        add("acf60", "ACF of 1/f² noise (f_r = 50 mHz) during the passage (Sec. 5.2)", 60.0, "%",
            100 * float(np.interp(tp, lz["x"], lz["y"])), "Fig. 6(c) data at T_pass", erratum=7,
            alt=f"ρ = 0.6 is reached at τ = {float(np.interp(-0.6, -lz['y'], lz['x'])):.2f} s",
            digits=0)
        add("tpass", "T_pass = 2R_d/γ, M1 (Sec. 5.2)", 4.0, "s", tp, "Fig. 6(c) data", digits=0)
    add("fny-2", "f_ny for T_int = 2 s (Sec. 5.3)", 250.0, "mHz",
        1e3 * float(analytic.nyquist_frequency(2.0)), "analytic.nyquist_frequency", digits=0)
    add("fny-1", "f_ny for T_int = 1 s (Sec. 5.3)", 500.0, "mHz",
        1e3 * float(analytic.nyquist_frequency(1.0)), "analytic.nyquist_frequency", digits=0)
    add("nw-1", "windows in the passage, T_int = 1 s (Sec. 5.3)", 4.0, "",
        float(analytic.n_windows_in_passage(RD, GAMMA, 1.0)), "analytic.n_windows_in_passage",
        digits=0)
    add("nw-2", "windows in the passage, T_int = 2 s (Sec. 5.3)", 2.0, "",
        float(analytic.n_windows_in_passage(RD, GAMMA, 2.0)), "analytic.n_windows_in_passage",
        digits=0)
    t10 = tables.get(10)
    if t10 is not None:
        add("fmin-a", "f_min, 2-dof, 150 µrad/√Hz (Sec. 5.4)", 0.8, "Hz",
            float(t10.get("f_min (2 dof)", "mark-a")["x"][0]), "Fig. 10 data (analytic.f_min)",
            digits=1)
        add("fmin-b", "f_min, 1-dof, 300 µrad/√Hz (Sec. 5.4)", 0.4, "Hz",
            float(t10.get("f_min (1 dof)", "mark-b")["x"][0]), "Fig. 10 data (analytic.f_min)",
            digits=1)
        add("fmin-ratio", "1-dof f_min / 2-dof f_min at equal LSD (Sec. 5.4: 'twice as high')",
            2.0, "", float(t10.get("f_min (1 dof)", "mark-a")["x"][0] /
                           t10.get("f_min (2 dof)", "mark-a")["x"][0]), "Fig. 10 data", digits=1)
    add("rms-2rd", "RMS at f_min equals the beam diameter 2R_d (Sec. 5.4)", 270.0, "µrad",
        float(spectra.BLWGN(lsd=150.0, f_cut=analytic.f_min(150.0, 2 * RD, dof=2)).rms(dof=2)),
        "spectra.BLWGN.rms(dof=2) at f_min", digits=0)
    return q


# =============================================================================================
# the report
# =============================================================================================
def write_report(out_dir, tables: dict[int, Table], claims: dict[int, list[Claim]],
                 quoted: list[Quoted], meta: dict) -> str:
    """Write ``report.md`` into ``out_dir`` and return its text."""
    lines = ["# linkacq reproduction report", "",
             "Seed: Hechenblaikner, *Impact of spectral noise shape and correlations of laser "
             "beam jitter on acquiring optical links in space* (Appl. Opt. 2022). Figures are "
             "numbered by order of appearance in the seed; Fig. 11 is the fixed-E_crit "
             "comparison that Sec. 5.3 states without a figure.", "",
             f"- mode: **{'quick' if meta['quick'] else 'full'}**, seed {meta['seed']}, "
             f"{meta['trials_per_point']} trials per Monte Carlo point "
             f"({meta['mc_points']} points, {meta['mc_trials']} trials in all)",
             f"- runtime: {meta['elapsed_s']:.1f} s in all, Monte Carlo {meta['mc_elapsed_s']:.1f} s"
             f" ({meta['workers']} workers, {meta['cpu_count']} CPUs on {meta['machine']}, "
             f"executor {meta.get('executor', 'process')}), exact correlated-window LIM "
             f"{meta.get('exact_s', 0.0):.1f} s",
             *([f"- resumed: {meta['mc_resumed']} of the {meta['mc_points']} Monte Carlo points "
                f"came from `{POINTS_FILE}` of earlier runs; the Monte Carlo of all points took "
                f"{meta['mc_elapsed_total_s']:.1f} s of wall time when they were made"]
              if meta.get("mc_resumed") else []),
             f"- rendering: {meta.get('render', 'not run')}", ""]
    if meta["quick"]:
        lines += ["> **Quick mode**: few points and trials. Verdicts that the 95 % intervals "
                  "cannot decide are labelled *inconclusive*; run without `--quick` for the "
                  "paper's statistics (≥ 6E4 trials per point).", ""]
    if meta.get("mc_errors"):
        lines += ["> **Monte Carlo errors** (points left empty, their claims inconclusive):", ""]
        lines += [f"> - `{e[:300]}`" for e in meta["mc_errors"][:20]]
        lines.append("")
    tot = {"agrees": 0, "differs": 0, "inconclusive": 0}
    for cl in claims.values():
        for c in cl:
            tot[c.verdict] = tot.get(c.verdict, 0) + 1
    n_expl = sum(c.verdict == "differs" and bool(c.explanation) for cl in claims.values()
                 for c in cl)
    lines += [f"Claims: {tot['agrees']} agree, {tot['differs']} differ ({n_expl} of them "
              "explained), "
              f"{tot['inconclusive']} inconclusive. Quoted numbers: "
              f"{sum(q.verdict == 'agrees' for q in quoted)} of {len(quoted)} agree; the others "
              "differ as errata of docs/conventions.md explain"
              + ("" if all(q.verdict != 'differs: unexplained' for q in quoted)
                 else " (except those marked unexplained)") + ".", ""]
    for n in tables:
        fd = FIGURES[n]
        lines += [f"## Figure {n} — {fd.title}", "",
                  f"![Figure {n}](fig{n}.png)", "",
                  f"*Paper:* {fd.caption}", "",
                  f"Data: [`fig{n}.csv`](fig{n}.csv) ({len(tables[n])} rows; x: {fd.x_label}, "
                  f"y: {fd.y_label}).", "",
                  "| claim (paper) | linkacq numbers | verdict |", "|---|---|---|"]
        for c in claims[n]:
            nums = c.numbers_text() + (f" — {c.detail}" if c.detail else "")
            lines.append(f"| {c.paper} | {nums.replace('|', '/')} | **{c.label}** |")
        lines.append("")
    lines += ["## Numbers quoted in the paper", "",
              "Tolerance: 2 % or half a unit of the last printed digit, whichever is larger.", "",
              "| quantity | paper | linkacq | verdict | source / erratum reading |",
              "|---|---|---|---|---|"]
    for x in quoted:
        unit = f" {x.unit}" if x.unit else ""
        src = x.source + (f"; {x.alt}" if x.alt else "")
        lines.append(f"| {x.quantity} | {x.paper:g}{unit} | {_fmt(x.value)}{unit} | "
                     f"**{x.verdict}** | {src} |")
    lines += ["", "## Runtime per figure", "", "| figure | build [s] | MC points |", "|---|---|---|"]
    for n in tables:
        lines.append(f"| {n} | {meta['figure_s'].get(str(n), 0):.1f} | "
                     f"{meta['figure_mc'].get(str(n), 0)} |")
    text = "\n".join(lines) + "\n"
    with open(os.path.join(out_dir, "report.md"), "w", encoding="utf-8") as fh:
        fh.write(text)
    return text


def run_all(out_dir, cfg: Config, figures: Iterable[int] | None = None, *,
            resume: bool = True) -> dict:
    """Build every figure's CSV, evaluate claims and numbers; return the run's metadata.

    The report itself is written by :func:`finish` (after the PNGs are rendered), from the CSVs.
    Finished points are appended to ``out_dir/points.jsonl``; with ``resume`` (default) the
    points already there are reused, so a long run can be stopped and restarted (or built a few
    figures at a time) without losing work; ``resume=False`` starts that file afresh.
    """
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
                mc_points=len(mc.cache), mc_trials=mc.total_trials, mc_elapsed_s=mc.elapsed_s,
                mc_resumed=mc.resumed, mc_elapsed_total_s=mc.elapsed_total_s,
                mc_errors=mc.errors, exact_s=mc.exact_s, executor=str(cfg.executor),
                build_s=time.perf_counter() - t0, figure_s=fig_s,
                figure_mc=fig_mc, workers=cfg.workers or os.cpu_count() or 1,
                cpu_count=os.cpu_count() or 1, machine=platform.machine() or "?",
                figures=list(figures or FIGURES))
    with open(os.path.join(out_dir, "meta.json"), "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=1)
    return meta


def finish(out_dir, meta: dict) -> tuple[str, dict]:
    """Read the CSVs back, evaluate claims and quoted numbers, write ``report.md``."""
    tables = {n: Table.from_csv(os.path.join(out_dir, f"fig{n}.csv")) for n in meta["figures"]}
    claims = {n: evaluate_claims(n, t) for n, t in tables.items()}
    quoted = quoted_numbers(tables)
    text = write_report(out_dir, tables, claims, quoted, meta)
    with open(os.path.join(out_dir, "meta.json"), "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=1)
    summary = {"claims": {str(n): [dict(key=c.key, verdict=c.verdict, label=c.label)
                              for c in cl]
                          for n, cl in claims.items()},
               "quoted": [dict(key=x.key, paper=x.paper, value=x.value, verdict=x.verdict)
                          for x in quoted]}
    with open(os.path.join(out_dir, "claims.json"), "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1, default=float)
    return text, summary
