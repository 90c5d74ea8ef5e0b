"""Report plots (matplotlib, no pyplot, so no GUI backend or global figure state).

Per table: success rates with Wilson error bars; degradation curves per disturbance family
(x = magnitude, base at 0, Wilson bands); ring-score distributions; Beta posterior densities.
matplotlib is imported only here, inside the functions.
"""

from __future__ import annotations

import base64
import io
import re
from collections import Counter
from pathlib import Path
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import Column, TableInfo
from evo0_eval.report.render.escape import controls
from evo0_eval.report.render.layout import cell_name

FORMATS = ("png", "svg")


def _figure(width: float = 7.0, height: float = 3.6) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=100, layout="constrained")


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "table"


def _binary_columns(info: TableInfo) -> list[Column]:
    return [c for c in info.columns if not c.ordinal]


def success_plot(report: Report, info: TableInfo) -> Any | None:
    cols = _binary_columns(info)
    if not cols:
        return None
    idx = report.index()
    fig = _figure(max(5.0, 1.1 * len(cols) + 2), 3.8)
    ax = fig.add_subplot()
    width = 0.8 / len(info.policies)
    for i, policy in enumerate(info.policies):
        xs, ys, lo, hi = [], [], [], []
        for j, col in enumerate(cols):
            c = idx.get((info.name, col.key, policy, col.primary_metric))
            if c is None or c.value is None:
                continue
            xs.append(j + (i - (len(info.policies) - 1) / 2) * width)
            ys.append(100 * c.value)
            lo.append(100 * (c.value - (c.ci_low or 0)))
            hi.append(100 * ((c.ci_high or 0) - c.value))
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=info.labels.get(policy, policy))
    ax.set_xticks(
        range(len(cols)), [cell_name(info, *c.key) for c in cols], rotation=30, ha="right"
    )
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate (%), Wilson 95% CI")
    ax.set_title(f"{info.name}: success per cell")
    ax.legend(fontsize="small")
    return fig


def degradation_plots(report: Report, info: TableInfo) -> list[tuple[str, Any]]:
    """One figure per condition whose levels have magnitudes and per task in it, the base
    condition at x = 0: a curve never mixes tasks, and a ring task's curve is its mean score
    (a rate and a 0-5 mean on one axis would read as one quantity)."""
    groups: dict[tuple[str | None, str], list[Column]] = {}
    for c in info.columns:
        if c.magnitude is not None:
            groups.setdefault((c.condition, c.task), []).append(c)
    per_family = Counter(family for family, _ in groups)
    families = list(per_family)  # first appearance: figures by family, then task
    idx = report.index()
    out = []
    for (family, task), cols in sorted(groups.items(), key=lambda g: families.index(g[0][0])):
        cols.sort(key=lambda c: float(c.magnitude or 0.0))
        name = f"degradation-{family}"
        if per_family[family] > 1:
            name += f"-{slug(task)}"
        out.append((name, _degradation_figure(idx, info, cols)))
    return out


def _degradation_figure(idx: dict[tuple, Any], info: TableInfo, cols: list[Column]) -> Any:
    """One task's curve per policy over one family's magnitudes, with its interval band."""
    first = cols[0]
    base = next(
        (c for c in info.columns if c.condition == info.base_condition and c.task == first.task),
        None,
    )
    scale = 1.0 if first.ordinal else 100.0
    fig = _figure(5.5, 3.6)
    ax = fig.add_subplot()
    for policy in info.policies:
        pts = [(0.0, base)] if base is not None else []
        pts += [(float(c.magnitude or 0.0), c) for c in cols]
        rows = [(x, idx.get((info.name, col.key, policy, col.primary_metric))) for x, col in pts]
        shown = sorted(
            ((x, r) for x, r in rows if r is not None and r.value is not None), key=lambda xr: xr[0]
        )
        if not shown:
            continue
        xs = [x for x, _ in shown]
        line = ax.plot(
            xs,
            [scale * (r.value or 0.0) for _, r in shown],
            marker="o",
            label=info.labels.get(policy, policy),
        )[0]
        ax.fill_between(
            xs,
            [scale * (r.ci_low or 0) for _, r in shown],
            [scale * (r.ci_high or 0) for _, r in shown],
            color=line.get_color(),
            alpha=0.15,
        )
    family = first.condition or ""
    ax.set_xlabel(f"{first.condition_title or family} magnitude ({first.unit or ''}); 0 = base")
    if first.ordinal:
        ax.set_ylabel(f"mean score (0-{first.max_score})")
        ax.set_ylim(0, (first.max_score or 5) * 1.05)
    else:
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(0, 105)
    # the task on a line of its own: a long task title would run off a one-line title
    ax.set_title(
        f"{info.name}: degradation, {family}\n{first.task_title or first.task}", fontsize="medium"
    )
    ax.legend(fontsize="small")
    return fig


