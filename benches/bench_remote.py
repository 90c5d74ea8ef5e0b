"""Per-call overhead of the remote policy client on loopback vs the same policy in-process.

One policy (`infer`: a cheap numpy function of the DROID-layout request, returning a
(10, 8) chunk) is called two ways in the same run, with two 224×224×3 images per call and
one query per `act` (replan_steps=1):
  in-process — encode the observation, call `infer`, take the row;
  remote     — `RemotePolicy.act` against the openpi-style test server on 127.0.0.1
               (msgpack encode, websocket send, server decode + `infer` + encode, decode).
Prints p50/p95 per path, their ratio and the added milliseconds. BENCH_CALLS sets the count.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "policies"))

from wsserver import PolicyServer

from evo0_eval.policies.base import ActionChunks, Observation, Policy
from evo0_eval.policies.remote import RemoteOptions, RemotePolicy, encode_observation

N_CALLS = int(os.environ.get("BENCH_CALLS", "500"))
WARMUP = 20


def infer(request: dict) -> dict:
    """The policy under test: touches every input so neither path can skip work."""
    level = float(
        request["observation/exterior_image_1_left"].mean()
        + request["observation/wrist_image_left"].mean()
    )
    joints = np.concatenate(
        [request["observation/joint_position"], request["observation/gripper_position"]]
    )
    return {"actions": np.tile(joints + level / 510.0, (10, 1)).astype(np.float32)}


class InProcess(Policy):
    """The same `infer`, called directly with the same request dict and the same chunking."""

    def __init__(self):
        self.uri, self.options = "inprocess:bench", RemoteOptions(replan_steps=1)
        self._chunks = ActionChunks(1)

    def act(self, observation: Observation) -> np.ndarray:
        if not self._chunks:
            self._chunks.push(
                infer(encode_observation(observation, self.options, self.uri))["actions"]
            )
        return self._chunks.pop()


def time_calls(policy: Policy, obs: Observation, n: int) -> list[float]:
    for _ in range(WARMUP):
        policy.act(obs)
    out = []
    for _ in range(n):
        start = time.perf_counter()
        policy.act(obs)
        out.append((time.perf_counter() - start) * 1000.0)
    return out


def pct(values: list[float], q: int) -> float:
    return statistics.quantiles(values, n=100, method="inclusive")[q - 1]


def main() -> None:
    rng = np.random.default_rng(0)
    obs = Observation(
        images={c: rng.integers(0, 255, (224, 224, 3), dtype=np.uint8) for c in ("base", "wrist")},
        state=rng.standard_normal(8).astype(np.float32),
        instruction="put the can on the shelf",
    )
    with PolicyServer(lambda request, n: infer(request)) as server:
        remote = RemotePolicy.from_uri(server.uri, replan_steps=1, action_dim=8)
        local = time_calls(InProcess(), obs, N_CALLS)
        wire = time_calls(remote, obs, N_CALLS)
        remote.close()
    print(
        f"policy calls: {N_CALLS} per path, two 224x224x3 uint8 images + 8-d state, (10, 8) chunk reply"
    )
    print(f"{'path':<12}{'p50 ms':>10}{'p95 ms':>10}")
    for name, values in (("in-process", local), ("remote", wire)):
        print(f"{name:<12}{pct(values, 50):>10.3f}{pct(values, 95):>10.3f}")
    for q in (50, 95):
        print(
            f"p{q}: remote / in-process = {pct(wire, q) / pct(local, q):.1f}x, "
            f"added {pct(wire, q) - pct(local, q):.3f} ms per call"
        )


if __name__ == "__main__":
    main()
