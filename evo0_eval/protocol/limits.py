"""Caps on what a protocol may ask for, so every protocol `validate` accepts also plans,
powers and runs in bounded time and memory.

A 64 KB file can describe billions of trials (tasks × condition levels × trials × policies);
the planner writes every trial up front and the stopping rules compute per decision unit, so
the sizes are counted from the raw mapping, before the model builds a single cell, and a
protocol over a cap is one located line. The caps belong to whoever runs evo0-eval, not to
the file (a hostile file could raise its own): environment variables set them, each up to a
hard ceiling that the code itself imposes (4-character display codes are unique per campaign
among 24**4 = 331,776, so a campaign cannot hold many more than 200,000 trials).

| cap | default | ceiling | environment variable |
|---|---|---|---|
| trials of a campaign (all policies) | 100,000 | 200,000 | EVO0_EVAL_MAX_TRIALS |
| cells (task × condition level) | 10,000 | 100,000 | EVO0_EVAL_MAX_CELLS |
| n_max of a stopping unit (pairs; a primary unit sums its cells) | 10,000 | 10,000 | EVO0_EVAL_MAX_N_MAX |
| group-sequential looks | 20 | 100 | EVO0_EVAL_MAX_LOOKS |
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from evo0_eval.errors import UserError


@dataclass(frozen=True)
class Limits:
    trials: int = 100_000
    cells: int = 10_000
    n_max: int = 10_000
    looks: int = 20


CEILING = Limits(trials=200_000, cells=100_000, n_max=10_000, looks=100)
ENV = {
    "trials": "EVO0_EVAL_MAX_TRIALS",
    "cells": "EVO0_EVAL_MAX_CELLS",
    "n_max": "EVO0_EVAL_MAX_N_MAX",
    "looks": "EVO0_EVAL_MAX_LOOKS",
}


def current() -> Limits:
    """The caps in force: the defaults, or the environment's values (a bad one is one line)."""
    values = {}
    for name, var in ENV.items():
        raw = os.environ.get(var, "").strip()
        if not raw:
            continue
        top = getattr(CEILING, name)
        if not raw.isdigit() or not 1 <= int(raw) <= top:
            raise UserError(
                f"expected a whole number from 1 to {top:,}, got {raw[:40]!r}", location=var
            )
        values[name] = int(raw)
    return Limits(**values)


Where = Callable[[tuple[Any, ...]], str]


def problems(data: Any, where: Where, limits: Limits, *, planned: bool = True) -> list[str]:
    """Located lines for every cap the raw protocol mapping exceeds (none when its shape is
    wrong: the schema reports that). `planned=False` (an import: its trials come from the
    file) counts cells and stopping units but not the planned trials."""
    if not isinstance(data, dict):
        return []
    tasks = [t for t in _list(data.get("tasks")) if isinstance(t, dict)]
    conditions = _list(data.get("conditions"))
    cells, pairs = _cells(tasks, conditions)
    out = []
    if cells > limits.cells:
        out.append(
            f"{where(('tasks',))}: {cells:,} cells (tasks × condition levels), more than "
            f"the limit of {limits.cells:,} ({ENV['cells']})"
        )
    total = pairs * _policies(data)
    if planned and total > limits.trials:
        out.append(
            f"{where(('tasks',))}: {total:,} trials to plan, more than the limit of "
            f"{limits.trials:,} ({ENV['trials']})"
        )
    if out:
        return out  # the stopping units are counted over the cells: not over too many
    return _stopping(data, tasks, conditions, where, limits)


def _cells(tasks: list[dict[str, Any]], conditions: list[Any], cap: int = 0) -> tuple[int, int]:
    """(cells, trials per policy), counted without building a cell; with `cap`, each task's
    trials counted as at most `cap` (a primary stopping unit's pairs)."""
    counts: dict[Any, int] = {}
    for i, t in enumerate(tasks):
        n = _int(t.get("trials"))
        ident = t.get("id")  # any YAML value: a list or mapping id is the schema's to report
        counts[ident if isinstance(ident, str) else i] = min(n, cap) if cap else n
    if not conditions:
        return len(tasks), sum(counts.values())
    every = sum(counts.values())
    cells = pairs = 0
    for cond in conditions:
        if not isinstance(cond, dict):
            continue
        levels = max(1, len(_list(cond.get("levels"))))
        named = cond.get("tasks")
        if isinstance(named, list):
            chosen = {n for n in named if isinstance(n, str)} & set(counts)
            cells += levels * len(chosen)
            pairs += levels * sum(counts[n] for n in chosen)
        else:
            cells += levels * len(tasks)
            pairs += levels * every
    return cells, pairs


def _policies(data: dict[str, Any]) -> int:
    """Baseline + compared policies, each swept one counted as its variants."""
    pol: Any = data.get("policies") if isinstance(data.get("policies"), dict) else {}
    compare = [c for c in _list(pol.get("compare")) if isinstance(c, str)]
    variants = {}
    for sw in _list(data.get("sweeps")):
        if isinstance(sw, dict) and sw.get("policy") in compare:
            axis = sw.get("checkpoint") if sw.get("checkpoint") is not None else sw.get("values")
            variants[sw["policy"]] = max(1, len(_list(axis)))
    return 1 + sum(variants.get(c, 1) for c in compare)


def _stopping(
    data: dict[str, Any],
    tasks: list[dict[str, Any]],
    conditions: list[Any],
    where: Where,
    limits: Limits,
) -> list[str]:
    """n_max and looks of every stopping block; a primary unit's n_max is the sum over its
    cells of min(n_max, the task's trials), as `stopping.units` counts it."""
    out = []
    blocks = [(("stopping",), data.get("stopping"))] + [
        (("tasks", i, "stopping"), t.get("stopping")) for i, t in enumerate(tasks)
    ]
    for path, block in blocks:
        if not isinstance(block, dict) or block.get("rule", "none") == "none":
            continue
        looks = _list(block.get("looks"))
        if len(looks) > limits.looks:
            out.append(
                f"{where(path + ('looks',))}: {len(looks):,} looks, more than the limit "
                f"of {limits.looks} ({ENV['looks']})"
            )
        n_max = _int(block.get("n_max"))
        if path == ("stopping",) and block.get("scope") == "primary":
            n_max = _cells(tasks, conditions, cap=n_max)[1]
        if n_max > limits.n_max:
            out.append(
                f"{where(path)}: a stopping unit of {n_max:,} pairs (n_max), more than "
                f"the limit of {limits.n_max:,} ({ENV['n_max']})"
            )
    return out


def _list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def _int(value: Any) -> int:
    return value if isinstance(value, int) and not isinstance(value, bool) and value > 0 else 0
