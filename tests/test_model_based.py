"""A model-based test over the feature matrix (issue 21, section 3).

Hypothesis draws a protocol (tests/model_based/protocols.py: binary, ring and staged tasks,
one or two tasks per condition, levels with magnitudes, blinding on or off, stopping anytime,
group-sequential or none, one or two stations) and drives the real faces with random
operator actions: record (any valid answer, or one that leans a policy's way so the stopping
rules fire), invalid, undo, amend, quit and resume (each terminal step is one `run`),
unblind, a station killed and taken over, import of an export. After every step the store is
checked against an independent model (tests/model_based/model.py): the stored current
outcomes, the counts, each cell's decision recomputed from the model's pairs with
`stats.sequential`'s rule functions, and that no blinded view names a policy or a decision's
direction. Rules check the reports in every format, export -> import -> report and `agree`
whenever they are allowed. The terminal and the web face are checked against the same
model, so fed the same answers they must store the same outcomes
(test_terminal_and_web_store_the_same_outcomes checks it directly too).

Profiles: `ci` (the default: bounded, derandomized, so CI is reproducible) and `slow`
(HYPOTHESIS_PROFILE=slow, many more examples; test_model_based_slow, marked slow)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

from tests.conftest import import_or_need

import_or_need("fastapi", "the web console needs the 'web' extra")
import_or_need("httpx", "FastAPI's TestClient needs httpx")

from hypothesis import HealthCheck, Phase, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.stateful import (  # noqa: E402
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
)

from tests.model_based import views  # noqa: E402
from tests.model_based.faces import (  # noqa: E402
    OPERATOR,
    Lab,
    TerminalSession,
    api_score,
    close_console,
    open_console,
    open_store,
)
from tests.model_based.model import Model, answer  # noqa: E402
from tests.model_based.protocols import Spec, TaskSpec, specs  # noqa: E402

COMMON = {
    "deadline": None,
    "report_multiple_bugs": False,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}
# Registered by name, applied to this machine only (loading one would change every other
# hypothesis test of the session).
# CI: generate only (each example costs a second; shrinking a failure takes minutes, so
# it is the slow profile's job); no explain phase anywhere: it traces every line again.
settings.register_profile(
    "ci",
    max_examples=6,
    stateful_step_count=10,
    derandomize=True,
    phases=(Phase.explicit, Phase.reuse, Phase.generate),
    **COMMON,
)
settings.register_profile(
    "slow",
    max_examples=150,
    stateful_step_count=30,
    phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink),
    **COMMON,
)
PROFILE = "slow" if os.environ.get("HYPOTHESIS_PROFILE") == "slow" else "ci"

ACTIONS = st.lists(
    st.tuples(
        st.sampled_from(("record", "record", "record", "invalid", "undo")),
        st.booleans(),
        st.integers(0, 1023),
    ),
    min_size=1,
    max_size=4,
)
STATIONS = ("north", "south")


class Campaign(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.tmp = Path(tempfile.mkdtemp(prefix="model-based-"))
        self.lab: Lab | None = None
        self.store = None
        self.stations: dict[str, tuple] = {}
        self.held: dict[str, tuple | None] = {}
        self.rendered: set[tuple[str, int]] = set()  # (format, model clock) already checked

    # ------------------------------------------------------------------ set-up
    @initialize(spec=specs())
    def create(self, spec: Spec) -> None:
        self.lab = Lab(self.tmp, spec.yaml())
        r = self.lab.cli("run", str(self.lab.proto), "--operator", OPERATOR, input="quit\n")
        assert r.returncode == 0, r.stderr
        self.model = Model.from_rows(spec, self.lab.plan_rows())
        self.store = open_store(self.lab.db)
        if spec.stations == 2:
            for name in STATIONS:
                self._join(name)

    def _join(self, name: str) -> None:
        self.stations[name] = open_console(self.lab, self.store, name, station=name)
        self.held[name] = None

    @property
    def plain(self) -> bool:
        return self.lab is not None and self.model.spec.stations == 1

    @property
    def running(self) -> bool:
        return self.lab is not None and not self.model.finished

    def teardown(self) -> None:
        for con, client in self.stations.values():
            close_console(con, client)
        if self.store is not None:
            self.store.close()
        if self.lab is not None:
            self.lab.close()
        shutil.rmtree(self.tmp, ignore_errors=True)

    # ------------------------------------------------------------------ the terminal
    @precondition(lambda self: self.plain and self.running)
    @rule(actions=ACTIONS)
    def terminal(self, actions) -> None:
        """One `run`: the actions typed in order, then `quit` (the next step resumes)."""
        session = TerminalSession(self.lab, self.model)
        for what, favour, r in actions:
            tid = self.model.next_trial()
            if tid is None:
                break
            if what == "record":
                session.record(tid, answer(self.model, tid, favour, r))
            elif what == "invalid":
                session.invalidate(tid, f"e-stop {r}")
            else:
                session.undo()  # with nothing to undo: one error line, the same prompt again
        session.run()

    # ------------------------------------------------------------------ the web console
    @precondition(lambda self: self.plain and self.running)
    @rule(
        what=st.sampled_from(("record", "record", "invalid", "undo", "bad")),
        favour=st.booleans(),
        r=st.integers(0, 1023),
    )
    def web(self, what: str, favour: bool, r: int) -> None:
        con, client = open_console(self.lab, self.store, "web-op")
        try:
            self._console_step(client, None, what, favour, r)
        finally:
            close_console(con, client)

    def _console_step(self, client, station: str | None, what: str, favour: bool, r: int):
        if not self.model.revealed:
            assert views.check_blinded_web(client) == []
        if what == "undo" and station is None:  # reopens the last scored trial, whichever
            return self._act(client, None, 0, what, favour, r)
        res = client.get("/api/v1/next")
        if station is not None:
            return self._station_step(client, station, res, what, favour, r)
        want = self.model.next_trial()
        if res.status_code == 204:
            assert want is None, f"the console shows nothing, the model's next is {want}"
            return None
        tid = res.json()["trial"]
        assert tid == want, f"the console's next trial is {tid}, the model's {want}"
        return self._act(client, None, tid, what, favour, r)

    def _act(self, client, station, tid: int, what: str, favour: bool, r: int):
        m = self.model
        if what == "record":
            o = answer(m, tid, favour, r)
            body = {"score": api_score(m, tid, o), "tags": o["tags"], "notes": o["notes"]}
            res = client.post(f"/api/v1/trials/{tid}/outcome", json=body)
            assert res.status_code == 200, res.text
            m.record(tid, o, station=station)
        elif what == "invalid":
            res = client.post(f"/api/v1/trials/{tid}/invalid", json={"reason": f"fault {r}"})
            assert res.status_code == 200, res.text
            m.invalidate(tid, f"fault {r}", res.json()["replacement"])
        elif what == "undo":
            cell = self.held.get(station) if station else None
            last = m.last_written(station=station, cell=cell)
            res = client.post("/api/v1/undo", json={})
            if last is None:
                assert res.status_code == 409, res.text
            else:
                assert res.status_code == 200 and res.json()["trial"] == last, (res.text, last)
                m.undo(last)
        else:  # a score out of range: one clear line, nothing stored
            res = client.post(f"/api/v1/trials/{tid}/outcome", json={"score": 99})
            assert res.status_code == 422 and "detail" in res.json(), res.text

    # ------------------------------------------------------------------ stations
    def _station_step(self, client, station, res, what, favour, r):
        m = self.model
        others = {c for s, c in self.held.items() if s != station and c is not None}
        if res.status_code == 204:
            free = [c for c in m.pending_cells() if c not in others]
            assert not free, f"station {station} got nothing; free cells {free}"
            self.held[station] = None
            return None
        view = res.json()
        cell = (view["task"], view["condition"], view["level"])
        if cell != self.held.get(station):
            assert m.next_trial(self.held[station]) is None if self.held[station] else True, (
                f"station {station} left cell {self.held[station]} with trials pending"
            )
            free = [c for c in m.pending_cells() if c not in others]
            assert free and cell == free[0], (station, cell, free)
            self.held[station] = cell
        assert view["trial"] == m.next_trial(cell), (view["trial"], m.next_trial(cell))
        return self._act(client, station, view["trial"], what, favour, r)

    @precondition(lambda self: self.stations and self.running)
    @rule(
        which=st.sampled_from(STATIONS),
        what=st.sampled_from(("record", "record", "record", "invalid", "undo", "bad")),
        favour=st.booleans(),
        r=st.integers(0, 1023),
    )
    def station(self, which: str, what: str, favour: bool, r: int) -> None:
        _, client = self.stations[which]
        self._console_step(client, which, what, favour, r)

    @precondition(lambda self: self.stations and self.running)
    @rule(which=st.sampled_from(STATIONS), r=st.integers(0, 1023))
    def kill_station(self, which: str, r: int) -> None:
        """A station dies holding its cell; its claim expires; the dead console writes
        nothing more; the station restarts (a new claim) and the cells are taken over."""
        _dead, client = self.stations.pop(which)
        cell = self.held.pop(which, None)
        self.lab.expire_claims(which)
        tid = self.model.next_trial(cell) if cell else None
        if tid is not None:
            o = answer(self.model, tid, True, r)
            res = client.post(
                f"/api/v1/trials/{tid}/outcome", json={"score": api_score(self.model, tid, o)}
            )
            assert res.status_code == 409, ("a dead station wrote", res.status_code, res.text)
        client.__exit__(None, None, None)  # killed: its lease is never released
        self._join(which)

    @precondition(lambda self: self.lab is not None and self.running)
    @rule(favour=st.booleans(), r=st.integers(0, 1023))
    def finish(self, favour: bool, r: int) -> None:
        """Score everything left (a whole session), so campaigns reach their end."""
        if self.plain:
            session = TerminalSession(self.lab, self.model)
            while (tid := self.model.next_trial()) is not None:
                session.record(tid, answer(self.model, tid, favour, r + tid))
            session.run()
            return
        for _ in range(4 * len(self.model.order)):
            if self.model.finished:
                break
            for name in STATIONS:
                _, client = self.stations[name]
                self._console_step(client, name, "record", favour, r + len(self.model.audit))
        assert self.model.finished, "the stations left trials pending"

    # ------------------------------------------------------------------ the CLI
    @precondition(lambda self: self.lab is not None and self._done())
    @rule(pick=st.integers(0, 10**6), favour=st.booleans(), r=st.integers(0, 1023))
    def amend(self, pick: int, favour: bool, r: int) -> None:
        done = self._done()
        tid = done[pick % len(done)]
        o = answer(self.model, tid, favour, r)
        o["notes"] = f"amended {r}"
        kind = self.model.kind(tid)
        score = {
            "binary": lambda: "y" if o["success"] else "n",
            "rings": lambda: str(o["score"]),
            "stages": lambda: ",".join("y" if s else "n" for s in o["stages"]),
        }[kind]()
        res = self.lab.cli(
            "amend",
            str(tid),
            "--score",
            score,
            "--tags",
            ",".join(o["tags"]) or "none",
            "--notes",
            o["notes"],
            "--reason",
            f"video review {r}",
        )
        assert res.returncode == 0, res.stderr
        self.model.amend(tid, o)

    @precondition(lambda self: self.lab is not None)
    @rule(pick=st.integers(0, 10**6))
    def amend_an_unscored_trial(self, pick: int) -> None:
        """Bad input: one clear line, no traceback, nothing written (the invariants)."""
        st_ = self.model.statuses()
        open_ = [t for t in self.model.order if st_[t] != "done"]
        if not open_:
            return
        tid = open_[pick % len(open_)]
        res = self.lab.cli("amend", str(tid), "--notes", "x", "--reason", "typo")
        assert res.returncode != 0, f"amend of {st_[tid]} trial {tid} was taken"
        assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1

    @precondition(lambda self: self.lab is not None and not self.model.revealed)
    @rule()
    def unblind(self) -> None:
        r = self.lab.cli("unblind", str(self.lab.cid), "--reason", "safety review")
        assert r.returncode == 0, r.stderr
        self.model.unblinded = True

    @precondition(lambda self: self.lab is not None and not self.model.revealed)
    @rule()
    def blinded_views(self) -> None:
        assert views.check_blinded_cli(self.lab) == []

    @precondition(lambda self: self.lab is not None and self.model.revealed and self._done())
    @rule(fmt=st.sampled_from(views.REPORT_FORMATS))
    def reports(self, fmt: str) -> None:
        """The report renders, once allowed: under `ci` the drawn format (the plots cost
        seconds a format; the examples between them cover every one), under `slow` all."""
        formats = views.REPORT_FORMATS if PROFILE == "slow" else (fmt,)
        todo = [f for f in formats if (f, self.model.clock) not in self.rendered]
        views.check_reports(self.lab, str(self.tmp / "reports"), todo)
        self.rendered |= {(f, self.model.clock) for f in todo}

    @precondition(lambda self: self.lab is not None and self.model.revealed and self._done())
    @rule()
    def export_import(self) -> None:
        folder = Path(tempfile.mkdtemp(prefix="io", dir=self.tmp))
        copy = views.import_copy(self.lab, folder)
        views.check_agree(self.lab, self.model, copy)
        views.check_same_report(self.lab, copy)

    def _done(self) -> list[int]:
        st_ = self.model.statuses()
        return [t for t in self.model.order if st_[t] == "done"]

    # ------------------------------------------------------------------ after every step
    @invariant()
    def stored_equals_model(self) -> None:
        if self.lab is None:
            return
        views.check_outcomes(self.lab, self.model)
        status = self.lab.status()
        views.check_counts(self.lab, self.model, status)
        assert status["finished"] == self.model.finished, (status["finished"], self.model.audit)
        if not self.model.revealed:
            assert views.leaks(str(status), "status --format json") == []
            assert views.leaks(self.lab.export("jsonl").stdout, "export") == []


TestModelBased = Campaign.TestCase
TestModelBased.settings = settings.get_profile(PROFILE)
if os.environ.get("MODEL_EXAMPLES"):  # a mutation check's budget: more examples, shrinking on
    TestModelBased.settings = settings(
        settings.get_profile("slow"), max_examples=int(os.environ["MODEL_EXAMPLES"])
    )


# The slow lane's budget in CI (which runs every test, slow ones included): longer runs than
# the fast lane's, seeded, a few minutes at most. HYPOTHESIS_PROFILE=slow asks for the whole
# `slow` profile (150 runs of 30 steps, shrinking on): a session of its own, not CI's.
CI_SLOW = settings(
    settings.get_profile("slow"),
    max_examples=12,
    stateful_step_count=20,
    derandomize=True,
    phases=(Phase.explicit, Phase.reuse, Phase.generate),
)


@pytest.mark.slow
def test_model_based_slow() -> None:
    """The same machine with more and longer runs: CI's bounded slow budget, or the whole
    `slow` profile under HYPOTHESIS_PROFILE=slow."""
    from hypothesis.stateful import run_state_machine_as_test

    budget = settings.get_profile("slow") if PROFILE == "slow" else CI_SLOW
    run_state_machine_as_test(Campaign, settings=budget)


FACES = Spec(
    tasks=(TaskSpec("t0", "rings", 2, 3), TaskSpec("t1", "stages", 2), TaskSpec("t2", "binary", 2)),
    condition_tasks=("t0", "t1"),
    magnitudes=True,
    blinding=True,
    rule="anytime",
    n_max=2,  # futile at the first complete pair whichever arm wins: the same in both runs
    stations=1,
    lean="even",
)
SCRIPT = [("record", r) for r in range(5)] + [("invalid", 5), ("undo", 6)]
SCRIPT += [("record", r) for r in range(7, 40)]


def _drive(tmp: Path, face: str) -> list[tuple]:
    """Run SCRIPT (answers chosen by position, never by policy) through one face, to the
    campaign's end; the stored rows by execution order, policy and codes left out (a
    campaign draws its arms' order from its own secret)."""
    lab = Lab(tmp, FACES.yaml())
    r = lab.cli("run", str(lab.proto), "--operator", OPERATOR, input="quit\n")
    assert r.returncode == 0, r.stderr
    model = Model.from_rows(FACES, lab.plan_rows())
    store = open_store(lab.db)
    try:
        for what, r in SCRIPT:
            tid = model.next_trial()
            if tid is None:
                break
            if face == "terminal":
                session = TerminalSession(lab, model)
                if what == "record":
                    session.record(tid, answer(model, tid, False, r * 37))
                elif what == "invalid":
                    session.invalidate(tid, f"e-stop {r}")
                else:
                    session.undo()
                session.run()
                continue
            con, client = open_console(lab, store, OPERATOR)
            try:
                if what == "record":
                    o = answer(model, tid, False, r * 37)
                    body = {
                        "score": api_score(model, tid, o),
                        "tags": o["tags"],
                        "notes": o["notes"],
                    }
                    assert (
                        client.post(f"/api/v1/trials/{tid}/outcome", json=body).status_code == 200
                    )
                    model.record(tid, o)
                elif what == "invalid":
                    res = client.post(
                        f"/api/v1/trials/{tid}/invalid", json={"reason": f"e-stop {r}"}
                    )
                    model.invalidate(tid, f"e-stop {r}", res.json()["replacement"])
                else:
                    last = model.last_written()
                    assert client.post("/api/v1/undo", json={}).json()["trial"] == last
                    model.undo(last)
            finally:
                close_console(con, client)
        views.check_outcomes(lab, model)
        rows = views.stored_rows(lab)
    finally:
        store.close()
        lab.close()
    keep = ("seq", "task", "condition", "level", "initial", "status", "success", "score")
    keep += ("stages", "tags", "notes", "invalid_reason")
    return [tuple(str(row.get(k)) for k in keep) for row in sorted(rows, key=lambda x: x["seq"])]


