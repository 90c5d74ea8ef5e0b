"""The protocol model's shared pieces: its strict, frozen base class (every key declared,
unknown keys are errors) and the two field types built from registries at run time, the
score union (`evo0_eval.scores`) and the stopping rule names (`protocol.stopping_rules`), so
a new score kind or rule joins the YAML format and its JSON Schema unedited.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field

from evo0_eval.protocol.stopping_rules import rule_names
from evo0_eval.scores import ScoreSpec, spec_classes


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# The union is built from the registry: a new kind in evo0_eval/scores/ joins it unedited.
if TYPE_CHECKING:  # a union built at run time is no static type; every kind is a ScoreSpec
    Score = ScoreSpec
else:
    Score = Annotated[Union[spec_classes()], Field(discriminator="kind")]  # noqa: UP007  a tuple of classes: only Union[] takes it


# The rule names come from the registry (protocol.stopping_rules): a new rule joins unedited.
if TYPE_CHECKING:
    RuleName = str
else:
    RuleName = Literal[rule_names()]
