"""Share-link state and exports (no GUI import, unit-tested without a browser).

A share link's query holds the scenario as ``Scenario.to_spec()`` (parameters that differ from
the defaults, one query field each, lists as JSON), plus ``view`` (visible tab) and ``seed``
(Monte Carlo seed)::

    ?scan_speed=100&model=lim&view=gamma&seed=7

:func:`parse_query` turns such a query back into a state; a bad field produces a readable
message naming it, and only that field falls back to its default.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from urllib.parse import urlencode

from linkacq.scenario import (PRESETS, Choice, Count, Quantity, Scenario, ScenarioError,
                              parameter_names)

from .curves import VIEWS, ViewData

#: Query fields that are not scenario parameters.
APP_FIELDS = ("view", "seed", "preset")
DEFAULT_VIEW = "rms"
DEFAULT_SEED = 1
MAX_SEED = 2**53 - 1  # exact in the browser (JS numbers)


@dataclass
class AppState:
    """What a share link restores."""

    scenario: Scenario = field(default_factory=Scenario)
    view: str = DEFAULT_VIEW
    seed: int = DEFAULT_SEED
    errors: list[str] = field(default_factory=list)


def _one(v):
    """session_args give lists of bytes; location.query_params give str / parsed values."""
    if isinstance(v, (list, tuple)):
        v = v[-1] if v else ""
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    return v


def _coerce(name: str, text):
    """Text of a query field → the parameter's Python value (raises ValueError with a reason)."""
    p = Scenario.param[name]
    if not isinstance(text, str):
        return float(text) if isinstance(p, Quantity) and isinstance(text, int) else text
    t = text.strip()
    if isinstance(p, Quantity):
        if t.lower() in ("", "none", "null", "auto"):
            if p.allow_None:
                return None
            raise ValueError("a number is required")
        try:
            return float(t)
        except ValueError:
            raise ValueError(f"{t!r} is not a number") from None
    if isinstance(p, Count):
        try:
            return int(t)
        except ValueError:
            raise ValueError(f"{t!r} is not an integer") from None
    if isinstance(p, Choice):
        for o in p.objects:
            if str(o) == t:
                return o
        raise ValueError(f"{t!r} is not one of " + ", ".join(str(o) for o in p.objects))
    try:
        return json.loads(t)
    except json.JSONDecodeError:
        raise ValueError("is not valid JSON") from None


def _label(name: str) -> str:
    p = Scenario.param[name]
    unit = getattr(p, "unit", "")
    return f"{name} ({p.label}{', ' + unit if unit else ''})"


def parse_query(args: dict) -> AppState:
    """A share-link query → state; bad fields are reported and left at their defaults.

    Parameters
    ----------
    args : dict
        ``{field: value}``; values may be str, bytes or lists of them (``pn.state.session_args``).
    """
    q = {str(k): _one(v) for k, v in (args or {}).items()}
    errors: list[str] = []
    values: dict = {}
    if "preset" in q:
        key = next((k for k in PRESETS if k.lower() == str(q["preset"]).lower()), None)
        if key is None:
            errors.append(f"preset = {q['preset']!r} is unknown: choose one of {', '.join(PRESETS)}"
                          " — using the defaults")
        else:
            values.update(PRESETS[key])
    names = set(parameter_names())
    candidates = {}
    for k, v in q.items():
        if k in APP_FIELDS:
            continue
        if k not in names:
            errors.append(f"{k!r} is not a scenario parameter — ignored")
            continue
        try:
            candidates[k] = _coerce(k, v)
        except ValueError as exc:
            errors.append(f"{_label(k)} = {v!r}: {exc} — using the default")
    # apply one field at a time so that each bad value is named and only it is dropped
    base = Scenario(**values) if _valid(values) else Scenario()
    current = {n: getattr(base, n) for n in parameter_names()}
    if _valid(dict(current, **candidates)):
        current.update(candidates)
        candidates = {}
    # passes until nothing more applies: coupled fields (psd_shape=table + psd_table) go in
    # once their partner is in
    failed: dict = {}
    while candidates:
        progress = False
        failed = {}
        for k, v in candidates.items():
            trial = dict(current, **{k: v})
            try:
                Scenario(**trial)
            except (ScenarioError, ValueError, TypeError) as exc:
                failed[k] = (v, exc)
                continue
            current, progress = trial, True
        if not progress:
            break
        candidates = {k: v for k, (v, _) in failed.items()}
    for k, (v, exc) in failed.items():
        errors.append(f"{exc} — using {k} = {_fmt(current[k])}")
    scenario = Scenario(**current)
    view = str(q.get("view", DEFAULT_VIEW))
    if view not in VIEWS:
        errors.append(f"view = {view!r} is unknown: choose one of {', '.join(VIEWS)} — showing "
                      f"{DEFAULT_VIEW!r}")
        view = DEFAULT_VIEW
    seed = DEFAULT_SEED
    if "seed" in q:
        try:
            seed = int(str(q["seed"]).strip())
            if not 0 <= seed <= MAX_SEED:
                raise ValueError
        except ValueError:
            errors.append(f"seed = {q['seed']!r} must be an integer between 0 and {MAX_SEED} — "
                          f"using {DEFAULT_SEED}")
            seed = DEFAULT_SEED
    return AppState(scenario, view, seed, errors)


