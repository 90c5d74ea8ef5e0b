"""Score kinds, one module each; importing the package registers them in this order (the
order of the protocol's discriminated union and of its JSON Schema)."""

from evo0_eval.scores.base import (
    Outcome, RowScore, ScoreError, ScoreSpec, kind_class, kinds, parse_yes_no, spec_classes,
)
from evo0_eval.scores.binary import BinaryScore
from evo0_eval.scores.rings import RingsScore
from evo0_eval.scores.stages import StagesScore

__all__ = ["BinaryScore", "Outcome", "RingsScore", "RowScore", "ScoreError", "ScoreSpec",
           "StagesScore", "kind_class", "kinds", "parse_yes_no", "spec_classes"]
