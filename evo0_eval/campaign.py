"""The campaign API: open (create or resume) a campaign and run it with a backend.

This is what `evo0-eval run` does, as a library, so a Python user runs a campaign without
copying the CLI:

    with open_store("trials.db") as store:  # closed at the end: its engine's connections
        camp = open_campaign(store, load_protocol("protocols/sim/realworld.yaml"))
        result = run_campaign(store, camp, SimBackend(bindings={"evo0": "scripted:oracle"}))

`run_campaign` holds the campaign's lease (store/leases/locks.py) for the whole run, with its
heartbeat thread, and hands it to the backend, which passes it to every write.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import timedelta
from typing import TYPE_CHECKING, Any, Protocol

from evo0_eval.protocol.loader import LoadedProtocol

if TYPE_CHECKING:
    from evo0_eval.protocol.schema import Protocol as ProtocolSpec
    from evo0_eval.store.leases.locks import Lease
    from evo0_eval.store.schema import models as m
    from evo0_eval.store.schema.db import Store


@dataclass(frozen=True)
class Campaign:
    """A handle on one campaign: its id, pinned row and its protocol, parsed once."""

    id: int
    row: m.Campaign
    protocol: ProtocolSpec
    created: bool
    pending: int

    @property
    def seed(self) -> int:
        return self.row.seed


@dataclass
class RunResult:
    """How a run ended: 'finished' (nothing pending), 'quit', 'ended' (input ended),
    'interrupted' (Ctrl-C), 'stopped' (sim: stopped early) or 'drained' (a station: no
    free cell left for it, others still pending); counts are this run's."""

    campaign_id: int
    status: str
    done: int = 0
    invalid: int = 0
    remaining: int = 0
    detail: Any = field(default=None, repr=False)

    @property
    def interrupted(self) -> bool:
        return self.status == "interrupted"


class Backend(Protocol):
    """Anything that plays a campaign's pending trials: the operator session, the sim
    runner. `run` writes every outcome through store/writes/outcome_versions.py with `lease=lease`."""

    name: str
    operator: str

    def run(self, store: Store, campaign: Campaign, lease: Lease) -> RunResult: ...


def open_campaign(
    store: Store,
    loaded: LoadedProtocol,
    *,
    seed: int | None = None,
    new: bool = False,
    backend_name: str = "operator",
    operator: str = "coordinator",
) -> Campaign:
    """Resume the unfinished campaign of this protocol, or create one (exactly one, even
    when several runs start at once). Refuses a changed protocol under the same version,
    and a finished campaign unless `new` (it would silently repeat the same seed)."""
    from evo0_eval.store.schema import models as m
    from evo0_eval.store.writes import lifecycle, lookups

    with store.session() as s:
        row, created = lifecycle.open_or_create_campaign(
            s, loaded, seed=seed, new=new, backend=backend_name, operator=operator
        )
        pending = lookups.count_status(s, row.id, m.PENDING)
        protocol = lookups.campaign_protocol(row)
    return Campaign(row.id, row, protocol, created, pending)


def run_campaign(
    store: Store,
    campaign: Campaign,
    backend: Backend,
    *,
    station: str | None = None,
    tasks: tuple[str, ...] = (),
    claim_length: timedelta | None = None,
) -> RunResult:
    """Take the lease (a UserError names the holder if another run has it), keep it alive
    while `backend` runs, and release it however the run ends. With `station`, the lease
    is that station's claim on one cell at a time (store/leases/claims.py; only cells of `tasks`
    when given), and stations run the campaign together."""
    from evo0_eval.store.leases import claims, locks

    with store.session() as s:
        if station is None:
            lease = locks.acquire(s, campaign.id, holder=backend.operator)
        else:
            lease = claims.join(s, campaign.id, station, tasks, claim_length)
    with lease:
        return backend.run(store, campaign, lease)
