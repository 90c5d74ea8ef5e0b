"""`import` end to end: check a file and store it as a new campaign, all or nothing.

A clean CSV file (what `export` writes) is checked in pieces in a thread of its own while
the bulk insert stores the pieces before it: the check is Python and holds the GIL, the
inserts run in the database's C code (or its server) and release it, so on two cores they
overlap: the check disappears behind SQLite's longer B-tree work (docs/performance.md). Where the column path declines a file part way (a bad row,
a quoted line break), the transaction rolls back, so nothing is written, and the row path
reads the file again: it stores a clean file, or names every bad line before any write.
"""

from __future__ import annotations

import itertools
import queue
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

from evo0_eval.protocol.loader import LoadedProtocol
from evo0_eval.store.schema.models import Campaign
from evo0_eval.transfer.records import Source

AHEAD = 2  # pieces checked ahead of the insert: bounded memory, the insert never waits long
T = TypeVar("T")


@dataclass(frozen=True)
class Imported:
    campaign: Campaign
    trials: int
    source: Source  # its row and line counts, for the summary line


def import_file(
    db: str | None, loaded: LoadedProtocol, path: Path, operator: str = "import"
) -> Imported:
    """Raises ImportErrors for a bad file, store failures as UserErrors; either way nothing
    is written, and a database that did not exist is not created."""
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes.bulk import insert_campaign
    from evo0_eval.transfer.columns import Declined
    from evo0_eval.transfer.importer import check_rows

    source = Source(path)
    if source.kind == "csv":
        try:
            return _streamed(db, loaded, source, operator)
        except Declined:
            pass
    again = Source(path, text=source.text)
    batch = check_rows(again, loaded.protocol)
    store = open_store(db)
    try:
        with store.session() as s:
            camp = insert_campaign(s, loaded, batch, str(path), operator)
            settle_imported(s, camp, loaded, operator)
    finally:
        store.close()
    return Imported(camp, len(batch), again)


def settle_imported(session, camp: Campaign, loaded: LoadedProtocol, operator: str) -> None:
    """The stopping rule's decisions of the imported campaign, replayed from its imported
    outcomes (in file order, the order `export` writes: execution order) and written as a
    run writes them, so its report shows the decisions behind its `skipped` trials."""
    from evo0_eval import stopping

    if any(u.active for u in stopping.units(loaded.protocol)):
        stopping.settle(session, camp.id, loaded.protocol, operator=operator)


def _streamed(db: str | None, loaded: LoadedProtocol, source: Source, operator: str) -> Imported:
    """The column path, stored piece by piece as the pieces are checked; the store is
    opened once the first piece has passed (a file declined at its header or first rows
    does not touch it)."""
    from evo0_eval.store.schema.db import store_kept_on_success
    from evo0_eval.store.writes.bulk import insert_pieces
    from evo0_eval.store.writes.bulk_pieces import staged_pieces
    from evo0_eval.transfer.columns import Declined
    from evo0_eval.transfer.importer import column_chunks

    expected = source.lines - 1
    checked = staged_pieces(loaded.protocol, column_chunks(source, loaded.protocol), expected)
    with Prefetched(checked) as pieces:
        first = next(pieces, None)
        if first is None:
            raise Declined  # the column path always raises before; but never a bare stop
        with store_kept_on_success(db) as store, store.session() as s:
            camp = insert_pieces(
                s, loaded, itertools.chain([first], pieces), expected, str(source.path), operator
            )
            settle_imported(s, camp, loaded, operator)
    return Imported(camp, source.rows, source)


class Prefetched(Generic[T]):
    """Iterates `items` in a thread of its own, up to AHEAD items before the consumer.
    What the iterator raises is raised to the consumer, in order; leaving the block early
    (an error of the consumer's, Ctrl-C) stops the thread at its next item."""

    def __init__(self, items: Iterator[T]):
        self._queue: queue.Queue = queue.Queue(maxsize=AHEAD)
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._produce, args=(items,), daemon=True, name="import-check"
        )

    def __enter__(self) -> Iterator[T]:
        self._thread.start()
        return self._consume()

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def _produce(self, items: Iterator[T]) -> None:
        try:
            for item in items:
                if not self._put(("item", item)):
                    return
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, who raises it
            self._put(("raise", exc))
        else:
            self._put(("end", None))

    def _put(self, message: tuple) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(message, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def _consume(self) -> Iterator[T]:
        while True:
            kind, value = self._queue.get()
            if kind == "end":
                return
            if kind == "raise":
                raise value
            yield value
