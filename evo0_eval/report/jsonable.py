"""Report values made standard JSON: shared by the report's row types (`report.model`,
`report.model_multi`), which is why it is a module of its own rather than one of theirs."""

from __future__ import annotations

import math
from typing import Any


def clean(value: Any) -> Any:
    """NaN/inf -> None recursively, so the JSON is standard (no NaN tokens)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    return value
