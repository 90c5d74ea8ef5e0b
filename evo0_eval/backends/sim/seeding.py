"""Seeds from trial identity, never from execution order, so any worker count and any resume
point give the same outcomes. Hashing is sha256 of JSON (Python's `hash` is salted)."""

from __future__ import annotations

import hashlib
import json

import numpy as np


def seed_sequence(campaign_seed: int, purpose: str, *identity) -> np.random.SeedSequence:
    blob = json.dumps([int(campaign_seed), purpose, *identity], separators=(",", ":"))
    return np.random.SeedSequence(int.from_bytes(hashlib.sha256(blob.encode()).digest()[:16], "little"))


def initial_rng(campaign_seed: int, task: str, initial_index: int) -> np.random.Generator:
    """Initial layout: the same for every policy and every condition at this index (paired)."""
    return np.random.default_rng(seed_sequence(campaign_seed, "initial", task, initial_index))


def variation_rng(campaign_seed: int, task: str, condition: str | None, level: str | None,
                  initial_index: int) -> np.random.Generator:
    return np.random.default_rng(
        seed_sequence(campaign_seed, "variation", task, condition, level, initial_index))


def episode_seed(campaign_seed: int, task: str, initial_index: int) -> int:
    """Handed to policies (doubles seed their perception noise with it): common random numbers
    across policies and conditions at the same initial index."""
    return int(seed_sequence(campaign_seed, "episode", task, initial_index).generate_state(1)[0])
