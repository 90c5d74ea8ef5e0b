"""The checks of what the faces show and write, against the model: stored outcomes and
counts, decisions, blinded views, reports in every format, export -> import and `agree`."""

from __future__ import annotations

import json
import re

from tests.model_based.faces import Lab
from tests.model_based.model import Model
from tests.model_based.protocols import POLICIES
from tests.report.conftest import IMPORT_VOLATILE, scrub_import

KEYS = ("task", "condition", "level", "status", "success", "score", "stages", "tags", "notes")
KEYS_MORE = ("invalid_reason", "replaces", "station")
DIRECTION = re.compile(r"\b(better|worse)\b", re.I)
REPORT_FORMATS = ("table", "md", "latex", "html", "csv", "json")


def stored_rows(lab: Lab, db: str | None = None, campaign: int | None = None) -> list[dict]:
    r = lab.export("jsonl", db=db, campaign=campaign)
    assert r.returncode == 0, r.stderr
    return [json.loads(line) for line in r.stdout.splitlines() if line.strip()]


def stages_list(value):
    """Export writes a staged outcome's stages as {stage: passed} or [passed...]."""
    if value is None:
        return None
    if isinstance(value, dict):
        return list(value.values())
    return [bool(v) if not isinstance(v, dict) else bool(v.get("passed")) for v in value]


def check_outcomes(lab: Lab, model: Model) -> None:
    """Stored current outcomes equal the model's: every trial once, in the model's order,
    nothing saved lost, nothing duplicated, each replacement pointing at its invalid trial."""
    rows = stored_rows(lab)
    ids = [r["trial"] for r in rows]
    assert len(ids) == len(set(ids)), f"a trial exported twice: {ids}"
    by_seq = [r["trial"] for r in sorted(rows, key=lambda r: r["seq"])]
    assert by_seq == model.order, ("execution order", by_seq, model.order)
    want = model.expected_rows()
    for r in rows:
        got = {k: r.get(k) for k in KEYS + KEYS_MORE}
        got["stages"] = stages_list(got["stages"])
        got["tags"] = list(got["tags"] or [])
        exp = want[r["trial"]]
        assert got == exp, (
            f"trial {r['trial']}: stored {got} != model {exp}; history {model.audit[-8:]}"
        )


def check_counts(lab: Lab, model: Model, status: dict) -> None:
    """done + pending + invalid + skipped = planned + replacements, overall and per cell, and
    each equals the model's; each cell's decision is the model's recomputation."""
    st = model.statuses()
    replacements = sum(t.replaces is not None for t in model.trials.values())
    planned = len(model.trials) - replacements
    total = {k: sum(v == k for v in st.values()) for k in ("done", "pending", "invalid", "skipped")}
    got = {k: status[k] for k in total}
    assert got == total, ("counts", got, total, model.audit[-8:])
    assert sum(got.values()) == status["planned"] + replacements, (status, replacements)
    assert status["planned"] == planned, (status["planned"], planned)
    for cell in status["cells"]:
        key = (cell["task"], cell["condition"], cell["level"])
        mine = [t for t in model.trials if model.trials[t].cell == key]
        counts = {k: sum(st[t] == k for t in mine) for k in total}
        assert {k: cell[k] for k in counts} == counts, (key, cell, counts, model.audit[-8:])
        want = model.shown_decision(key, counts["pending"])
        assert cell["decision"] == want, (
            f"cell {key}: status says {cell['decision']!r}, the rule over the stored outcomes "
            f"says {want!r} (looks {model.looks().get(key)}); history {model.audit[-8:]}"
        )


def leaks(text: str, where: str, *, directions: bool = True) -> list[str]:
    """What a hidden campaign's view must not show: a policy name, a decision's direction."""
    found = [f"{where}: policy {p!r}" for p in POLICIES if p in text]
    if directions:
        found += [f"{where}: direction {m.group(0)!r}" for m in DIRECTION.finditer(text)]
    return found


def check_blinded_cli(lab: Lab) -> list[str]:
    """The CLI's views of a hidden campaign: status (JSON and table), export (both forms),
    report (refused) and `plan --campaign`."""
    out: list[str] = []
    status = lab.cli("status", "--format", "json")
    out += leaks(status.stdout, "status --format json")
    out += leaks(lab.cli("status").stdout, "status")
    out += leaks(lab.cli("status", "--trials").stdout, "status --trials")
    for fmt in ("jsonl", "csv"):
        r = lab.export(fmt)
        out += leaks(r.stdout + r.stderr, f"export --format {fmt}")
    r = lab.cli("report", "--campaign", str(lab.cid), "--format", "json", "--out", "-")
    assert r.returncode != 0, "a hidden campaign's report was not refused"
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    out += leaks(r.stdout + r.stderr, "report")
    return out


def check_blinded_web(client) -> list[str]:
    out: list[str] = []
    for path in ("/api/v1/status", "/api/v1/next", "/dashboard", "/dashboard/cells", "/"):
        r = client.get(path)
        assert r.status_code in (200, 204), (path, r.status_code, r.text[:300])
        out += leaks(r.text, path)
    return out


