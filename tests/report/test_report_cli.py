"""`evo0-eval report` and `reference show` through the real CLI: JSON contract keys and
values on a known campaign, files under --out, and the bad-input errors."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from evo0_eval import stats
from evo0_eval.protocol.loader import load_protocol
from evo0_eval.store.reads import blinding_rows
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lifecycle
from tests.conftest import PROTOCOLS, cli
from tests.report.conftest import PAPER, invoke

REPORTS_PAGE = Path(__file__).resolve().parents[2] / "docs" / "reports.md"
ROW_KINDS = {"ring": ("metric", "score")}  # "... on ring rows": the rows whose metric is score


def documented_contract() -> dict[str, tuple[set[str], dict[str, tuple[str, str]]]]:
    """The JSON contract as docs/reports.md states it (not as the serialisers define it): per
    top-level key, the keys every row has and the keys only some rows have (`x` on ring rows).
    Asides between em dashes list values, not keys, and are dropped."""
    text = REPORTS_PAGE.read_text(encoding="utf-8")
    start = text.index("The JSON contract (`--format json`)")
    para = " ".join(text[start : text.index("\n\n", start)].split())
    out = {}
    for name, inner in re.findall(r"`(\w+)` \(([^()]*)\)", para):
        inner = re.sub(r"—[^—]*—", "", inner)
        if "`" not in inner:  # prose (provenance): only the key itself is contract
            out[name] = (set(), {})
            continue
        only = {k: ROW_KINDS[kind] for k, kind in re.findall(r"`(\w+)` on (\w+) rows", inner)}
        keys = set(re.findall(r"`(\w+)`", inner)) - only.keys()
        out[name] = (keys, only)
    return out


def test_readme_contract_parses():
    contract = documented_contract()
    assert set(contract) == {"cells", "comparisons", "pooled", "tags", "provenance"}
    assert contract["tags"][0] == {"table", "policy", "tag", "count", "failed", "n"}
    assert {"table", "metric", "value", "ci_low", "ci_high"} <= contract["cells"][0]
    assert "success" not in contract["cells"][0]  # a value in an aside, not a key
    assert contract["cells"][1] == {"percent_of_max": ("metric", "score")}
    assert {"p_adjusted", "diff_ci_high", "test"} <= contract["comparisons"][0]


def _json(db: str, *extra: str) -> dict:
    res = invoke("report", "--db", db, "--format", "json", "--out", "-", *extra)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


@pytest.mark.slow
def test_json_contract_on_the_paper_campaign(paper_db):
    data = _json(paper_db)
    contract = documented_contract()
    assert set(contract) <= data.keys()
    for name, (keys, only) in contract.items():
        rows = data[name] if isinstance(data[name], list) else []
        assert rows or name in ("provenance", "tags"), name  # no tagged failures here
        for row in rows:
            assert keys <= row.keys(), (name, keys - row.keys())
            for key, (field, value) in only.items():
                assert (key in row) == (row[field] == value), (name, key, row)
    peg = {c["policy"]: c for c in data["cells"] if c["task"] == "peg_in_hole"}
    assert (peg["pi0"]["n"], peg["pi0"]["value"], peg["evo0"]["value"]) == (15, 0.2, 10 / 15)
    assert [peg["pi0"]["ci_low"], peg["pi0"]["ci_high"]] == pytest.approx(list(stats.wilson(3, 15)))
    ring = next(c for c in data["cells"] if c["task"] == "centering" and c["policy"] == "pi0")
    assert ring["metric"] == "score" and ring["percent_of_max"] == pytest.approx(ring["value"] * 20)
    comps = {c["task"]: c for c in data["comparisons"]}
    expect = stats.compare_binary(10, 15, 3, 15)
    assert comps["peg_in_hole"]["p_value"] == pytest.approx(expect.p_value)
    assert comps["peg_in_hole"]["test"] == expect.test
    assert comps["peg_in_hole"]["diff_ci_low"] == pytest.approx(expect.diff_ci_low)
    holm = stats.holm([comps[t]["p_value"] for t in comps])
    assert [comps[t]["p_adjusted"] for t in comps] == pytest.approx(holm)
    assert comps["centering"]["test"].startswith("brunner-munzel")
    pooled = data["pooled"]
    strata = [
        (PAPER[t]["evo0"], n, PAPER[t]["pi0"], n)
        for t, n in (
            ("peg_in_hole", 15),
            ("middle_bottle", 15),
            ("can_shelf", 10),
            ("transparent", 20),
        )
    ]
    # the campaign records pairs (shared initial conditions), so the primary is the
    # stratified exact McNemar over them (issue 22 item 9): successes sit at the first k
    # initial conditions, so each cell's discordant pairs all go one way
    from statsmodels.stats.contingency_tables import mcnemar

    b = sum(max(k1 - k0, 0) for k1, _, k0, _ in strata)
    c = sum(max(k0 - k1, 0) for k1, _, k0, _ in strata)
    n = sum(n for _, n, _, _ in strata)
    exact = mcnemar([[0, b], [c, n - b - c]], exact=True).pvalue
    assert len(pooled) == 1 and pooled[0]["p_value"] == pytest.approx(exact, rel=1e-12)
    assert pooled[0]["paired"] is True and pooled[0]["pairs"] == n
    assert pooled[0]["diff"] == pytest.approx((b - c) / n)
    assert pooled[0]["diff_ci_low"] < pooled[0]["diff"] < pooled[0]["diff_ci_high"]
    assert stats.pooled_stratified(strata).p_value != pytest.approx(exact)  # not the CMH
    prov = data["provenance"]
    assert prov["campaign_ids"] == [1] and prov["operators"] == ["alice"]
    p = prov["protocols"][0]
    assert (p["name"], p["version"], len(p["sha256"])) == ("evo0-realworld", "1", 64)
    assert p["trials"] == {"done": 150, "invalid": 0, "pending": 0}
    assert data["descriptive"][0]["descriptive"] is True
    family = data["tables"][0]["adjustment"]["family"]
    assert len(family) == 5 and any(f.startswith("centering:score") for f in family)


@pytest.mark.slow
def test_default_terminal_table_and_files(paper_db, tmp_path):
    res = invoke("report", "--db", paper_db)
    assert res.returncode == 0, res.stderr
    assert (
        "peg_in_hole (15)" in res.stdout and "10/15" in res.stdout and "Average (75)*" in res.stdout
    )
    out = tmp_path / "rep"
    for fmt in ("md", "latex", "html", "csv"):
        res = invoke("report", "--db", paper_db, "--format", fmt, "--out", str(out))
        assert res.returncode == 0, res.stderr
    names = {p.name for p in out.iterdir()}
    assert {
        "report.md",
        "report.tex",
        "report.html",
        "report-cells.csv",
        "report-comparisons.csv",
        "report-pooled.csv",
    } <= names
    plots = {p.name for p in (out / "plots").iterdir()}
    assert "evo0-realworld-success.png" in plots and "evo0-realworld-rings.svg" in plots
    assert "](plots/evo0-realworld-success.png)" in (out / "report.md").read_text()


@pytest.mark.slow
def test_default_out_is_reports_folder(paper_db, tmp_path):
    res = invoke("report", "--db", paper_db, "--format", "json", cwd=tmp_path)
    assert res.returncode == 0 and (tmp_path / "reports" / "report.json").is_file()


@pytest.mark.slow
def test_bad_input_errors(paper_db, tmp_path):
    res = cli("report", "--db", paper_db, "--campaign", "7")
    assert res.returncode == 1 and "no campaign 7; campaigns here: 1" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = cli("report", "--db", paper_db, "--baseline", "pi1")
    assert res.returncode == 1 and "policies: pi0, evo0" in res.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")
    # --out unwritable is reported before any work: even the missing database is not opened
    res = cli(
        "report",
        "--db",
        str(tmp_path / "missing.db"),
        "--format",
        "md",
        "--out",
        str(blocker / "sub"),
    )
    assert res.returncode == 1 and "--out" in res.stderr and "database" not in res.stderr
    assert not (tmp_path / "missing.db").exists()
    res = cli("report", "--db", paper_db, "--reference", "no-such-paper")
    assert res.returncode == 1 and "unknown reference" in res.stderr


@pytest.mark.slow
@pytest.mark.parametrize("where", ["under_a_file", "is_a_file"])
def test_out_permission_denied(paper_db, tmp_path, where):
    """An unwritable --out on a real campaign: one line, exit 1, nothing written. A path under
    a regular file, or a regular file itself, is unwritable for root too (how CI runs), where a
    read-only folder is not."""
    blocker = tmp_path / "out-blocker"
    blocker.write_text("x")
    out = blocker / "sub" if where == "under_a_file" else blocker
    before = sorted(tmp_path.rglob("*"))
    res = cli("report", "--db", paper_db, "--format", "json", "--out", str(out))
    assert res.returncode == 1 and "cannot write there" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert blocker.read_text() == "x" and sorted(tmp_path.rglob("*")) == before


def test_empty_campaign_says_so(tmp_path, db_url):
    db = db_url
    store = open_store(db)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(PROTOCOLS / "robustness.yaml"))
        blinding_rows.record_unblind(
            s, camp, "coordinator", "report test"
        )  # blinded: see blinding.py
    store.close()
    res = invoke("report", "--db", db)
    assert res.returncode == 0, res.stderr
    assert "No scored trials" in res.stdout and "has no scored trials yet" in res.stdout
    data = _json(db)
    assert data["empty"] is True and all(c["n"] == 0 for c in data["cells"])
    assert all(c["p_value"] is None for c in data["comparisons"])


@pytest.mark.slow
def test_reference_show_and_report_reference(paper_db):
    res = invoke("reference", "show", "evo0-paper")
    assert res.returncode == 0, res.stderr
    assert "10/15" in res.stdout and "rlbench" in res.stdout and "0.013" in res.stdout
    data = _json(paper_db, "--reference", "evo0-paper")
    peg = next(c for c in data["cells"] if c["task"] == "peg_in_hole" and c["policy"] == "evo0")
    assert (peg["ref_k"], peg["ref_n"]) == (10, 15)
    assert peg["ref_p_value"] == pytest.approx(stats.consistency(10, 15, 10, 15)[0])
    ring = next(c for c in data["cells"] if c["task"] == "centering" and c["policy"] == "evo0")
    assert ring["ref_value"] == pytest.approx(3.4335) and ring["ref_p_value"] is None
    res = invoke(
        "report", "--db", paper_db, "--reference", "evo0-paper", "--format", "md", "--out", "-"
    )
    assert "reproduction check" in res.stdout.lower()


def test_reference_show_json_statistics():
    res = invoke("reference", "show", "evo0-paper", "--format", "json", "--out", "-")
    data = json.loads(res.stdout)
    peg = next(c for c in data["comparisons"] if c["task"] == "peg_in_hole")
    # Holm over the four binary Table I tasks (the ring task has no published scores)
    family = next(t for t in data["tables"] if t["name"] == "realworld")["adjustment"]["family"]
    assert len(family) == 4
    ps = [c["p_value"] for c in data["comparisons"] if c["table"] == "realworld" and c["p_value"]]
    assert peg["p_adjusted"] == pytest.approx(stats.holm(ps)[0])


@pytest.mark.slow
def test_html_links_trial_videos_relative_to_the_report(tmp_path, db_url):
    from tests.report.conftest import paper_outcome, record_all

    db = db_url
    record_all(
        db,
        PROTOCOLS / "realworld.yaml",
        paper_outcome,
        artifact=lambda t: f"videos/trial {t.id}.mp4" if t.task == "can_shelf" else None,
        binding=lambda t: "scripted:noisy" if t.policy == "pi0" else "scripted:oracle",
    )
    res = invoke("report", "--db", db, "--format", "html", "--out", "reports", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    html = (tmp_path / "reports" / "report.html").read_text()
    assert html.count('href="../videos/trial%20') == 20
    assert "pi0 ← scripted:noisy" in html and "evo0 ← scripted:oracle" in html
    assert html.count('<img class="plot"') == 3


@pytest.mark.slow
def test_hostile_campaign_in_every_format(tmp_path, hostile_protocol, db_url):
    """Titles, bindings, operators and artifact paths from the store are escaped or
    neutralised in every format (the LaTeX compiles: see test_render)."""
    import csv as csvmod
    import re

    from evo0_eval.scoring import Outcome
    from tests.report.conftest import HOSTILE_BINDING, record_all

    db = db_url
    record_all(
        db,
        hostile_protocol,
        lambda t: Outcome(success=t.initial_index % 2 == 0, notes="=cmd|' /C calc'!A0"),
        operator='=HYPERLINK("http://evil.example")',
        binding=lambda t: HOSTILE_BINDING,
        artifact=lambda t: "javascript:alert(1)",
    )
    out = tmp_path / "rep"
    for fmt in ("md", "html", "latex", "csv", "json"):
        assert invoke("report", "--db", db, "--format", fmt, "--out", str(out)).returncode == 0
    html = (out / "report.html").read_text()
    assert "<script" not in html.lower() and "<img src=x" not in html and "<b>bold" not in html
    assert 'href="javascript' not in html and "&lt;img src=x onerror=alert(1)&gt;" in html
    assert not re.search(r"""(src|href)=["']?(https?:|//)""", html)
    md_text = (out / "report.md").read_text()
    assert "<img" not in md_text and "<script" not in md_text
    assert "&lt;img src=x onerror=alert(1)&gt;" in md_text and "&lt;script&gt;" in md_text
    tex = (out / "report.tex").read_text()
    assert "onerror=alert(1)\\textgreater{}\\&\\$\\#\\_\\%\\{\\}\\textbar{}" in tex
    for path in out.glob("*.csv"):
        for row in csvmod.reader(path.open()):
            assert not any(c.startswith(("=", "+", "@")) for c in row)
    res = invoke("export", "--db", db, "--format", "csv")
    rows = list(csvmod.DictReader(res.stdout.splitlines()))
    assert rows[0]["operator"].startswith("'=HYPERLINK") and rows[0]["notes"].startswith("'=cmd")
