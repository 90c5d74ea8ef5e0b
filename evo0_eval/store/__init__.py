"""The store: every SQL statement, the sessions, the migrations (SQLite and PostgreSQL).

Grouped by what each module is: `reads/` (what reports, summaries, exports and the faces ask),
`writes/` (trials, outcomes, events, the bulk import), `leases/` (the campaign lock, stations'
cell claims and the rules they share) and `schema/` (models, engine and sessions, transactions,
the Alembic migrations). `open_store`, `Store` and `resolve_url` are importable from here; they
load SQLAlchemy only when first used, so importing a frozen-count module (`reads.counts`) stays
free of it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from evo0_eval.store.schema.db import Store, open_store, resolve_url

__all__ = ["Store", "open_store", "resolve_url"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from evo0_eval.store.schema import db

        return getattr(db, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
