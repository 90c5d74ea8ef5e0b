"""What binary and ring statistics share: the minimum arm size, the "insufficient" label, the
one `Comparison` result type and Holm's adjustment (a table's family mixes both kinds).

Nothing here imports `binary` or `rings`, so the three modules form no cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MIN_N = 5
"""Arms with fewer trials than this get no p-value: too little data for a meaningful test."""


def insufficient(min_n: int = MIN_N) -> str:
    """The ``test`` label of a cell that gets no p-value."""
    return f"insufficient trials (n<{min_n})"


@dataclass(frozen=True)
class Comparison:
    """Compared policy vs baseline: the difference (rate or mean score) with its interval and
    a p-value; ``test`` names the test that gave it (or why there is none)."""

    diff: float
    diff_ci_low: float
    diff_ci_high: float
    p_value: float | None
    test: str


def check_counts(k: int, n: int) -> None:
    if not (0 <= k <= n):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")


def holm(p_values: list[float | None]) -> list[float | None]:
    """Holm step-down adjustment over the non-None p-values; None (and nan) pass through.

    The family is exactly the non-None entries, so callers decide (and report) what it covers.
    """
    idx = [i for i, p in enumerate(p_values) if p is not None and not math.isnan(p)]
    out: list[float | None] = [None] * len(p_values)
    if not idx:
        return out
    for i in idx:
        if not 0.0 <= p_values[i] <= 1.0:  # type: ignore[operator]  # idx: the non-None ones
            raise ValueError(f"p-value out of [0, 1]: {p_values[i]}")
    # Holm (1979), "A simple sequentially rejective multiple test procedure": the j-th
    # smallest of m p-values is multiplied by m - j + 1, made monotone by a running maximum and
    # capped at 1. statsmodels' `multipletests(method="holm")` computes the same numbers (the
    # tests compare the two) but calls gc.collect() on every call, a full collection of every
    # object the report holds; this is the same arithmetic without that side effect.
    order = sorted(idx, key=lambda i: p_values[i])  # type: ignore[arg-type, return-value]
    m, running = len(order), 0.0
    for j, i in enumerate(order):
        running = max(running, (m - j) * p_values[i])  # type: ignore[operator]  # idx: non-None
        out[i] = min(1.0, running)
    return out
