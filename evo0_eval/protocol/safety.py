"""The protocol's `safety:` block: the limits the policy router holds every action chunk to
before the robot sees it (`evo0_eval.router.safety` enforces them; docs/safety.md).

The limits are part of the pre-registered protocol (and so of its sha256): a policy that
needed clamping is judged against limits fixed before the data, and the report counts every
clamp, hold and stop per trial instead of hiding them.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Finite = Annotated[float, Field(strict=False, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=False, gt=0, allow_inf_nan=False)]
ON_VIOLATION = ("clamp", "hold", "stop")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SafetyDim(_Model):
    """One action dimension (one column of the chunk), in the chunk's column order."""

    name: str | None = Field(None, max_length=40, description="Shown in violation messages")
    min: Finite | None = Field(None, description="Lowest value the robot may be sent")
    max: Finite | None = Field(None, description="Highest value the robot may be sent")
    max_step: Positive | None = Field(
        None,
        description="Largest change from one step to the next, within a chunk and from the "
        "last executed step of the previous chunk to the first of the next",
    )

    @model_validator(mode="after")
    def _ordered(self) -> SafetyDim:
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min ({self.min:g}) is above max ({self.max:g})")
        return self

    def label(self, index: int) -> str:
        return f"dimension {index}" + (f" ({self.name})" if self.name else "")


class EndEffector(_Model):
    """End-effector position actions: which columns are x, y, z, the workspace box they must
    stay in, and the largest speed of the position (Euclidean, units per second)."""

    position: list[Annotated[int, Field(ge=0, strict=True)]] = Field(
        min_length=3, max_length=3, description="The action columns holding x, y, z"
    )
    min: list[Finite] | None = Field(
        None, min_length=3, max_length=3, description="Workspace box: lowest x, y, z"
    )
    max: list[Finite] | None = Field(
        None, min_length=3, max_length=3, description="Workspace box: highest x, y, z"
    )
    max_rate: Positive | None = Field(
        None, description="Largest end-effector speed, units per second (needs control_hz)"
    )

    @model_validator(mode="after")
    def _box(self) -> EndEffector:
        if len(set(self.position)) != 3:
            raise ValueError("end_effector.position must name three different columns")
        if self.min is not None and self.max is not None:
            for axis, lo, hi in zip("xyz", self.min, self.max):
                if lo > hi:
                    raise ValueError(f"end_effector: the box's {axis} min is above its max")
        return self


class Safety(_Model):
    """What the router does with every action chunk before the robot sees it."""

    dims: list[SafetyDim] = Field(
        min_length=1,
        max_length=256,
        description="One entry per action dimension, in the chunk's column order; a chunk "
        "with another number of columns is a violation",
    )
    on_violation: Literal["clamp", "hold", "stop"] = Field(
        "stop",
        description="clamp: send the chunk held inside the limits; hold: send a chunk that "
        "keeps the robot still instead; stop: stop the robot (every later chunk is a hold) "
        "and mark the trial invalid until the operator resumes",
    )
    max_chunk: int | None = Field(
        None, ge=1, le=100_000, strict=True, description="Most rows a chunk may have"
    )
    action_horizon: int | None = Field(
        None,
        ge=1,
        le=100_000,
        strict=True,
        description="Rows of each chunk the robot executes (its ActionChunkBroker's "
        "action_horizon); default: every row",
    )
    control_hz: Positive | None = Field(
        None, description="Steps per second the robot executes (for end_effector.max_rate)"
    )
    hold: Literal["last", "zeros"] = Field(
        "last",
        description="What a hold chunk repeats: the last action sent (absolute actions) or "
        "zeros (delta or velocity actions)",
    )
    end_effector: EndEffector | None = None

    @model_validator(mode="after")
    def _consistent(self) -> Safety:
        ee = self.end_effector
        if ee is not None:
            wide = [c for c in ee.position if c >= len(self.dims)]
            if wide:
                raise ValueError(
                    f"end_effector.position names column {wide[0]}, but dims declares "
                    f"{len(self.dims)} column(s)"
                )
            if ee.max_rate is not None and self.control_hz is None:
                raise ValueError("end_effector.max_rate needs control_hz (steps per second)")
        if self.action_horizon and self.max_chunk and self.action_horizon > self.max_chunk:
            raise ValueError(
                f"action_horizon ({self.action_horizon}) is above max_chunk ({self.max_chunk})"
            )
        return self
