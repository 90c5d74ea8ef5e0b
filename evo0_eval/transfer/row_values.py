"""One import row's plain values: text (stripped, a CSV value without a str() call),
optional columns, y/n booleans and ISO date-times (UTC, naive), each bad one a `RowError`
that quotes the value short, so a 30 MB cell is never printed back.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from evo0_eval.scoring import NO, YES
from evo0_eval.transfer.records import RowError

SHOWN_CHARS = 40  # of a bad value echoed in an error: a 30 MB cell is not printed back


def quoted(value: Any) -> str:
    """A bad value as an error message quotes it: repr, at most SHOWN_CHARS characters."""
    text = repr(value)
    return text if len(text) <= SHOWN_CHARS else text[: SHOWN_CHARS - 1] + "…"


def field_text(row: dict, key: str) -> str:
    v = row.get(key)
    if v.__class__ is str:  # every CSV value: no str() call
        return v.strip()
    return "" if v is None else str(v).strip()


BLANK = (None, "")  # `in` compares by ==: JSON's 0 and false are not blank


def optional(row: dict, key: str) -> str | None:
    """A column that may be absent or blank (most files leave these out): None then."""
    return None if row.get(key) in BLANK else (field_text(row, key) or None)


def yes_no(v: Any, what: str) -> bool:
    if isinstance(v, bool):
        return v
    t = str(v).strip().lower()
    if t in YES:
        return True
    if t in NO:
        return False
    raise RowError(f"{what} must be y or n, not {quoted(v)}")


def iso_time(row: dict, key: str) -> datetime | None:
    t = field_text(row, key)
    if not t:
        return None
    try:
        value = datetime.fromisoformat(t)
        return value.astimezone(UTC).replace(tzinfo=None) if value.tzinfo else value
    except ValueError:
        raise RowError(f"{key} is not an ISO date-time: {quoted(t)}") from None
    except OverflowError:  # a time zone that moves year 1 or 9999 out of range
        raise RowError(f"{key} is out of range in UTC: {quoted(t)}") from None
