"""The claims of every figure (:data:`CLAIMS`): one function per figure, computed from its table."""

from __future__ import annotations

from typing import Callable

from .claims_mc import CLAIMS_MC
from .claims_model import CLAIMS_MODEL
from .table import Table
from .verdicts import Claim

__all__ = ["CLAIMS", "evaluate_claims"]

CLAIMS: dict[int, Callable[[Table], list[Claim]]] = {**CLAIMS_MODEL, **CLAIMS_MC}


def evaluate_claims(n: int, table: Table) -> list[Claim]:
    """Claims of figure ``n`` evaluated on ``table``; a failing claim function is reported as
    one inconclusive claim with key "error" (and :func:`linkacq.figures.report.failures`
    lists it)."""
    try:
        return CLAIMS[n](table)
    except Exception as exc:  # noqa: BLE001 - surfaced in the report, never hidden
        return [Claim(n, "error", "claim evaluation", "inconclusive", {},
                      f"{type(exc).__name__}: {exc}")]
