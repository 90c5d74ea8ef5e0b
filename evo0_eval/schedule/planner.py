"""Pure planner: protocol + seed -> the ordered, counterbalanced, blinded list of trials.

Design: every cell (task × condition level) runs each initial condition once per policy;
the trials sharing an initial condition form a *pair* (a block for >2 policies) run back to
back, so the operator sets the scene up once. Policy order within pairs is a balanced Latin
rotation, assigned to pairs at random; cells and the pairs inside them are shuffled. Cells stay
contiguous because re-staging a disturbance between every trial costs an operator minutes.

Only `random.Random` is used for the ORDER: its integer seeding, `shuffle` and `choice` are
stable across platforms and Python versions, so the same inputs give the same order anywhere.
Display CODES are separate (structural blinding): each campaign draws a secret at creation and
a trial's code is HMAC-SHA256(secret, seq). The seeded stream still makes its old per-trial
code draws (discarded), so a seed gives exactly the order it gave before codes moved to the
secret: every past campaign's order reproduces.

The ARMS (which policy runs at which position of a pair) are the secret of a blinded campaign
run by people (`ORDER_SECRET`): the seed still shuffles the cells, the initial conditions and
the rotations exactly as before, then a second generator keyed by HMAC(secret, seed) shuffles
each cell's rotations again. The seed, printed to operators, fixes only what they see anyway
(cells, scenes); the policy at each position is uniform given the seed, and known only to
whoever holds the secret (docs/threat-model.md). Campaigns from before this rule, unblinded
ones and sim ones keep `ORDER_SEED`: the seed alone, as always.
"""

from __future__ import annotations

import hashlib
import hmac
import random
import secrets
from dataclasses import asdict, dataclass
from typing import Any

from evo0_eval.protocol.schema import Cell, Protocol

CODE_ALPHABET = "ACDEFHJKLMNPRTUVWXY34679"  # no look-alikes (0/O, 1/I/L, 5/S, 8/B, 2/Z)
CODE_LENGTH = 4
SECRET_BYTES = 32
PREVIEW_NOTE = (
    "codes are drawn per campaign from a secret stored with it: these preview "
    "codes are not any campaign's"
)
BLINDED_PREVIEW_NOTE = (
    "a preview that matches no campaign: codes and the order of the arms in "
    "each pair are drawn per campaign from its secret, not from the seed"
)
ORDER_SEED = "seed"  # the seed alone orders everything (older, unblinded and sim campaigns)
ORDER_SECRET = "secret"  # the policy order within pairs comes from the campaign's secret


def new_secret() -> str:
    """A campaign's code secret (hex), drawn once at creation and stored with the campaign."""
    return secrets.token_bytes(SECRET_BYTES).hex()


def preview_secret(seed: int) -> str:
    """The key of `plan PROTOCOL`'s preview codes: fixed per seed so a preview is repeatable,
    distinct from every campaign's random secret."""
    return hashlib.sha256(f"evo0-eval:preview:{seed}".encode()).hexdigest()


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

    def as_dict(self, reveal: bool) -> dict[str, Any]:
        d = asdict(self)
        if not reveal:
            del d["policy"]
        return d


def arm_order(protocol: Protocol, backend: str) -> str:
    """How a new campaign's arms are ordered: by its secret when people run a blinded protocol
    (they must not be able to work out the policy from the seed they are shown); a sim
    campaign is scored by the simulator, so it keeps the seed's order and reproduces from the
    protocol file alone."""
    return ORDER_SECRET if protocol.blinding and backend != "sim" else ORDER_SEED


def plan(
    protocol: Protocol,
    seed: int | None = None,
    secret: str | None = None,
    *,
    order: str = ORDER_SEED,
    seed_codes: bool = False,
) -> list[PlannedTrial]:
    """The whole schedule in execution order; `seed` (default: the protocol's) decides the
    cells and scenes, `order` whether the seed (ORDER_SEED) or `secret` (ORDER_SECRET) decides
    the policy within each pair, `secret` (hex; default: the seed's preview key) the display
    codes; `seed_codes`: the codes of a campaign created before secrets (no secret)."""
    seed = protocol.seed if seed is None else seed
    if order not in (ORDER_SEED, ORDER_SECRET) or (order == ORDER_SECRET and not secret):
        raise ValueError(f"arm order {order!r} without a secret")
    rng = random.Random(seed)
    arms = arm_rng(secret, seed) if order == ORDER_SECRET and secret else None  # (checked above)
    stream = CodeDrawer(rng)  # keeps the seeded stream as it always was (see module doc)
    codes = SecretCodes(secret or preview_secret(seed))
    old_codes = seed_codes and not secret
    cells = protocol.cells()
    cell_order = list(range(len(cells)))
    rng.shuffle(cell_order)
    trials: list[PlannedTrial] = []
    pair_no = 0
    for ci in cell_order:
        cell = cells[ci]
        labels = cell.task.initial_labels()  # once per cell: per trial it was quadratic
        for block in _cell_blocks(cell, protocol.policies.all, rng, arms):
            for initial_index, policy in block:
                drawn = stream.draw()
                trials.append(
                    PlannedTrial(
                        seq=len(trials),
                        task=cell.task.id,
                        condition=cell.condition.id if cell.condition else None,
                        level=cell.level.id if cell.level else None,
                        initial=labels[initial_index],
                        initial_index=initial_index,
                        policy=policy,
                        code=drawn if old_codes else codes.code(len(trials)),
                        pair=pair_no,
                    )
                )
            pair_no += 1
    return trials


def arm_rng(secret: str, seed: int) -> random.Random:
    """The generator of a secret-ordered campaign's arms: keyed by HMAC(secret, seed), so
    nothing short of the secret predicts it."""
    digest = hmac.new(bytes.fromhex(secret), f"arm-order:{seed}".encode(), hashlib.sha256)
    return random.Random(int.from_bytes(digest.digest(), "big"))


def _cell_blocks(
    cell: Cell, policies: list[str], rng: random.Random, arms: random.Random | None = None
) -> list[list[tuple[int, str]]]:
    n = cell.task.trials
    k = len(policies)
    rotations = [i % k for i in range(n)]  # each policy leads equally often (±1)
    rng.shuffle(rotations)  # the seeded stream as it always was (see module doc)
    if arms is not None:
        arms.shuffle(rotations)  # uniform whatever the seed did: the arms are the secret's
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


class SecretCodes:
    """Codes keyed by a campaign secret: HMAC(secret, label) mapped onto CODE_ALPHABET, with a
    counter appended on a collision so every code in a campaign stays unique."""

    def __init__(self, secret: str, used: set[str] | None = None):
        self._key = bytes.fromhex(secret)
        self._used = set(used or ())

    def code(self, label: object) -> str:
        for attempt in range(10_000):
            msg = f"{label}" if attempt == 0 else f"{label}:{attempt}"
            digest = hmac.new(self._key, msg.encode(), hashlib.sha256).digest()
            code = "".join(CODE_ALPHABET[b % len(CODE_ALPHABET)] for b in digest[:CODE_LENGTH])
            if code not in self._used:
                self._used.add(code)
                return code
        raise RuntimeError("no free display code left")  # 24**4 codes: unreachable in practice


def replacement_code(seed: int, used: set[str], salt: int, secret: str | None = None) -> str:
    """A fresh code for a replacement trial: keyed by the campaign's secret, or for a
    campaign created before secrets existed, reproducible from its seed as it always was."""
    if secret:
        return SecretCodes(secret, used).code(f"replacement:{salt}")
    return CodeDrawer(random.Random(f"{seed}:replacement:{salt}"), used).draw()
