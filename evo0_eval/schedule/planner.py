"""Pure planner: protocol + seed -> the ordered, counterbalanced, blinded list of trials.

Design: every cell (task × condition level) runs each initial condition once per policy;
the trials sharing an initial condition form a *pair* (a block for >2 policies) run back to
back, so the operator sets the scene up once. Policy order within pairs is a balanced Latin
rotation, assigned to pairs at random; cells and the pairs inside them are shuffled. Cells stay
contiguous because re-staging a disturbance between every trial costs an operator minutes.

Only `random.Random(seed)` is used: its integer seeding, `shuffle` and `getrandbits` are
stable across platforms and Python versions, so the same seed gives the same plan anywhere.
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass

from evo0_eval.protocol.schema import Cell, Protocol

CODE_ALPHABET = "ACDEFHJKLMNPRTUVWXY34679"  # no look-alikes (0/O, 1/I/L, 5/S, 8/B, 2/Z)
CODE_LENGTH = 4


@dataclass(frozen=True)
class PlannedTrial:
    seq: int
    task: str
    condition: str | None
    level: str | None
    initial: str
    initial_index: int
    policy: str
    code: str
    pair: int

    def as_dict(self, reveal: bool) -> dict:
        d = asdict(self)
        if not reveal:
            del d["policy"]
        return d


def plan(protocol: Protocol, seed: int | None = None) -> list[PlannedTrial]:
    """The whole schedule in execution order; `seed` defaults to the protocol's."""
    rng = random.Random(protocol.seed if seed is None else seed)
    codes = CodeDrawer(rng)
    cells = protocol.cells()
    order = list(range(len(cells)))
    rng.shuffle(order)
    trials: list[PlannedTrial] = []
    pair_no = 0
    for ci in order:
        for block in _cell_blocks(cells[ci], protocol.policies.all, rng):
            for initial_index, policy in block:
                trials.append(PlannedTrial(
                    seq=len(trials), task=cells[ci].task.id,
                    condition=cells[ci].condition.id if cells[ci].condition else None,
                    level=cells[ci].level.id if cells[ci].level else None,
                    initial=cells[ci].task.initial_labels()[initial_index],
                    initial_index=initial_index, policy=policy, code=codes.draw(), pair=pair_no,
                ))
            pair_no += 1
    return trials


def _cell_blocks(cell: Cell, policies: list[str], rng: random.Random) -> list[list[tuple[int, str]]]:
    n = cell.task.trials
    k = len(policies)
    rotations = [i % k for i in range(n)]  # each policy leads equally often (±1)
    rng.shuffle(rotations)
    initials = list(range(n))
    rng.shuffle(initials)
    blocks = []
    for initial_index, rot in zip(initials, rotations):
        ordered = policies[rot:] + policies[:rot]
        blocks.append([(initial_index, p) for p in ordered])
    return blocks


class CodeDrawer:
    """Display codes drawn fresh for every trial, unique in a campaign, unrelated to policy."""

    def __init__(self, rng: random.Random, used: set[str] | None = None):
        self._rng = rng
        self._used = set(used or ())

    def draw(self) -> str:
        while True:
            code = "".join(self._rng.choice(CODE_ALPHABET) for _ in range(CODE_LENGTH))
            if code not in self._used:
                self._used.add(code)
                return code


def replacement_code(seed: int, used: set[str], salt: int) -> str:
    """A fresh code for a replacement trial, reproducible from the campaign seed."""
    return CodeDrawer(random.Random(f"{seed}:replacement:{salt}"), used).draw()
