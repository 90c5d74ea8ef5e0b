"""Stopping rules, one registry by name: what a protocol's `stopping: {rule: ...}` may say and
what each rule is, for every reader (the schema's checks, the decision units, the report).

A rule's behaviour (replaying it over the stored pairs) is statistics and lives in
`evo0_eval.stats`; what is declared here is what the protocol's checks and the callers ask
of a rule: whether it stops anything, whether it takes `looks`, whether it can stop a
ring-scored cell, and whether its decision carries an anytime-valid p (Ville's). Adding a rule
is one `register(...)` here and its replay in the statistics.
"""

from __future__ import annotations

from dataclasses import dataclass

from evo0_eval.textsafe import excerpt


@dataclass(frozen=True)
class StoppingRule:
    name: str
    summary: str
    active: bool = True  # whether it ever stops a cell (`none` does not)
    takes_looks: bool = False  # planned looks at information fractions (`looks:`)
    stops_rings: bool = True  # whether it can decide a ring-scored cell
    anytime_valid: bool = False  # its p at the decision is Ville's (valid at any look)


_RULES: dict[str, StoppingRule] = {}


def register(rule: StoppingRule) -> StoppingRule:
    if rule.name in _RULES:
        raise ValueError(f"stopping rule {rule.name!r} is already registered")
    _RULES[rule.name] = rule
    return rule


def rule_names() -> tuple[str, ...]:
    return tuple(_RULES)


def stopping_rule(name: str) -> StoppingRule:
    """The rule called `name`; an unknown name is a ValueError with a did-you-mean and the
    known rules (the schema turns it into the protocol's one located line)."""
    try:
        return _RULES[name]
    except (KeyError, TypeError):
        from evo0_eval.suggest import did_you_mean

        hint = did_you_mean(name, list(_RULES))
        raise ValueError(
            f"unknown stopping rule {excerpt(str(name))}{hint}; known: {', '.join(_RULES)}"
        ) from None


ANYTIME = register(
    StoppingRule(
        "anytime",
        "calibrated mixture e-value on the discordant pairs (sign of the ring difference), "
        "valid for any within-pair dependence and tie rate",
        anytime_valid=True,
    )
)
GROUP_SEQUENTIAL = register(
    StoppingRule(
        "group-sequential",
        "Lan-DeMets alpha spending over planned looks (paired sign statistic, exact "
        "boundaries; its repeated interval is a success-rate difference)",
        takes_looks=True,
        stops_rings=False,
    )
)

CURTAIL = register(
    StoppingRule(
        "curtail",
        "the fixed paired design (exact sign test at n_max), stopped as soon as no completion "
        "of the remaining pairs can change its verdict: the fixed design's size and power",
        stops_rings=False,
    )
)

BETTING = register(
    StoppingRule(
        "betting",
        "betting e-process on the paired score differences scaled to [-1, 1] (partial "
        "credit of rings and stages; Waudby-Smith & Ramdas 2024), Ville's 1/alpha: valid "
        "for any tie rate and within-pair dependence",
        anytime_valid=True,
    )
)

NONE = register(StoppingRule("none", "no stopping: every planned trial runs", active=False))