def test_terminal_and_web_store_the_same_outcomes(tmp_path: Path) -> None:
    (tmp_path / "terminal").mkdir()
    (tmp_path / "web").mkdir()
    terminal = _drive(tmp_path / "terminal", "terminal")
    web = _drive(tmp_path / "web", "web")
    assert {"done", "invalid", "skipped"} <= {row[5] for row in terminal}  # the joints
    assert terminal == web


def _run_steps(spec: Spec, steps: list[tuple[str, dict]]) -> None:
    """One explicit example of the machine: `create`, then each rule with the invariants
    checked after every step, as hypothesis runs it."""
    state = Campaign()
    try:
        state.create(spec=spec)
        state.stored_equals_model()
        for name, kwargs in steps:
            getattr(state, name)(**kwargs)
            state.stored_equals_model()
    finally:
        state.teardown()


def _one_task(kind: str, trials: int, *more: TaskSpec, **kw) -> Spec:
    base = {
        "condition_tasks": (),
        "magnitudes": False,
        "blinding": False,
        "rule": "anytime",
        "n_max": trials,
        "stations": 1,
        "lean": "even",
    }
    return Spec(tasks=(TaskSpec("t0", kind, trials), *more), **{**base, **kw})


TIE = {"favour": True, "r": 1}  # `even` lean, odd r: a full success whichever policy runs


