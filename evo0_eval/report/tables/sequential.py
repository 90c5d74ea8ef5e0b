"""Sequential inference for cells a stopping rule stopped (see evo0_eval.stopping), put into
the report's rows before any family, verdict or sentence is formed from them.

A fixed-n p-value computed on data a stopping rule stopped (because they looked decisive) is
not valid, so each stopped comparison's row takes the rule's own result: the anytime rule's
sequential p (the null probability, exact for n_max, of an e-value as large as the one that
stopped it; Ville's min(1, 1/E) only where the rule decides at 1/alpha) or the
group-sequential stage-wise p with its repeated confidence interval. That p enters the Holm
family the protocol declares like any other member (Holm is uniformly more powerful than the rule's own Bonferroni split, and the
family's size never depends on which cells stopped). Rows on the same stopped data that the
rule did not decide (the stage rows of a staged cell, comparisons with a stopped policy) keep
their fixed-n p, labelled descriptive: they enter the family at p = 1, so stopping can neither
shrink it nor lend them the decision. With `scope: primary` the decision is the campaign's
PRIMARY result and every cell comparison of it is descriptive.

The decisions are recomputed here from the stored current outcomes (`recomputed`), so a
stored payload that no longer matches them (written before an amend that did not settle)
never gives the report a statistic; it is said to be withdrawn, in the notes and the
deviations, like a decision an undo or amend withdrew in the store.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.model import Deviation
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_rows import ComparisonRow, PooledRow

SEQUENTIAL, FIXED, DESCRIPTIVE = "sequential", "fixed-n", "descriptive"
STALE = "the stored decision no longer follows from the stored outcomes"


def stopping_results(source: Any, campaigns: list[Any]) -> tuple[dict[int, list], dict[int, list]]:
    """Per campaign: its decisions as the stored current outcomes give them, and the
    withdrawn ones (the store's `withdrawn` events, plus any stored decision the
    recomputation does not reproduce). A source without `decisions` (an older or imported
    store view) has neither."""
    from evo0_eval.stats.units import same_decision

    ids = [c.id for c in campaigns]
    read = getattr(source, "decisions", None)
    if read is None or not ids:
        return {}, {}
    stored: dict[int, list] = read(ids)
    withdrawn: dict[int, list] = getattr(source, "withdrawals", lambda ids: {})(ids)
    scored = getattr(source, "scored_trials", None)
    if scored is None:
        return stored, withdrawn
    current: dict[int, list] = {}
    for camp in campaigns:
        now = recomputed(camp.protocol, scored(camp.id)) if _has_rule(camp.protocol) else []
        for old in stored.get(camp.id, []):
            same = next(
                (
                    d
                    for d in now
                    if (d["unit"], d["policy"]) == (old.get("unit"), old.get("policy"))
                ),
                None,
            )
            if same is None or not same_decision(old, same):
                withdrawn.setdefault(camp.id, []).append(
                    {
                        "unit": old.get("unit"),
                        "policy": old.get("policy"),
                        "withdrawn": old,
                        "reason": STALE,
                    }
                )
        if now:
            current[camp.id] = now
    return current, withdrawn


def _has_rule(protocol: Any) -> bool:
    from evo0_eval.stats.units import decision_units

    return any(u.active for u in decision_units(protocol))


def recomputed(protocol: Any, rows: list[Any]) -> list[dict]:
    """The payload of every stopped comparison, replayed from the stored scored trials (as
    `stopping.settle` computes them)."""
    from evo0_eval.stats.units import State, comparison_pairs, decision_units, replay

    base = protocol.policies.baseline
    out = []
    for unit in (u for u in decision_units(protocol) if u.active):
        for policy in protocol.policies.compare:
            pairs = comparison_pairs(rows, unit, base, policy)
            st = State(unit, policy, replay(unit, pairs), tuple(pairs))
            if st.look.stopped:
                out.append(st.payload(base))
    return out


def test_name(d: dict) -> str:
    if d["rule"] == "anytime":
        return "sequential anytime (mixture e-value, exact for n_max)"
    if d["rule"] == "curtail":
        return "fixed sign test at n_max, curtailed (exact McNemar p)"
    if d["rule"] == "betting":
        return "sequential betting (score-difference e-process, Ville's p)"
    return f"sequential {d['rule']} (Lan-DeMets, stage-wise p)"


def onto_rows(
    info: TableInfo, comps: list[ComparisonRow], decisions: tuple[dict, ...]
) -> tuple[list[ComparisonRow], dict[tuple, list[str]]]:
    """The table's comparison rows with every standing decision in them: the decided row
    takes the sequential p (and the repeated CI), the other rows on its stopped data become
    descriptive. Each row's `p_in_family` is what it enters Holm with. Also, per (unit,
    policy), the fixed-n p-values the sequential ones replaced (for the notes)."""
    metric = {col.key: col.primary_metric for col in info.columns}
    fixed: dict[tuple, list[str]] = {}
    out = []
    for row in comps:
        key = CellKey.of(row)
        for d in decisions:
            cells = {tuple(c) for c in d.get("cells", [])}
            if key not in cells or d["policy"] not in (row.policy, row.baseline):
                continue
            decided = (
                d.get("unit") != "primary"
                and (row.policy, row.baseline) == (d["policy"], d["baseline"])
                and row.metric == metric[key]
            )
            if decided:
                if row.p_value is not None:
                    fixed.setdefault((d.get("unit"), d["policy"]), []).append(
                        f"{row.metric} {row.p_value:.3g}"
                    )
                ci = d.get("ci") or (None, None)
                row = replace(
                    row,
                    p_value=d.get("p_value"),
                    test=test_name(d),
                    diff_ci_low=ci[0],
                    diff_ci_high=ci[1],
                    p_source=SEQUENTIAL,
                )
            elif row.p_source != SEQUENTIAL:
                row = replace(row, role=DESCRIPTIVE, p_source=DESCRIPTIVE)
        entered = None
        if row.in_family:
            entered = 1.0 if row.p_source == DESCRIPTIVE or row.p_value is None else row.p_value
        out.append(replace(row, p_in_family=entered))
    return out, fixed


def onto_pooled(
    info: TableInfo, rows: list[PooledRow], decisions: tuple[dict, ...]
) -> list[PooledRow]:
    """`scope: primary`: the rule's decision over every cell is the PRIMARY result of its
    compared policy (the fixed-n pooled test on the stopped data would not be valid)."""
    primary = {d["policy"]: d for d in decisions if d.get("unit") == "primary"}
    out = [r for r in rows if r.policy not in primary]
    for policy, d in primary.items():
        ci = d.get("ci") or (None, None)
        pairs = d.get("pairs") or 0
        # the share of pairs won minus lost: the difference the rule's direction is the sign of
        diff = (d.get("wins", 0) - d.get("losses", 0)) / pairs if pairs else None
        out.append(
            PooledRow(
                table=info.name,
                policy=policy,
                baseline=d["baseline"],
                p_value=d.get("p_value"),
                test=test_name(d) + f" over {d['pairs']} of {d['n_max']} pairs",
                odds_ratio=None,
                strata=len(d.get("cells", [])),
                diff=diff,
                p_source=SEQUENTIAL,
                diff_ci_low=ci[0],
                diff_ci_high=ci[1],
                pairs=d["pairs"],
                paired=True,
            )
        )
    order = {p: i for i, p in enumerate(info.policies)}
    return sorted(out, key=lambda r: order.get(r.policy, len(order)))


def notes(
    table: str,
    decisions: tuple[dict, ...],
    withdrawals: tuple[dict, ...],
    fixed: dict[tuple, list[str]],
) -> list[str]:
    return [_note(table, d, fixed.get((d.get("unit"), d["policy"]), [])) for d in decisions] + [
        _withdrawn_note(table, w) for w in withdrawals
    ]


def withdrawn_deviations(table: str, withdrawals: tuple[dict, ...]) -> list[Deviation]:
    return [Deviation(table, "decision_withdrawn", _withdrawn_note(table, w)) for w in withdrawals]


def _withdrawn_note(table: str, w: dict) -> str:
    """A decision taken and later withdrawn (the outcomes it rested on were undone or
    amended): said, since trials were skipped and reopened, but it gives no inference."""
    old = w.get("withdrawn") or {}
    when = f" at {w['at'][:19]} UTC" if w.get("at") else ""
    why = (
        f"{STALE} (recomputed for this report); the store withdraws it at its next write"
        if w.get("reason") == STALE
        else "the outcomes it rested on were undone or amended; its skipped trials were reopened"
    )
    return (
        f"{table} {w.get('unit')} ({w.get('policy')} vs {old.get('baseline')}): the "
        f"sequential decision {old.get('decision')!s} after {old.get('pairs')} pairs was "
        f"withdrawn{when}: {why}; it gives no inference, and only the decisions above (if "
        "any) stand"
    )


def _note(table: str, d: dict, old: list[str]) -> str:
    what = {
        "better": f"{d['policy']} better than {d['baseline']}",
        "worse": f"{d['policy']} worse than {d['baseline']}",
        "futile": "futile (could not be decided by n_max)",
        "not_resolved": "not resolved at n_max",
    }.get(str(d.get("decision")), str(d.get("decision")))
    p = d.get("p_value")
    bound = "unreachable" if d.get("boundary") is None else f"{d['boundary']:.3g}"
    ville = "" if d.get("ville_p") is None else f", Ville p {d['ville_p']:.3g}"
    stat = (
        f"e-value {d['statistic']:.3g} vs threshold {bound}{ville}"
        if d["rule"] in ("anytime", "betting")
        else f"McNemar z {d['statistic']:.3g}, verdict settled before n_max"
        if d["rule"] == "curtail"
        else f"McNemar z {d['statistic']:.3g} vs boundary {bound}"
    )
    ci = d.get("ci")
    interval = f", repeated CI {ci[0]:+.3f} to {ci[1]:+.3f}" if ci else ""
    where = (
        "it is the PRIMARY result; every cell comparison on the stopped data is descriptive"
        if d.get("unit") == "primary"
        else "its sequential p enters the protocol's Holm family; other rows on the stopped "
        "data (stages, comparisons with the stopped policy) keep their fixed-n p, descriptive"
    )
    if old:
        where += (
            f"; the fixed-n p ({', '.join(old)}) is not valid after sequential stopping and is "
            "not the primary result"
        )
    return (
        f"{table} {d['unit']} ({d['policy']} vs {d['baseline']}): {d.get('method', '')}: "
        f"after {d['pairs']} of {d['n_max']} pairs, {what}; sequential p "
        f"{'-' if p is None else f'{p:.3g}'} (the rule ran at alpha {d['alpha']:.3g})"
        f"{interval}; {stat}; {where}"
    )
