"""A stopping rule's decision units, as the statistics see them: what one decision covers
(`Unit`), its comparison's pairs in completion order (`comparison_pairs`), the rule replayed
over them (`replay`, by `stats.sequential`) and the stored payload of the result (`State`).

Pure: rows and rules are read by attribute, so this module imports nothing else of the
package; `evo0_eval.stopping` builds the units from a protocol and does the store I/O.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

from evo0_eval.stats import betting as bt
from evo0_eval.stats import curtail as ct
from evo0_eval.stats import sequential as sq
from evo0_eval.stats.sequential import Look

Key = tuple[str, "str | None", "str | None"]
LABELS = {"decided": None, "futile": "futile", "n_max": "not_resolved"}


class Rule(Protocol):
    """What a unit needs of a protocol's `stopping:` block (`protocol.analysis_plan.Stopping`)."""

    @property
    def rule(self) -> str: ...
    @property
    def alpha(self) -> float: ...
    @property
    def futility(self) -> bool: ...
    @property
    def spending(self) -> str: ...

    def look_fractions(self) -> tuple[float, ...]: ...


@dataclass(frozen=True)
class Unit:
    name: str
    cells: tuple[Key, ...]
    rule: Rule
    n_max: int
    alpha: float  # per comparison, after the family adjustment
    rings: frozenset[Key]  # cells scored by rings: the sign of the ring difference counts
    # each partial-credit cell's top score (rings: max; stages: the number of stages), the
    # scale of the betting rule's differences; a cell not named here scores 0/1
    tops: tuple[tuple[Key, int], ...] = ()
    staged: frozenset[Key] = frozenset()  # cells scored by stages (stages passed count)

    @property
    def active(self) -> bool:
        return self.rule.rule != "none"

    @property
    def needs_stages(self) -> bool:
        """Whether the rule reads how many stages each staged outcome passed (the betting
        rule's partial credit); the sign rules read the overall success only."""
        return self.rule.rule == bt.BETTING and bool(self.staged & set(self.cells))

    @property
    def method(self) -> str:
        if self.rule.rule == "anytime":
            return sq.anytime_method(self.n_max)
        if self.rule.rule == "curtail":
            return ct.CURTAIL_METHOD
        if self.rule.rule == bt.BETTING:
            return bt.BETTING_METHOD
        looks = len(sq.look_pairs(self.rule.look_fractions(), self.n_max))
        return sq.gs_method(self.rule.spending, looks)


def cell_name(key: Key) -> str:
    return "/".join(k for k in key if k)


@dataclass(frozen=True)
class State:
    """One comparison of one unit: the rule's look over its stored pairs."""

    unit: Unit
    policy: str
    look: Look
    pairs: tuple[Any, ...]  # ((cell, pair), sign, baseline 0/1, compared 0/1, X) by completion

    def payload(self, baseline: str) -> dict[str, Any]:
        lk = self.look
        label = LABELS[lk.state] or ("better" if lk.direction > 0 else "worse")
        ville = None
        if self.unit.rule.rule == "anytime":  # only where it is the decision's own p
            ville = sq.ville_p(lk.statistic, self.unit.n_max)
        elif self.unit.rule.rule == bt.BETTING:  # its p is Ville's min(1, 1/max K)
            ville = lk.p_value
        return {
            "unit": self.unit.name,
            "cells": [list(c) for c in self.unit.cells],
            "policy": self.policy,
            "baseline": baseline,
            "rule": self.unit.rule.rule,
            "method": self.unit.method,
            "state": lk.state,
            "decision": label,
            "direction": lk.direction,
            "pairs": lk.pairs,
            "n_max": self.unit.n_max,
            "alpha": self.unit.alpha,
            "alpha_nominal": self.unit.rule.alpha,
            "statistic": _finite(lk.statistic),
            "boundary": _finite(lk.boundary),  # None: no attainable value crosses (JSON)
            "p_value": lk.p_value,
            "ville_p": ville,
            "ci": list(lk.ci) if lk.ci else None,
            "wins": sum(1 for p in self.pairs[: lk.pairs] if p[1] > 0),
            "losses": sum(1 for p in self.pairs[: lk.pairs] if p[1] < 0),
        }


def _finite(x: float) -> float | None:
    """A payload number JSON (and PostgreSQL's json type) can store: inf becomes None."""
    return x if math.isfinite(x) else None


def replay(unit: Unit, pairs: list[Any]) -> Look:
    rule = unit.rule
    if rule.rule == "anytime":
        return sq.run_anytime([p[1] for p in pairs], unit.n_max, unit.alpha, rule.futility)
    if rule.rule == "curtail":
        return curtail_look(pairs, unit)
    if rule.rule == bt.BETTING:
        return bt.run_betting([p[4] for p in pairs], unit.n_max, unit.alpha, rule.futility)
    return sq.run_group_sequential(
        [(p[2], p[3]) for p in pairs],
        unit.n_max,
        unit.alpha,
        rule.look_fractions(),
        rule.spending,
        rule.futility,
        signs=[p[1] for p in pairs],
    )


