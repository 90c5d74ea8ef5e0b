"""A value changed outside evo0-eval (raw SQL, a hand-edited file): one line naming the table,
the row and the column, never the traceback of whichever reader met it first.

evo0-eval writes every JSON and date-time column itself, so a reader trusts them; a tampered
one (`tags` that is not JSON, a truncated stage cache, a lock time that is not ISO) surfaces
deep inside SQLAlchemy's result processing or a parser as a ValueError, TypeError, KeyError...
`Store.session` then asks `changed_outside` whether the database holds such a value: it
reads every checked column as text, with SQL of its own (no type processing), and names the
first value that is not what evo0-eval writes. The scan runs only on that error path; a
failure it cannot trace to a stored value is re-raised unchanged.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from datetime import datetime
from typing import Any

from sqlalchemy import JSON, DateTime, Table, cast, inspect, select
from sqlalchemy import Text as SqlText
from sqlalchemy.engine import Engine

from evo0_eval.errors import UserError
from evo0_eval.textsafe import excerpt

# What a reader may raise for a value it cannot take (json.JSONDecodeError and pydantic's
# ValidationError are ValueErrors).
READER_ERRORS = (ValueError, TypeError, KeyError, IndexError, AttributeError)


def _json(kind: type | None) -> Callable[[str], str | None]:
    def check(text: str) -> str | None:
        try:
            value = json.loads(text)
        except ValueError:
            return "is not JSON"
        if kind is not None and not isinstance(value, kind):
            return f"is not a JSON {'list' if kind is list else 'object'}"
        return None

    return check


def _stage_cache(text: str) -> str | None:
    problem = _json(list)(text)
    if problem:
        return problem
    pairs = json.loads(text)
    if not all(
        isinstance(p, list) and len(p) == 2 and isinstance(p[0], str) and isinstance(p[1], bool)
        for p in pairs
    ):
        return "is not a list of [stage, passed] pairs"
    return None


def _tag_cache(text: str) -> str | None:
    problem = _json(list)(text)
    if problem is None and not all(isinstance(t, str) for t in json.loads(text)):
        return "is not a list of tag names"
    return problem


def _iso(text: str) -> str | None:
    try:
        datetime.fromisoformat(text)
    except ValueError:
        return "is not an ISO date and time"
    return None


def _protocol(text: str) -> str | None:
    problem = _json(dict)(text)
    if problem:
        return problem
    from evo0_eval.protocol.pinned import protocol_from_json

    try:
        protocol_from_json(text)
    except ValueError:
        return "is not a valid protocol"
    return None


# Columns whose SQL type says nothing of their content: the caches and the pinned protocol.
_TEXT_COLUMNS = {
    ("trials", "tags"): _tag_cache,
    ("trials", "stages"): _stage_cache,
    ("campaigns", "protocol_json"): _protocol,
}
_JSON_SHAPES = {
    ("outcomes", "tags"): list,
    ("outcomes", "extra"): dict,
    ("events", "payload"): dict,
}


def _checks(table: Table) -> Iterator[tuple[str, Callable[[str], str | None]]]:
    for column in table.columns:
        key = (table.name, column.name)
        if key in _TEXT_COLUMNS:
            yield column.name, _TEXT_COLUMNS[key]
        elif isinstance(column.type, JSON):
            yield column.name, _json(_JSON_SHAPES.get(key))
        elif isinstance(column.type, DateTime):
            yield column.name, _iso


def changed_outside(exc: Exception, engine: Engine, label: str) -> UserError | None:
    """For a failure inside a store session: the one-line error when a stored value explains
    it, else None (re-raise `exc`). The command ends with it, so the engine's pooled
    connections are closed here rather than whenever the store is collected."""
    if not isinstance(exc, READER_ERRORS) or isinstance(exc, UserError):
        return None
    found = explain(engine, label)
    if found is not None:
        engine.dispose()
    return found


def explain(engine: Engine, label: str) -> UserError | None:
    """The UserError naming the first stored value evo0-eval would not have written, or None
    when every checked column holds what it should (the failure was not tampering)."""
    from evo0_eval.store.schema.models import Base

    try:
        with engine.connect() as conn:
            present = set(inspect(conn).get_table_names())
            for table in Base.metadata.sorted_tables:
                if table.name not in present:
                    continue
                for name, check in _checks(table):
                    found = _first_bad(conn, table, name, check)
                    if found is not None:
                        return _line(label, table, name, *found)
    except Exception:  # noqa: BLE001 - the scan explains a failure; it must never replace it
        return None
    return None


def _first_bad(
    conn, table: Table, name: str, check: Callable[[str], str | None]
) -> tuple[tuple, str, str] | None:
    keys = list(table.primary_key.columns)
    column = table.c[name]
    query = (
        select(*keys, cast(column, SqlText))
        .where(column.isnot(None))
        .order_by(*keys)
        .execution_options(stream_results=True, yield_per=10_000)
    )
    with conn.execute(query) as result:  # a server-side cursor on PostgreSQL: closed early
        for row in result:
            text = row[-1]
            problem = check(text) if isinstance(text, str) else "is not text"
            if problem:
                return tuple(row[:-1]), problem, text
    return None


def _line(
    label: str, table: Table, column: str, key: tuple[Any, ...], problem: str, value: Any
) -> UserError:
    """`trials.db: trial 17: tags is not JSON ('x'); ...`."""
    noun = table.name.removesuffix("s").replace("_", " ")
    names = [c.name for c in table.primary_key.columns]
    row = (
        f"{noun} {key[0]}"
        if names == ["id"]
        else f"{noun} of " + ", ".join(f"{n.removesuffix('_id')} {v}" for n, v in zip(names, key))
    )
    err = UserError(
        f"{row}: {column} {problem} ({excerpt(value)}); the database was changed "
        f"outside evo0-eval: restore it from a backup, or correct that value",
        location=label,
    )
    err.__suppress_context__ = True
    return err