# The mutation checks of issue 21 as explicit examples (they fail on the commit before each
# fix: the closing note names the invariant that fails there).
REGRESSIONS = {
    "item1-undo-withdraws": (
        _one_task("rings", 4, TaskSpec("t1", "binary", 2, stopping_none=True)),
        [
            ("terminal", {"actions": [("record", True, 1), ("record", True, 1)]}),  # futile
            ("web", {"what": "undo", **TIE}),
            ("web", {"what": "record", "favour": True, "r": 0}),  # the pair now differs
        ],
    ),
    "item2-blinded-no-direction": (
        _one_task(
            "binary",
            8,
            TaskSpec("t1", "binary", 3, stopping_none=True),
            blinding=True,
            lean="compared",
        ),
        [("terminal", {"actions": [("record", True, 0)] * 4})] * 3 + [("blinded_views", {})],
    ),
    "item4-skipped-rows-round-trip": (
        _one_task("binary", 4),
        [
            ("terminal", {"actions": [("record", True, 1), ("record", True, 1)]}),  # futile
            ("export_import", {}),
        ],
    ),
    # issue 23 section 2: the betting rule decides a staged cell from its stages passed
    # (compared passes both stages, baseline none: X = 1, K crosses 20 at pair 8 of 9)
    "betting-staged-decides": (
        _one_task("stages", 9, rule="betting", lean="compared"),
        [("terminal", {"actions": [("record", True, 0)] * 16})],
    ),
    "item5-agree-rings": (
        _one_task("rings", 2, TaskSpec("t1", "binary", 2), rule="none", lean="compared"),
        [("terminal", {"actions": [("record", True, 0)] * 4}), ("export_import", {})],
    ),
}


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_issue_21_regressions(name: str) -> None:
    _run_steps(*REGRESSIONS[name])