def _valid(values: dict) -> bool:
    try:
        Scenario(**values)
        return True
    except (ScenarioError, ValueError, TypeError):
        return False


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else repr(v)


def _query_value(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, float):
        return repr(v)  # shortest round-tripping text
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


def to_query(scenario: Scenario, view: str = DEFAULT_VIEW, seed: int = DEFAULT_SEED) -> dict:
    """The query fields of a share link (scenario diff from defaults, view, seed)."""
    q = {k: _query_value(v) for k, v in scenario.to_spec().items()}
    if view != DEFAULT_VIEW:
        q["view"] = view
    if seed != DEFAULT_SEED:
        q["seed"] = str(int(seed))
    return q


def to_search(scenario: Scenario, view: str = DEFAULT_VIEW, seed: int = DEFAULT_SEED) -> str:
    """``?a=1&b=2`` (or ``""``) for ``pn.state.location.search``."""
    q = to_query(scenario, view, seed)
    return "?" + urlencode(q) if q else ""


def scenario_json(scenario: Scenario) -> str:
    """The scenario file that ``linkacq mc --scenario FILE`` accepts (= to_spec())."""
    return json.dumps(scenario.to_spec(), indent=2, sort_keys=True) + "\n"


# --------------------------------------------------------------------------------------------
# CSV export of the visible view
# --------------------------------------------------------------------------------------------
CSV_COLUMNS = ["view", "series", "kind", "x_name", "x", "y_name", "y", "ci95_low", "ci95_high",
               "trials", "failures", "outside_scan"]


def _num(v):
    v = float(v)
    return repr(v) if math.isfinite(v) else ""


def export_csv(vd: ViewData, mc_points: list[dict] | None = None) -> str:
    """Every curve, mark and Monte Carlo point of one view as CSV (one row per point).

    Columns: ``view, series, kind (curve|mark|point|mc), x_name, x, y_name, y, ci95_low,
    ci95_high, trials, failures, outside_scan``; units are in ``x_name`` / ``y_name``; empty
    cells where a column does not apply (a non-finite analytic value is written empty too).
    As in ``linkacq sweep``'s CSV, a Monte Carlo ``y`` is failures / (trials − outside_scan).
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    xn, yn = vd.x_label, vd.y_label
    for name, (x, y) in vd.curves.items():
        for xi, yi in zip(x, y):
            w.writerow([vd.view, name, "curve", xn, _num(xi), yn, _num(yi), "", "", "", "", ""])
    if "acf" in vd.extra:
        tau, rho = vd.extra["acf"]
        for xi, yi in zip(tau, rho):
            w.writerow([vd.view, "autocorrelation", "curve", "lag τ [s]", _num(xi), "ρ(τ)",
                        _num(yi), "", "", "", "", ""])
    for name, xv in vd.vlines.items():
        w.writerow([vd.view, name, "mark", xn, _num(xv), "", "", "", "", "", "", ""])
    for name, yv in vd.hlines.items():
        w.writerow([vd.view, name, "mark", "", "", yn, _num(yv), "", "", "", "", ""])
    for name, (xv, yv) in vd.points.items():
        w.writerow([vd.view, name, "point", xn, _num(xv), yn, _num(yv), "", "", "", "", ""])
    for p in mc_points or []:
        w.writerow([vd.view, "Monte Carlo", "mc", xn, _num(p["x"]), yn, _num(p["p_fail"]),
                    _num(p["ci_low"]), _num(p["ci_high"]), int(p["trials"]), int(p["failures"]),
                    int(p.get("outside", 0))])
    return buf.getvalue()
