"""Blind review by a second rater (`evo0-eval review`, the console's /review page): the one
workflow both faces ask. A rater is shown a campaign's completed, valid trials in a fresh
random order under fresh codes, never the policy, never the operator's score or notes, and
scores each with the score kind's own prompts; each score is a `reviews` row of its own
(store/writes/reviews.py), never an outcome.

The order is drawn once per rater from a random seed and stored (an append-only
`review_order` event with the seed, the trials and their codes), so a resumed review goes on
in the same order with the same codes; trials completed after the order was drawn join it
as a new, freshly shuffled batch at its end. Trials the rater scored as the operator are not
offered (a rater re-scoring their own trial is no second rater). A video or artifact path is
shown with every policy name of the campaign masked, whatever the campaign's blinding: the
review is blind by design.

    svc = ReviewService(store, 3, "bea")
    svc.open()             # draw or extend the order; UserError when nothing is reviewable
    item = svc.next()      # ReviewItem (code, position, cell, initial, video) or None
    svc.record(item.code, Outcome(success=True))
"""

from __future__ import annotations

import random
import secrets
from dataclasses import dataclass

from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Cell, CellKey, Protocol
from evo0_eval.scoring import Outcome, ScoreError
from evo0_eval.service.errors import NotFound
from evo0_eval.store.reads import reviews as reads
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import Store
from evo0_eval.store.schema.txn import one_transaction
from evo0_eval.store.writes import lookups
from evo0_eval.store.writes import reviews as writes

CODE_ALPHABET = "ACDEFHJKMNPRTUVWXY"  # no look-alikes (B/8, O/0, I/1, S/5, G/6, L, Q, Z/2)
CODE_LENGTH = 4
MAX_RATER = 64  # the reviews.rater column


@dataclass(frozen=True)
class ReviewItem:
    """One trial as the rater sees it: no trial id, policy, display code or first score."""

    code: str
    position: int  # 1-based place in the rater's order
    total: int
    reviewed: int  # how many of the order the rater has scored
    cell: Cell
    initial: str
    video: str | None  # the trial's stored artifact, policy names masked


@dataclass(frozen=True)
class ReviewSaved:
    code: str
    reviewed: int
    total: int


def rater_name(rater: str | None) -> str:
    """The rater's name as stored, or one line naming --rater: 1 to 64 printable characters
    on one line (a newline or escape in a name would forge lines in exports and terminals)."""
    from evo0_eval.textsafe import excerpt

    name = (rater or "").strip()
    if not name:
        raise UserError("a rater name is required (--rater NAME)", location="--rater")
    if len(name) > MAX_RATER or not name.isprintable():
        raise UserError(
            f"a rater name must be 1 to {MAX_RATER} printable characters on one line "
            f"(got {excerpt(name)})",
            location="--rater",
        )
    return name


