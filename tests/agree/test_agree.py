"""`evo0-eval agree`: rank metrics checked against hand computations, cells matched by
task/condition/level with the unmatched listed, `--real evo0-paper`, undefined not NaN."""

from __future__ import annotations

import json

import pytest

from evo0_eval.agree.match import agree, reference_counts
from evo0_eval.agree.metrics import mmrv, rank_agreement
from evo0_eval.protocol.loader import load_protocol
from evo0_eval.report.tables.reference import load_reference, reference_rows
from evo0_eval.stats import newcombe_diff_ci
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes.bulk import insert_campaign
from evo0_eval.transfer.importer import validate_file
from tests.conftest import write
from tests.report.conftest import invoke

SIM = [0.9, 0.5, 0.1]
REAL = [0.8, 0.2, 0.4]


def test_mmrv_by_hand():
    # only policies 2 and 3 swap; each of them violates by the real margin |0.2 - 0.4|
    assert mmrv(SIM, REAL) == pytest.approx(0.4 / 3)
    # the weights are the second argument's margins: reversed, they are |0.5 - 0.1|
    assert mmrv(REAL, SIM) == pytest.approx(0.8 / 3)
    assert mmrv([0.3, 0.6], [0.3, 0.6]) == 0.0
    # a tie in sim and an order in real is a violation (strict comparison), for policy 2 only
    assert mmrv([0.5, 0.5], [0.2, 0.6]) == pytest.approx(0.2)


def test_correlations_by_hand():
    r = rank_agreement(SIM, REAL)
    # Pearson: cov 0.16 / sqrt(0.32 * 0.18667)
    assert r.pearson == pytest.approx(0.16 / (0.32 * (0.56 / 3)) ** 0.5)
    assert r.spearman == pytest.approx(0.5)  # ranks (3,2,1) vs (3,1,2): 1 - 6*2/(3*8)
    assert r.kendall == pytest.approx(1 / 3)  # 2 concordant, 1 discordant pair
    assert r.n_policies == 3 and r.undefined == ()


def test_too_few_policies_or_constant_rates_are_undefined():
    two = rank_agreement([0.9, 0.1], [0.7, 0.3])
    assert (two.pearson, two.spearman, two.kendall) == (None, None, None)
    assert two.mmrv == 0.0
    assert any("2 policies (needs 3)" in why for why in two.undefined)
    one = rank_agreement([0.5], [0.5])
    assert one.mmrv is None and "mmrv: 1 policies (needs 2)" in one.undefined
    flat = rank_agreement([0.5, 0.5, 0.5], [0.1, 0.2, 0.3])
    assert flat.pearson is None and flat.mmrv is not None
    assert any("same sim success rate" in why for why in flat.undefined)


def test_cells_matched_unmatched_listed_and_rates_pooled_per_task():
    sim = {
        ("a", None, None, "p"): (9, 10),
        ("a", None, None, "q"): (5, 10),
        ("b", None, None, "p"): (3, 10),
        ("c", None, None, "p"): (1, 10),
    }
    real = {
        ("a", None, None, "p"): (6, 10),
        ("a", None, None, "q"): (2, 10),
        ("b", None, None, "p"): (5, 10),
        ("b", None, None, "q"): (0, 0),
        ("d", None, None, "p"): (2, 5),
    }
    res = agree(sim, real, sim_label="s", real_label="r")
    assert [(c.task, c.policy) for c in res.cells] == [("a", "p"), ("a", "q"), ("b", "p")]
    first = res.cells[0].to_dict()
    assert first["diff"] == pytest.approx(0.3)
    assert (first["diff_ci_low"], first["diff_ci_high"]) == pytest.approx(
        newcombe_diff_ci(9, 10, 6, 10)
    )
    # an empty cell (0 trials) counts as absent
    assert [(u.side, u.task) for u in res.unmatched] == [("sim", "c"), ("real", "d")]
    a = res.tasks[0]
    assert a.task == "a" and a.sim_rates == (0.9, 0.5) and a.real_rates == (0.6, 0.2)
    # pooled over a and b: p = 12/20 sim, 11/20 real; q = 5/10, 2/10
    assert res.pooled.sim_rates == (0.6, 0.5) and res.pooled.real_rates == (0.55, 0.2)
    out = json.dumps(res.to_dict())
    assert "NaN" not in out and json.loads(out)["tasks"][0]["pearson"] is None


