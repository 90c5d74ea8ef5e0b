"""Repository functions: the only code that writes trials, outcomes and events.

Every function that changes state commits before it returns, in one transaction, so a
crash leaves either the whole change or none of it. A write given `lease=` (a
`store.leases.locks.Lease`) proves, as the first statement of that same transaction, that its run
still holds the campaign; otherwise it rolls back and raises, so two runs never both write.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import TYPE_CHECKING

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from evo0_eval import __version__
from evo0_eval.errors import UserError
from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import lock_writers, serialized_write, unsynced
from evo0_eval.textsafe import NUL_REFUSAL, has_nul

if TYPE_CHECKING:  # the pydantic protocol and the planner load where a function needs them,
    # so the readers that only look campaigns up (`status`) start without pydantic
    from evo0_eval.protocol.loader import LoadedProtocol
    from evo0_eval.protocol.schema import Protocol
    from evo0_eval.scoring import Outcome


def utcnow() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)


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


def count_status(session: Session, campaign_id: int, status: str) -> int:
    return (
        session.scalar(
            select(func.count())
            .select_from(m.Trial)
            .where(m.Trial.campaign_id == campaign_id, m.Trial.status == status)
        )
        or 0
    )


def pending_trials(session: Session, campaign_id: int) -> list[m.Trial]:
    return list(
        session.scalars(
            select(m.Trial)
            .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.PENDING)
            .order_by(m.Trial.seq)
        )
    )


def next_pending(session: Session, campaign_id: int) -> m.Trial | None:
    return session.scalars(
        select(m.Trial)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.PENDING)
        .order_by(m.Trial.seq)
        .limit(1)
    ).first()


def record_outcome(
    session: Session,
    trial: m.Trial,
    outcome: Outcome,
    operator: str,
    started_at: datetime | None = None,
    ended_at: datetime | None = None,
    binding: str | None = None,
    artifact: str | None = None,
    *,
    reason: str | None = None,
    kind: str = "score",
    lease=None,
    protocol: Protocol | None = None,
    overshoot: bool = False,
    station: str | None = None,
) -> m.Outcome:
    """Append a new outcome version and make it current, durably, in one commit.
    `protocol` is the campaign's parsed protocol when the caller holds it (stage names).
    `overshoot`: the sim stores a trial that was already in flight when sequential stopping
    skipped its cell (stored and reported, never hidden), so `skipped` may become done.
    The outcome's `station` is the station lease's (several-station runs) or `station`."""
    storable(f"trial {trial.id}", notes=outcome.notes, operator=operator, reason=reason)
    if lease is not None:
        lease.check(session, f"trial {trial.id}")
    if kind == "score":
        _claim_pending(session, trial, (m.PENDING, m.SKIPPED) if overshoot else (m.PENDING,))
    else:
        _hold_scored(session, trial)
    version = (
        session.scalar(select(func.max(m.Outcome.version)).where(m.Outcome.trial_id == trial.id))
        or 0
    ) + 1
    row = m.Outcome(
        trial_id=trial.id,
        version=version,
        success=outcome.success,
        score=outcome.score,
        tags=list(outcome.tags),
        notes=outcome.notes,
        operator=operator,
        started_at=started_at,
        ended_at=ended_at,
        recorded_at=utcnow(),
        reason=reason,
        extra=dict(outcome.extra),
        station=getattr(lease, "station", None) or station,
        stages=[],  # set while new: set_current reads the stages it caches without a query
    )
    session.add(row)
    session.flush()
    if outcome.stages is not None:
        spec = protocol or campaign_protocol(trial.campaign)
        names = _stage_names(spec, trial)
        row.stages = [
            m.OutcomeStage(outcome_id=row.id, position=i, stage=names[i], passed=p)
            for i, p in enumerate(outcome.stages)
        ]
    trial.status = m.DONE
    trial.set_current(row)
    if binding is not None:
        trial.binding = binding
    if artifact is not None:
        trial.artifact = artifact
    add_event(
        session,
        trial.campaign_id,
        trial.id,
        kind,
        operator,
        {
            "outcome_id": row.id,
            "version": version,
            "success": outcome.success,
            "score": outcome.score,
            "stages": list(outcome.stages or []),
            "reason": reason,
        },
    )
    session.commit()
    return row


def _claim_pending(
    session: Session, trial: m.Trial, open_statuses: tuple[str, ...] = (m.PENDING,)
) -> None:
    """Inside the write's transaction: a first score needs a trial that is still pending
    in the database (a double tap, a replayed POST or a second face of the campaign may
    have scored or invalidated it meanwhile); the guarded UPDATE makes that atomic."""
    _guard_status(session, trial, open_statuses, "not pending: it was scored or invalidated")


def _hold_scored(session: Session, trial: m.Trial) -> None:
    """An amend's guard, in its transaction: the trial is still scored (an undo elsewhere may
    have reopened it), and its row stays locked until commit, so two amends at once number
    their versions one after the other (PostgreSQL would otherwise read the same max)."""
    _guard_status(session, trial, (m.DONE,), "not scored: it was undone or invalidated")


def _guard_status(
    session: Session, trial: m.Trial, statuses: tuple[str, ...], refusal: str
) -> None:
    """Set the trial done only while its stored status is one of `statuses` (this takes its
    row lock until commit); otherwise roll back and refuse in one line."""
    res = session.execute(
        update(m.Trial)
        .where(m.Trial.id == trial.id, m.Trial.status.in_(statuses))
        .values(status=m.DONE)
        .execution_options(synchronize_session=False)
    )
    if res.rowcount == 1:  # type: ignore[attr-defined]  # an UPDATE gives a CursorResult
        return
    session.rollback()
    now = session.scalar(select(m.Trial.status).where(m.Trial.id == trial.id))
    raise UserError(f"trial {trial.id} is {now}, {refusal} meanwhile; nothing was written")


def amend(
    session: Session, trial: m.Trial, outcome: Outcome, reason: str, operator: str, lease=None
) -> m.Outcome:
    if trial.status != m.DONE:
        raise UserError(f"trial {trial.id} is {trial.status}; only scored trials can be amended")
    old = trial.outcome
    return record_outcome(
        session,
        trial,
        outcome,
        operator,
        old.started_at if old else None,
        old.ended_at if old else None,
        reason=reason,
        kind="amend",
        lease=lease,
        station=old.station if old else None,
    )


def undo_last(
    session: Session,
    campaign_id: int,
    operator: str,
    lease=None,
    *,
    station: str | None = None,
    cell: tuple | None = None,
) -> m.Trial | None:
    """Send the most recently scored trial back to pending (its outcome stays in the audit).
    A station (`station`, `cell`: see last_scored) reopens only its own, in its own cell."""
    if lease is not None:
        lease.check(session, "the undo")
    last = last_scored(session, campaign_id, station=station, cell=cell)
    if last is None:
        session.commit()
        return None
    add_event(session, campaign_id, last.id, "undo", operator, {"outcome_id": last.outcome_id})
    last.status = m.PENDING
    last.set_current(None)
    unfinish_if_pending(session, campaign_id, operator)
    session.commit()
    return last


def last_scored(
    session: Session, campaign_id: int, *, station: str | None = None, cell: tuple | None = None
) -> m.Trial | None:
    """The trial whose current outcome was recorded last (what `undo` reopens); with
    `station`, the last one that station wrote, and with `cell` (task, condition, level)
    only in that cell: a station never reopens another station's trial."""
    q = (
        select(m.Trial)
        .join(m.Outcome, m.Trial.outcome_id == m.Outcome.id)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.DONE)
    )
    if station is not None:
        q = q.where(m.Outcome.station == station)
    if cell is not None:
        q = q.where(
            m.Trial.task == cell[0],
            m.Trial.condition.is_not_distinct_from(cell[1]),
            m.Trial.level.is_not_distinct_from(cell[2]),
        )
    return session.scalars(
        q.order_by(m.Outcome.recorded_at.desc(), m.Outcome.id.desc()).limit(1)
    ).first()


