"""Seeds from trial identity, never from execution order, so any worker count and any resume
point give the same outcomes. Hashing is sha256 of JSON (Python's `hash` is salted).

Policies are paired: every policy at the same cell and initial index sees the same layout
and noise. Cells (strata) are NOT: under conditions the condition and level join the
identity, so one unlucky draw is not replayed in every stratum and a pooled test over the
strata counts it once. A protocol that wants common random numbers across cells says
`analysis: {common_random_numbers: true}` (its report then refuses to pool the strata)."""

from __future__ import annotations

import hashlib
import json

import numpy as np


def seed_sequence(campaign_seed: int, purpose: str, *identity) -> np.random.SeedSequence:
    blob = json.dumps([int(campaign_seed), purpose, *identity], separators=(",", ":"))
    return np.random.SeedSequence(
        int.from_bytes(hashlib.sha256(blob.encode()).digest()[:16], "little")
    )


Stratum = tuple[str | None, str | None] | None


def stratum(protocol, condition: str | None, level: str | None) -> Stratum:
    """What separates one cell's draws from another's: (condition, level) under conditions,
    None for task cells (the task already does) and with common random numbers."""
    analysis = getattr(protocol, "analysis", None)
    if condition is None or getattr(analysis, "common_random_numbers", False):
        return None
    return (condition, level)


def _cell(cell: Stratum) -> tuple:
    return () if cell is None else (list(cell),)


def initial_rng(
    campaign_seed: int, task: str, initial_index: int, cell: Stratum = None
) -> np.random.Generator:
    """Initial layout: the same for every policy at this cell and index (paired)."""
    return np.random.default_rng(
        seed_sequence(campaign_seed, "initial", task, initial_index, *_cell(cell))
    )


def variation_rng(
    campaign_seed: int, task: str, condition: str | None, level: str | None, initial_index: int
) -> np.random.Generator:
    return np.random.default_rng(
        seed_sequence(campaign_seed, "variation", task, condition, level, initial_index)
    )


def episode_seed(campaign_seed: int, task: str, initial_index: int, cell: Stratum = None) -> int:
    """Handed to policies (doubles seed their perception noise with it): common random numbers
    across policies at the same cell and initial index, independent across cells."""
    return int(
        seed_sequence(campaign_seed, "episode", task, initial_index, *_cell(cell)).generate_state(
            1
        )[0]
    )
