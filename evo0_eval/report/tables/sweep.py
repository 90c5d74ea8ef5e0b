"""Success against a swept parameter (protocol `sweeps:`), per binary cell of a table.

Trend: the linear-by-linear association test (statsmodels `Table.test_ordinal_association`;
with a 2-column outcome it is Mantel's (N - 1) r^2 form of the Cochran-Armitage trend test,
which uses N instead: the two differ by the factor (N - 1) / N) with the parameter's values as
scores (positions for checkpoints or text values). Largest drop from the best value: the
variant with the highest rate against each other variant, one-sided (lower) exact test,
Holm over those m-1 tests; the biggest difference is reported with its adjusted p.
"""

from __future__ import annotations

from typing import Any

from evo0_eval.report.model import CellRow, TableInfo
from evo0_eval.report.model_multi import SweepPoint, SweepRow

TREND_TEST = "linear-by-linear association (Mantel's N-1 form of Cochran-Armitage), two-sided"


def sweep_rows(info: TableInfo, cells: list[CellRow], sweeps: list[Any]) -> list[SweepRow]:
    index = {((c.task, c.condition, c.level), c.policy, c.metric): c for c in cells}
    out = []
    for sweep in sweeps:
        ids = [v for v in sweep.variant_ids() if v in info.policies]
        if len(ids) < 2:
            continue
        values = dict(zip(sweep.variant_ids(), sweep.axis_values()))
        labels = dict(zip(sweep.variant_ids(), sweep.variant_labels()))
        for col in info.columns:
            if col.kind == "rings":
                continue
            pts = []
            for vid in ids:
                c = index[(col.key, vid, col.primary_metric)]
                pts.append(
                    SweepPoint(
                        vid, values[vid], labels[vid], c.k or 0, c.n, c.value, c.ci_low, c.ci_high
                    )
                )
            out.append(_row(info, col, sweep, tuple(pts)))
    return out


def scores(points: tuple[SweepPoint, ...]) -> list[float]:
    """Numeric values as scores when every value is a number, else positions."""
    vals = [p.value for p in points]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return [float(v) for v in vals]
    return [float(i) for i in range(len(vals))]


def trend(points: tuple[SweepPoint, ...]) -> tuple[float | None, float | None]:
    """(z, two-sided p) of the linear-by-linear test; None when it cannot be computed."""
    import numpy as np
    from statsmodels.stats.contingency_tables import Table

    table = np.array([[p.k, p.n - p.k] for p in points], dtype=float)
    if np.any(table.sum(1) == 0) or np.any(table.sum(0) == 0) or len(set(scores(points))) < 2:
        return None, None
    res = Table(table, shift_zeros=False).test_ordinal_association(
        row_scores=np.array(scores(points)), col_scores=np.array([1.0, 0.0])
    )
    return float(res.zscore), float(res.pvalue)


def largest_drop(
    points: tuple[SweepPoint, ...],
) -> tuple[str | None, float | None, str | None, float | None, str]:
    """(best label, largest drop, where, its Holm-adjusted one-sided p, test)."""
    from evo0_eval import stats

    scored = [p for p in points if p.n > 0 and p.rate is not None]
    if len(scored) < 2:
        return None, None, None, None, "no test: fewer than two scored values"
    # every point in `scored` has a rate (the filter above)
    best = max(scored, key=lambda p: p.rate)  # type: ignore[arg-type, return-value]
    others = [p for p in scored if p is not best]
    tested = [stats.one_sided_drop(best.k, best.n, p.k, p.n) for p in others]
    adjusted = stats.holm([p for p, _ in tested])
    worst = max(range(len(others)), key=lambda i: best.rate - others[i].rate)  # type: ignore[operator]  # rated
    return (
        best.label,
        best.rate - others[worst].rate,  # type: ignore[operator]  # rated
        others[worst].label,
        adjusted[worst],
        f"{tested[worst][1]}, Holm over {len(others)} value(s)",
    )


def _row(info: TableInfo, col: Any, sweep: Any, pts: tuple[SweepPoint, ...]) -> SweepRow:
    z, p = trend(pts)
    best, drop, at, drop_p, test = largest_drop(pts)
    return SweepRow(
        info.name,
        col.task,
        col.condition,
        col.level,
        sweep.policy,
        sweep.axis,
        pts,
        z,
        p,
        TREND_TEST,
        best,
        drop,
        at,
        drop_p,
        test,
    )
