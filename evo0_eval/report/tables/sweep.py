"""Success against a swept parameter (protocol `sweeps:`), per binary cell of a table.

Trend: the linear-by-linear association test (statsmodels `Table.test_ordinal_association`;
with a 2-column outcome it is Mantel's (N - 1) r^2 form of the Cochran-Armitage trend test,
which uses N instead: the two differ by the factor (N - 1) / N) with the parameter's values as
scores (positions for checkpoints or text values). Largest drop from the best value: the
range of the rates (best minus worst), with the exact permutation p of that maximum given the
total successes (`stats.max_drop`): the best is chosen after the data, so testing it against
each other value (one-sided, Holm) gave 12.5 % false positives on flat sweeps. The JSON key
stays `drop_p_holm` (the p that decides the drop; see CHANGELOG).
"""

from __future__ import annotations

from typing import Any

from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_multi import SweepPoint, SweepRow
from evo0_eval.report.model_rows import CellRow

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
    """(best label, largest drop, where, its max-type exact p, test)."""
    from evo0_eval.stats.maxdrop import max_drop

    scored = [p for p in points if p.n > 0 and p.rate is not None]
    if len(scored) < 2:
        return None, None, None, None, "no test: fewer than two scored values"
    # every point in `scored` has a rate (the filter above)
    best = max(scored, key=lambda p: p.rate)  # type: ignore[arg-type, return-value]
    worst = min(scored, key=lambda p: p.rate)  # type: ignore[arg-type, return-value]
    p, test = max_drop([p.k for p in scored], [p.n for p in scored])
    return best.label, best.rate - worst.rate, worst.label, p, f"{test}, over {len(scored)} values"  # type: ignore[operator]  # rated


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