class ReviewService:
    """One rater on one campaign, for one face ("terminal", "console")."""

    def __init__(
        self,
        store: Store,
        campaign_id: int,
        rater: str | None,
        *,
        face: str = "terminal",
        seed: int | None = None,
    ):
        self.rater = rater_name(rater)
        self.store, self.campaign_id, self.face, self._seed = store, campaign_id, face, seed
        with store.session() as s:
            camp = lookups.get_campaign(s, campaign_id)
            self.protocol: Protocol = lookups.campaign_protocol(camp)
            self.name = f"{camp.protocol_name} v{camp.protocol_version}"

    def open(self) -> int:
        """Draw the rater's order, or add the trials completed since to its end; returns
        how many are left to review. Nothing reviewable at all is one line."""
        with self.store.session() as s, one_transaction(s):
            slots = reads.order(s, self.campaign_id, self.rater)
            have = {slot.trial_id for slot in slots}
            new = [t for t in reads.reviewable(s, self.campaign_id, self.rater) if t not in have]
            if not slots and not new:
                raise UserError(
                    f"campaign {self.campaign_id} has no completed trials for {self.rater} "
                    "to review (trials scored by this rater as the operator are not offered)",
                    location="--campaign",
                )
            if new:
                writes.add_order(s, self.campaign_id, self.rater, *self._shuffled(s, new))
            done = reads.reviewed(s, self.campaign_id, self.rater)
            return len(have | set(new)) - len(done)

    def _shuffled(self, s: Session, trial_ids: list[int]) -> tuple[int, list[tuple[int, str]]]:
        seed = self._seed if self._seed is not None else secrets.randbits(63)
        rng = random.Random(seed)
        order = list(trial_ids)
        rng.shuffle(order)
        taken = reads.all_codes(s, self.campaign_id)
        slots = []
        for trial_id in order:
            code = _fresh_code(rng, taken)
            taken.add(code)
            slots.append((trial_id, code))
        return seed, slots

    def next(self) -> ReviewItem | None:
        """The first trial of the order the rater has not reviewed, or None."""
        with self.store.session() as s:
            slots = reads.order(s, self.campaign_id, self.rater)
            done = reads.reviewed(s, self.campaign_id, self.rater)
            for position, slot in enumerate(slots, 1):
                if slot.trial_id not in done:
                    item = self._item(s, slot, position, len(slots), len(done))
                    if item is not None:  # else undone since: skipped until scored again
                        return item
        return None

    def item(self, code: str) -> ReviewItem:
        """The trial shown under `code` in this rater's order (NotFound else)."""
        with self.store.session() as s:
            slots = reads.order(s, self.campaign_id, self.rater)
            done = reads.reviewed(s, self.campaign_id, self.rater)
            for position, slot in enumerate(slots, 1):
                item = None
                if slot.code == code:
                    item = self._item(s, slot, position, len(slots), len(done))
                if item is not None:
                    return item
        raise NotFound(f"no trial {code} in {self.rater}'s review of campaign {self.campaign_id}")

    def video_file(self, code: str) -> str | None:
        """The stored artifact of the trial shown under `code`, unmasked: for a face that
        serves the file under the fresh code (the console), never to show as text."""
        with self.store.session() as s:
            slot = next(
                (x for x in reads.order(s, self.campaign_id, self.rater) if x.code == code), None
            )
            if slot is None:
                raise NotFound(
                    f"no trial {code} in {self.rater}'s review of campaign {self.campaign_id}"
                )
            return lookups.get_trial(s, slot.trial_id).artifact

    def record(self, code: str, outcome: Outcome, notes: str = "") -> ReviewSaved:
        """Store the rater's score of the trial shown under `code`: checked against its
        score kind first (a ScoreError, nothing stored), refused if already reviewed."""
        with self.store.session() as s, one_transaction(s):
            slots = reads.order(s, self.campaign_id, self.rater)
            slot = next((x for x in slots if x.code == code), None)
            if slot is None:
                raise NotFound(
                    f"no trial {code} in {self.rater}'s review of campaign {self.campaign_id}"
                )
            trial = lookups.get_trial(s, slot.trial_id)
            if trial.status != m.DONE:
                raise ScoreError(f"trial {code} is {trial.status} now; nothing was stored")
            spec = self.protocol.cell(CellKey.of(trial)).score
            spec.check(outcome)
            stages = None
            if outcome.stages is not None:
                stages = list(zip(spec.stage_names(), outcome.stages))
            writes.add_review(
                s,
                trial,
                self.rater,
                code,
                success=outcome.success,
                score=outcome.score,
                stages=stages,
                notes=notes.strip()[:4000],
                face=self.face,
            )
            done = len(reads.reviewed(s, self.campaign_id, self.rater))
            return ReviewSaved(code, done, len(slots))

    def _item(self, s: Session, slot, position: int, total: int, done: int) -> ReviewItem | None:
        """The slot as shown, or None while its trial is not completed (undone since)."""
        from evo0_eval.blinding import arm_names, mask_anywhere

        trial = lookups.get_trial(s, slot.trial_id)
        if trial.status != m.DONE:
            return None
        return ReviewItem(
            slot.code,
            position,
            total,
            done,
            self.protocol.cell(CellKey.of(trial)),
            trial.initial,
            mask_anywhere(trial.artifact, arm_names(s, trial.campaign)),
        )


def _fresh_code(rng: random.Random, taken: set[str]) -> str:
    while True:
        code = "R-" + "".join(rng.choice(CODE_ALPHABET) for _ in range(CODE_LENGTH))
        if code not in taken:
            return code
