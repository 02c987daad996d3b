"""Checks before computing: refuse with the parameter that drives the cost and the value that
would fit (see :mod:`linkacq.cost`); the CLI's --max-memory-mb / --max-work."""

from __future__ import annotations

import math
import os
from typing import Callable, Sequence

from ..scenario import Scenario, ScenarioError

from .limits import (
    CostError, DEFAULT_MAX_MEMORY_MB, DEFAULT_MAX_WORK, ENV_MAX_MEMORY, ENV_MAX_WORK,
    Estimate, Limits, _count, limits,
)
from .estimates import (
    _scenario_windows, analytic_estimate, mc_estimate, p_fail_estimate, scales_estimate,
    view_estimate,
)

# --------------------------------------------------------------------------------------------
# checks and the value that would fit
# --------------------------------------------------------------------------------------------
def _unit(name: str) -> str:
    p = Scenario.param[name]
    return getattr(p, "unit", "")


def _label(name: str) -> str:
    p = Scenario.param[name]
    sym = getattr(p, "symbol", "")
    return f"{name} ({sym})" if sym else name


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def fitting_value(estimator: Callable[[Scenario], Estimate], sc: Scenario, name: str,
                  lim: Limits | None = None, steps: int = 16,
                  deadline: float | None = None, scan_deadline: float | None = None
                  ) -> tuple[str, float] | None:
    """``(">=" or "<=", value)``: the value of scenario parameter ``name`` from which on (all
    other parameters kept) ``estimator(scenario)`` fits the limits; None where no valid value
    within the parameter's declared bounds fits.

    Solved on the estimate itself: from the current value, steps of ×10 (then ÷10) until a
    valid scenario fits, then bisection in log space between the last value that does not fit
    and the first that does.  The value is rounded (4 significant digits) towards the fitting
    side.  Past ``deadline`` (a :func:`time.monotonic` value) the bisection stops early: the
    value returned still fits, it is only less tight; past ``scan_deadline`` the search for a
    fitting value gives up (None).
    """
    import time

    lim = lim or limits()
    p = Scenario.param[name]
    lo, hi = p.bounds
    x0 = getattr(sc, name)
    if x0 is None or isinstance(x0, bool) or not float(x0) > 0:
        return None
    x0 = float(x0)

    def ok(x):
        try:
            return estimator(sc.replace(**{name: x})).fits(lim)
        except (ScenarioError, ValueError, ZeroDivisionError, OverflowError):
            return False  # a value the scenario refuses

    for factor, end, sign in ((10.0, hi, ">="), (0.1, lo, "<=")):
        if end is None or not end > 0:
            continue
        prev, x = x0, x0
        found = False
        while (x < end) if factor > 1 else (x > end):
            x = min(x * factor, end) if factor > 1 else max(x * factor, end)
            if scan_deadline is not None and time.monotonic() > scan_deadline:
                return None
            if ok(x):
                found = True
                break
            prev = x
        if not found:
            continue
        a, b = math.log(prev), math.log(x)  # a: does not fit, b: fits
        for _ in range(steps):
            if deadline is not None and time.monotonic() > deadline:
                break
            mid = 0.5 * (a + b)
            if ok(math.exp(mid)):
                b = mid
            else:
                a = mid
        v = _round_towards(math.exp(b), up=sign == ">=")
        if lo is not None:
            v = max(v, lo)
        if hi is not None:
            v = min(v, hi)
        return sign, v
    return None


def _round_towards(v: float, up: bool) -> float:
    if v == 0 or not math.isfinite(v):
        return v
    e = math.floor(math.log10(abs(v))) - 3
    q = 10.0 ** e
    return (math.ceil(v / q) if up else math.floor(v / q)) * q


def _limits_text(est: Estimate, lim: Limits) -> str:
    parts = []
    if est.bytes > lim.max_bytes:
        parts.append(f"{_mb(est.bytes)} of arrays (limit {_mb(lim.max_bytes)}, "
                     f"{ENV_MAX_MEMORY} or --max-memory-mb)")
    if est.work > lim.max_work:
        parts.append(f"{est.work:.3g} element operations (limit {lim.max_work:.3g}, "
                     f"{ENV_MAX_WORK} or --max-work)")
    return " and ".join(parts)


