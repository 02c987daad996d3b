"""The integration windows of one passage: J per side and their radii R_d(n) (Eq. 2).

The one definition of J = max(1, round(T_pass/(2 T_int))) (docs/conventions.md, LIM)
and of a scenario's window radii, used by the analytic model, every simulator, the
cost model and the dashboard.
"""

from __future__ import annotations

import math

import numpy as np

from .energy import critical_energy, operating_radius, scenario_e_crit, window_detection_radius
from .timescales import passage_time

__all__ = [
    "n_windows_in_passage",
    "paired_window_radii",
    "scenario_window_radii",
    "scenario_windows_per_side",
    "window_radii",
    "window_radii_for_passage",
    "windows_per_side",
]


def window_radii(detection_radius, waist, scan_speed, integration_time, n_windows, e_crit=None):
    """Radii R_d(1), …, R_d(n_windows) of consecutive windows from closest approach (Eq. 2).

    Parameters
    ----------
    detection_radius : float
        R_d [µrad]; with ``e_crit=None`` it defines ``E_crit`` at ``integration_time``
        (fixed-R_d mode, so that ``R_d(1) = R_d``).
    waist : float
        w [µrad].
    scan_speed : float
        γ [µrad/s].
    integration_time : float
        T_int [s].
    n_windows : int
        Number of windows, ``>= 1``.
    e_crit : float, optional
        Critical energy to use instead (fixed-E_crit mode).

    Returns
    -------
    ndarray
        ``n_windows`` radii [µrad] (0.0 for windows that cannot detect).
    """
    from .. import cost

    cost.check(cost.window_radii_estimate(int(n_windows)))
    if e_crit is None:
        e_crit = critical_energy(detection_radius, waist, scan_speed, integration_time)
    n = np.arange(1, int(n_windows) + 1)
    return np.atleast_1d(window_detection_radius(n, e_crit, waist, scan_speed, integration_time))


def paired_window_radii(radii_one_side, n_windows):
    """Window radii in pairs around closest approach: R(1), R(1), R(2), R(2), ….

    The LIM convention (docs/conventions.md): windows are aligned to the closest-approach instant,
    the two touching it have radius R_d(1), the next pair R_d(2), and so on.  For an odd
    ``n_windows = 2J + 1`` the extra window is one more R_d(J+1) on one side (the windows
    are then J on one side of closest approach and J+1 on the other).

    Parameters
    ----------
    radii_one_side : array_like
        R_d(1), R_d(2), … [µrad]; at least ``ceil(n_windows/2)`` of them.
    n_windows : int
        Total number of windows, ``>= 1``.

    Returns
    -------
    ndarray
        ``n_windows`` radii [µrad].
    """
    r = np.asarray(radii_one_side, dtype=float)
    n_windows = int(n_windows)
    need = (n_windows + 1) // 2
    if r.size < need:
        raise ValueError(f"need {need} one-sided radii for {n_windows} windows, got {r.size}")
    return np.repeat(r[:need], 2)[:n_windows]


def window_radii_for_passage(detection_radius, n_windows):
    """One-sided radii R_d(1..ceil(n/2)) for windows tiling the passage, w = R_d (Sec. 4.2).

    ``n_windows`` windows of length ``y_int = 2 R_d / n_windows`` cover ``T_pass = 2R_d/γ``;
    E_crit is the fixed-R_d one for that y_int.  Independent of γ (only y_int = γ T_int
    enters Eq. 2).
    """
    rd = float(detection_radius)
    n_windows = int(n_windows)
    y_int = 2.0 * rd / n_windows
    return window_radii(rd, rd, 1.0, y_int, (n_windows + 1) // 2)


def windows_per_side(detection_radius, scan_speed, integration_time):
    """Windows on each side of closest approach, ``J = max(1, round(T_pass/(2 T_int)))``.

    The one definition of J (docs/conventions.md, LIM: windows aligned to the closest-approach
    instant, J on each side), used by the analytic model, the Monte Carlo engine, the rare-event
    estimator, the reference simulator, the cost model and the dashboard.  ``round`` is
    Python's (half to even).  Pass the operating radius R_d(1) at T_int
    (:func:`scenario_windows_per_side` does so for a scenario).  M1 (T_pass = 4 s): J = 2 at
    T_int = 1 s, 1 at 2 s.  Returns ``math.inf`` where T_pass/T_int overflows a float.
    """
    ratio = float(passage_time(detection_radius, scan_speed)) / (2.0 * float(integration_time))
    if not ratio < 1e300:  # no window count a caller could allocate; cost.py reports it
        return math.inf
    return max(1, int(round(ratio)))


def n_windows_in_passage(detection_radius, scan_speed, integration_time):
    """Number of windows during a passage, ``2 J`` (:func:`windows_per_side`)."""
    return 2 * windows_per_side(detection_radius, scan_speed, integration_time)


def scenario_windows_per_side(scenario) -> int:
    """J of a scenario (:func:`windows_per_side` at the operating radius R_d(1) at T_int)."""
    return windows_per_side(operating_radius(scenario), scenario.scan_speed,
                            scenario.integration_time)


def scenario_window_radii(scenario, n_per_side=None):
    """R_d(1), …, R_d(n) [µrad] of a scenario's windows after closest approach (Eq. 2).

    With the scenario's E_crit (:func:`scenario_e_crit`, so fixed-E_crit mode included);
    ``n_per_side`` defaults to J (:func:`scenario_windows_per_side`).  0.0 for windows that
    cannot detect.  :func:`paired_window_radii` lays them out on both sides.
    """
    n = scenario_windows_per_side(scenario) if n_per_side is None else n_per_side
    return window_radii(scenario.detection_radius, scenario.waist, scenario.scan_speed,
                        scenario.integration_time, n, e_crit=scenario_e_crit(scenario))
