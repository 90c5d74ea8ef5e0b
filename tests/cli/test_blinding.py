"""Structural blinding (issue 9 §2): a blinded, unfinished campaign shows codes only in every
CLI output until it finishes or is unblinded, and its codes come from its own secret."""

import json

import pytest
from sqlalchemy import create_engine, text

from tests.conftest import cli, write

PROTO = """\
name: blind
version: 1
seed: 11
policies: {baseline: orca, compare: [heron]}
failure_tags: [no_grasp]
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 2, setup: "sticker {initial}"}
"""
POLICY_NAMES = ("orca", "heron")  # not substrings of "evo0-eval"


def rows(db, sql):
    with create_engine(f"sqlite:///{db}").connect() as c:
        return c.execute(text(sql)).all()


@pytest.fixture
def blinded(tmp_path):
    """A campaign with one of its 4 trials scored (a note naming a policy, as a slip)."""
    proto = write(tmp_path / "blind.yaml", PROTO)
    db = str(tmp_path / "t.db")
    r = cli("run", str(proto), "--db", db, input="\nn\nno_grasp\nlooked like orca\nquit\n")
    assert r.returncode == 0, r.stderr
    return proto, db, tmp_path


def outputs(proto, db, tmp_path) -> dict[str, object]:
    """Every CLI view of the campaign, by name."""
    views = {
        "plan table": cli("plan", str(proto)),
        "plan --campaign": cli("plan", "--campaign", "1", "--db", db),
        "plan --campaign --reveal": cli("plan", "--campaign", "1", "--reveal", "--db", db),
        "plan --campaign json": cli("plan", "--campaign", "1", "--format", "json", "--db", db),
        "status": cli("status", "--db", db),
        "status json": cli("status", "--db", db, "--format", "json", "--trials", "--next", "5"),
        "status --next": cli("status", "--next", "5", "--trials", "--db", db),
        "export csv": cli("export", "--db", db),
        "export jsonl": cli("export", "--db", db, "--format", "jsonl"),
        "regress": cli("regress", "--baseline", "1", "--candidate", "1", "--db", db),
        "agree": cli("agree", "--sim", "1", "--real", "evo0-paper", "--db", db),
    }
    for fmt in ("table", "md", "latex", "html", "csv", "json"):
        out = tmp_path / f"rep-{fmt}"
        args = ("--out", "-") if fmt in ("md", "latex", "html", "json") else ("--out", str(out))
        views[f"report {fmt}"] = cli("report", "--db", db, "--format", fmt, *args)
    return views


def leaked(result, tmp_path) -> list[str]:
    text_ = result.stdout + result.stderr
    for f in tmp_path.glob("rep-*/**/*"):
        if f.is_file() and f.suffix not in (".png", ".pdf"):
            text_ += f.read_text(errors="replace")
    return [n for n in POLICY_NAMES if n in text_]


@pytest.mark.slow
def test_no_view_of_a_blinded_unfinished_campaign_names_a_policy_until_unblind(blinded):
    proto, db, tmp_path = blinded
    for name, res in outputs(proto, db, tmp_path).items():
        assert not leaked(res, tmp_path), (name, res.stdout[-500:], res.stderr[-500:])
    refused = cli("report", "--db", db)
    assert refused.returncode == 1 and "blinded and unfinished" in refused.stderr
    assert len(refused.stderr.splitlines()) == 1
    exported = [
        json.loads(x) for x in cli("export", "--db", db, "--format", "jsonl").stdout.splitlines()
    ]
    assert {r["policy"] for r in exported} == {""} and len(exported) == 4
    assert "[blinded]" in exported[0]["notes"] or "[blinded]" in "".join(
        r["notes"] for r in exported
    )

    r = cli("unblind", "1", "--reason", "safety review", "--operator", "dana", "--db", db)
    assert r.returncode == 0 and "unblinded by dana" in r.stdout and "3 trials pending" in r.stdout
    event = rows(db, "SELECT operator, payload FROM events WHERE kind = 'unblind'")
    assert event[0][0] == "dana" and json.loads(event[0][1])["reason"] == "safety review"
    shown = cli("plan", "--campaign", "1", "--reveal", "--db", db, "--format", "json")
    assert {t["policy"] for t in json.loads(shown.stdout)} == set(POLICY_NAMES)
    assert "orca" in cli("status", "--trials", "--db", db).stdout
    assert "orca" in cli("export", "--db", db).stdout
    rep = cli("report", "--db", db, "--format", "json", "--out", "-")
    assert rep.returncode == 0 and "heron" in rep.stdout, rep.stderr


@pytest.mark.slow
def test_a_finished_campaign_is_revealed_as_before(blinded):
    proto, db, _ = blinded
    r = cli("run", str(proto), "--db", db, input="\ny\n\n" * 4)
    assert r.returncode == 0 and "complete" in r.stdout, r.stderr
    assert "heron" in cli("report", "--db", db, "--format", "json", "--out", "-").stdout
    assert "orca" in cli("plan", "--campaign", "1", "--reveal", "--db", db).stdout


@pytest.mark.slow
def test_the_protocol_and_seed_give_the_scenes_but_not_the_codes(blinded):
    """The seed orders cells and scenes (the operator sees those anyway); codes and arms are
    the campaign's secret (tests/cli/test_secret_order.py checks the arms at scale)."""
    proto, db, _ = blinded
    plan = json.loads(cli("plan", str(proto), "--format", "json", "--reveal").stdout)
    stored = rows(
        db, "SELECT task, condition, level, initial, policy, code FROM trials ORDER BY seq"
    )
    assert [r[:4] for r in stored] == [
        (p["task"], p["condition"], p["level"], p["initial"]) for p in plan
    ]
    assert [r[5] for r in stored] != [p["code"] for p in plan]
    assert "drawn per campaign" in cli("plan", str(proto), "--format", "json").stderr
    assert "matches no campaign" in cli("plan", str(proto)).stdout
    # A second campaign from the same protocol and seed: same scenes, other codes.
    r = cli("run", str(proto), "--db", db, "--new", input="quit\n")
    assert r.returncode == 0, r.stderr
    a = rows(db, "SELECT initial, code FROM trials WHERE campaign_id = 1 ORDER BY seq")
    b = rows(db, "SELECT initial, code FROM trials WHERE campaign_id = 2 ORDER BY seq")
    assert [x[0] for x in a] == [x[0] for x in b] and [x[1] for x in a] != [x[1] for x in b]
