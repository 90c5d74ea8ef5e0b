"""The paper's reference data: loads, matches the shipped protocols, reproduces the printouts."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Protocol, StagesScore
from evo0_eval.report.tables.reference import (
    ScoreResult,
    load_reference,
    reference_names,
    reference_rows,
)
from evo0_eval.stats import compare_binary, holm

REPO = Path(__file__).resolve().parents[3]
REF_FILE = REPO / "protocols" / "reference" / "evo0-paper.yaml"


@pytest.fixture(scope="module")
def ref():
    return load_reference("evo0-paper")


def _row(rows, table, task, policy, metric="success", level=None):
    return next(
        r
        for r in rows
        if (r.table, r.task, r.policy, r.metric) == (table, task, policy, metric)
        and (level is None or r.level == level)
    )


def test_loads_with_three_tables(ref):
    assert "evo0-paper" in reference_names()
    assert [t.id for t in ref.tables] == ["realworld", "robustness", "rlbench"]
    assert ref.source.url and ref.source.citation and "Evo-0" in ref.title
    assert all(t.source.locator for t in ref.tables)


def test_counts_reproduce_published_percentages(ref):
    rows = reference_rows(ref)
    peg = _row(rows, "realworld", "peg_in_hole", "evo0")
    assert (peg.k, peg.n) == (10, 15) and round(100 * peg.k / peg.n, 2) == 66.67 == peg.percent
    assert _row(rows, "realworld", "middle_bottle", "pi0").percent == 13.30  # 2/15, printed so
    for r in rows:
        if r.k is not None:
            assert abs(100 * r.k / r.n - r.percent) <= 0.05, r
            assert r.value == pytest.approx(r.k / r.n)
    assert len(rows) == 5 * 2 + 12 * 2 + 5 * 3


def test_trial_numbers_match_the_paper(ref):
    rows = reference_rows(ref)
    n_by_task = {r.task: r.n for r in rows if r.table == "realworld"}
    assert n_by_task == {
        "centering": 15,
        "peg_in_hole": 15,
        "middle_bottle": 15,
        "can_shelf": 10,
        "transparent": 20,
    }
    assert {r.n for r in rows if r.table == "robustness"} == {10}
    assert {r.n for r in rows if r.table == "rlbench"} == {20}


def test_published_averages_are_plain_means_of_the_percents(ref):
    for table in ref.tables:
        avg = table.published_average
        if avg is None:
            continue
        for policy, printed in avg.percent.items():
            cells = [e.results[policy].percent for e in table.entries if policy in e.results]
            assert sum(cells) / len(cells) == pytest.approx(printed, abs=0.01), (table.id, policy)


def test_ring_task_is_a_mean_not_a_count(ref):
    rows = reference_rows(ref)
    ring = [r for r in rows if r.task == "centering"]
    assert [r.policy for r in ring] == ["pi0", "evo0"] and all(r.k is None for r in ring)
    pi0 = ring[0]
    assert pi0.score_max == 5 and pi0.percent == 59.33
    total = pi0.percent / 100 * pi0.score_max * pi0.n
    assert total == pytest.approx(44.5, abs=0.01)  # not an integer sum of integer scores
    assert ring[1].value == pytest.approx(3.43, abs=0.005)  # the caption's "3.43 out of 5"
    entry = ref.table("realworld").entries[0]
    assert isinstance(entry.results["evo0"], ScoreResult)


def test_ids_match_the_shipped_protocols(ref):
    for table in ref.tables:
        if table.protocol is None:
            continue
        path = REPO / "protocols" / f"{table.protocol.removeprefix('evo0-')}.yaml"
        proto = Protocol.model_validate(yaml.safe_load(path.read_text()))
        assert proto.name == table.protocol
        cells = {c.key: c for c in proto.cells()}
        for e in table.entries:
            cell = cells[(e.task, e.condition, e.level)]
            score = cell.score
            if isinstance(score, StagesScore):
                assert e.metric in score.stages
            else:
                assert e.metric == ("score" if score.kind == "rings" else "success")
            assert set(e.results) == set(proto.policies.all)
            assert all(r.n == cell.task.trials for r in e.results.values())
        assert len(table.entries) == sum(
            len(c.score.stages) if isinstance(c.score, StagesScore) else 1 for c in cells.values()
        )


def test_staged_distractor_overall_never_exceeds_pick(ref):
    rows = [r for r in reference_rows(ref) if r.condition == "distractor"]
    for policy in ("pi0", "evo0"):
        pick = next(r for r in rows if r.policy == policy and r.metric == "picked_correct")
        placed = next(r for r in rows if r.policy == policy and r.metric == "placed")
        assert placed.k <= pick.k
    assert {r.level for r in rows} == {"distractor"}  # implicit level named after condition


def test_rows_put_the_baseline_first(ref):
    rows = reference_rows(ref)
    for i in range(0, 34, 2):
        assert rows[i].policy == "pi0"
    jenga = [r.policy for r in rows if r.task == "play_jenga"]
    assert jenga == ["pi0", "evo0", "openvla_oft"]


def test_reference_statistics_on_paper_counts(ref):
    """The reference rows feed the statistics directly: peg-in-hole is the strongest cell."""
    rows = reference_rows(ref)
    binary = ["peg_in_hole", "middle_bottle", "can_shelf", "transparent"]
    ps = []
    for task in binary:
        a, b = _row(rows, "realworld", task, "evo0"), _row(rows, "realworld", task, "pi0")
        ps.append(compare_binary(a.k, a.n, b.k, b.n).p_value)
    assert min(ps) == ps[0] and holm(ps)[0] == pytest.approx(4 * ps[0])


def test_unknown_name_lists_available():
    with pytest.raises(UserError, match=r"unknown reference 'evo0-papr' \(available: .*evo0-paper"):
        load_reference("evo0-papr")


def _write(tmp_path, text: str) -> str:
    path = tmp_path / "custom.yaml"
    path.write_text(text)
    return str(path)


def test_load_by_path_and_bad_files(tmp_path):
    data = yaml.safe_load(REF_FILE.read_text())
    assert load_reference(_write(tmp_path, yaml.safe_dump(data))).name == "evo0-paper"

    data["tables"][0]["entries"][1]["results"]["evo0"]["k"] = 9  # 9/15 is not 66.67%
    with pytest.raises(UserError, match=r"does not match the published 66.67%"):
        load_reference(_write(tmp_path, yaml.safe_dump(data)))

    data = yaml.safe_load(REF_FILE.read_text())
    data["tables"][0]["colour"] = "red"
    with pytest.raises(UserError, match="colour"):
        load_reference(_write(tmp_path, yaml.safe_dump(data)))

    data = yaml.safe_load(REF_FILE.read_text())
    data["tables"][1]["entries"][0]["results"]["gpt"] = {"k": 1, "n": 10, "percent": 10}
    with pytest.raises(UserError, match="unknown policy 'gpt'"):
        load_reference(_write(tmp_path, yaml.safe_dump(data)))

    with pytest.raises(UserError, match="cannot read reference"):
        load_reference(_write(tmp_path, "tables: [unclosed"))
    with pytest.raises(UserError, match="not found"):
        load_reference(str(tmp_path / "missing.yaml"))
