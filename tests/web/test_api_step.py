"""The API's step (issue 21: one round trip, benches/bench_console.py): a POST that scores
the trial shown as next stores it and reads the following trial in one store session, and
the `next` it carries is what GET /next then answers, through every score kind to the end."""

from __future__ import annotations

from tests.web.conftest import valid_answer


def test_a_step_is_one_session_and_next_is_what_get_next_answers(client, console):
    con, store = console
    opened: list[int] = []
    session = store.session

    def counted():
        opened.append(1)
        return session()

    nxt = client.get("/api/v1/next").json()
    kinds = set()
    store.session = counted  # the service's store: every session it opens is counted
    try:
        while nxt is not None:
            kinds.add(nxt["score"]["kind"])
            opened.clear()
            r = client.post(
                f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)}
            )
            assert r.status_code == 200, r.text
            assert len(opened) == 1, (nxt["trial"], len(opened))
            carried = r.json()["next"]
            after = client.get("/api/v1/next")
            assert carried == (after.json() if after.status_code == 200 else None)
            nxt = carried
    finally:
        del store.session
    assert kinds == {"binary", "rings", "stages"}
    assert con.service.status()["finished"]


def test_a_step_hops_to_the_thread_pool_once(client, monkeypatch):
    """Only the endpoint's store work runs in a worker thread: the per-route id check is
    async and the answer is not validated against a response model (FastAPI runs both in
    the pool for a sync endpoint), so under load a step waits for a worker once, not 3x."""
    import anyio.to_thread

    hops: list[str] = []
    run_sync = anyio.to_thread.run_sync

    async def counted(func, *args, **kwargs):
        hops.append(getattr(func, "__name__", repr(func)))
        return await run_sync(func, *args, **kwargs)

    nxt = client.get("/api/v1/next").json()
    monkeypatch.setattr(anyio.to_thread, "run_sync", counted)
    r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)})
    assert r.status_code == 200, r.text
    assert len(hops) == 1, hops
