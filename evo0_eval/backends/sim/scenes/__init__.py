"""Task twins, one scene per module; each registers itself with `@register_scene`.

`SCENES.get(name)` finds a scene class by its `scene:` key (a miss says the nearest name);
the modules are imported on first look-up, without MuJoCo (it loads when a scene is built).
"""

from evo0_eval.backends.sim.scenes.base import SCENES, SceneTask, register_scene

__all__ = ["SCENES", "SceneTask", "register_scene"]
