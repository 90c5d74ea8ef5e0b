"""The test's own model of a campaign: which trials exist in which execution order, what each
face was told to store, and what follows from it. The stopping decisions are recomputed here
from the model's pairs with `evo0_eval.stats.sequential`'s rule functions (never the store's
rows or `evo0_eval.stopping`), so a decision the store keeps after its data changed, or a
skip it forgot to undo, shows as a difference."""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field
from pathlib import Path

import evo0_eval
from tests.model_based.protocols import BASELINE, COMPARED, STAGES, TAGS, Spec

# The rule functions of the tree under test: evo0_eval/stats, or evo0_eval/decide before the
# one stats package (the mutation checks run this test on old trees, where an editable
# install of the newer tree would otherwise answer `evo0_eval.stats`).
_STATS = (Path(evo0_eval.__file__).parent / "stats" / "sequential.py").exists()
sq = importlib.import_module(f"evo0_eval.{'stats' if _STATS else 'decide'}.sequential")

Cell = tuple[str, "str | None", "str | None"]
LABEL = {"futile": "futile", "n_max": "not_resolved"}


def partial_credit(task, b: dict, c: dict) -> float:
    """The betting rule's pair difference on [-1, 1], from the model's own outcomes: rings
    over the ring max, stages as stages passed over the stages, binary the success."""
    if task.kind == "rings":
        return (c["score"] - b["score"]) / task.rings_max
    if task.kind == "stages":
        return (sum(c["stages"]) - sum(b["stages"])) / len(STAGES)
    return float(c["success"]) - float(b["success"])


@dataclass
class Trial:
    id: int
    cell: Cell
    policy: str
    pair: int
    status: str = "open"  # open | done | invalid (open ones are pending or skipped)
    outcome: dict | None = None
    scored_at: int = 0  # when its current outcome was last *scored* (an amend keeps it)
    written_at: int = 0  # when its current outcome was last written (what undo reopens)
    station: str | None = None
    replaces: int | None = None
    reason: str | None = None


