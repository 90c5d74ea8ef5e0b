"""Score kinds, one module each. Importing the package imports every module in it, sorted by
name, and each registers its spec with `@register`: a new kind is one new file here, and the
sorted order is the order of the protocol's discriminated union and its JSON Schema."""

import importlib
import pkgutil

from evo0_eval.scores.base import (
    Outcome,
    RowScore,
    ScoreError,
    ScoreSpec,
    kind_class,
    kinds,
    parse_yes_no,
    spec_classes,
)

for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _mod != "base":
        importlib.import_module(f"{__name__}.{_mod}")

from evo0_eval.scores.binary import BinaryScore  # noqa: E402  (already registered above)
from evo0_eval.scores.rings import RingsScore  # noqa: E402
from evo0_eval.scores.stages import StagesScore  # noqa: E402

__all__ = [
    "BinaryScore",
    "Outcome",
    "RingsScore",
    "RowScore",
    "ScoreError",
    "ScoreSpec",
    "StagesScore",
    "kind_class",
    "kinds",
    "parse_yes_no",
    "spec_classes",
]
