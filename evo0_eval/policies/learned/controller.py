"""The pick-and-place controller a learned policy drives, re-planned at every look.

It is the scripted doubles' controller (`policies/scripted.PickPlaceDouble`: the same
waypoints, tolerances and phase timeouts) fed with *predicted* poses instead of true ones.
Between looks it servos on proprioception (the TCP state, read every control step) toward
the latest prediction; only vision is open-loop. At a look (`replan`):

- before the gripper closes (phases 0-2: travel, hover, descend) the pick position and
  grasp height are replaced by the new prediction — the closed-loop correction;
- while the object should be in the gripper (from the lift until the release) the object's
  predicted position relative to the TCP becomes the carry offset used to place it; without
  such a look the nominal grasp offset is kept (the scripted double measures it from true
  poses instead). After the release the object is no longer carried: a look then must not
  move the retreat (it would chase the placed object's offset upward);
- the place target is always replaced.
"""

from __future__ import annotations

import numpy as np

from evo0_eval.policies.scripted import LIFT, PickPlaceDouble

CLOSE = 3  # the waypoint index at which the gripper closes
RELEASE = 7  # ... and at which it opens over the place target


class ReplanningController(PickPlaceDouble):
    """`PickPlaceDouble` whose plan is updated from predictions, never from true poses."""

    is_test_double = False

    def replan(self, priv: dict, state) -> None:
        """Fold one look's predicted poses (`priv`, the privileged-pose layout) into the plan."""
        if self._plan is None:
            self._plan = self._perceive(priv)
            return
        new = self._perceive(priv)
        if self._phase < CLOSE:
            self._plan.update(pick=new["pick"], grasp_z=new["grasp_z"])
        elif LIFT <= self._phase < RELEASE and self._plan["place"] is not None:
            self._plan["offset"] = new["pick"] - np.asarray(state, float)[:3]
        if new["place"] is not None:
            self._plan["place"] = new["place"]

    def _measure_offset(self, state: np.ndarray, priv: dict) -> None:
        """No true pose to measure from: the offset comes from looks (see `replan`)."""
