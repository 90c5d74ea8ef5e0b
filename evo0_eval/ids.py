"""Identifier rules shared by the protocol schema and the score specs (a stage name is an id
too); kept apart so `scores/` does not import the protocol package it is part of."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"

Ident = Annotated[str, Field(pattern=ID_PATTERN, max_length=64)]


def first_duplicate(items: list[str]) -> str | None:
    seen: set[str] = set()
    for item in items:
        if item in seen:
            return item
        seen.add(item)
    return None