def sweep_plots(report: Report, info: TableInfo) -> list[tuple[str, Any]]:
    """One figure per swept policy and task: success against the parameter, Wilson bands,
    the trend test's p in the legend (x = the values, or positions for checkpoints)."""
    from evo0_eval.report.tables.sweep import scores

    rows = [r for r in report.sweeps if r.table == info.name]
    out = []
    for key in dict.fromkeys((r.policy, r.parameter, r.task) for r in rows):
        fig = _figure(5.5, 3.6)
        ax = fig.add_subplot()
        for r in (r for r in rows if (r.policy, r.parameter, r.task) == key):
            xs = scores(r.points)
            pts = [(x, p) for x, p in zip(xs, r.points) if p.rate is not None]
            if not pts:
                continue
            label = f"{cell_name(info, r.task, r.condition, r.level)} (trend p " + (
                f"{r.trend_p:.3g})" if r.trend_p is not None else "–)"
            )
            # pts keeps the points with a rate
            line = ax.plot(
                [x for x, _ in pts],
                [100 * p.rate for _, p in pts],  # type: ignore[operator]  # pts keeps rated points
                marker="o",
                label=label,
            )[0]
            ax.fill_between(
                [x for x, _ in pts],
                [100 * (p.ci_low or 0) for _, p in pts],
                [100 * (p.ci_high or 0) for _, p in pts],
                color=line.get_color(),
                alpha=0.15,
            )
            ax.set_xticks(xs, [p.label for p in r.points])
        ax.set_xlabel(f"{key[0]}: {key[1]}")
        ax.set_ylabel("success rate (%), Wilson 95% band")
        ax.set_ylim(0, 105)
        ax.set_title(f"{info.name}: {key[2]} vs {key[1]}")
        ax.legend(fontsize="small")
        out.append((f"sweep-{slug(key[0])}-{slug(key[1])}-{slug(key[2])}", fig))
    return out


def ring_plot(report: Report, info: TableInfo) -> Any | None:
    dists = [d for d in report.distributions if d.table == info.name]
    if not dists:
        return None
    keys = list(dict.fromkeys(CellKey.of(d) for d in dists))
    fig = _figure(5.5 * len(keys), 3.4)
    for j, key in enumerate(keys):
        ax = fig.add_subplot(1, len(keys), j + 1)
        mine = [d for d in dists if CellKey.of(d) == key]
        width = 0.8 / len(mine)
        for i, d in enumerate(mine):
            total = sum(n for _, n in d.counts) or 1
            freq = dict(d.counts)
            xs = [s + (i - (len(mine) - 1) / 2) * width for s in range(d.max_score + 1)]
            ax.bar(
                xs,
                [100 * freq.get(s, 0) / total for s in range(d.max_score + 1)],
                width,
                label=f"{info.labels.get(d.policy, d.policy)} (n={sum(freq.values())})",
            )
        ax.set_xticks(range(mine[0].max_score + 1))
        ax.set_xlabel("ring score")
        ax.set_ylabel("trials (%)")
        ax.set_title(f"{info.name}: {cell_name(info, *key)} ring scores")
        ax.legend(fontsize="small")
    return fig


