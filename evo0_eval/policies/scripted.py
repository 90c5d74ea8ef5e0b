"""Scripted test doubles. They read `Observation.privileged` (true poses), never images, and
are labelled `is_test_double` so no report passes one off as a real model.

- `scripted:oracle` — privileged poses, near-perfect pick and place.
- `scripted:noisy?lateral_mm=2&depth_mm=12&seed=0` — the same plan on *perceived* poses: each
  perceived position carries a per-episode bias, `lateral_mm` (std, across the base camera's
  ray) and `depth_mm` (std, along it). A large depth error mimics a 2D-only policy, a small one
  a geometry-aware policy (the paper's hypothesis). `replan_steps=N` executes open-loop for N
  control steps (the state is read once per chunk, as a chunked policy's executed horizon).
- `scripted:faulty?mode=raise|nan|shape&after=3` — misbehaves after N steps; exercises the
  runner's invalid-trial path.

Privileged contract (written by the sim env): `episode_seed`; `pick` {`pos`, `grasp_z`};
`place` {`pos`} or None (lift in place by `lift_m`); `camera` {`pos`} of the base camera.
Actions are absolute: [tcp_x, tcp_y, tcp_z, yaw, opening_m].
"""

from __future__ import annotations

from typing import Any, cast
from urllib.parse import parse_qsl, urlsplit

import numpy as np

from evo0_eval.policies.base import Observation, Policy, PolicyError

OPEN, CLOSED = 0.09, 0.0
HOVER, CARRY, TOL, SAFE_Z = 0.08, 0.10, 0.004, 0.25
PHASE_TIMEOUT = 80  # control steps before a stuck move gives up and goes on
LIFT = 4  # index of the lift waypoint: the grasp offset is measured when it is reached
_PARAMS = {
    "oracle": {},
    "noisy": {"lateral_mm": float, "depth_mm": float, "seed": int, "replan_steps": int},
    "faulty": {"mode": str, "after": int},
}
_FAULTS = ("raise", "nan", "shape")


def parse_uri(uri: str) -> tuple[str, dict]:
    """`scripted:NAME?k=v&...` -> (NAME, typed params); ValueError says what is wrong."""
    parts = urlsplit(uri)
    name = parts.path
    if parts.scheme != "scripted" or name not in _PARAMS:
        from evo0_eval.suggest import did_you_mean

        raise ValueError(
            f"unknown scripted policy {name!r}{did_you_mean(name, _PARAMS)}; "
            f"known: {', '.join(_PARAMS)}"
        )
    params = {}
    for key, value in parse_qsl(parts.query, keep_blank_values=True):
        if key not in _PARAMS[name]:
            known = ", ".join(_PARAMS[name]) or "none"
            raise ValueError(f"scripted:{name} has no parameter {key!r} (parameters: {known})")
        try:
            params[key] = _PARAMS[name][key](value)
        except ValueError:
            raise ValueError(
                f"scripted:{name} parameter {key}={value!r} is not a {_PARAMS[name][key].__name__}"
            ) from None
    for key in ("lateral_mm", "depth_mm"):
        if params.get(key, 0.0) < 0 or not np.isfinite(params.get(key, 0.0)):
            raise ValueError(f"scripted:{name} {key} must be a finite number >= 0")
    if params.get("replan_steps", 1) < 1:
        raise ValueError(f"scripted:{name} replan_steps must be >= 1")
    if name == "faulty" and params.get("mode", "raise") not in _FAULTS:
        raise ValueError(f"scripted:faulty mode must be one of {', '.join(_FAULTS)}")
    return name, params


def make_scripted(uri: str, **_options) -> Policy:
    name, params = parse_uri(uri)
    if name == "faulty":
        return FaultyDouble(uri, **params)
    return PickPlaceDouble(uri, **params)


def perception_bias(rng: np.random.Generator, point, camera, lateral_m: float, depth_m: float):
    """A position error with std `depth_m` along the camera ray and `lateral_m` across it."""
    ray = np.asarray(point, float) - np.asarray(camera, float)
    ray /= np.linalg.norm(ray)
    across = np.cross(ray, (0.0, 0.0, 1.0))
    across /= max(np.linalg.norm(across), 1e-9)
    up = np.cross(across, ray)
    n = rng.standard_normal(3)
    return lateral_m * (n[0] * across + n[1] * up) + depth_m * n[2] * ray


