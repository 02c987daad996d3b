"""Small numeric helpers shared by the analytic modules."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_SQRT2 = math.sqrt(2.0)

_SQRT_HALF_PI = math.sqrt(0.5 * math.pi)


def _positive(name: str, value: Any, unit: str, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number ({unit})") from None
    ok = v >= 0.0 if allow_zero else v > 0.0
    if not (math.isfinite(v) and ok):
        rng = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} = {v:g} {unit} is out of range: must be finite and {rng} {unit}")
    return v


def _out(x: np.ndarray) -> Any:
    x = np.asarray(x)
    return float(x) if x.ndim == 0 else x