def invalidate(session: Session, trial: m.Trial, reason: str, operator: str, lease=None) -> m.Trial:
    """Mark a trial invalid (hardware fault, reset error, dead server: not a policy failure)
    and insert a replacement with the same cell, initial condition and policy at the END OF
    ITS OWN CELL: later trials move down one seq in the same transaction, so cells stay
    together (re-staging a disturbance costs the operator minutes)."""
    storable(f"trial {trial.id}", reason=reason, operator=operator)
    # Stations invalidate side by side: one seq shift at a time, from a fresh max(seq). The
    # exclusive lock comes before the lease check, which takes the shared form: taken the
    # other way round, two stations would each wait for the other's shared hold.
    lock_writers(session)
    if lease is not None:
        lease.check(session, f"trial {trial.id}")
    from evo0_eval.schedule.planner import replacement_code

    camp = trial.campaign
    used = set(session.scalars(select(m.Trial.code).where(m.Trial.campaign_id == camp.id)))
    last = session.scalar(
        select(func.max(m.Trial.seq)).where(
            m.Trial.campaign_id == camp.id,
            m.Trial.task == trial.task,
            _same(m.Trial.condition, trial.condition),
            _same(m.Trial.level, trial.level),
        )
    )
    seq = (trial.seq if last is None else last) + 1
    _shift_after(session, camp.id, seq - 1)
    repl = m.Trial(
        campaign_id=camp.id,
        seq=seq,
        task=trial.task,
        condition=trial.condition,
        level=trial.level,
        initial=trial.initial,
        initial_index=trial.initial_index,
        policy=trial.policy,
        code=replacement_code(camp.seed, used, seq, camp.code_secret),
        pair=trial.pair,
        status=m.PENDING,
        replaces_id=trial.id,
    )
    trial.status = m.INVALID
    trial.invalid_reason = reason
    session.add(repl)
    session.flush()
    add_event(
        session,
        camp.id,
        trial.id,
        "invalidate",
        operator,
        {"reason": reason, "replacement": repl.id, "seq": seq},
    )
    session.commit()
    return repl