class PickPlaceDouble(Policy):
    """Pick, carry, place (or lift) through waypoints; one phase per waypoint."""

    needs_images = False
    is_test_double = True

    def __init__(
        self,
        uri: str,
        lateral_mm: float = 0.0,
        depth_mm: float = 0.0,
        seed: int = 0,
        replan_steps: int = 1,
    ):
        self.uri, self.replan_steps = uri, max(1, replan_steps)
        self.lateral_m, self.depth_m, self.seed = lateral_mm / 1000, depth_mm / 1000, seed
        self.reset("", "")

    def reset(self, task: str, instruction: str) -> None:
        self._plan: dict[str, Any] | None = None
        self._phase, self._steps, self._last_open = 0, 0, None
        self._tick = 0
        self._held: np.ndarray | None = None

    def act(self, observation: Observation) -> np.ndarray:
        priv = observation.privileged
        if not priv or "pick" not in priv:
            raise PolicyError("scripted doubles need privileged poses (sim backend only)")
        state = np.asarray(observation.state, float)
        if self._plan is None:
            self._plan = self._perceive(priv)
        self._tick += 1
        if self._held is not None and (self._tick - 1) % self.replan_steps:
            return self._held.copy()  # inside an open-loop chunk: the state is not read
        self._held = self._step(state, priv)
        return self._held.copy()

    def _perceive(self, priv: dict) -> dict:
        rng = np.random.default_rng([self.seed, int(priv.get("episode_seed", 0))])
        cam = priv["camera"]["pos"]
        pick = np.asarray(priv["pick"]["pos"], float)
        b_pick = perception_bias(rng, pick, cam, self.lateral_m, self.depth_m)
        plan = {
            "pick": pick + b_pick,
            "grasp_z": priv["pick"]["grasp_z"] + b_pick[2],
            "bias_pick": b_pick,
            "place": None,
            "lift": float(priv.get("lift_m", 0.1)),
        }
        if priv.get("place") is not None:
            place = np.asarray(priv["place"]["pos"], float)
            plan["place"] = place + perception_bias(rng, place, cam, self.lateral_m, self.depth_m)
        return plan

    def _waypoints(self, priv: dict) -> list[tuple]:
        p = cast("dict[str, Any]", self._plan)  # act() perceives before any step
        x, y, gz = p["pick"][0], p["pick"][1], p["grasp_z"]
        travel = max(gz + HOVER, SAFE_Z)  # cross the table above every object, then descend
        ways = [
            ((x, y, travel), OPEN),
            ((x, y, gz + HOVER), OPEN),
            ((x, y, gz), OPEN),
            ((x, y, gz), CLOSED),
        ]
        if p["place"] is None:
            return ways + [((x, y, gz + p["lift"] + 0.02), CLOSED)]
        off = p.get("offset", np.array([0.0, 0.0, p["pick"][2] - gz]))
        goal = p["place"] - off
        carry = max(gz, goal[2]) + CARRY
        return ways + [
            ((x, y, carry), CLOSED),
            ((goal[0], goal[1], carry), CLOSED),
            ((goal[0], goal[1], goal[2] + 0.01), CLOSED),
            ((goal[0], goal[1], goal[2] + 0.01), OPEN),
            ((goal[0], goal[1], goal[2] + 0.01 + CARRY), OPEN),
        ]

    def _step(self, state: np.ndarray, priv: dict) -> np.ndarray:
        ways = self._waypoints(priv)
        self._phase = min(self._phase, len(ways) - 1)
        target, opening = ways[self._phase]
        self._steps += 1
        reached = np.linalg.norm(state[:3] - np.asarray(target)) < TOL
        settled = self._last_open is not None and abs(state[4] - self._last_open) < 5e-4
        gripper_phase = self._phase > 0 and ways[self._phase - 1][1] != opening
        done = (settled and self._steps >= 4) if gripper_phase else reached
        if (done or self._steps > PHASE_TIMEOUT) and self._phase < len(ways) - 1:
            if self._phase == LIFT and self._plan["place"] is not None:  # type: ignore[index]  # perceived
                self._measure_offset(state, priv)
            self._phase, self._steps = self._phase + 1, 0
        self._last_open = state[4]
        return np.array([*target, 0.0, opening])

    def _measure_offset(self, state: np.ndarray, priv: dict) -> None:
        """Object centre relative to the TCP once lifted, as this double perceives it."""
        true_obj = np.asarray(priv["pick"]["pos"], float)
        self._plan["offset"] = true_obj + self._plan["bias_pick"] - state[:3]  # type: ignore[index]  # perceived


class FaultyDouble(Policy):
    """Behaves (stands still) for `after` steps, then raises, returns NaN or a wrong shape."""

    needs_images = False
    is_test_double = True

    def __init__(self, uri: str, mode: str = "raise", after: int = 3):
        self.uri, self.mode, self.after, self._n = uri, mode, after, 0

    def reset(self, task: str, instruction: str) -> None:
        self._n = 0

    def act(self, observation: Observation) -> np.ndarray:
        self._n += 1
        hold = np.asarray(observation.state, float).copy()
        if self._n <= self.after:
            return hold
        if self.mode == "raise":
            raise RuntimeError("faulty double raised on purpose")
        if self.mode == "nan":
            hold[0] = np.nan
            return hold
        return hold[:-1]