def test_reference_stages_use_the_last_stage_and_ring_means_are_left_out():
    counts, notes = reference_counts(reference_rows(load_reference("evo0-paper")))
    assert counts[("can_frontal", "distractor", "distractor", "evo0")] == (7, 10)  # placed
    assert counts[("play_jenga", None, None, "openvla_oft")] == (11, 20)
    assert not any(k[0] == "centering" for k in counts)
    assert any("centering" in n for n in notes)


PROTOCOL = """\
name: agreeing
version: "1"
policies: {baseline: pi0, compare: [evo0, openvla_oft]}
tasks:
  - {id: play_jenga, title: J, instruction: j, trials: 10}
  - {id: extra, title: E, instruction: e, trials: 10}
"""


def _campaign(tmp_path, db: str, name: str, counts: dict) -> None:
    lines = ["task,policy,initial,success"]
    for (task, policy), k in counts.items():
        lines += [f"{task},{policy},{i + 1},{'y' if i < k else 'n'}" for i in range(10)]
    f = write(tmp_path / f"{name}.csv", "\n".join(lines) + "\n")
    loaded = load_protocol(tmp_path / "agreeing.yaml")
    store = open_store(db)
    with store.session() as s:
        insert_campaign(s, loaded, validate_file(f, loaded.protocol), source=str(f))
    store.close()


@pytest.fixture
def two_campaigns(tmp_path):
    write(tmp_path / "agreeing.yaml", PROTOCOL)
    db = str(tmp_path / "t.db")
    _campaign(
        tmp_path,
        db,
        "sim",
        {
            ("play_jenga", "pi0"): 9,
            ("play_jenga", "evo0"): 5,
            ("play_jenga", "openvla_oft"): 1,
            ("extra", "pi0"): 4,
        },
    )
    _campaign(
        tmp_path,
        db,
        "real",
        {("play_jenga", "pi0"): 8, ("play_jenga", "evo0"): 2, ("play_jenga", "openvla_oft"): 4},
    )
    return db


@pytest.mark.slow
def test_cli_json_between_two_campaigns(two_campaigns):
    res = invoke("agree", "--db", two_campaigns, "--sim", "1", "--real", "2", "--format", "json")
    assert res.returncode == 0, res.stdout + res.stderr
    data = json.loads(res.stdout)
    task = data["tasks"][0]
    assert set(task) >= {"task", "pearson", "mmrv", "spearman", "kendall", "n_policies"}
    assert task["mmrv"] == pytest.approx(0.4 / 3) and task["spearman"] == pytest.approx(0.5)
    assert set(data["cells"][0]) >= {
        "task",
        "condition",
        "level",
        "policy",
        "sim",
        "real",
        "diff",
        "diff_ci_low",
        "diff_ci_high",
    }
    assert data["unmatched"] == [
        {"side": "sim", "task": "extra", "condition": None, "level": None, "policy": "pi0"}
    ]
    assert data["pooled"]["n_policies"] == 3


@pytest.mark.slow
def test_cli_table_against_the_paper(two_campaigns):
    res = invoke("agree", "--db", two_campaigns, "--sim", "1", "--real", "evo0-paper")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "reference evo0-paper" in res.stdout
    # Jenga published 11/20, 13/20, 11/20: sim's 9/10 vs real 55% is listed as a cell
    assert "sim 9/10 (90%)  real 11/20 (55%)" in res.stdout
    assert "unmatched" in res.stdout
    assert (
        "real  peg_in_hole" in res.stdout and "the whole task (2 cell-policy pairs)" in res.stdout
    )


def test_cli_bad_campaign_is_one_line(two_campaigns):
    res = invoke("agree", "--db", two_campaigns, "--sim", "x1", "--real", "2")
    assert res.returncode == 1 and "--sim" in res.stderr and "campaign id" in res.stderr
    res = invoke("agree", "--db", two_campaigns, "--sim", "1", "--real", "99")
    assert res.returncode == 1 and "99" in res.stderr
    res = invoke("agree", "--db", two_campaigns, "--sim", "1", "--real", "no-such-paper")
    assert res.returncode == 1 and "unknown reference" in res.stderr
