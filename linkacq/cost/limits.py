"""Limits of one computation (arrays [MB], work [element operations]), their overrides, the
Estimate of a computation and CostError (see :mod:`linkacq.cost`)."""

from __future__ import annotations

import contextlib
import math
import os
import threading
from dataclasses import dataclass, field
from typing import Iterator

from ..scenario import ScenarioError



#: Default limit on the arrays of one computation [MB]: fits a 2 GB container.  The paper's
#: figures fit except the top of Fig. 10 (300 µrad/√Hz: NLPM at f_cut >= 1.4 Hz, HSM from
#: ~1.4 Hz; the NLPM 2-dof point at 2 Hz measured 0.85 GB peak RSS per block of 1000 trials,
#: estimated 1.24 GB), which need a raised limit (``LINKACQ_MAX_MEMORY_MB``).
DEFAULT_MAX_MEMORY_MB = 1200.0
#: Default limit on the work of one computation [element operations]: ~3 s on one core where
#: an estimate is tight (~30 ns per unit in the offset integral). Most estimates are looser:
#: `linkacq scales` measured 0.5–2 ns per estimated unit on the presets and on M1 / M2 variants
#: up to ~500 windows per passage (M2 with R_d = 135 µrad is refused at 1.5e8 units although it
#: takes 0.07 s); a higher default let a LIM power-law case through, so the cure is a tighter
#: estimate per regime, not a larger limit.
DEFAULT_MAX_WORK = 1e8
ENV_MAX_MEMORY = "LINKACQ_MAX_MEMORY_MB"
ENV_MAX_WORK = "LINKACQ_MAX_WORK"

_F8 = 8  # bytes per float64


class CostError(ScenarioError):
    """A computation refused because its estimated memory or work exceeds the limits."""


@dataclass(frozen=True)
class Limits:
    """Limits of one computation: arrays [MB] and work [element operations]."""

    max_memory_mb: float = DEFAULT_MAX_MEMORY_MB
    max_work: float = DEFAULT_MAX_WORK

    @property
    def max_bytes(self) -> float:
        return self.max_memory_mb * 1e6


_local = threading.local()


def _env_number(name: str, default: float) -> float:
    text = os.environ.get(name)
    if text is None or not text.strip():
        return default
    try:
        v = float(text)
    except ValueError:
        raise CostError(f"environment {name} = {text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise CostError(f"environment {name} = {text!r} is out of range: must be > 0")
    return v


def limits() -> Limits:
    """The limits in force: :func:`override` if active, else the environment, else defaults."""
    stack = getattr(_local, "stack", None)
    if stack:
        return stack[-1]
    return Limits(_env_number(ENV_MAX_MEMORY, DEFAULT_MAX_MEMORY_MB),
                  _env_number(ENV_MAX_WORK, DEFAULT_MAX_WORK))


@contextlib.contextmanager
def override(max_memory_mb: float | None = None, max_work: float | None = None) -> Iterator[Limits]:
    """Use other limits in this thread (None keeps the current one); ``math.inf`` = no limit."""
    cur = limits()
    new = Limits(cur.max_memory_mb if max_memory_mb is None else float(max_memory_mb),
                 cur.max_work if max_work is None else float(max_work))
    stack = getattr(_local, "stack", None)
    if stack is None:
        stack = _local.stack = []
    stack.append(new)
    try:
        yield new
    finally:
        stack.pop()


# --------------------------------------------------------------------------------------------
# estimates
# --------------------------------------------------------------------------------------------
@dataclass
class Estimate:
    """Estimated peak memory and work of one computation.

    ``sizes``: the counts that drive the cost, most important first, e.g.
    ``{"windows per passage": 40000, "tracks": 6}``; they are quoted in a refusal.
    """

    what: str
    bytes: float
    work: float
    sizes: dict = field(default_factory=dict)

    def fits(self, lim: Limits | None = None) -> bool:
        lim = lim or limits()
        return self.bytes <= lim.max_bytes and self.work <= lim.max_work

    def __add__(self, other: "Estimate") -> "Estimate":
        sizes = dict(self.sizes)
        for k, v in other.sizes.items():
            sizes[k] = max(v, sizes.get(k, v))
        return Estimate(other.what, max(self.bytes, other.bytes), self.work + other.work, sizes)

    def describe(self) -> str:
        return ", ".join(f"{_count(v)} {k}" for k, v in list(self.sizes.items())[:2])


def _count(v) -> str:
    v = float(v)
    if v < 1e7:
        return f"{v:,.0f}"
    return f"{v:.3g}"


def _big(x: float) -> float:
    """A float for sizes that may overflow an int (inf stays inf)."""
    try:
        return float(x)
    except OverflowError:
        return math.inf


