"""All pairwise comparisons, compact letters and a Bradley-Terry-Davidson ranking for one
table (when its protocol asks for `analysis: comparisons: all-pairs`).

The unit is the block: one initial condition of one binary (or staged: overall success) cell
in which every policy was scored exactly once. Pairs are compared over the same blocks (exact
McNemar), Holm-adjusted over all pairs of the table; the letters come from the adjusted tests
at ALPHA; the ranking's intervals resample blocks with the report's seeded generator.
"""

from __future__ import annotations

from typing import Any

from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_multi import PairRow, RankingRow

ALPHA = 0.05
RESAMPLES = 200
MIN_BLOCKS = 5


def block_matrix(info: TableInfo, rows: list[tuple]) -> list[list[int]]:
    """Blocks (rows) × policies (columns, in `info.policies` order) of 0/1 outcomes."""
    keys = {c.key for c in info.columns if c.kind != "rings"}
    seen: dict[tuple, dict[str, tuple[int, int]]] = {}
    for task, cond, level, ic, policy, n, k in rows:
        if (task, cond, level) in keys and policy in info.policies:
            seen.setdefault((task, cond, level, ic), {})[policy] = (n, k)
    out = []
    for block in sorted(seen, key=lambda b: tuple("" if x is None else str(x) for x in b)):
        got = seen[block]
        if all(got.get(p, (0, 0))[0] == 1 for p in info.policies):
            out.append([got[p][1] for p in info.policies])
    return out


def all_pairs(
    info: TableInfo, rows: list[tuple], *, rng: Any
) -> tuple[list[RankingRow], list[PairRow], list[str]]:
    """(ranking, pairwise rows, notes) for the table; empty with a note when too few blocks."""
    from evo0_eval.stats import holm
    from evo0_eval.stats import ranking as rk

    blocks = block_matrix(info, rows)
    names = list(info.policies)
    if len(blocks) < MIN_BLOCKS or len(names) < 2:
        return (
            [],
            [],
            [
                f"{info.name}: all-pairs comparisons need {MIN_BLOCKS} or more initial "
                f"conditions scored once for every policy (have {len(blocks)})"
            ],
        )
    raw = rk.pairwise_mcnemar(blocks, names)
    adjusted = holm([r[5] for r in raw])
    # every raw p is a float, so is every Holm-adjusted one (holm passes only None through)
    pairs = [
        PairRow(info.name, a, b, wa, wb, t, p, pa)  # type: ignore[arg-type]  # raw p are floats
        for (a, b, wa, wb, t, p), pa in zip(raw, adjusted)
    ]
    fit = rk.btd_fit(*rk.pair_counts(blocks))
    ci = rk.btd_bootstrap(blocks, rng=rng, resamples=RESAMPLES)
    order = sorted(range(len(names)), key=lambda i: -fit.strengths[i])
    different = {frozenset((r.policy_a, r.policy_b)) for r in pairs if r.p_adjusted < ALPHA}
    letters = rk.compact_letters([names[i] for i in order], different)
    ranking = [
        RankingRow(
            info.name,
            names[i],
            fit.strengths[i],
            ci[i][0],
            ci[i][1],
            letters[names[i]],
            info.labels.get(names[i], names[i]),
            rank + 1,
            len(blocks),
            fit.at_bound,
        )
        for rank, i in enumerate(order)
    ]
    notes = []  # the omnibus Cochran's Q is the report's per-cell one (tables.comparisons.omnibus_rows)
    if fit.at_bound:
        notes.append(
            f"{info.name}: a policy never won or never lost a pair, so its "
            f"Bradley-Terry strength has no finite estimate (bounded at "
            f"±{rk.STRENGTH_BOUND:g} on the log scale)"
        )
    return ranking, pairs, notes
