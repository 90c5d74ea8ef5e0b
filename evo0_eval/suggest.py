"""'Did you mean' hints for mistyped names (stdlib difflib: no extra dependency needed).

Ground floor, like `errors` and `textsafe`: protocols, score kinds, policies and the sim
registries all suggest names, so it belongs to none of them."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(word: object, choices: Iterable[str]) -> str:
    """A hint for a short mistyped name; nothing for non-text or long input (difflib is
    quadratic, and a value from a hostile file may be anything)."""
    if not isinstance(word, str) or len(word) > 64:
        return ""
    match = difflib.get_close_matches(word, [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""
