"""Typed `sim:` blocks (pure: no MuJoCo here, so `validate` stays fast).

Protocol level (`ProtocolSim`): embodiment, policy bindings, control and image settings.
Task level: `TaskSimBase`, the fields every scene takes; each scene's own model lives in its
file under `scenes/`. Condition / level level: each disturbance's model is the disturbance
itself, in its file under `disturbances/`.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

Range = tuple[float, float]
KNOWN_EMBODIMENTS = ("gripper", "panda")  # panda: see panda.py (gym-hil assets)


class SimModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    @model_validator(mode="after")
    def _ranges_ordered(self):
        for name, value in self:
            if (
                name.endswith("_mm")
                and isinstance(value, tuple)
                and len(value) == 2
                and value[0] > value[1]
            ):
                raise ValueError(f"{name}: range [{value[0]}, {value[1]}] has low > high")
        return self


class ProtocolSim(SimModel):
    embodiment: str = "gripper"
    policies: dict[str, str] = Field(default_factory=dict, description="policy id -> URI")
    control_hz: float = Field(20.0, ge=1, le=500)
    max_speed_mps: float = Field(0.3, gt=0, le=2.0, description="gripper speed limit")
    image_size: tuple[int, int] = Field((224, 224), description="policy images, height width")
    video_size: tuple[int, int] = Field((240, 320), description="per camera, height width")
    video_fps: float = Field(10.0, gt=0, le=60)
    idle_stop_s: float = Field(1.0, ge=0.1, le=10, description="end early once all is still")

    @model_validator(mode="after")
    def _check(self) -> ProtocolSim:
        if self.embodiment not in KNOWN_EMBODIMENTS:
            raise ValueError(
                f"unknown embodiment {self.embodiment!r}; known: {', '.join(KNOWN_EMBODIMENTS)}"
            )
        for h, w in (self.image_size, self.video_size):
            if not (16 <= h <= 480 and 16 <= w <= 640):
                raise ValueError(f"image size {h}x{w} outside 16..480 x 16..640")
        return self


class TaskSimBase(SimModel):
    scene: str
    time_limit_s: float = Field(20.0, gt=0, le=300)
    object_x_mm: Range = (-150.0, -90.0)
    object_y_mm: Range = (-60.0, 60.0)
