"""The pick-and-place controller a learned policy drives, re-planned at every look.

It is the scripted doubles' controller (`policies/scripted.PickPlaceDouble`: the same
waypoints, tolerances and phase timeouts) fed with *predicted* poses instead of true ones.
Between looks it servos on proprioception (the TCP state, read every control step) toward
the latest prediction; only vision is open-loop. At a look (`replan`):

- before the gripper closes (phases 0-2: travel, hover, descend) the pick position and
  grasp height are replaced by the new prediction — the closed-loop correction;
- once the object is grasped its offset in the gripper is the nominal one of a centred grasp
  (grasp height below the object's centre), not re-measured from a look: the base camera
  sees the can half hidden by the fingers, and on 40 layouts of an unused seed (777) the
  measured offset placed worse than the nominal one (153/160 vs 157/160 successes over both
  models at replan_steps 15 and 25);
- the place target is replaced until the release; after it a look changes nothing (the
  retreat must not chase the placed object, nor jitter with each look so that the
  episode's idle stop never comes).
"""

from __future__ import annotations

import numpy as np

from evo0_eval.policies.scripted import PickPlaceDouble

CLOSE = 3  # the waypoint index at which the gripper closes
RELEASE = 7  # ... and at which it opens over the place target


class ReplanningController(PickPlaceDouble):
    """`PickPlaceDouble` whose plan is updated from predictions, never from true poses."""

    is_test_double = False

    def replan(self, priv: dict) -> None:
        """Fold one look's predicted poses (`priv`, the privileged-pose layout) into the plan."""
        if self._plan is None:
            self._plan = self._perceive(priv)
            return
        if self._phase >= RELEASE:
            return  # placed: nothing is left to plan, and a moving target defeats idle stop
        new = self._perceive(priv)
        if self._phase < CLOSE:
            self._plan.update(pick=new["pick"], grasp_z=new["grasp_z"])
        if new["place"] is not None:
            self._plan["place"] = new["place"]

    def _measure_offset(self, state: np.ndarray, priv: dict) -> None:
        """No true pose to measure from: the nominal grasp offset stands (see the module)."""
