"""Bootstrap streams: every cell and comparison resamples from its own random stream, derived
from (the report's seed, the campaign's seed, the cell, the policy, the use), so adding a
campaign or a table to a report leaves every other interval unchanged.
"""

from __future__ import annotations

from typing import Any


def bootstrap_seed(rng: Any) -> int:
    """The integer a `numpy.random.default_rng(seed)` was made from (0 if unknown)."""
    entropy = getattr(
        getattr(getattr(rng, "bit_generator", None), "seed_seq", None), "entropy", None
    )
    return int(entropy) if isinstance(entropy, int) else 0


class Streams:
    """Independent bootstrap streams per (report seed, campaign seed, cell, policy, use)."""

    def __init__(self, base: int, campaign_seed: int) -> None:
        self.base, self.campaign_seed = base, campaign_seed

    def rng(self, *identity: Any) -> Any:
        import hashlib
        import json

        import numpy as np

        blob = json.dumps([self.base, self.campaign_seed, *identity], separators=(",", ":"))
        digest = hashlib.sha256(blob.encode()).digest()[:16]
        return np.random.default_rng(np.random.SeedSequence(int.from_bytes(digest, "little")))
