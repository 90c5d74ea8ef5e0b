"""Task twins by scene name (the `scene:` key of a task's sim block)."""

from __future__ import annotations

from evo0_eval.backends.sim.tasks.base import SceneTask


def task_class(scene: str) -> type[SceneTask]:
    from evo0_eval.backends.sim.tasks import insertion, shelf, tabletop

    return {
        "centering": tabletop.Centering,
        "middle_bottle": tabletop.MiddleBottle,
        "peg_in_hole": insertion.PegInHole,
        "can_shelf": shelf.CanShelf,
        "transparent": shelf.Transparent,
        "can_frontal": shelf.CanFrontal,
    }[scene]