def storable(what: str, **texts: str | None) -> None:
    """Text a write would store, held to one rule on every database: PostgreSQL's text
    columns refuse a NUL that SQLite would keep, so it is refused on both, in one line and
    before anything is written (each face refuses it earlier, where it is typed)."""
    for name, value in texts.items():
        if has_nul(value):
            raise UserError(f"{what}: the {name} {NUL_REFUSAL}; nothing was written")


def _same(column, value):
    return column.is_(None) if value is None else column == value


def _shift_after(session: Session, campaign_id: int, seq: int) -> None:
    """seq += 1 for every trial after `seq`, in two steps through negative values: the unique
    (campaign_id, seq) index is checked per row, so a one-step shift could collide."""
    t = m.Trial.__table__
    after = (t.c.campaign_id == campaign_id) & (t.c.seq > seq)
    session.execute(t.update().where(after).values(seq=-t.c.seq - 2))
    session.execute(
        t.update().where((t.c.campaign_id == campaign_id) & (t.c.seq < 0)).values(seq=-t.c.seq - 1)
    )
    session.expire_all()  # loaded Trial objects must not keep their old seq


def start_trial(
    session: Session, trial: m.Trial, operator: str, lease=None, face: str | None = None
) -> None:
    """Record that the rollout of `trial` has started (a `start` event). The policy router
    and the web console read the current trial from these events, so every face of the
    operator backend calls this when the person at the robot starts a rollout. `face`
    (terminal, console) is stored with it: a face times an outcome only from its own start,
    and a restarted console still finds it. Its commit is not synced (txn.unsynced): the
    score that follows is, and carries it to the disk."""
    unsynced(session)
    if lease is not None:
        lease.check(session, f"trial {trial.id}")
    if trial.status != m.PENDING:
        raise UserError(f"trial {trial.id} is {trial.status}; only a pending trial can start")
    payload: dict = {"seq": trial.seq} if face is None else {"seq": trial.seq, "face": face}
    add_event(session, trial.campaign_id, trial.id, "start", operator, payload)
    session.commit()


