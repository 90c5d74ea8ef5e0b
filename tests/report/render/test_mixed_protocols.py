"""Reports of protocols the paper does not have: two tasks of different score kinds under one
condition whose levels have magnitudes (issue: joints, item 3). Every format renders, each
degradation curve is one task's, and Table II groups its rows by task."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from evo0_eval.scoring import Outcome
from tests.conftest import write
from tests.report.conftest import invoke, record_all

MIXED = """\
name: mixed
version: 1
seed: 3
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: ring, title: Ring task, instruction: center it, trials: 4, score: {kind: rings, max: 5}}
  - {id: pick, title: Pick, instruction: pick it, trials: 4}
conditions:
  - {id: base, title: Base}
  - id: light
    title: Lighting
    levels:
      - {id: dim, title: Dim, magnitude: 0.5}
      - {id: dark, title: Dark, magnitude: 1.0}
"""


@pytest.fixture
def mixed_db(tmp_path: Path) -> str:
    rng = random.Random(1)
    db = f"sqlite:///{tmp_path / 'mixed.db'}"

    def outcome(trial):
        if trial.task == "ring":
            return Outcome(score=rng.randint(0, 5))
        return Outcome(success=rng.random() < 0.5)

    record_all(db, write(tmp_path / "mixed.yaml", MIXED), outcome)
    return db


@pytest.mark.parametrize("fmt", ["md", "html", "latex", "csv", "json", "table"])
def test_every_format_renders(mixed_db, tmp_path, fmt):
    res = invoke("report", "--db", mixed_db, "--format", fmt, "--out", str(tmp_path / "out"))
    assert res.returncode == 0, res.stderr


def test_one_degradation_plot_per_task_and_score_kind(mixed_db):
    import numpy as np

    from evo0_eval.report.collect import collect_report
    from evo0_eval.report.render.plots import figures
    from evo0_eval.store.reads.queries import ReportQueries
    from evo0_eval.store.schema.db import open_store

    store = open_store(mixed_db)
    try:
        with store.session() as s:
            q = ReportQueries(s)
            report = collect_report(
                q, q.campaigns(None), baseline=None, rng=np.random.default_rng(0)
            )
    finally:
        store.close()
    figs = {name: fig for _, name, fig in figures(report)}
    assert {"degradation-light-ring", "degradation-light-pick"} <= set(figs)
    assert "degradation-light" not in figs
    ring_axis = figs["degradation-light-ring"].axes[0]
    assert ring_axis.get_ylabel().startswith("mean score")
    assert figs["degradation-light-pick"].axes[0].get_ylabel() == "success rate (%)"
    # One curve per policy, each over base + two magnitudes of its own task only.
    assert [len(line.get_xdata()) for line in ring_axis.get_lines()] == [3, 3]


def test_table_two_groups_rows_by_task(mixed_db, tmp_path):
    res = invoke("report", "--db", mixed_db, "--format", "json", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    data = json.loads(next(tmp_path.glob("*.json")).read_text())
    cells = [(c["task"], c["condition"], c["level"]) for c in data["cells"] if c["policy"] == "pi0"]
    tasks = [t for t, _, _ in dict.fromkeys(cells)]
    # Each task's rows are one block: ring's three cells, then pick's three.
    assert tasks == ["ring"] * 3 + ["pick"] * 3
    assert [lv for t, _, lv in dict.fromkeys(cells) if t == "pick"] == ["base", "dim", "dark"]


def test_posterior_panels_name_the_policy_and_the_figure_gives_the_full_labels(tmp_path):
    """A test double's long label ("pi0 ← scripted:noisy") once below the grid, not in every
    small panel, where it collapsed the axes."""
    import numpy as np

    from evo0_eval.report.collect import collect_report
    from evo0_eval.report.render.plots import figures
    from evo0_eval.store.reads.queries import ReportQueries
    from evo0_eval.store.schema.db import open_store

    db = f"sqlite:///{tmp_path / 'labels.db'}"
    record_all(
        db,
        write(tmp_path / "mixed.yaml", MIXED),
        lambda t: Outcome(score=2) if t.task == "ring" else Outcome(success=True),
        binding=lambda t: "scripted:noisy",
    )
    store = open_store(db)
    try:
        with store.session() as s:
            q = ReportQueries(s)
            report = collect_report(
                q, q.campaigns(None), baseline=None, rng=np.random.default_rng(0)
            )
    finally:
        store.close()
    (fig,) = [f for _, name, f in figures(report) if name == "posterior"]
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        "pi0 ← scripted:noisy",
        "evo0 ← scripted:noisy",
    ]
    for ax in fig.axes:
        assert all("←" not in t.get_text() for t in ax.get_legend().get_texts())
