"""run: create or resume a campaign and drive it with the operator or the sim backend."""

from __future__ import annotations

import getpass
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from evo0_eval.cli.options import DbOption
from evo0_eval.cli.protocol_cmds import ProtocolArg, load_checked


class Backend(str, Enum):
    operator = "operator"
    sim = "sim"


class Video(str, Enum):
    none = "none"
    failures = "failures"
    all = "all"


def run(
    protocol: ProtocolArg,
    db: DbOption = None,
    operator: Annotated[str | None, typer.Option(help="Who is scoring (default: login name).")] = None,
    seed: Annotated[int | None, typer.Option(help="Override the protocol's seed (new campaigns).")] = None,
    new: Annotated[bool, typer.Option("--new", help="Start a new campaign even if one is unfinished.")] = False,
    backend: Annotated[Backend, typer.Option(help="operator (prompts) or sim (MuJoCo, unattended).")] = Backend.operator,
    policy: Annotated[list[str] | None, typer.Option("--policy", help="Sim policy binding ID=URI (repeatable).")] = None,
    workers: Annotated[int, typer.Option(min=1, help="Sim worker processes.")] = 1,
    video: Annotated[Video, typer.Option(help="Sim videos: none, failures or all.")] = Video.none,
    video_dir: Annotated[Path, typer.Option(help="Where sim videos go.")] = Path("reports/videos"),
    factory: Annotated[str | None, typer.Option(help="Sim: module factory 'pkg.mod:make' for torch: policies.")] = None,
    device: Annotated[str, typer.Option(help="Sim: torch device for torch: policies (cpu or cuda).")] = "cpu",
    replan_steps: Annotated[int | None, typer.Option(min=1, help="Sim: action-chunk steps run open-loop before re-querying a torch: policy.")] = None,
    executor: Annotated[str | None, typer.Option(help="Operator: command run per trial, e.g. 'robot-run --policy {policy} --trial {trial}' (split like a shell line, run without one).")] = None,
    executor_artifact: Annotated[str | None, typer.Option(help="Operator: path template of the file the executor writes (e.g. a video).")] = None,
) -> None:
    """Run every pending trial of PROTOCOL's campaign (created on first run, resumed after)."""
    from evo0_eval.store import locks, repo
    from evo0_eval.store.db import open_store

    loaded = load_checked(protocol, for_sim=backend is Backend.sim)
    exec_spec = _executor(executor, executor_artifact)
    opts = {"factory": factory, "device": device, "replan_steps": replan_steps}
    bindings, probed = (_sim_bindings(policy or [], loaded.protocol, opts)
                        if backend is Backend.sim else ({}, None))
    who = "sim" if backend is Backend.sim else (operator or _login())
    store = open_store(db)
    with store.session() as s:
        camp, _ = repo.campaign_for_run(s, loaded, seed=seed, new=new)
        if camp is None:
            camp = repo.create_campaign(s, loaded, seed=seed, backend=backend.value, operator=who)
            typer.echo(f"Campaign {camp.id} created: {loaded.protocol.name} v{camp.protocol_version}, "
                       f"seed {camp.seed}, {repo.count_status(s, camp.id, 'pending')} trials.")
        else:
            typer.echo(f"Resuming campaign {camp.id} ({repo.count_status(s, camp.id, 'pending')} pending).")
        locks.acquire(s, camp.id, holder=who)
        try:
            if backend is Backend.sim:
                _run_sim(store, camp.id, loaded.protocol, bindings, workers, video, video_dir,
                         opts, probed)
            else:
                _run_operator(s, camp, who, exec_spec)
        finally:
            s.rollback()
            locks.release(s, camp.id)


def _executor(template: str | None, artifact: str | None):
    if template is None:
        return None
    import shlex

    from pydantic import ValidationError

    from evo0_eval.errors import UserError
    from evo0_eval.protocol.schema import Executor

    try:
        return Executor(command=shlex.split(template), artifact=artifact)
    except (ValueError, ValidationError) as exc:
        msg = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else str(exc)
        raise UserError(msg.removeprefix("Value error, "), location="--executor") from None


def _run_operator(session, camp, who: str, exec_spec=None) -> None:
    from evo0_eval.backends.operator import OperatorSession
    from evo0_eval.backends.terminal import Terminal

    term = Terminal()
    try:
        OperatorSession(session, camp, term, who, exec_spec).run()
    except EOFError:
        term.say("Input ended; every saved trial is stored. Run again to resume.")


def _run_sim(store, campaign_id, protocol, bindings, workers, video, video_dir, opts,
             probed) -> None:
    from evo0_eval.backends.sim.runner import run_sim_campaign

    summary = run_sim_campaign(store, campaign_id, protocol, bindings=bindings, workers=workers,
                               video=video.value, video_dir=video_dir, console=None,
                               policy_options=opts, probed=probed)
    if summary.interrupted:
        raise typer.Exit(130)


def _sim_bindings(items: list[str], protocol, opts: dict) -> tuple[dict[str, str], dict]:
    """Command-line bindings, with every policy built once (a bad URI, checkpoint or API key
    is one line) before any campaign is written."""
    from evo0_eval.backends.sim.runner import probe_policies, resolve_bindings

    bindings = _parse_bindings(items, protocol)
    return bindings, probe_policies(resolve_bindings(protocol, bindings), opts)


def _parse_bindings(items: list[str], protocol) -> dict[str, str]:
    from evo0_eval.errors import UserError

    out: dict[str, str] = {}
    for item in items:
        pid, sep, uri = item.partition("=")
        if not sep or not uri:
            raise UserError("expected ID=URI, e.g. evo0=scripted:oracle", location=f"--policy {item}")
        if pid not in protocol.policies.all:
            from evo0_eval.protocol.suggest import did_you_mean

            raise UserError(f"unknown policy {pid!r}{did_you_mean(pid, protocol.policies.all)}; "
                            f"protocol policies: {', '.join(protocol.policies.all)}",
                            location=f"--policy {item}")
        out[pid] = uri
    return out


def _login() -> str:
    try:
        return getpass.getuser()
    except Exception:
        return "operator"


def register(app: typer.Typer) -> None:
    app.command()(run)