def posterior_plot(report: Report, info: TableInfo) -> Any | None:
    import numpy as np
    from scipy.stats import beta

    cols = _binary_columns(info)
    if not cols:
        return None
    idx = report.index()
    ncols = min(4, len(cols))
    nrows = -(-len(cols) // ncols)
    fig = _figure(3.2 * ncols, 2.4 * nrows + 0.4 + 0.25 * len(info.policies))
    x = np.linspace(0, 1, 401)
    for j, col in enumerate(cols):
        ax = fig.add_subplot(nrows, ncols, j + 1)
        for i, policy in enumerate(info.policies):
            c = idx.get((info.name, col.key, policy, col.primary_metric))
            if c is None or c.k is None:
                continue
            # short labels in the small panels; the full ones (a test double says so) once,
            # below the grid, with the same colour per policy in every panel
            ax.plot(
                x, beta.pdf(x, 1 + c.k, 1 + c.n - c.k), color=f"C{i}", label=f"{policy} {c.k}/{c.n}"
            )
        ax.set_title(cell_name(info, *col.key), fontsize="small")
        ax.set_yticks([])
        ax.legend(fontsize="x-small")
    _policy_legend(fig, info)
    fig.suptitle(f"{info.name}: Beta(1+k, 1+n-k) posterior of the success rate")
    return fig


def _policy_legend(fig: Any, info: TableInfo) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=f"C{i}") for i in range(len(info.policies))]
    fig.legend(
        handles,
        [info.labels.get(p, p) for p in info.policies],
        loc="outside lower center",
        fontsize="small",
        ncols=1,
    )


def figures(report: Report) -> list[tuple[str, str, Any]]:
    """(table name, plot name, figure) for every plot the report has data for. User text
    (names, labels, bindings) is plain text in a plot: no mathtext (a `$` in a task title
    would otherwise be parsed, and an odd one fails the whole report) and no raw controls."""
    from matplotlib import rc_context

    with rc_context({"text.parse_math": False}):
        out = _figures(report)
    for _, _, fig in out:
        _plain_texts(fig)
    return out


def _plain_texts(fig: Any) -> None:
    from matplotlib.text import Text

    for text in fig.findobj(Text):
        shown = controls(text.get_text())
        if shown != text.get_text():
            text.set_text(shown)


def _figures(report: Report) -> list[tuple[str, str, Any]]:
    from evo0_eval.report.render.degradation import drop_plots

    out: list[tuple[str, str, Any]] = []
    for info in report.tables:
        if not any(c.n for c in report.cells_of(info.name)):
            continue
        named = [
            ("success", success_plot(report, info)),
            *degradation_plots(report, info),
            *drop_plots(report, info),
            *sweep_plots(report, info),
            ("rings", ring_plot(report, info)),
            ("posterior", posterior_plot(report, info)),
        ]
        out.extend((info.name, name, fig) for name, fig in named if fig is not None)
    return out


def save_figures(
    figs: list[tuple[str, str, Any]], out: Path, formats: tuple[str, ...] = FORMATS
) -> dict[str, list[Path]]:
    """Write each figure as PNG and SVG; returns the paths per table name."""
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, list[Path]] = {}
    for table, name, fig in figs:
        for fmt in formats:
            path = out / f"{slug(table)}-{name}.{fmt}"
            fig.savefig(path, format=fmt, metadata=_metadata(fmt))
            paths.setdefault(table, []).append(path)
    return paths


def _metadata(fmt: str) -> dict:
    return {"Date": None} if fmt == "svg" else {"Software": None} if fmt == "png" else {}


def data_uri(fig: Any, fmt: str = "svg") -> str:
    """The figure as a base64 data URI: an <img> source needing no request (and an SVG
    loaded as an image runs no script)."""
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, metadata=_metadata(fmt))
    mime = "image/svg+xml" if fmt == "svg" else "image/png"
    return f"data:{mime};base64,{base64.b64encode(buf.getvalue()).decode('ascii')}"
