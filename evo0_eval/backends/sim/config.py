"""Typed `sim:` blocks (pure: no MuJoCo here, so `validate` stays fast).

Protocol level: embodiment, policy bindings, control and image settings. Task level: which
scene twins the task and the ranges its initial conditions are sampled from. Condition /
level level: the disturbance applied at reset, its amount defaulting to the level's
`magnitude` (so `back_20mm` with magnitude 20 mm needs no sim block of its own).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Range = tuple[float, float]
KNOWN_EMBODIMENTS = ("gripper", "panda")  # panda: see panda.py (gym-hil assets)


class SimModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    @model_validator(mode="after")
    def _ranges_ordered(self):
        for name, value in self:
            if name.endswith("_mm") and isinstance(value, tuple) and len(value) == 2:
                if value[0] > value[1]:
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
    def _check(self) -> "ProtocolSim":
        if self.embodiment not in KNOWN_EMBODIMENTS:
            raise ValueError(f"unknown embodiment {self.embodiment!r}; known: "
                             f"{', '.join(KNOWN_EMBODIMENTS)}")
        for h, w in (self.image_size, self.video_size):
            if not (16 <= h <= 480 and 16 <= w <= 640):
                raise ValueError(f"image size {h}x{w} outside 16..480 x 16..640")
        return self


class TaskSimBase(SimModel):
    scene: str
    time_limit_s: float = Field(20.0, gt=0, le=300)
    object_x_mm: Range = (-150.0, -90.0)
    object_y_mm: Range = (-60.0, 60.0)


class CenteringSim(TaskSimBase):
    scene: Literal["centering"] = "centering"
    target_x_mm: Range = (60.0, 130.0)
    target_y_mm: Range = (-60.0, 60.0)
    rings_mm: list[float] = Field([12.0, 24.0, 36.0, 48.0, 60.0], min_length=1)

    @model_validator(mode="after")
    def _rings_increase(self) -> "CenteringSim":
        if any(b <= a for a, b in zip(self.rings_mm, self.rings_mm[1:])) or self.rings_mm[0] <= 0:
            raise ValueError("rings_mm must be positive and increasing (innermost first)")
        return self


class PegSim(TaskSimBase):
    scene: Literal["peg_in_hole"] = "peg_in_hole"
    holes_x_mm: Range = (70.0, 120.0)
    holes_y_mm: Range = (-30.0, 30.0)
    clearance_mm: float = Field(2.0, ge=0.5, le=10)
    depth_mm: float = Field(20.0, gt=0, le=35, description="insertion counted as success")
    hole_spacing_mm: float = Field(60.0, ge=45, le=120)


class MiddleBottleSim(TaskSimBase):
    scene: Literal["middle_bottle"] = "middle_bottle"
    object_x_mm: Range = (-30.0, 30.0)
    object_y_mm: Range = (-40.0, 40.0)
    spacing_mm: float = Field(95.0, ge=80, le=200, description="centre to centre, along the ray")
    lift_mm: float = Field(50.0, gt=0, le=200)
    moved_mm: float = Field(20.0, gt=0, le=100, description="neighbour displacement allowed")
    upright_deg: float = Field(15.0, gt=0, le=90)


class ShelfSim(TaskSimBase):
    scene: Literal["can_shelf"] = "can_shelf"
    shelf_x_mm: Range = (70.0, 130.0)
    shelf_y_mm: Range = (-80.0, 80.0)
    shelf_height_mm: Range = (60.0, 160.0)
    spot_radius_mm: float = Field(30.0, gt=0, le=100)


class TransparentSim(ShelfSim):
    scene: Literal["transparent"] = "transparent"  # type: ignore[assignment]
    alpha: float = Field(0.25, gt=0, lt=1)


class FrontalSim(TaskSimBase):
    scene: Literal["can_frontal"] = "can_frontal"
    object_x_mm: Range = (-40.0, 20.0)
    object_y_mm: Range = (-130.0, -70.0)
    target_x_mm: Range = (-30.0, 30.0)
    target_y_mm: Range = (60.0, 120.0)
    spot_radius_mm: float = Field(20.0, gt=0, le=100)


SCENES: dict[str, type[TaskSimBase]] = {
    m.model_fields["scene"].default: m
    for m in (CenteringSim, PegSim, MiddleBottleSim, ShelfSim, TransparentSim, FrontalSim)
}
# What each scene can score: "ring" (rings score) and named checks usable as stages.
SCENE_CHECKS = {
    "centering": {"ring", "grasped"},
    "peg_in_hole": {"grasped", "success"},
    "middle_bottle": {"grasped", "success"},
    "can_shelf": {"grasped", "success"},
    "transparent": {"grasped", "success"},
    "can_frontal": {"grasped", "picked_correct", "placed", "success"},
}
TARGET_SCENES = {"centering", "can_shelf", "transparent", "can_frontal"}
PLATFORM_SCENES = {"can_shelf", "transparent", "can_frontal"}


class NoDisturbance(SimModel):
    disturbance: Literal["none"] = "none"


class Distractor(SimModel):
    disturbance: Literal["distractor"] = "distractor"
    offset_mm: Range = Field((75.0, 95.0), description="distance of the distractor from the object")


class Cloth(SimModel):
    disturbance: Literal["cloth"] = "cloth"
    rgba: tuple[float, float, float, float] = (0.12, 0.25, 0.65, 1.0)


class TargetShift(SimModel):
    disturbance: Literal["target_shift"] = "target_shift"
    back_mm: float | None = Field(None, ge=-100, le=100, description="away from the base camera")


class TargetRaise(SimModel):
    disturbance: Literal["target_raise"] = "target_raise"
    up_mm: float | None = Field(None, ge=0, le=100)


class CameraTilt(SimModel):
    disturbance: Literal["camera_tilt"] = "camera_tilt"
    deg: float | None = Field(None, ge=-45, le=45, description="positive tilts the view up")


DISTURBANCES: dict[str, type[SimModel]] = {
    m.model_fields["disturbance"].default: m
    for m in (NoDisturbance, Distractor, Cloth, TargetShift, TargetRaise, CameraTilt)
}
# Disturbances whose amount may come from the level's magnitude, and the unit it must have.
AMOUNT_FIELD = {"target_shift": ("back_mm", "mm"), "target_raise": ("up_mm", "mm"),
                "camera_tilt": ("deg", "deg")}
DISTURBANCE_SCENES = {"target_shift": TARGET_SCENES, "target_raise": PLATFORM_SCENES,
                      "distractor": {"can_frontal"}}
