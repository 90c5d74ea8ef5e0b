"""Sim-assisted (PPI++) estimates for `report --sim-twin CAMPAIGN`.

Why: the sim twin runs the same cells and initial conditions, so each real trial has a cheap
prediction, and the twin's other trials of the cell are unlabelled predictions; PPI++
(stats.ppi) tightens each real success rate and difference with them.  These rows sit
beside the classic intervals and are labelled exploratory: the primary test stays the
pre-registered one.

Pairing: per cell, policy and initial condition, the real trials and the twin's trials are
matched in execution order; the twin trials left over are the unlabelled set.  A real trial
with no twin trial of its initial condition leaves the cell without a row (and a note): PPI
needs a prediction for every labelled trial.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.stats.ppi import MIN_PPI_N, PPIEstimate, ppi_difference, ppi_mean

LABEL = "sim-assisted (PPI++), exploratory"


@dataclass(frozen=True)
class SimAssistedRow:
    task: str
    condition: str | None
    level: str | None
    policy: str  # one policy, or "A - B" for a difference against the baseline
    estimate: float
    ci_low: float
    ci_high: float
    classic_ci_low: float
    classic_ci_high: float
    effective_trials: float
    twin_campaign: int
    n: int
    label: str = LABEL

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _key(t: Any) -> tuple[CellKey, str]:
    return CellKey.of(t), t.policy


def _pairs(real: list[Any], twin: list[Any]) -> tuple[list[float], list[float], list[float]] | None:
    """(y, f, unlabelled f) for one cell and policy; None if a real trial has no twin."""
    by_ic: dict[int, list[float]] = defaultdict(list)
    for t in twin:
        by_ic[t.initial_index].append(float(t.success))
    y, f = [], []
    for t in real:
        pool = by_ic.get(t.initial_index)
        if not pool:
            return None
        y.append(float(t.success))
        f.append(pool.pop(0))
    rest = [v for vals in by_ic.values() for v in vals]
    return y, f, rest


def _newcombe(p1: float, ci1: tuple[float, float], p2: float, ci2: tuple[float, float]):
    """Newcombe's hybrid score interval for p1 − p2 from the two Wilson intervals (the
    classic counterpart of the PPI difference; Newcombe, Stat. Med. 1998, method 10)."""
    d = p1 - p2
    lo = d - ((p1 - ci1[0]) ** 2 + (ci2[1] - p2) ** 2) ** 0.5
    hi = d + ((ci1[1] - p1) ** 2 + (p2 - ci2[0]) ** 2) ** 0.5
    return lo, hi


def sim_assisted_rows(
    real: Iterable[Any], twin: Iterable[Any], *, twin_campaign: int, baseline: str
) -> tuple[list[SimAssistedRow], list[str]]:
    """Rows per (cell, policy) and per (cell, policy − baseline), and notes on cells left out."""
    from evo0_eval.stats.binary import wilson

    real_by: dict[tuple[CellKey, str], list[Any]] = defaultdict(list)
    twin_by: dict[tuple[CellKey, str], list[Any]] = defaultdict(list)
    for t in real:
        if t.success is not None:
            real_by[_key(t)].append(t)
    for t in twin:
        if t.success is not None:
            twin_by[_key(t)].append(t)
    rows: list[SimAssistedRow] = []
    notes: list[str] = []
    ests: dict[tuple[CellKey, str], tuple[PPIEstimate, tuple[float, float]]] = {}
    for (cell, policy), trials in real_by.items():
        where = "/".join(x for x in cell if x) + f" {policy}"
        data = _pairs(trials, twin_by.get((cell, policy), []))
        if data is None or len(data[0]) < MIN_PPI_N or not data[2]:
            notes.append(
                f"{LABEL}: {where}: no twin trial for every real trial's initial "
                f"condition (or too few trials); no sim-assisted estimate"
            )
            continue
        e = ppi_mean(*data)
        ci = wilson(int(sum(data[0])), len(data[0]))
        ests[(cell, policy)] = (e, ci)
        rows.append(_row(cell, policy, e, ci, twin_campaign))
    for (cell, policy), (e, ci) in ests.items():
        base = ests.get((cell, baseline))
        if policy == baseline or base is None:
            continue
        d = ppi_difference(e, base[0])
        classic = _newcombe(e.classic_estimate, ci, base[0].classic_estimate, base[1])
        rows.append(_row(cell, f"{policy} - {baseline}", d, classic, twin_campaign))
    return rows, notes


def _row(cell: CellKey, policy: str, e: PPIEstimate, ci: tuple[float, float], twin: int):
    return SimAssistedRow(
        cell.task,
        cell.condition,
        cell.level,
        policy,
        e.estimate,
        e.ci_low,
        e.ci_high,
        ci[0],
        ci[1],
        e.effective_trials,
        twin,
        e.n,
    )


def note_lines(rows: list[SimAssistedRow]) -> list[str]:
    """One line per row for the text formats."""
    out = []
    for r in rows:
        cell = "/".join(x for x in (r.task, r.condition, r.level) if x)
        out.append(
            f"{LABEL} (twin campaign {r.twin_campaign}): {cell} {r.policy}: "
            f"{r.estimate:.3f} [{r.ci_low:.3f}, {r.ci_high:.3f}] vs classic "
            f"[{r.classic_ci_low:.3f}, {r.classic_ci_high:.3f}], worth "
            f"{r.effective_trials:.1f} real trials (n = {r.n})"
        )
    return out
