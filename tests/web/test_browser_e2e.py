"""End to end in a real headless Chromium (Playwright driving the system browser): score a
small campaign through the phone-sized page with taps and keys, reload mid-trial, undo,
invalid, watch the dashboard update, and check every page for the code and for the absence
of policy names, external requests and CSP violations."""

from __future__ import annotations

import os
import shutil
import socket
import threading
from pathlib import Path

import pytest

from tests.conftest import import_or_need, needs
from tests.web.conftest import POLICIES

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
PHONE = {"width": 390, "height": 844}

import_or_need("playwright", "the browser test needs playwright (dev extra)")
if not Path(CHROMIUM).exists():
    needs("chromium", f"{CHROMIUM} not found (apt-get install chromium)")


@pytest.fixture
def server(console):
    import uvicorn

    con, store = console
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    srv = uvicorn.Server(uvicorn.Config(con.app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    while not srv.started:
        if not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        threading.Event().wait(0.02)
    yield f"http://127.0.0.1:{port}", con, store
    srv.should_exit = True
    thread.join()


@pytest.fixture
def page(server):
    from playwright.sync_api import sync_playwright

    _base, _, _ = server
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        ctx = browser.new_context(viewport=PHONE, device_scale_factor=2, has_touch=True)
        ctx.set_default_timeout(120_000)  # a loaded CI box is slow; nothing here is timed
        from playwright.sync_api import expect

        expect.set_options(timeout=120_000)
        pg = ctx.new_page()
        pg.seen = {"requests": [], "errors": [], "html": []}
        pg.on("request", lambda r: pg.seen["requests"].append(r.url))
        pg.on(
            "console",
            lambda msg: (
                msg.type == "error"
                and pg.seen["errors"].append(f"{msg.text} at {msg.location.get('url')}")
            ),
        )
        pg.on("pageerror", lambda exc: pg.seen["errors"].append(str(exc)))
        yield pg
        browser.close()


def submit(pg, action) -> None:
    """Run `action` (a tap or key that submits a form) and wait for the page it leads to,
    so no later read sees the page before it."""
    with pg.expect_navigation():
        action()


def snapshot(pg) -> str:
    html = pg.content()
    pg.seen["html"].append(html)
    return html


def score_current(pg, answer: str = "good") -> str:
    """Score the trial on the page by tapping; returns its code."""
    code = pg.locator("#code").inner_text()
    if pg.locator("#score-rings").count():
        pg.locator("#score-rings label", has_text="4").first.click()
    elif pg.locator("#score-binary").count():
        pg.locator("label.opt.yes").click()
    else:
        first = pg.locator("fieldset.stage").first
        if answer == "fail-first":
            first.locator("label.opt.no").click()
        else:
            for fs in pg.locator("fieldset.stage").all():
                fs.locator("label.opt.yes").click()
    submit(pg, pg.locator("#save").click)
    pg.wait_for_selector("#flash")
    return code


@pytest.mark.slow
def test_score_a_campaign_through_the_page(page, server, tmp_path):
    base, con, store = server
    pg = page
    pg.goto(base + "/")
    html = snapshot(pg)
    code = pg.locator("#code").inner_text()
    assert code in html and "Setup" in html
    shot = tmp_path / "phone.png"
    pg.screenshot(path=str(shot), full_page=True)
    if os.environ.get("EVO0_SCREENSHOT"):
        shutil.copy(shot, os.environ["EVO0_SCREENSHOT"])
    assert shot.stat().st_size > 10_000

    # Start, reload mid-trial: the trial and its running timer survive.
    submit(pg, pg.locator("#start").click)
    pg.wait_for_selector("#clock")
    pg.reload()
    assert pg.locator("#code").inner_text() == code and pg.locator("#clock").count() == 1
    first = score_current(pg)
    assert first == code and "Saved." in pg.locator("#flash").inner_text()
    with store.session() as s:
        from evo0_eval.store.schema import models as m

        t = s.query(m.Trial).filter_by(code=code).one()
        assert t.outcome.extra["duration_s"] >= 0 and t.outcome.extra["key"]

    # Undo: the undone trial comes back with its previous answers selected.
    submit(pg, pg.locator("#undo").click)
    pg.wait_for_selector(".flash-undone")
    assert pg.locator("#code").inner_text() == code
    assert pg.locator("#score-form input:checked").count() >= 1
    snapshot(pg)
    score_current(pg)

    # Invalid with a reason; a replacement is appended.
    bad = pg.locator("#code").inner_text()
    pg.fill("#reason", "gripper fault")
    submit(pg, pg.locator("#invalid").click)
    pg.wait_for_selector(".flash-invalid")
    assert bad in pg.locator("#flash").inner_text()

    # The rest: keyboard on a laptop for one trial, taps for the others.
    submit(pg, lambda: pg.keyboard.press("s"))
    pg.wait_for_selector("#clock")
    kind_keys = {"#score-rings": ["3"], "#score-binary": ["n"]}
    keys = next((k for sel, k in kind_keys.items() if pg.locator(sel).count()), ["y", "y"])
    for k in keys:
        pg.keyboard.press(k)
    submit(pg, lambda: pg.keyboard.press("Enter"))
    pg.wait_for_selector("#flash")
    fail_first = True
    while pg.locator("#complete").count() == 0:
        staged = pg.locator("fieldset.stage").count() > 0
        if staged and fail_first:
            pg.locator("fieldset.stage").first.locator("label.opt.no").click()
            assert "off" in pg.locator("fieldset.stage").nth(1).get_attribute("class")
            fail_first = False
            submit(pg, pg.locator("#save").click)
            pg.wait_for_selector("#flash")
            assert "placed=n" in pg.locator("#flash").inner_text()
            continue
        score_current(pg)
        snapshot(pg)
    assert "is complete" in snapshot(pg)
    status = con.service.status()
    assert status["finished"] and status["pending"] == 0 and status["invalid"] == 1

    for html in pg.seen["html"]:
        assert not any(p in html for p in POLICIES)
    assert all(u.startswith(base) for u in pg.seen["requests"]), pg.seen["requests"]
    assert pg.seen["errors"] == []  # no CSP violation, no script error


@pytest.mark.slow
def test_dashboard_updates_without_a_reload(page, server):
    base, con, _ = server
    pg = page
    pg.goto(base + "/dashboard")
    assert "0/12 scored" in pg.locator("#overall").inner_text()
    nxt = con.service.next_view()
    from evo0_eval.web.model import Outcome

    answer = {"binary": Outcome(success=True), "rings": Outcome(score=5)}.get(
        nxt["score"]["kind"], Outcome(success=True, stages=(True, True))
    )
    con.service.record(nxt["trial"], answer, None, None)
    from playwright.sync_api import expect

    expect(pg.locator("#overall")).to_contain_text("1/12 scored")  # htmx polled it in
    assert pg.evaluate("performance.getEntriesByType('navigation').length") == 1
    assert pg.seen["errors"] == []


@pytest.mark.slow
def test_a_reload_keeps_the_unsaved_answer(page, server):
    """Issue 21 item 8: an answer tapped but not saved survives a reload of the page."""
    base, con, _ = server
    pg = page
    pg.goto(base + "/")
    code = pg.locator("#code").inner_text()
    pg.locator("textarea[name=notes]").fill("wobbly gripper")
    if pg.locator("#score-binary").count():
        pg.locator("label.opt.no").click()
        picked = "input[name=success][value=n]"
    elif pg.locator("#score-rings").count():
        pg.locator("#score-rings label", has_text="2").first.click()
        picked = "input[name=score][value='2']"
    else:
        pg.locator("fieldset.stage").first.locator("label.opt.no").click()
        picked = "fieldset.stage input[value=n]"
    pg.reload()
    assert pg.locator("#code").inner_text() == code
    assert pg.locator("textarea[name=notes]").input_value() == "wobbly gripper"
    assert pg.locator(picked).first.is_checked()
    # Kept by campaign and trial, answers only (no policy name); dropped once saved.
    trial = pg.locator("#score-form").get_attribute("data-trial")
    kept = [kv for kv in pg.evaluate("Object.entries(sessionStorage)") if kv[0].startswith("evo0")]
    assert [k for k, _ in kept] == [f"evo0-unsaved-{con.service.campaign_id}-{trial}"], kept
    assert not any(p in v for _, v in kept for p in POLICIES)
    submit(pg, pg.locator("#save").click)
    assert not any(k.startswith("evo0") for k in pg.evaluate("Object.keys(sessionStorage)"))


def _thumb_layout(pg) -> dict:
    """Where the page puts what a thumb needs, read before any scrolling."""
    return pg.evaluate(
        """() => {
          const box = (el) => { const r = el.getBoundingClientRect();
            return {top: r.top, bottom: r.bottom, left: r.left, right: r.right}; };
          const shown = (el) => el.getClientRects().length > 0;
          return {
            scrollY: window.scrollY,
            width: document.documentElement.scrollWidth,
            save: box(document.getElementById('save')),
            choices: [...document.querySelectorAll('#score-form label.opt')].filter(shown).map(box),
            hints: [...document.querySelectorAll('kbd')].filter(shown).length,
            kbds: document.querySelectorAll('kbd').length,
          };
        }"""
    )


@pytest.mark.slow
def test_phone_layout_one_thumb(page, server):
    """Issue 21 (phone layout), at 390x844 with touch, for each score kind: the score buttons
    and Save are on screen before any scrolling (the thumb bar), keyboard hints are hidden,
    nothing is wider than the screen, and the last card scrolls clear of the bar; the
    dashboard's table scrolls in its own box, not the page."""
    from evo0_eval.web.model import Outcome

    base, con, _ = server
    pg = page
    answers = {"binary": Outcome(success=True), "rings": Outcome(score=5)}
    seen: set[str] = set()
    for _ in range(12):
        nxt = con.service.next_view()
        kind = nxt["score"]["kind"]
        if kind not in seen:
            seen.add(kind)
            pg.goto(base + "/")
            at = _thumb_layout(pg)
            assert at["scrollY"] == 0 and at["width"] <= PHONE["width"], (kind, at)
            assert at["choices"], kind
            for b in [at["save"], *at["choices"]]:
                assert b["top"] >= 0 and b["bottom"] <= PHONE["height"], (kind, b)
                assert b["left"] >= 0 and b["right"] <= PHONE["width"], (kind, b)
            assert at["kbds"] > 0 and at["hints"] == 0, kind  # touch: no key hints
            pg.evaluate("window.scrollTo(0, document.documentElement.scrollHeight)")
            undo = pg.locator("#undo").bounding_box()
            bar = pg.locator("#thumb").bounding_box()
            assert undo["y"] + undo["height"] <= bar["y"], (kind, undo, bar)
        n = len(nxt["score"].get("stages") or ())
        answer = answers.get(kind, Outcome(success=True, stages=(True,) * n))
        con.service.record(nxt["trial"], answer, None, None)
        if seen == {"binary", "rings", "stages"}:
            break
    assert seen == {"binary", "rings", "stages"}

    pg.goto(base + "/dashboard")
    assert pg.locator("table.cells tbody tr").count() == 3
    wide = pg.evaluate("document.documentElement.scrollWidth")
    assert wide <= PHONE["width"], wide
    assert pg.seen["errors"] == []
