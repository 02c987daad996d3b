"""Sub-command ``time``: the acquisition-time distribution (:mod:`linkacq.acqtime`).

``linkacq time --preset M2 [--rescan restart|continue] [--reset-time S] [--max-scans N]
[--cdf] [--json]`` → P(acquired), mean, median and 95th percentile of the acquisition time,
the probability that one scan misses, and the idealised mean 2π σ_uc²/(γ D_t'); ``--cdf`` adds
P(acquired by t) on a grid (always in the JSON).
"""

from __future__ import annotations

from .. import acqtime
from ..cli import add_scenario_arguments, emit, scenario_from_args

__all__ = ["register"]

#: Units of the text output, by key.
UNITS = {"reset_time_s": "s", "scan_duration_s": "s", "mean_s": "s", "median_s": "s",
         "p95_s": "s", "first_scan_mean_s": "s", "ideal_mean_s": "s", "sigma_urad": "µrad",
         "detection_radius_urad": "µrad"}


def register(sub) -> None:
    p = sub.add_parser("time", help="acquisition time: P(acquired by t), mean, median, p95",
                       description="Distribution of the acquisition time of the spiral scan "
                                   "for a 2-D Gaussian target, with misses (Eq. 4 per passage, "
                                   "σ up to f_crit) and re-scans (--rescan, --reset-time, "
                                   "--max-scans). Deterministic quadrature, no random numbers.")
    add_scenario_arguments(p, acquisition_time=True)
    p.add_argument("--cdf", action="store_true", help="also print P(acquired by t) on a grid")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)


def _run(args) -> int:
    sc = scenario_from_args(args)
    result = acqtime.acquisition_time(sc).to_dict()
    if getattr(args, "json", False):
        emit(result, args)
        return 0
    lines = []
    for k, v in result.items():
        if k == "cdf":
            continue
        if v is None:
            text = "never reached (fewer targets are ever acquired)"
        elif isinstance(v, float):
            text = f"{v:.6g} {UNITS.get(k, '')}".rstrip()
        else:
            text = str(v)
        lines.append(f"{k:>22s}: {text}")
    if args.cdf:
        lines.append(f"{'t [s]':>14s}  P(acquired by t)")
        cdf = result["cdf"]
        for t, p in list(zip(cdf["t_s"], cdf["p"]))[:: max(1, len(cdf["t_s"]) // 40)]:
            lines.append(f"{t:14.6g}  {p:.6f}")
    emit(result, args, text="\n".join(lines))
    return 0