def record_route(
    session: Session, campaign_id: int, trial_id: int, payload: dict, operator: str = "router"
) -> None:
    """Append a `route` event: the policy router's per-trial call count, latency p50/p95 and
    any server fault. No lease: the router runs beside the process that holds the campaign
    (the operator session or console) and must not take it over; the event is append-only
    and changes no trial or outcome, which is all the lease protects. The lease holder acts
    on a recorded fault (invalidates the trial) with its own leased write."""
    add_event(session, campaign_id, trial_id, "route", operator, dict(payload))
    session.commit()


def current_trial(session: Session, campaign_id: int) -> m.Trial | None:
    """The trial whose rollout was started last, while it is still pending (None once it
    is scored, invalidated or undone-and-not-restarted)."""
    last = session.scalars(
        select(m.Event)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == "start")
        .order_by(m.Event.id.desc())
        .limit(1)
    ).first()
    if last is None or last.trial_id is None:
        return None
    trial = session.get(m.Trial, last.trial_id)
    if trial is None or trial.status != m.PENDING:
        return None
    later = session.scalar(
        select(func.count())
        .select_from(m.Event)
        .where(
            m.Event.campaign_id == campaign_id,
            m.Event.id > last.id,
            m.Event.kind.in_(("score", "invalidate", "undo")),
        )
    )
    return None if later else trial


def get_trial(session: Session, trial_id: int) -> m.Trial:
    trial = session.get(m.Trial, trial_id)
    if trial is None:
        raise UserError(f"no trial {trial_id} in this database", location="TRIAL")
    return trial


def get_campaign(session: Session, campaign_id: int) -> m.Campaign:
    camp = session.get(m.Campaign, campaign_id)
    if camp is None:
        ids = ", ".join(str(i) for i in session.scalars(select(m.Campaign.id))) or "none"
        raise UserError(f"no campaign {campaign_id}; campaigns here: {ids}", location="--campaign")
    return camp


def latest_campaigns(session: Session) -> list[m.Campaign]:
    """The newest campaign of each protocol name."""
    newest = (select(func.max(m.Campaign.id)).group_by(m.Campaign.protocol_name)).scalar_subquery()
    return list(
        session.scalars(select(m.Campaign).where(m.Campaign.id.in_(newest)).order_by(m.Campaign.id))
    )


def all_campaigns(session: Session) -> list[m.Campaign]:
    return list(session.scalars(select(m.Campaign).order_by(m.Campaign.id)))


def campaign_protocol(campaign: m.Campaign) -> Protocol:
    """Parse the pinned protocol. Not cached here: a caller that needs it per trial keeps
    the result (the operator session, the campaign handle). A pinned text that no longer
    parses (edited in the DB) is one line, not a traceback."""
    from evo0_eval.protocol.pinned import protocol_from_json

    try:
        return protocol_from_json(campaign.protocol_json)
    except (ValueError, TypeError, UserError) as exc:  # pydantic's ValidationError is a ValueError
        first = str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__
        raise UserError(
            f"campaign {campaign.id}: the protocol pinned in the database does not "
            f"parse (was protocol_json edited?): {first}"
        ) from None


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


def _stage_names(protocol: Protocol, trial: m.Trial) -> list[str]:
    try:
        return list(protocol.cell(CellKey.of(trial)).score.stage_names())
    except KeyError:
        raise UserError(f"trial {trial.id} names a cell the protocol does not have") from None


def add_event(
    session: Session,
    campaign_id: int,
    trial_id: int | None,
    kind: str,
    operator: str,
    payload: dict,
) -> m.Event:
    event = m.Event(
        campaign_id=campaign_id,
        trial_id=trial_id,
        kind=kind,
        operator=operator,
        at=utcnow(),
        payload=payload,
    )
    session.add(event)
    return event