@dataclass
class Model:
    spec: Spec
    trials: dict[int, Trial]
    order: list[int]  # execution order (replacements at the end of their own cell)
    clock: int = 0
    unblinded: bool = False
    finished: bool = False
    audit: list[str] = field(default_factory=list)  # what happened, for failure messages

    @classmethod
    def from_rows(cls, spec: Spec, rows: list[tuple]) -> Model:
        """`rows`: (id, task, condition, level, policy, pair) in execution order, the plan as
        created (the schedule's job; the model takes it as given and follows every write)."""
        trials = {r[0]: Trial(r[0], (r[1], r[2], r[3]), r[4], r[5]) for r in rows}
        return cls(spec, trials, [r[0] for r in rows])

    # ------------------------------------------------------------------ what is known
    @property
    def revealed(self) -> bool:
        return not self.spec.blinding or self.unblinded or self.finished

    def task(self, cell: Cell):
        return next(t for t in self.spec.tasks if t.id == cell[0])

    def kind(self, tid: int) -> str:
        return self.task(self.trials[tid].cell).kind

    def cells(self) -> list[Cell]:
        seen: dict[Cell, None] = {}
        for tid in self.order:
            seen.setdefault(self.trials[tid].cell, None)
        return list(seen)

    def active(self, cell: Cell) -> bool:
        return self.spec.rule != "none" and not self.task(cell).stopping_none

    # ------------------------------------------------------------------ decisions
    def looks(self) -> dict[Cell, sq.Look]:
        """Each active cell's rule replayed over its complete pairs in completion order."""
        active = [c for c in self.cells() if self.active(c)]
        alpha = 0.05 / max(1, len(active))  # Bonferroni over the family, one compared policy
        out = {}
        for cell in active:
            task = self.task(cell)
            n_max = min(self.spec.n_max, task.trials)
            pairs = []
            for pair in sorted({t.pair for t in self.trials.values() if t.cell == cell}):
                both = {
                    t.policy: t
                    for t in self.trials.values()
                    if t.cell == cell and t.pair == pair and t.status == "done"
                }
                if len(both) < 2:
                    continue
                b, c = both[BASELINE].outcome, both[COMPARED].outcome
                if task.kind == "rings":
                    vb, vc = b["score"], c["score"]
                else:
                    vb, vc = int(b["success"]), int(c["success"])
                done_at = max(both[BASELINE].scored_at, both[COMPARED].scored_at)
                x = partial_credit(task, b, c)
                pairs.append((done_at, (vc > vb) - (vc < vb), min(vb, 1), min(vc, 1), x))
            pairs.sort()
            if self.spec.rule == "betting":  # the tree's own replay of the e-process
                from evo0_eval.stats.betting import run_betting

                look = run_betting([p[4] for p in pairs], n_max, alpha, True)
            elif self.spec.rule == "anytime":
                look = sq.run_anytime([p[1] for p in pairs], n_max, alpha, True)
            else:
                args = ([(p[2], p[3]) for p in pairs], n_max, alpha, (0.5, 1.0), "obrien-fleming")
                if "signs" in inspect.signature(sq.run_group_sequential).parameters:
                    look = sq.run_group_sequential(*args, signs=[p[1] for p in pairs])
                else:  # before the paired sign statistic (the mutation checks' old trees)
                    look = sq.run_group_sequential(*args)
            out[cell] = look
        return out

    def decision_words(self) -> dict[Cell, str | None]:
        """cell -> better | worse | futile | not_resolved, or None while it runs."""
        out: dict[Cell, str | None] = {c: None for c in self.cells()}
        for cell, look in self.looks().items():
            if look.stopped:
                out[cell] = LABEL.get(look.state) or ("better" if look.direction > 0 else "worse")
        return out

    def status(self, tid: int) -> str:
        t = self.trials[tid]
        if t.status != "open":
            return t.status
        return "skipped" if self.decision_words()[t.cell] is not None else "pending"

    def statuses(self) -> dict[int, str]:
        words = self.decision_words()
        return {
            tid: (t.status if t.status != "open" else ("skipped" if words[t.cell] else "pending"))
            for tid, t in self.trials.items()
        }

    def shown_decision(self, cell: Cell, pending: int) -> str:
        """What `status` says of a cell: the decision (`decided` while hidden), else
        complete / continue."""
        word = self.decision_words()[cell]
        if word is None:
            return "continue" if pending else "complete"
        if word in ("better", "worse") and not self.revealed:
            return "decided"
        return word

    # ------------------------------------------------------------------ the plan as it runs
    def next_trial(self, cell: Cell | None = None) -> int | None:
        st = self.statuses()
        for tid in self.order:
            if st[tid] == "pending" and (cell is None or self.trials[tid].cell == cell):
                return tid
        return None

    def pending_cells(self) -> list[Cell]:
        st = self.statuses()
        return list(dict.fromkeys(self.trials[t].cell for t in self.order if st[t] == "pending"))

    # ------------------------------------------------------------------ writes
    def tick(self) -> int:
        self.clock += 1
        return self.clock

    def record(self, tid: int, outcome: dict, station: str | None = None) -> None:
        t = self.trials[tid]
        assert self.status(tid) == "pending", (tid, self.status(tid))
        t.status, t.outcome, t.station = "done", outcome, station
        t.scored_at = t.written_at = self.tick()
        self.audit.append(f"record {tid} {outcome}")
        if self.next_trial() is None:
            self.finished = True

    def invalidate(self, tid: int, reason: str, replacement: int) -> None:
        t = self.trials[tid]
        t.status, t.reason = "invalid", reason
        self.trials[replacement] = Trial(replacement, t.cell, t.policy, t.pair, replaces=tid)
        last = max(i for i, x in enumerate(self.order) if self.trials[x].cell == t.cell)
        self.order.insert(last + 1, replacement)
        self.audit.append(f"invalid {tid} -> {replacement}")

    def last_written(self, station: str | None = None, cell: Cell | None = None) -> int | None:
        done = [
            t
            for t in self.trials.values()
            if t.status == "done"
            and (station is None or t.station == station)
            and (cell is None or t.cell == cell)
        ]
        return max(done, key=lambda t: t.written_at).id if done else None

    def undo(self, tid: int) -> None:
        t = self.trials[tid]
        t.status, t.outcome, t.station = "open", None, None
        self.audit.append(f"undo {tid}")

    def amend(self, tid: int, outcome: dict) -> None:
        t = self.trials[tid]
        assert t.status == "done"
        t.outcome, t.written_at = outcome, self.tick()
        self.audit.append(f"amend {tid} {outcome}")

    # ------------------------------------------------------------------ what is expected
    def expected_rows(self) -> dict[int, dict]:
        """trial id -> what export must say of it (every trial, current outcome only)."""
        st = self.statuses()
        out = {}
        for tid, t in self.trials.items():
            o = t.outcome or {}
            out[tid] = {
                "task": t.cell[0],
                "condition": t.cell[1],
                "level": t.cell[2],
                "status": st[tid],
                "success": o.get("success"),
                "score": o.get("score"),
                "stages": o.get("stages"),
                "tags": o.get("tags", []),
                "notes": o.get("notes", ""),
                "invalid_reason": t.reason,
                "replaces": t.replaces,
                "station": t.station,
            }
        return out

    def success_rates(self) -> dict[tuple[str, str], tuple[int, int]]:
        """(task, policy) -> (successes, scored) over the binary and staged cells."""
        out: dict[tuple[str, str], list[int]] = {}
        for t in self.trials.values():
            if t.status == "done" and self.task(t.cell).kind != "rings":
                k = out.setdefault((t.cell[0], t.policy), [0, 0])
                k[0] += bool(t.outcome["success"])
                k[1] += 1
        return {k: (v[0], v[1]) for k, v in out.items()}


def answer(model: Model, tid: int, favour: bool, r: int) -> dict:
    """A valid answer for trial `tid`: with `favour`, a full success or a full failure as
    the example's lean says; else any answer of the trial's kind, drawn from `r`."""
    t = model.trials[tid]
    task = model.task(t.cell)
    if favour:
        lean = model.spec.lean
        good = (
            (t.policy == COMPARED)
            if lean == "compared"
            else ((t.policy == BASELINE) if lean == "baseline" else bool(r % 2))
        )
        level = 1.0 if good else 0.0
    else:
        level = (r % 7) / 6
    if task.kind == "binary":
        success, score, stages = level >= 0.5, None, None
    elif task.kind == "rings":
        score = round(level * task.rings_max)
        success, stages = None, None
    else:
        passed = round(level * len(STAGES))
        stages = [i < passed for i in range(len(STAGES))]
        success, score = all(stages), None
    full = success is True or (score is not None and score == task.rings_max)
    tags = [] if full else [TAGS[k] for k in range(len(TAGS)) if (r >> (k + 3)) & 1]
    notes = f"note {r % 97}" if (r >> 6) & 1 else ""
    return {"success": success, "score": score, "stages": stages, "tags": tags, "notes": notes}