def curtail_look(pairs: list[Any], unit: Unit) -> Look:
    """The curtailed fixed design over the stored pairs, as a `Look` (statistic: McNemar's z;
    p: the sign test's on the pairs so far, which at a stop has the verdict of n_max)."""
    signs = [p[1] for p in pairs]
    c = ct.run_curtail(signs, unit.n_max, unit.alpha, unit.rule.futility)
    w = sum(1 for s in signs[: c.pairs] if s > 0)
    l = sum(1 for s in signs[: c.pairs] if s < 0)
    z = 0.0 if w + l == 0 else (w - l) / math.sqrt(w + l)
    return Look(c.state, c.pairs, c.direction, z, math.inf, c.p_value)


def comparison_pairs(
    rows: Iterable[Any], unit: Unit, baseline: str, policy: str
) -> list[tuple[Any, ...]]:
    """The unit's complete pairs for `policy` vs `baseline`, in completion order: each
    ((cell, pair), sign, baseline 0/1, compared 0/1, X), X the score difference over the
    cell's top score (`scaled`). `rows` are the stored scored trials
    (`store.reads.interim.scored_trials`, with stages passed where `unit.needs_stages`), read
    by attribute."""
    cells = set(unit.cells)
    tops = dict(unit.tops)
    by_pair: dict[tuple[Any, ...], dict[str, Any]] = {}
    for r in rows:
        if r.cell in cells and r.policy in (baseline, policy):
            by_pair.setdefault((r.cell, r.pair), {})[r.policy] = r
    out: list[tuple[Any, ...]] = []
    for key, both in by_pair.items():
        if len(both) < 2:
            continue
        b, c = both[baseline], both[policy]
        if key[0] in unit.rings:
            sb, sc = b.score or 0, c.score or 0
        else:
            sb, sc = int(bool(b.success)), int(bool(c.success))
        x = scaled(b, c, key[0], unit, tops) if unit.rule.rule == bt.BETTING else 0.0
        sign = (sc > sb) - (sc < sb)
        out.append((max(b.order, c.order), key, sign, min(sb, 1), min(sc, 1), x))
    out.sort()
    return [p[1:] for p in out]


def scaled(b: Any, c: Any, cell: Key, unit: Unit, tops: dict[Key, int]) -> float:
    """The pair's partial-credit difference on [-1, 1]: rings (compared - baseline ring) /
    max, stages (stages passed) / stages, binary the success difference."""
    top = tops.get(cell, 1)
    if cell in unit.rings:
        return bt.scaled_difference(b.score or 0, c.score or 0, top)
    if cell in unit.staged:

        def passed(r: Any) -> int:
            n = getattr(r, "stages_passed", None)
            return (top if r.success else 0) if n is None else int(n)

        return bt.scaled_difference(passed(b), passed(c), top)
    return float(bool(c.success)) - float(bool(b.success))


def decision_units(protocol: Any) -> list[Unit]:
    """The protocol's decision units, each with its rule, n_max and adjusted alpha (read by
    attribute: `stopping.units` and the report's recomputation both call this, so neither
    needs the other, and the report no store session)."""
    cells = protocol.cells()
    rings = frozenset(c.key for c in cells if c.score.ordinal)
    staged = frozenset(c.key for c in cells if c.score.per_stage)
    tops = tuple(
        (c.key, int(c.score.max_score if c.key in rings else len(c.score.stage_names())))
        for c in cells
        if c.key in rings or c.key in staged
    )
    compares = len(protocol.policies.compare)
    top = protocol.stopping
    if top is not None and top.scope == "primary" and top.rule != "none":
        n_max = sum(min(top.n_max or c.task.trials, c.task.trials) for c in cells)
        return [
            Unit(
                "primary",
                tuple(c.key for c in cells),
                top,
                n_max,
                top.alpha / compares,
                rings,
                tops,
                staged,
            )
        ]
    rules = [(c, protocol.stopping_for(c.task)) for c in cells]
    family = compares * sum(r.rule != "none" for _, r in rules) or 1
    return [
        Unit(
            cell_name(c.key),
            (c.key,),
            r,
            min(r.n_max or c.task.trials, c.task.trials),
            r.alpha / family,
            rings,
            tops,
            staged,
        )
        for c, r in rules
    ]


SAME = ("state", "decision", "direction", "pairs", "wins", "losses", "n_max", "rule")


def same_decision(old: dict[str, Any], new: dict[str, Any]) -> bool:
    """A stored decision is the recomputed one (its statistic to 9 digits: JSON floats)."""

    def stat(d: dict[str, Any]) -> float | None:
        v = d.get("statistic")
        return None if v is None else float(f"{v:.9g}")

    return all(old.get(k) == new.get(k) for k in SAME) and stat(old) == stat(new)
