"""Protocols drawn across the feature matrix: binary, ring and staged tasks, one or two tasks
per condition, levels with and without magnitudes, blinding on and off, stopping anytime,
group-sequential, betting or none (a task may opt out), one or two stations. Small plans, so an
example can finish its campaign within a bounded number of steps."""

from __future__ import annotations

from dataclasses import dataclass

from hypothesis import strategies as st

BASELINE, COMPARED = "ctrl_policy", "new_policy"  # names that appear nowhere else on a page
POLICIES = (BASELINE, COMPARED)
TAGS = ("no_grasp", "dropped")
KINDS = ("binary", "rings", "stages")
STAGES = ("picked", "placed")


@dataclass(frozen=True)
class TaskSpec:
    id: str
    kind: str
    trials: int
    rings_max: int = 3
    stopping_none: bool = False  # the task opts out of the protocol's stopping rule


@dataclass(frozen=True)
class Spec:
    tasks: tuple[TaskSpec, ...]
    condition_tasks: tuple[str, ...]  # tasks the disturbance applies to (empty: no condition)
    magnitudes: bool
    blinding: bool
    rule: str  # none | anytime | group-sequential | betting
    n_max: int
    stations: int  # 1: plain runs (terminal and web console); 2: two station consoles
    lean: str  # which policy the favoured answers favour: compared | baseline | even

    def yaml(self) -> str:
        lines = [
            "name: matrix",
            "version: 1",
            "seed: 7",
            f"blinding: {'true' if self.blinding else 'false'}",
            f"policies: {{baseline: {BASELINE}, compare: [{COMPARED}]}}",
            f"failure_tags: [{', '.join(TAGS)}]",
        ]
        if self.rule in ("anytime", "betting"):
            lines.append(f"stopping: {{rule: {self.rule}, n_max: {self.n_max}}}")
        elif self.rule == "group-sequential":
            lines.append(
                f"stopping: {{rule: group-sequential, n_max: {self.n_max}, looks: [0.5, 1.0]}}"
            )
        lines.append("tasks:")
        for t in self.tasks:
            score = {
                "binary": "",
                "rings": f", score: {{kind: rings, max: {t.rings_max}}}",
                "stages": f", score: {{kind: stages, stages: [{', '.join(STAGES)}]}}",
            }[t.kind]
            opt_out = ", stopping: {rule: none}" if t.stopping_none else ""
            lines.append(
                f"  - {{id: {t.id}, title: Task {t.id}, instruction: do {t.id}, "
                f'trials: {t.trials}{score}{opt_out}, setup: "sticker {{initial}}"}}'
            )
        if self.condition_tasks:
            mag = (lambda v: f", magnitude: {v}") if self.magnitudes else (lambda v: "")
            lines += [
                "conditions:",
                "  - {id: base, title: Base}",
                "  - id: light",
                "    title: Light",
                f"    tasks: [{', '.join(self.condition_tasks)}]",
                "    levels:",
                f"      - {{id: dim, title: Dim{mag(1)}}}",
                f"      - {{id: dark, title: Dark{mag(2)}}}",
            ]
        return "\n".join(lines) + "\n"


@st.composite
def specs(draw) -> Spec:
    n = draw(st.integers(1, 2))
    rule = draw(st.sampled_from(("none", "anytime", "anytime", "group-sequential", "betting")))
    tasks = []
    for i in range(n):
        kind = draw(st.sampled_from(KINDS))
        # group-sequential cannot stop a ring-scored task (the schema says so): it opts out
        opt_out = rule == "group-sequential" and kind == "rings"
        tasks.append(
            TaskSpec(
                f"t{i}",
                kind,
                draw(st.integers(2, 4)),
                draw(st.integers(2, 4)),
                stopping_none=opt_out or (i > 0 and rule != "none" and draw(st.booleans())),
            )
        )
    where = draw(st.sampled_from(("none", "first", "all")))
    condition = {"none": (), "first": (tasks[0].id,), "all": tuple(t.id for t in tasks)}[where]
    return Spec(
        tasks=tuple(tasks),
        condition_tasks=condition,
        magnitudes=draw(st.booleans()),
        blinding=draw(st.booleans()),
        rule=rule,
        n_max=draw(st.integers(2, 4)),
        stations=draw(st.sampled_from((1, 1, 2))),
        lean=draw(st.sampled_from(("compared", "compared", "baseline", "even"))),
    )
