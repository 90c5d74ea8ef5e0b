"""The policy interface every backend drives: `reset(task, instruction)`, `act(observation)`.

Kept tiny on purpose (lerobot's `reset`/`select_action`): a sim env, a websocket client and a
torch checkpoint all fit behind it, and the runner never needs to know which one it holds.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


class PolicyError(Exception):
    """The trial is *invalid*, not a policy failure: unreachable server, timeout, server error,
    malformed / NaN / wrongly shaped action. The runner marks the trial invalid and goes on."""


@dataclass
class Observation:
    """What a policy sees at one control step."""

    images: dict[str, np.ndarray]  # camera name -> HxWx3 uint8 ("base", "wrist"); {} if unused
    state: np.ndarray  # float32 proprioception; gripper embodiment: [x, y, z, yaw, opening]
    instruction: str
    privileged: dict | None = None  # true object poses; only scripted test doubles may read it


class Policy(ABC):
    """A policy bound to a URI; the URI is stored with every trial it plays."""

    uri: str = ""
    needs_images: bool = True  # scripted doubles set False so the sim can skip rendering
    is_test_double: bool = False  # scripted doubles set True; reports label them

    def __init_subclass__(cls, **kwargs):
        """Check the contract when a class is defined, not when a campaign is half done."""
        super().__init_subclass__(**kwargs)
        for name in ("needs_images", "is_test_double"):
            if not isinstance(getattr(cls, name), bool):
                raise TypeError(f"{cls.__name__}.{name} must be a bool")

    def reset(self, task: str, instruction: str) -> None:  # noqa: B027  optional hook, a no-op by default
        """Start an episode; drop any buffered action chunk."""

    @abstractmethod
    def act(self, observation: Observation) -> np.ndarray:
        """One action row: a 1-D float array of the env's action_dim."""

    def close(self) -> None:  # noqa: B027  optional hook, a no-op by default
        """Release connections or devices; called once when the runner is done."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.uri!r})"


def check_action(action, dim: int) -> np.ndarray:
    """Return `action` as a finite float64 row of length `dim`, or raise PolicyError saying why."""
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PolicyError(f"action is not numeric: {exc}") from None
    if arr.ndim == 2 and arr.shape[0] == 1:
        arr = arr[0]
    if arr.shape != (dim,):
        raise PolicyError(f"action has shape {arr.shape}, expected ({dim},)")
    if not np.all(np.isfinite(arr)):
        raise PolicyError(f"action contains NaN or inf: {np.array2string(arr, precision=3)}")
    return arr


class ActionChunks:
    """Open-loop execution of (horizon, dim) chunks: `steps` rows per query, then re-query.

    Remote and torch policies share it so chunking behaves the same whichever model serves it.
    """

    def __init__(self, steps: int | None = None):
        if steps is not None and steps < 1:
            raise ValueError("open-loop steps must be >= 1")
        self.steps = steps
        self._rows: list[np.ndarray] = []

    def clear(self) -> None:
        self._rows = []

    def __bool__(self) -> bool:
        return bool(self._rows)

    def push(self, chunk) -> None:
        """Buffer a new chunk (a single row counts as a chunk of one)."""
        arr = np.asarray(chunk, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[0] == 0:
            raise PolicyError(f"action chunk has shape {arr.shape}, expected (horizon, dim)")
        n = arr.shape[0] if self.steps is None else min(self.steps, arr.shape[0])
        self._rows = [arr[i] for i in range(n)]

    def pop(self) -> np.ndarray:
        return self._rows.pop(0)


def latency_summary(latencies_ms: list[float]) -> dict:
    """Query count and latency p50/p95 in ms, for an outcome's `extra` (report shows them)."""
    if not latencies_ms:
        return {"policy_calls": 0}
    import numpy as np

    p50, p95 = np.percentile(latencies_ms, [50, 95])
    return {
        "policy_calls": len(latencies_ms),
        "latency_p50_ms": round(float(p50), 3),
        "latency_p95_ms": round(float(p95), 3),
        "latency_ms": [round(float(x), 3) for x in latencies_ms],
    }
