"""The console's blind review (/review, /api/v1/review): thin over service.review, so the
same order, codes and rows as `evo0-eval review`; no policy, trial id or first score in
anything it sends."""

from __future__ import annotations

import re

from sqlalchemy import text

from tests.conftest import db_connect
from tests.web.conftest import POLICIES, valid_answer


def _score_all(client) -> int:
    n = 0
    while (r := client.get("/api/v1/next")).status_code == 200:
        nxt = r.json()
        answer = valid_answer(nxt)
        if nxt["score"]["kind"] == "binary":
            answer = n % 3 != 1  # some failures: first scores that would show if leaked
        got = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": answer})
        assert got.status_code == 200, got.text
        n += 1
    return n


def test_review_through_the_api_and_the_page_stores_rows_and_shows_no_policy(console, client):
    _, store = console
    assert client.get("/api/v1/review/next", params={"rater": "tester"}).status_code == 409
    total = _score_all(client)
    first = client.get("/api/v1/review/next", params={"rater": "bea"}).json()
    assert first["done"] is False and first["total"] == total and first["position"] == 1
    assert re.fullmatch(r"R-[A-Z]{4}", first["code"])
    assert "trial" not in first and "policy" not in first
    seen = [first]
    for _ in range(total):
        nxt = client.get("/api/v1/review/next", params={"rater": "bea"}).json()
        if nxt["done"]:
            break
        seen.append(nxt)
        page = client.get("/review", params={"rater": "bea"})
        assert page.status_code == 200 and nxt["code"] in page.text
        for name in POLICIES:
            assert name not in page.text and name not in str(nxt)
        body = {"rater": "bea", "score": valid_answer(nxt), "notes": "looked fine"}
        r = client.post(f"/api/v1/review/{nxt['code']}", json=body)
        assert r.status_code == 200, r.text
    assert client.get("/api/v1/review/next", params={"rater": "bea"}).json()["done"] is True
    again = client.post(f"/api/v1/review/{first['code']}", json={"rater": "bea", "score": 3})
    assert again.status_code in (409, 422)
    plain = client.post(
        f"/api/v1/review/{first['code']}",
        content='{"rater": "bea", "score": true}',
        headers={"content-type": "text/plain"},
    )
    assert plain.status_code in (415, 422)
    with db_connect(store.label) as c:
        rows = c.execute(text("SELECT rater, face, code FROM reviews")).all()
        outcomes = c.execute(text("SELECT count(*) FROM outcomes")).scalar()
    assert (
        len(rows) == total
        and {r[0] for r in rows} == {"bea"}
        and {r[1] for r in rows} == {"console"}
    )
    assert outcomes == total  # a review is no outcome


def test_the_review_form_page_scores_and_refuses_a_bad_answer(console, client):
    _score_all(client)
    page = client.get("/review")
    assert page.status_code == 200 and 'name="rater"' in page.text
    nxt = client.get("/api/v1/review/next", params={"rater": "cy"}).json()
    csrf = re.search(
        r'name="csrf" value="([^"]+)"', client.get("/review", params={"rater": "cy"}).text
    )
    assert csrf is not None
    bad = client.post(f"/review/{nxt['code']}", data={"csrf": csrf.group(1), "rater": "cy"})
    assert bad.status_code == 422 and nxt["code"] in bad.text
    form = {"csrf": csrf.group(1), "rater": "cy", **_form_answer(nxt)}
    ok = client.post(f"/review/{nxt['code']}", data=form, follow_redirects=False)
    assert ok.status_code == 303, ok.text
    after = client.get("/api/v1/review/next", params={"rater": "cy"}).json()
    assert after.get("code") != nxt["code"] and after["reviewed"] == 1


def _form_answer(nxt) -> dict:
    kind = nxt["score"]["kind"]
    if kind == "binary":
        return {"success": "y"}
    if kind == "rings":
        return {"score": "3"}
    return {f"stage_{s}": "y" for s in nxt["score"]["stages"]}


def test_a_rater_who_agrees_everywhere_gives_the_operators_counts(console, client):
    """store.reads.rated folds the rater's scores as report_counts.aggregate folds the operator's:
    on every kind (rings, stages, binary) and for the McNemar pairs."""
    from evo0_eval.service.outcomes import stored_outcome
    from evo0_eval.service.review import ReviewService
    from evo0_eval.store.reads import report_counts
    from evo0_eval.store.reads import reviews as review_reads
    from evo0_eval.store.reads.rated import rated_aggregate
    from evo0_eval.store.schema import models as m

    con, store = console
    _score_all(client)
    svc = ReviewService(store, con.service.campaign_id, "bea", seed=2)
    svc.open()
    with store.session() as s:
        slots = review_reads.order(s, con.service.campaign_id, "bea")
        first = {t.id: stored_outcome(t.outcome) for t in s.query(m.Trial) if t.outcome}
    for slot in slots:
        o = first[slot.trial_id]
        svc.record(slot.code, type(o)(success=o.success, score=o.score, stages=o.stages))
    paired = {con.service.campaign_id: ("ctrl_policy", ["new_policy"])}
    with store.session() as s:
        ops = report_counts.aggregate(s, [con.service.campaign_id], paired=paired)
        rated, coverage = rated_aggregate(s, con.service.campaign_id, "bea", paired=paired)
    assert dict(rated.cells) == dict(ops.cells)
    assert dict(rated.pairs) == dict(ops.pairs) and ops.pairs
    assert (coverage.done, coverage.reviewed, coverage.unreviewed) == (len(first), len(first), ())
    assert rated.spans[con.service.campaign_id].operators == {"bea"}


def test_the_page_serves_a_stored_video_under_the_fresh_code_not_its_path(
    console, client, tmp_path
):
    _, store = console
    _score_all(client)
    video = tmp_path / "new_policy_trial.mp4"
    video.write_bytes(b"not really an mp4")
    with db_connect(store.label) as c:
        c.execute(text("UPDATE trials SET artifact = :p"), {"p": str(video)})
        c.commit()
    nxt = client.get("/api/v1/review/next", params={"rater": "bea"}).json()
    assert nxt["video"] and "new_policy" not in nxt["video"]
    page = client.get("/review", params={"rater": "bea"}).text
    assert f"/review/{nxt['code']}/video" in page and str(tmp_path) not in page
    got = client.get(f"/review/{nxt['code']}/video", params={"rater": "bea"})
    assert got.status_code == 200 and got.content == b"not really an mp4"
    assert "new_policy" not in got.headers.get("content-disposition", "")
    assert client.get("/review/R-XXXX/video", params={"rater": "bea"}).status_code == 404