def check_reports(lab: Lab, tmp: str, formats=REPORT_FORMATS) -> None:
    """Every report format renders, without an exception, once the report is allowed."""
    for fmt in formats:
        r = lab.cli("report", "--campaign", str(lab.cid), "--format", fmt, "--out", tmp)
        assert r.returncode == 0 and "Traceback" not in r.stderr, (fmt, r.stderr[-3000:])


def scrub(value):
    """A report without what an import may change: ids, codes, times and seq numbers."""
    return scrub_import(value, IMPORT_VOLATILE | {"seq"})


def trial_rows(rows: list[dict]) -> list[tuple]:
    keys = KEYS + KEYS_MORE + ("initial", "policy", "operator")
    seq = {r["trial"]: r["seq"] for r in rows}
    return [
        tuple(json.dumps(r.get(k)) for k in keys if k != "replaces") + (seq.get(r["replaces"]),)
        for r in sorted(rows, key=lambda r: r["seq"])
    ]


def differences(a, b, path: str = "") -> list[str]:
    """Where two JSON values differ (the first few paths, with both values)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            out += differences(a.get(k, "<missing>"), b.get(k, "<missing>"), f"{path}.{k}")
        return out[:6]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) == len(b):
            pairs = enumerate(zip(a, b))
            return [d for i, (x, y) in pairs for d in differences(x, y, f"{path}[{i}]")][:6]
        only_a = [x for x in a if x not in b]
        only_b = [y for y in b if y not in a]
        return [
            f"{path}: only before {json.dumps(only_a)[:400]}; only after {json.dumps(only_b)[:400]}"
        ]
    return [] if a == b else [f"{path}: {json.dumps(a)[:300]} != {json.dumps(b)[:300]}"]


AUDIT_ONLY = {"amend", "undo", "unblind", "decision_withdrawn"}


def portable(report):
    """What an export can carry: the audit trail (amendments, undos, an early unblinding, a
    decision withdrawn on the way) lives in events that `export` does not write, so the
    report's lines drawn from it are left out of the comparison; everything else must match."""
    if isinstance(report, dict):
        return {
            k: (
                [d for d in v if not (isinstance(d, dict) and d.get("kind") in AUDIT_ONLY)]
                if k == "deviations" and isinstance(v, list)
                else (
                    [n for n in v if not (isinstance(n, str) and "withdrawn" in n)]
                    if k == "notes" and isinstance(v, list)
                    else portable(v)
                )
            )
            for k, v in report.items()
        }
    if isinstance(report, list):
        return [portable(v) for v in report]
    return report


def report_json(lab: Lab, db: str, campaign: int) -> dict:
    r = lab.cli("report", "--campaign", str(campaign), "--format", "json", "--out", "-", db=db)
    assert r.returncode == 0, r.stderr[-3000:]
    return portable(scrub(json.loads(r.stdout)))


def import_copy(lab: Lab, folder) -> str:
    """export -> import gives an equal campaign (trials, outcomes, statuses, stations,
    invalid reasons, replacements); the file imported twice into a fresh database (campaigns
    1 and 2, for `agree`), which is returned."""
    path = folder / "export.jsonl"
    r = lab.cli("export", "--campaign", str(lab.cid), "--format", "jsonl", "--out", str(path))
    assert r.returncode == 0, r.stderr
    fresh = str(folder / "imported.db")
    r = lab.cli("import", str(path), "--protocol", str(lab.proto), db=fresh)
    assert r.returncode == 0, f"import of an export refused: {r.stderr.strip()}"
    before = trial_rows(stored_rows(lab))
    after = trial_rows(stored_rows(lab, db=fresh, campaign=1))
    assert after == before, "export -> import changed the trials"
    r = lab.cli("import", str(path), "--protocol", str(lab.proto), db=fresh)
    assert r.returncode == 0, r.stderr
    return fresh


def check_same_report(lab: Lab, fresh: str) -> None:
    """export -> import -> report equals the report (what an export can carry)."""
    mine, theirs = report_json(lab, lab.db, lab.cid), report_json(lab, fresh, 1)
    assert theirs == mine, f"export -> import -> report differs: {differences(mine, theirs)}"


def check_agree(lab: Lab, model: Model, db: str) -> None:
    """`agree` between a campaign and its own copy: every cell it compares holds the model's
    success counts, and a ring-scored cell (no success stored) is never counted as 0 %."""
    r = lab.cli("agree", "--sim", "1", "--real", "2", "--format", "json", db=db)
    if r.returncode != 0:
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        return
    out = json.loads(r.stdout)
    for c in out.get("cells", []):
        key = (c["task"], c["condition"], c["level"])
        kind = model.task(key).kind
        assert kind != "rings" or "sim_k" not in c, (
            f"agree counts the ring cell {key} as successes: {c}"
        )
        done = [
            t
            for t in model.trials.values()
            if t.cell == key and t.policy == c["policy"] and t.status == "done"
        ]
        k = sum(bool(t.outcome["success"]) for t in done)
        assert (c["sim_k"], c["sim_n"]) == (k, len(done)), (key, c, k, len(done))
        assert (c["real_k"], c["real_n"]) == (k, len(done)), (key, c, k, len(done))
