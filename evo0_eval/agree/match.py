"""Sim ↔ real agreement of two sets of success counts (`evo0-eval agree`).

Each side is a mapping (task, condition, level, policy) -> (successes, trials): a campaign's
counts as `store.reads.queries` returns them, or a published reference table (`--real evo0-paper`).
Cells are matched by task/condition/level and policy; whatever one side has and the other
lacks is listed, never silently dropped. Per matched cell: sim − real with its Newcombe
interval. Per task: each policy's success rate over the task's matched cells (Σk/Σn), and the
rank agreement of those rates (`agree.metrics`); pooled: the same over every matched cell.
Pure computation: no session, no SQL.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from evo0_eval.agree.metrics import RankAgreement, rank_agreement

if TYPE_CHECKING:
    from evo0_eval.store.reads.counts import CellCounts

CellPolicy = tuple[str, str | None, str | None, str]  # task, condition, level, policy
Counts = Mapping[CellPolicy, tuple[int, int]]  # -> (successes, trials)


@dataclass(frozen=True)
class CellDiff:
    task: str
    condition: str | None
    level: str | None
    policy: str
    sim_k: int
    sim_n: int
    real_k: int
    real_n: int
    diff_ci: tuple[float, float]

    @property
    def sim(self) -> float:
        return self.sim_k / self.sim_n

    @property
    def real(self) -> float:
        return self.real_k / self.real_n

    def to_dict(self) -> dict:
        return {
            "task": self.task,
            "condition": self.condition,
            "level": self.level,
            "policy": self.policy,
            "sim": self.sim,
            "real": self.real,
            "diff": self.sim - self.real,
            "diff_ci_low": self.diff_ci[0],
            "diff_ci_high": self.diff_ci[1],
            "sim_k": self.sim_k,
            "sim_n": self.sim_n,
            "real_k": self.real_k,
            "real_n": self.real_n,
        }


@dataclass(frozen=True)
class Unmatched:
    side: str  # the side that has the cell: "sim" or "real"
    task: str
    condition: str | None
    level: str | None
    policy: str

    def to_dict(self) -> dict:
        return {
            "side": self.side,
            "task": self.task,
            "condition": self.condition,
            "level": self.level,
            "policy": self.policy,
        }


@dataclass(frozen=True)
class TaskAgreement:
    task: str | None  # None: pooled over every task
    policies: tuple[str, ...]
    sim_rates: tuple[float, ...]
    real_rates: tuple[float, ...]
    ranks: RankAgreement

    def to_dict(self) -> dict:
        r = self.ranks
        out = {"task": self.task} if self.task is not None else {}
        return {
            **out,
            "pearson": r.pearson,
            "mmrv": r.mmrv,
            "spearman": r.spearman,
            "kendall": r.kendall,
            "n_policies": r.n_policies,
            "policies": {
                p: {"sim": s, "real": x}
                for p, s, x in zip(self.policies, self.sim_rates, self.real_rates)
            },
            "undefined": list(r.undefined),
        }


@dataclass
class Agreement:
    sim_label: str
    real_label: str
    tasks: list[TaskAgreement] = field(default_factory=list)
    cells: list[CellDiff] = field(default_factory=list)
    pooled: TaskAgreement | None = None
    unmatched: list[Unmatched] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "sim": self.sim_label,
            "real": self.real_label,
            "tasks": [t.to_dict() for t in self.tasks],
            "cells": [c.to_dict() for c in self.cells],
            "pooled": self.pooled.to_dict() if self.pooled else None,
            "unmatched": [u.to_dict() for u in self.unmatched],
            "notes": self.notes,
        }


def agree(
    sim: Counts, real: Counts, *, sim_label: str, real_label: str, alpha: float = 0.05
) -> Agreement:
    """Match the two sides cell by cell and measure how well sim ranks what real ranks."""
    from evo0_eval.stats import newcombe_diff_ci

    result = Agreement(sim_label, real_label)
    sim = {k: v for k, v in sim.items() if v[1] > 0}
    real = {k: v for k, v in real.items() if v[1] > 0}
    for key in _ordered(sim, real):
        if key in sim and key in real:
            (sk, sn), (rk, rn) = sim[key], real[key]
            result.cells.append(
                CellDiff(*key, sk, sn, rk, rn, newcombe_diff_ci(sk, sn, rk, rn, alpha=alpha))
            )
        else:
            result.unmatched.append(Unmatched("sim" if key in sim else "real", *key))
    tasks = list(dict.fromkeys(c.task for c in result.cells))
    result.tasks = [_rates(task, [c for c in result.cells if c.task == task]) for task in tasks]
    if result.cells:
        result.pooled = _rates(None, result.cells)
    else:
        result.notes.append("no cell and policy is on both sides: nothing to compare")
    return result


def _ordered(sim: Counts, real: Counts) -> list[CellPolicy]:
    """Sim's order first (a campaign's table order), then what only real has."""
    return list(dict.fromkeys([*sim, *real]))


def _rates(task: str | None, cells: list[CellDiff]) -> TaskAgreement:
    """Each policy's success rate over the given cells on each side, then the rank metrics."""
    sums: dict[str, list[int]] = {}
    for c in cells:
        acc = sums.setdefault(c.policy, [0, 0, 0, 0])
        acc[0] += c.sim_k
        acc[1] += c.sim_n
        acc[2] += c.real_k
        acc[3] += c.real_n
    policies = tuple(sums)
    sim_rates = tuple(sums[p][0] / sums[p][1] for p in policies)
    real_rates = tuple(sums[p][2] / sums[p][3] for p in policies)
    return TaskAgreement(
        task, policies, sim_rates, real_rates, rank_agreement(sim_rates, real_rates)
    )


def campaign_counts(
    cells: Mapping[CellPolicy, CellCounts], side: str
) -> tuple[dict[CellPolicy, tuple[int, int]], list[str]]:
    """A campaign's `CellCounts` (from `Aggregates.of_campaign`) as (successes, scored
    trials), and notes on what was left out. A ring-scored cell stores no success (NULL, not
    a failure): counting it as 0 successes would rank every policy 0 % and agree perfectly,
    so it is left out with a note, as a reference's published ring mean is."""
    out: dict[CellPolicy, tuple[int, int]] = {}
    skipped: set[str] = set()
    for key, c in cells.items():
        if c.ring_hist:
            skipped.add(key[0])
            continue
        out[key] = (c.successes, c.n)
    notes = [
        f"{side}: {task} is ring-scored (a score, not a success count): left out"
        for task in sorted(skipped)
    ]
    return out, notes


def reference_counts(rows: list) -> tuple[dict[CellPolicy, tuple[int, int]], list[str]]:
    """A reference's success counts per cell and policy, and notes on what was left out.

    A cell scored in stages publishes one rate per stage and no `success` row: its last stage
    (e.g. Table II's "Overall correct rate", `placed`) is the trial's success. Ring-score
    means carry no success count and are left out, said in a note.
    """
    out: dict[CellPolicy, tuple[int, int]] = {}
    explicit: set[CellPolicy] = set()
    skipped: set[str] = set()
    for r in rows:
        key = (r.task, r.condition, r.level, r.policy)
        if r.k is None:
            skipped.add(f"{r.table}/{r.task}")
            continue
        if r.metric == "success":
            explicit.add(key)
            out[key] = (r.k, r.n)
        elif key not in explicit:
            out[key] = (r.k, r.n)  # later stages overwrite earlier ones: the last one wins
    notes = [
        f"real: {name} publishes a mean score, not a success count: left out"
        for name in sorted(skipped)
    ]
    return out, notes
