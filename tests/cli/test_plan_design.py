"""`plan PROTOCOL --design`: per binary cell the fixed paired design at the target power and
the cheapest valid stopping design, exact figures (checked against an independent
enumeration), JSON keys as issue 23 names them, and `--write` as a new protocol version."""

from __future__ import annotations

import json
import math

import pytest

from evo0_eval.protocol import load_protocol
from evo0_eval.stats import designs as ds
from tests.conftest import cli, write

PROTO = """\
name: seq
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 10}
"""
RING = "  - {id: ring, title: R, instruction: r, trials: 10, score: {kind: rings, max: 5}}\n"
ARGS = ("--design", "--baseline-rate", "0.2", "--effect", "0.6")


def _brute_power(p1: float, p2: float, n: int, alpha: float) -> float:
    """The fixed two-sided exact sign test's reject rate by enumerating (W, L) counts."""
    pw, pl = p2 * (1 - p1), p1 * (1 - p2)
    out = 0.0
    for w in range(n + 1):
        for lo in range(n + 1 - w):
            d, k = w + lo, max(w, lo)
            p = (
                1.0
                if d == 0
                else min(1.0, 2 * sum(math.comb(d, i) for i in range(k, d + 1)) / 2**d)
            )
            if w != lo and p <= alpha:
                out += (
                    math.comb(n, w)
                    * math.comb(n - w, lo)
                    * pw**w
                    * pl**lo
                    * (1 - pw - pl) ** (n - w - lo)
                )
    return out


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    path = write(tmp_path_factory.mktemp("d") / "seq.yaml", PROTO + RING)
    r = cli("plan", str(path), *ARGS, "--format", "json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_json_has_the_issues_keys_and_exact_figures(rows):
    pick, ring = rows
    assert (pick["task"], pick["condition"], pick["level"]) == ("pick", None, None)
    assert ring["recommended"] is None and "ring score" in ring["note"]
    for part in ("fixed", "recommended"):
        assert set(pick[part]) >= {"rule", "n_max", "size", "power", "ess_h0", "ess_h1", "stopping"}
    fx, rec = pick["fixed"], pick["recommended"]
    alpha = pick["alpha"]
    assert alpha == 0.05  # one binary cell x one compared policy: no Bonferroni share
    # the fixed n is the smallest reaching 80 % power, by an independent enumeration
    n = fx["n_max"]
    assert _brute_power(0.2, 0.8, n, alpha) == pytest.approx(fx["power"], abs=1e-12)
    assert fx["power"] >= 0.8 > _brute_power(0.2, 0.8, n - 1, alpha)
    assert (
        fx["size"] == pytest.approx(_brute_power(0.2, 0.2, n, alpha), abs=1e-12)
        and fx["size"] <= alpha
    )
    assert fx["ess_h0"] == fx["ess_h1"] == n and fx["stopping"] == {"rule": "none"}
    # the recommended design is valid, as powerful, and cheaper under H1
    assert rec["power"] >= 0.8 and rec["size"] <= alpha
    assert rec["ess_h1"] < fx["ess_h1"] and pick["saving_h1"] == pytest.approx(
        1 - rec["ess_h1"] / n
    )
    assert pick["wald_bound_h1"] < rec["ess_h1"]


def test_every_family_is_searched_and_the_recommendation_is_the_objectives_minimum():
    found = ds.search(0.2, 0.8, objective="average")
    rules = {(d.rule, len(d.looks or ()), d.spending, d.futility) for d in found["designs"]}
    assert {r[0] for r in rules} == {"fixed", "curtail", "anytime", "group-sequential"}
    assert {r[1] for r in rules if r[0] == "group-sequential"} == {2, 3, 4, 5}
    assert all(d.power >= 0.8 and d.size <= 0.05 for d in found["designs"])
    assert all(d.ess_h1 >= found["bound"] for d in found["designs"])  # no design beats Wald
    best = min(d.score("average") for d in found["designs"])
    assert found["recommended"].score("average") == best
    assert found["designs"][1].power == pytest.approx(
        found["fixed"].power, abs=1e-12
    )  # curtailment costs no power


def test_write_makes_a_new_version_that_loads_and_never_overwrites(tmp_path):
    path = write(tmp_path / "seq.yaml", PROTO)
    r = cli("plan", str(path), *ARGS, "--write")
    assert r.returncode == 0, r.stderr
    new = tmp_path / "seq.v2.yaml"
    assert f"wrote {new}" in r.stdout and path.read_text() == PROTO
    p = load_protocol(new).protocol
    js = json.loads(cli("plan", str(path), *ARGS, "--format", "json").stdout)[0]
    block = js["recommended"]["stopping"]
    assert p.version == "2" and p.tasks[0].stopping.rule == block["rule"]
    assert p.tasks[0].stopping.n_max == block["n_max"] <= p.tasks[0].trials
    again = cli("plan", str(path), *ARGS, "--write")
    assert again.returncode == 1 and "exists; give --out" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    out = tmp_path / "chosen.yaml"
    assert cli("plan", str(path), *ARGS, "--write", "--out", str(out)).returncode == 0
    assert load_protocol(out).protocol.tasks[0].stopping.rule == block["rule"]


@pytest.mark.parametrize(
    "extra,msg",
    [
        (("--objective", "fastest"), "--objective must be one of h1, average, minimax"),
        (("--effect", "0.9"), "is not a rate"),
        (("--target-power", "1.5"), "--target-power must be in (0, 1)"),
    ],
)
def test_bad_options_are_one_line_and_write_nothing(tmp_path, extra, msg):
    path = write(tmp_path / "seq.yaml", PROTO)
    r = cli("plan", str(path), *ARGS, *extra, "--write")
    assert r.returncode == 1 and msg in r.stderr and "Traceback" not in r.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["seq.yaml"]


def test_plan_power_gives_a_curtailed_cell_its_exact_expected_pairs(tmp_path):
    path = write(
        tmp_path / "c.yaml", PROTO.replace("trials: 10}", "trials: 10, stopping: {rule: curtail}}")
    )
    r = cli("plan", str(path), "--power", "--format", "json")
    assert r.returncode == 0, r.stderr
    e = json.loads(r.stdout)[0]["expected_pairs"]
    assert e["rule"] == "curtail" and 0 < e["mean_pairs"] < 10
    assert e["power"] == pytest.approx(_brute_power(0.3, 0.6, 10, 0.05), abs=1e-12)


def test_the_table_shows_fixed_and_recommended_side_by_side(tmp_path):
    path = write(tmp_path / "seq.yaml", PROTO)
    r = cli("plan", str(path), *ARGS)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "pick: 0.2 -> 0.8, alpha 0.05 per cell, objective h1"
    assert lines[1].split()[:4] == ["fixed", "fixed", "n_max", "14"]
    assert lines[2].startswith("  recommended ") and "power 0." in lines[2]
    assert lines[3].startswith("  saving ") and "no valid test needs fewer than" in lines[3]
    assert not (tmp_path / "seq.v2.yaml").exists()  # without --write nothing is written
