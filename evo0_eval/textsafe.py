"""Make user-supplied text safe to show: no terminal control sequences, no unbounded echoes.

Protocol text (titles, versions, initial-condition labels) comes from files someone else may
have written. Shown raw, an ESC or OSC sequence can retitle the terminal, plant a hyperlink or
hide text, and a 30 MB value echoed in an error buries the message. Every line printed to a
terminal passes protocol and database text through these pure functions (Rich output also
through `cli.options.safe_cell`, which never parses markup); nothing here imports more than
the standard library.
"""

from __future__ import annotations

import re

# C0 controls except \t and \n, DEL, C1 controls, and the Unicode bidi overrides/isolates
# (which reorder what the reader sees without changing what the program compares).
_UNSAFE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


NUL_REFUSAL = "contains a NUL character (Ctrl-@ types one), which cannot be stored"


def has_nul(text: object) -> bool:
    """Whether `text` holds a NUL, which PostgreSQL's text columns refuse (SQLite would store
    it): every face refuses it where the text enters, so both stores hold the same rule."""
    return isinstance(text, str) and "\x00" in text


def _visible(match: re.Match) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code <= 0xFF else f"\\u{code:04x}"


def visible(text: object) -> str:
    """`text` with every control character shown as a backslash escape (`\\x1b`), so an escape
    sequence is displayed instead of executed; newlines and tabs are kept."""
    return _UNSAFE.sub(_visible, str(text))


def one_line(text: object) -> str:
    """`visible`, with newlines and tabs escaped too (`\\n`, `\\t`): for protocol or database
    text inside a line of our own (`Campaign 3 created: NAME vVERSION ...`), where a newline
    in the text could forge a line that seems to come from evo0-eval."""
    return visible(text).replace("\n", "\\n").replace("\t", "\\t")


def excerpt(value: object, limit: int = 40) -> str:
    """A short, escaped quotation of a user value for error messages: `repr` (so control
    characters and newlines are escaped and the message stays one line), cut to about
    `limit` characters with an ellipsis and the full length when longer."""
    if isinstance(value, str) and len(value) > limit:
        return f"{value[:limit]!r}... ({len(value)} characters)"
    text = repr(value)
    if len(text) > limit + 2:
        return f"{text[:limit]}... ({len(text)} characters)"
    return text
