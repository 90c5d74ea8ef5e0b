import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # wsserver.py, shared with benches/
os.environ.setdefault("HF_HUB_OFFLINE", "1")  # the reference policy must never reach the hub

from evo0_eval.policies.base import Observation


@pytest.fixture
def observation() -> Observation:
    """A Panda-shaped observation: two camera images (not 224×224) and 7 joints + gripper."""
    rng = np.random.default_rng(1)
    return Observation(
        images={
            "base": rng.integers(0, 255, (120, 160, 3), dtype=np.uint8),
            "wrist": rng.integers(0, 255, (224, 224, 3), dtype=np.uint8),
        },
        state=np.arange(8, dtype=np.float32) / 10,
        instruction="put the can on the shelf",
    )
