"""Former home of the Monte Carlo engine, kept as a thin re-export of its public API.

The engine is the package :mod:`linkacq.mc` (plan, passages, one module per detection model,
engine, results; see its docstring), and executors, seeding and BLAS limits are in
:mod:`linkacq.runtime`.  ``from linkacq import montecarlo`` keeps working for external code,
docs and stored ``module:function`` paths (``linkacq.montecarlo:run``); code inside linkacq,
app, tests, benchmarks and scripts imports the new modules.
"""

from .mc import (BLOCK_TRIALS, HIST_BINS, RAW_TIMES_MAX_TRIALS, STREAM_VERSION, TAIL_SIGMA,
                 BlockCounts, EngineOptions, MCResult, run, simulate_block, wilson_interval)
from .runtime import (FuturesExecutor, ProcessExecutor, SerialExecutor, deterministic_blas,
                      resolve_executor, watch_parent)

__all__ = [
    "BLOCK_TRIALS",
    "HIST_BINS",
    "RAW_TIMES_MAX_TRIALS",
    "TAIL_SIGMA",
    "BlockCounts",
    "EngineOptions",
    "FuturesExecutor",
    "MCResult",
    "ProcessExecutor",
    "STREAM_VERSION",
    "SerialExecutor",
    "deterministic_blas",
    "resolve_executor",
    "run",
    "simulate_block",
    "watch_parent",
    "wilson_interval",
]