def _mb(b: float) -> str:
    if not math.isfinite(b):
        return "unbounded memory"
    if b >= 1e12:
        return f"{b / 1e12:.3g} TB"
    if b >= 1e9:
        return f"{b / 1e9:.3g} GB"
    return f"{b / 1e6:.4g} MB"


#: Time spent solving for the values that fit before a refusal is raised [s] (past it the
#: values are less tight, still fitting; further drivers are skipped).
SOLVE_SECONDS = 1.5


def check(est: Estimate, sc: Scenario | None = None,
          estimator: Callable[[Scenario], Estimate] | None = None,
          drivers: Sequence[str] = (), sizes_text: str | None = None) -> Estimate:
    """Return ``est`` if it fits the limits, else raise :class:`CostError`.

    With a scenario, an ``estimator(scenario) -> Estimate`` and the names of the scenario
    parameters that drive the cost (``drivers``, most important first), the message names the
    first one's value and quotes the value of each driver at which the computation would fit
    (:func:`fitting_value`), e.g. ``integration_time (T_int) = 0.0001 s gives 40,000 windows
    per passage, ...: fits with integration_time (T_int) >= 0.00213 s``.
    """
    lim = limits()
    if est.fits(lim):
        return est
    import time

    desc = sizes_text or est.describe()
    fits, named = [], None
    deadline = time.monotonic() + SOLVE_SECONDS
    if sc is not None and estimator is not None:
        for name in drivers:
            if fits and time.monotonic() > deadline:
                break
            # the first driver is always solved; the others only while time is left
            v = fitting_value(estimator, sc, name, lim, deadline=deadline,
                              scan_deadline=deadline if fits else None)
            if v is not None:
                named = named or name
                fits.append(f"{_label(name)} {v[0]} {_fmt(v[1])} {_unit(name)}".rstrip())
    named = named or (drivers[0] if sc is not None and drivers else None)
    if named is not None and getattr(sc, named) is not None:
        head = f"{_label(named)} = {_fmt(float(getattr(sc, named)))} {_unit(named)} gives {desc}"
    else:
        head = f"{est.what}: {desc}" if desc else f"{est.what} is too costly"
    msg = f"{head.replace('  ', ' ')}; {est.what} would need {_limits_text(est, lim)}"
    if fits:
        msg += ": fits with " + " or ".join(fits)
    elif sc is not None and drivers:
        msg += ": no single change of " + ", ".join(drivers) + " within its bounds fits"
    raise CostError(msg)


def check_points(n: int, what: str, flag: str, per_point: Estimate | None = None,
                 bytes_per_point: float = 0.0) -> None:
    """Refuse ``n`` points (sweep values, σ values, windows) whose total cost exceeds the
    limits; the message gives the most points that fit."""
    lim = limits()
    pb = bytes_per_point + (per_point.bytes if per_point is not None else 0.0)
    pw = per_point.work if per_point is not None else 0.0
    total = Estimate(what, n * pb, n * pw, {})
    if total.fits(lim):
        return
    most = math.inf
    if pb > 0:
        most = min(most, lim.max_bytes / pb)
    if pw > 0:
        most = min(most, lim.max_work / pw)
    most = int(max(0, math.floor(most)))
    raise CostError(f"{flag} = {n:,} {what} would need {_limits_text(total, lim)}: at most "
                    f"{most:,} fit")


# --- the checks each entry point calls -------------------------------------------------------
_ANALYTIC_DRIVERS = ("integration_time", "scan_speed", "detection_radius")
_MC_DRIVERS_BY_SIZE = {
    "windows per passage": ("integration_time", "scan_speed", "detection_radius"),
    "jitter lattice points per trial": ("sigma_uc", "scan_radius", "f_cut", "f_high",
                                        "scan_speed"),
    "samples per trial": ("scan_speed", "f_cut", "f_rolloff", "f_high", "detection_radius"),
    "Simpson nodes per trial": ("integration_time", "scan_speed", "f_cut", "f_high"),
    "windows per trial": ("integration_time", "scan_speed"),
    "window means per draw": ("integration_time", "scan_radius", "sigma_uc"),
}


