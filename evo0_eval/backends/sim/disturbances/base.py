"""A disturbance is its own typed parameters plus how it changes the scene (dm_control's
variation idea): the model validated from a condition/level `sim:` block is the very object
applied at reset, sampling from the trial's explicit generator.

`apply_layout` edits the sampled layout (where things are), `apply_model` edits the compiled
model (what things look like, where the camera points); `flags` asks the scene for extra
bodies; `needs` names the scene feature it acts on (see `SceneTask.features`); `amount`, when
set, is the (field, unit) that defaults to the level's `magnitude`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from evo0_eval.backends.sim.config import SimModel
from evo0_eval.backends.sim.registry import Registry


class Disturbance(SimModel):
    disturbance: str

    flags: ClassVar[frozenset[str]] = frozenset()
    needs: ClassVar[str | None] = None
    amount: ClassVar[tuple[str, str] | None] = None

    def apply_layout(self, layout: dict, rng: np.random.Generator, view: str) -> None:
        """Move things in the sampled layout before it is written into the scene."""

    def apply_model(self, env) -> None:
        """Change the compiled model after the layout is applied (restored at every reset)."""

    def with_amount(self, magnitude: float) -> Disturbance:
        """This disturbance with its `amount` field filled from a level's magnitude."""
        # only called for a kind with an amount (validate checks it)
        return self.model_copy(update={self.amount[0]: float(magnitude)})  # type: ignore[index]


def _disturbance_name(cls) -> str:
    return cls.model_fields["disturbance"].default


DISTURBANCES: Registry[Disturbance] = Registry(
    "disturbance", "evo0_eval.backends.sim.disturbances", _disturbance_name
)
register_disturbance = DISTURBANCES.register
