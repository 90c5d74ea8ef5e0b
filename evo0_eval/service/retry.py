"""Writes that meet a database locked past its busy timeout are tried again, with the
answers kept in the write's closure, so nothing typed is lost; if the lock never clears the
error names what could not be saved (the terminal then repeats the answers)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError

T = TypeVar("T")
SAVE_TRIES = 5  # each one already waits out the DB's busy timeout


def is_busy(exc: OperationalError) -> bool:
    text = str(exc.orig or exc).lower()
    return "locked" in text or "busy" in text


def retried(
    session: Session,
    what: str,
    write: Callable[[], T],
    *,
    warn: Callable[[str], None] | None = None,
    sleep: Callable[[float], None] = time.sleep,
) -> T:
    """Run one store write; a busy database is retried (rolled back first), with one
    `warn` line per retry."""
    for attempt in range(1, SAVE_TRIES + 1):
        try:
            return write()
        except OperationalError as exc:
            session.rollback()
            if not is_busy(exc):
                raise UserError(
                    f"could not save {what}: {str(exc.orig or exc).splitlines()[0]}"
                ) from None
            if attempt == SAVE_TRIES:
                raise UserError(
                    f"could not save {what}: the database stayed locked by "
                    f"another writer; run again to resume"
                ) from None
            if warn is not None:
                warn(
                    f"the database is locked by another writer; saving again "
                    f"(try {attempt + 1} of {SAVE_TRIES})"
                )
            sleep(min(2.0**attempt, 10.0))
    raise AssertionError("unreachable")
