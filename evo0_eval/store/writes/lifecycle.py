"""A campaign's lifecycle in the store: pinning the protocol and writing the whole plan up
front, finding the campaign a run resumes (refusing a changed protocol or a finished
campaign), and finishing and unfinishing it as its pending trials run out and come back.

Every function that changes state commits before it returns, in one transaction (or joins
the caller's, where it says so), so a crash leaves either the whole change or none of it.
"""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval import __version__
from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import serialized_write
from evo0_eval.store.writes.journal import add_event, utcnow
from evo0_eval.store.writes.lookups import count_status

if TYPE_CHECKING:  # the pydantic protocol and the planner load where a function needs them,
    # so the readers that only look campaigns up (`status`) start without pydantic
    from evo0_eval.protocol.loader import LoadedProtocol


def create_campaign(
    session: Session,
    loaded: LoadedProtocol,
    *,
    seed: int | None = None,
    backend: str = "operator",
    operator: str = "coordinator",
    commit: bool = True,
) -> m.Campaign:
    """Pin the protocol and write the whole plan up front as pending trials. The `created`
    event records how the arms were ordered (`order`, see schedule/planner.py), so the stored
    secret, seed and protocol rebuild the schedule exactly (`blinding.rebuilt_schedule`)."""
    from evo0_eval.schedule.planner import arm_order, plan

    protocol = loaded.protocol
    seed = protocol.seed if seed is None else seed
    camp = pinned_campaign(loaded, seed=seed, backend=backend, created_at=utcnow())
    session.add(camp)
    session.flush()
    order = arm_order(protocol, backend)
    rows = [
        dict(
            campaign_id=camp.id,
            seq=t.seq,
            task=t.task,
            condition=t.condition,
            level=t.level,
            initial=t.initial,
            initial_index=t.initial_index,
            policy=t.policy,
            code=t.code,
            pair=t.pair,
            status=m.PENDING,
        )
        for t in plan(protocol, seed, camp.code_secret, order=order)
    ]
    session.execute(m.Trial.__table__.insert(), rows)
    add_event(
        session,
        camp.id,
        None,
        "created",
        operator,
        {
            "seed": seed,
            "trials": len(rows),
            "sha256": loaded.sha256,
            "backend": backend,
            "order": order,
        },
    )
    if commit:
        session.commit()
    return camp


def open_or_create_campaign(
    session: Session,
    loaded: LoadedProtocol,
    *,
    seed: int | None,
    new: bool,
    backend: str,
    operator: str,
) -> tuple[m.Campaign, bool]:
    """(campaign, created): the lookup and the creation run in one serialized transaction,
    so simultaneous first runs of a protocol make exactly one campaign."""
    with serialized_write(session):
        camp, _ = campaign_for_run(session, loaded, seed=seed, new=new)
        if camp is not None:
            return camp, False
        return create_campaign(
            session, loaded, seed=seed, backend=backend, operator=operator, commit=False
        ), True


def pinned_campaign(
    loaded: LoadedProtocol, *, seed: int, backend: str, created_at: datetime
) -> m.Campaign:
    """A campaign row pinning the protocol (name, version, sha256, full text) and the app."""
    from evo0_eval.schedule.planner import new_secret

    p = loaded.protocol
    return m.Campaign(
        protocol_name=p.name,
        protocol_version=p.version,
        protocol_sha256=loaded.sha256,
        protocol_json=loaded.canonical_json,
        protocol_source=loaded.source_text,
        protocol_path=str(loaded.path),
        seed=seed,
        app_version=__version__,
        backend=backend,
        created_at=created_at,
        code_secret=new_secret(),
    )


def campaign_for_run(
    session: Session, loaded: LoadedProtocol, *, seed: int | None, new: bool
) -> tuple[m.Campaign | None, bool]:
    """(campaign to resume, or None to create one). Refuses a changed protocol under
    the same name and version, since that would mix two protocols in one table, and a
    finished campaign, which `--new` would start again."""
    p = loaded.protocol
    same = session.scalars(
        select(m.Campaign)
        .where(m.Campaign.protocol_name == p.name, m.Campaign.protocol_version == p.version)
        .order_by(m.Campaign.id.desc())
    ).all()
    changed = [c for c in same if c.protocol_sha256 != loaded.sha256]
    if changed and not new:
        raise UserError(
            f"protocol {p.name!r} version {p.version!r} changed since campaign {changed[0].id} "
            f"recorded trials with it; bump 'version' in the protocol or pass --new",
            location=str(loaded.path),
        )
    if new:
        return None, True
    for camp in same:
        if camp.protocol_sha256 == loaded.sha256 and count_status(session, camp.id, m.PENDING):
            if seed is not None and seed != camp.seed:
                raise UserError(
                    f"campaign {camp.id} runs with seed {camp.seed}, not {seed}; "
                    f"pass --new to start another campaign",
                    location="--seed",
                )
            return camp, False
    done = [c for c in same if c.protocol_sha256 == loaded.sha256]
    if done and done[0].finished_at is not None:
        c = done[0]
        raise UserError(
            f"campaign {c.id} ({p.name} v{p.version}, seed {c.seed}) is finished; "
            f"`evo0-eval report --campaign {c.id}` reports it, `run --new` starts another",
            location=str(loaded.path),
        )
    if done:
        return done[0], False  # every trial scored, not yet marked finished: finish it
    return None, True


def unfinish_if_pending(session: Session, campaign_id: int, operator: str) -> None:
    """A finished campaign that has pending trials again (an undo on the console's done page,
    a withdrawn decision's reopened trials) is unfinished, with an `unfinished` event, until
    they are scored: a finished blinded campaign shows its policies, a running one must not.
    Part of the caller's transaction (no commit here)."""
    camp = session.get(m.Campaign, campaign_id)
    if camp is None or camp.finished_at is None:
        return
    left = count_status(session, campaign_id, m.PENDING)
    if left:
        camp.finished_at = None
        add_event(session, campaign_id, None, "unfinished", operator, {"pending": left})


def mark_finished(session: Session, campaign: m.Campaign, operator: str, lease=None) -> None:
    if campaign.finished_at is None and not count_status(session, campaign.id, m.PENDING):
        if lease is not None:
            lease.check(session, "the campaign's finish")
        campaign.finished_at = utcnow()
        add_event(session, campaign.id, None, "finished", operator, {})
        session.commit()