def check_p_fail(n_sigma: int, radii_count: int, n_distinct: int | None, n_tracks: int,
                 pitch: float = 1.0, radii=None, n_positive: float | None = None) -> Estimate:
    """Check :func:`linkacq.analytic.p_fail` by its array sizes (no scenario at hand).

    ``radii``: the window radii themselves (their distinct positive values are counted),
    else ``n_distinct`` of ``radii_count`` are distinct."""
    distinct = None
    if radii is not None:
        import numpy as np

        r = np.asarray(radii, float)
        r = r[r > 0.0]
        if r.size <= 1_000_000:
            distinct = np.unique(r)
            n_distinct = distinct.size
        else:
            n_distinct = -(-r.size // 2)
    if distinct is not None:
        n_positive = r.size
    est = p_fail_estimate(n_sigma, radii_count, n_distinct or 1, n_tracks, pitch, distinct,
                          n_positive=n_positive)
    lim = limits()
    if est.fits(lim):
        return est
    raise CostError(f"analytic P_fail with {est.describe()} would need "
                    f"{_limits_text(est, lim)}: use fewer σ values or windows")


def check_analytic(sc: Scenario, n_sigma: int = 1, sigma_max: float | None = None,
                   n_windows: int = 1, windows_flag: str | None = None) -> Estimate:
    """Check :func:`linkacq.analytic.scenario_p_fail` (``n_windows`` from ``--windows``)."""
    est = analytic_estimate(sc, n_sigma, sigma_max, n_windows)
    if est.fits():
        return est
    auto = n_windows > 1 and n_windows == _scenario_windows(sc)[0]
    if n_windows > 1 and not auto:
        # an explicit window count: the most that fit
        lim = limits()
        lo, hi = 1, int(min(n_windows, 2**62))
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if analytic_estimate(sc, n_sigma, sigma_max, mid).fits(lim):
                lo = mid
            else:
                hi = mid
        flag = windows_flag or "n_windows"
        raise CostError(f"{flag} = {n_windows:,} windows would need {_limits_text(est, lim)}: "
                        f"at most {lo:,} windows fit")
    if n_sigma > 1 and analytic_estimate(sc, 1, sigma_max, n_windows).fits():
        check_points(n_sigma, "σ values", "--sigma", analytic_estimate(sc, 1, sigma_max,
                                                                        n_windows))
    return check(est, sc, lambda s: analytic_estimate(s, n_sigma, sigma_max,
                                                      _scenario_windows(s)[0] if auto
                                                      else n_windows),
                 _ANALYTIC_DRIVERS)


def check_scales(sc: Scenario) -> Estimate:
    """Check :func:`linkacq.analytic.scales` (and the tolerance solvers) for a scenario."""
    est = scales_estimate(sc)
    return check(est, sc, scales_estimate, _ANALYTIC_DRIVERS)


def _mc_drivers(sc: Scenario, est: Estimate) -> list[str]:
    """The scenario parameters behind the largest size of a Monte Carlo estimate."""
    order = []
    # the size whose growth matters: the first of these present and not small
    for key in ("windows per passage", "window means per draw", "jitter lattice points per trial",
                "samples per trial", "Simpson nodes per trial", "windows per trial"):
        if key in est.sizes and (key != "windows per passage" or est.what == "Monte Carlo plan"):
            order.append(key)
    names: list[str] = []
    shape = sc.psd_shape
    relevant = {"f_cut": shape == "blwgn", "f_rolloff": shape == "lorentz",
                "f_high": shape == "powerlaw", "scan_radius": True}
    lattice = est.sizes.get("jitter lattice points per trial", 0.0)
    samples = max(est.sizes.get("samples per trial", 0.0),
                  est.sizes.get("Simpson nodes per trial", 0.0))
    if lattice > samples and "jitter lattice points per trial" in order:
        order.remove("jitter lattice points per trial")
        order.insert(0, "jitter lattice points per trial")
    for key in order:
        for n in _MC_DRIVERS_BY_SIZE[key]:
            if relevant.get(n, True) and n not in names:
                if n == "scan_radius" and sc.scan_radius is None:
                    continue
                names.append(n)
    return names[:3]


def check_mc(sc: Scenario, trials: int = 1000, estimator: str = "plain") -> Estimate:
    """Check one Monte Carlo block of ``trials`` (at most BLOCK_TRIALS) of a scenario."""
    est = mc_estimate(sc, trials, estimator)
    if est.fits():
        return est
    acf = est.sizes.get("autocovariance pieces × lags", 0.0)
    if acf > 0.5 * est.work and sc.psd_shape == "table" and sc.psd_table:
        # the sampler's FFT autocovariance (spectra.lattice) needs a frequency grid finer than
        # the spectrum's lowest features over its whole band; too wide a band falls back to
        # one sum over the linear pieces per lag (a power law: the generic message, f_high)
        lim = limits()
        f = [r[0] for r in sc.psd_table]
        what = (f"psd_table = {len(f):,} rows from {min(f):g} to {max(f):g} Hz",
                "raise its lowest non-zero frequency or cut its top")
        raise CostError(
            f"{what[0]}: too wide a band for the jitter sampler's FFT autocovariance (about 1e5 "
            f"between the lowest spectral feature and the band edge); its piece sums would need "
            f"{_count(acf)} piece-lag sums ({_count(est.work)} element operations in all, limit "
            f"{lim.max_work:.3g}, {ENV_MAX_WORK} or --max-work): {what[1]}")
    drivers = _mc_drivers(sc, est)
    return check(est, sc, lambda s: mc_estimate(s, trials, estimator), drivers)


def check_view(view: str, sc: Scenario) -> Estimate:
    """Check one dashboard view (app/curves.py) before computing it."""
    est = view_estimate(view, sc)
    if est.fits():
        return est
    return check(est, sc, lambda s: view_estimate(view, s), _ANALYTIC_DRIVERS)


#: Memory kept per sweep point while a sweep runs (its scenario and its row) [bytes], measured
#: with tracemalloc on M1 (~25 kB per point) and rounded up.
SWEEP_POINT_BYTES = 40_000.0


def check_sweep(n_points: int, flag: str = "points") -> None:
    """Refuse a sweep of more points than fit the memory limit (before the values exist)."""
    check_points(int(n_points), "sweep points", flag, bytes_per_point=SWEEP_POINT_BYTES)


# --- CLI -----------------------------------------------------------------------------------------
def add_arguments(parser) -> None:
    """``--max-memory-mb`` and ``--max-work`` on a sub-command."""
    g = parser.add_argument_group("cost limits (refuse a computation estimated above them)")
    g.add_argument("--max-memory-mb", type=float, default=None, metavar="MB",
                   help=f"arrays of one computation [MB] (default {ENV_MAX_MEMORY} or "
                        f"{DEFAULT_MAX_MEMORY_MB:g})")
    g.add_argument("--max-work", type=float, default=None, metavar="OPS",
                   help=f"element operations of one computation (default {ENV_MAX_WORK} or "
                        f"{DEFAULT_MAX_WORK:g}; a few seconds)")


def apply_arguments(args) -> None:
    """Put ``--max-memory-mb`` / ``--max-work`` into the environment (worker processes inherit
    it); CostError for a value <= 0 or not finite."""
    for flag, attr, env in (("--max-memory-mb", "max_memory_mb", ENV_MAX_MEMORY),
                            ("--max-work", "max_work", ENV_MAX_WORK)):
        v = getattr(args, attr, None)
        if v is None:
            continue
        if not (math.isfinite(v) and v > 0):
            raise CostError(f"{flag} = {v:g} is out of range: must be a finite number > 0")
        os.environ[env] = repr(float(v))
