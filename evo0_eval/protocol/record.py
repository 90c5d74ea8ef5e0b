"""The protocol's `record:` block: which trials keep their episode (camera frames, state,
actions, timestamps) and how, declared before trial 1 like the rest of the protocol, so a
campaign's dataset is part of its pre-registration rather than an afterthought."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator

from evo0_eval.ids import Ident
from evo0_eval.ids import first_duplicate as _first_duplicate


class Record(BaseModel):
    """`record: {episodes: true, cameras: [base, wrist], fps: 10}`. The cameras are the
    names of the images the policy sees (a sim scene's cameras; a robot's openpi image
    keys), the fps the rate frames and rows are kept at (LeRobot datasets need an integer)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    episodes: bool = Field(True, strict=True, description="Store each trial's episode")
    cameras: list[Ident] = Field(
        min_length=1, max_length=8, description="Camera (image) names to record"
    )
    fps: int = Field(10, strict=True, ge=1, le=60, description="Frames (and rows) per second")

    @field_validator("cameras")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        dup = _first_duplicate(v)
        if dup:
            raise ValueError(f"camera {dup!r} is listed twice")
        return v
