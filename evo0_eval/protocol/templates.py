"""Placeholders in protocol text: only plain `{name}` fields from a fixed set.

`str.format` is a small language: `{initial:>2000000000}` allocates gigabytes, and
`{initial.__init__.__globals__}` walks objects. Protocol templates need neither, so anything
but a bare allowed name (and `{{` / `}}` for literal braces) is refused when the protocol loads.
"""

from __future__ import annotations

import string
from collections.abc import Iterable

from evo0_eval.textsafe import excerpt, visible


def template_problem(text: str, allowed: Iterable[str]) -> str | None:
    """None when `text` only uses `{name}` fields from `allowed`; else why it is refused."""
    names = tuple(allowed)
    use = ", ".join("{" + n + "}" for n in names)
    try:
        fields = list(string.Formatter().parse(text))
    except ValueError as exc:
        return f"{exc} (write {{{{ and }}}} for literal braces)"
    for _, name, spec, conversion in fields:
        if name is None:
            continue
        field = (
            "{"
            + name
            + (f"!{conversion}" if conversion else "")
            + (f":{spec}" if spec else "")
            + "}"
        )
        shown = visible(field) if len(field) <= 40 else excerpt(field)
        if name not in names:
            return f"unknown placeholder {shown}; use {use}"
        if spec or conversion:
            return f"placeholder {shown} may not have a format spec or conversion; use {use}"
    return None
