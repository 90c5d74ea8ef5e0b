"""run: parse the arguments, build the operator or sim backend, and hand both to the campaign
API (evo0_eval/campaign.py), which creates or resumes the campaign and holds its lease."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from evo0_eval.cli.options import (
    AllowIncludeOutsideOption,
    DbOption,
    StationOption,
    TasksOption,
    operator_name,
    station_tasks,
)
from evo0_eval.cli.protocol_cmds import ProtocolArg, load_checked
from evo0_eval.errors import UserError

if TYPE_CHECKING:  # the backends are imported where chosen (sim pulls in MuJoCo)
    from evo0_eval.backends.operator import OperatorBackend
    from evo0_eval.backends.sim.backend import SimBackend


class Backend(str, Enum):  # the --backend choice; the library's protocol is campaign.Backend
    operator = "operator"
    sim = "sim"


class Video(str, Enum):
    none = "none"
    failures = "failures"
    all = "all"


def run(
    protocol: ProtocolArg,
    db: DbOption = None,
    operator: Annotated[
        str | None, typer.Option(help="Who is scoring (default: login name).")
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="Override the protocol's seed (new campaigns).")
    ] = None,
    new: Annotated[
        bool, typer.Option("--new", help="Start a new campaign even if one is unfinished.")
    ] = False,
    backend: Annotated[
        Backend, typer.Option(help="operator (prompts) or sim (MuJoCo, unattended).")
    ] = Backend.operator,
    policy: Annotated[
        list[str] | None, typer.Option("--policy", help="Sim policy binding ID=URI (repeatable).")
    ] = None,
    workers: Annotated[int, typer.Option(min=1, help="Sim worker processes.")] = 1,
    cluster: Annotated[
        str | None,
        typer.Option(
            help="Sim on Dask: local, local:N (worker processes) or tcp://HOST:8786 (a running dask scheduler)."
        ),
    ] = None,
    video: Annotated[Video, typer.Option(help="Sim videos: none, failures or all.")] = Video.none,
    video_dir: Annotated[Path, typer.Option(help="Where sim videos go.")] = Path("reports/videos"),
    record: Annotated[
        bool,
        typer.Option(
            "--record",
            help="Keep every trial's episode (frames, state, actions; docs/episodes.md), as a protocol's record: block does.",
        ),
    ] = False,
    record_dir: Annotated[
        Path, typer.Option(help="Where recorded episodes go (export --dataset reads them).")
    ] = Path("reports/episodes"),
    factory: Annotated[
        str | None, typer.Option(help="Sim: module factory 'pkg.mod:make' for torch: policies.")
    ] = None,
    device: Annotated[
        str, typer.Option(help="Sim: torch device for torch: policies (cpu or cuda).")
    ] = "cpu",
    replan_steps: Annotated[
        int | None,
        typer.Option(
            min=1, help="Sim: action-chunk steps run open-loop before re-querying a torch: policy."
        ),
    ] = None,
    executor: Annotated[
        str | None,
        typer.Option(
            help="Operator: command run per trial, e.g. 'robot-run --policy {policy} --trial {trial}' (split like a shell line, run without one)."
        ),
    ] = None,
    executor_artifact: Annotated[
        str | None,
        typer.Option(
            help="Operator: path template of the file the executor writes (e.g. a video)."
        ),
    ] = None,
    max_consecutive_invalid: Annotated[
        int,
        typer.Option(
            min=1,
            help="Sim: stop (exit 1) after this many invalid trials in a row with the same reason.",
        ),
    ] = 3,
    station: StationOption = None,
    tasks: TasksOption = None,
    allow_include_outside: AllowIncludeOutsideOption = False,
    yes: Annotated[
        bool,
        typer.Option(
            "--yes",
            help="Confirm the protocol's executor command without a prompt (asked once per campaign).",
        ),
    ] = False,
) -> None:
    """Run every pending trial of PROTOCOL's campaign (created on first run, resumed after)."""
    from evo0_eval.campaign import open_campaign, run_campaign
    from evo0_eval.store.schema.db import open_store

    loaded = load_checked(
        protocol, for_sim=backend is Backend.sim, allow_include_outside=allow_include_outside
    )
    exec_spec = _executor(executor, executor_artifact)
    only = station_tasks(station, tasks, loaded.protocol)
    if station is not None and backend is Backend.sim:
        raise UserError(
            "--station is for operator runs (sim runs unattended)", location="--station"
        )
    runner: SimBackend | OperatorBackend
    if backend is Backend.sim:
        from evo0_eval.backends.sim.backend import SimBackend

        opts = {"factory": factory, "device": device, "replan_steps": replan_steps}
        _check_cluster(cluster, workers)
        bindings, probed = _sim_bindings(policy or [], loaded.protocol, opts, seed)
        runner = SimBackend(
            bindings=bindings,
            workers=workers,
            cluster=cluster,
            video=video.value,
            video_dir=video_dir,
            policy_options=opts,
            probed=probed,
            max_consecutive_invalid=max_consecutive_invalid,
            record=record,
            record_dir=record_dir,
        )
    else:
        from evo0_eval.backends.operator import OperatorBackend

        if cluster is not None:
            raise UserError("--cluster runs sim trials; add --backend sim", location="--cluster")
        if record:
            raise UserError(
                "an operator run's episodes are recorded by the router, between the robot "
                "and the policy server: `evo0-eval route --campaign N --record` (the "
                "protocol's record: block names the cameras)",
                location="--record",
            )
        runner = OperatorBackend(operator_name(operator), executor=exec_spec)
    announced = _announce_executor(db, loaded, exec_spec, runner, new=new, seed=seed, yes=yes)
    with open_store(db) as store:
        camp = open_campaign(
            store, loaded, seed=seed, new=new, backend_name=runner.name, operator=runner.operator
        )
        if announced is not None:
            announced(store, camp.id)
        if camp.created:
            from evo0_eval.textsafe import one_line

            typer.echo(
                f"Campaign {camp.id} created: {one_line(loaded.protocol.name)} "
                f"v{one_line(camp.row.protocol_version)}, seed {camp.seed}, {camp.pending} trials."
            )
        else:
            typer.echo(f"Resuming campaign {camp.id} ({camp.pending} pending).")
        result = run_campaign(store, camp, runner, station=station, tasks=only)
        if result.interrupted:
            raise typer.Exit(130)


def _announce_executor(db, loaded, typed, runner, *, new: bool, seed: int | None, yes: bool):
    """An operator run's executor, printed in full before anything is written; a protocol's
    is confirmed once per campaign (cli/executor_notice.py). Returns what records it."""
    from evo0_eval.cli import executor_notice

    if runner.name != "operator":
        return None
    if typed is not None:
        typer.echo(f"Executor (from --executor): {executor_notice.command_line(typed.command)}")
        return None
    if loaded.protocol.executor is None:
        return None
    return executor_notice.gate(db, loaded, new=new, seed=seed, yes=yes, operator=runner.operator)


def _check_cluster(cluster: str | None, workers: int) -> None:
    """A bad --cluster is one line before any campaign is written (Dask is not imported)."""
    if cluster is not None:
        from evo0_eval.backends.sim.runner import cluster_spec

        cluster_spec(cluster, workers)


def _executor(template: str | None, artifact: str | None):
    if template is None:
        return None
    import shlex

    from pydantic import ValidationError

    from evo0_eval.protocol.arms import Executor

    try:
        return Executor(command=shlex.split(template), artifact=artifact)
    except (ValueError, ValidationError) as exc:
        msg = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else str(exc)
        raise UserError(msg.removeprefix("Value error, "), location="--executor") from None


def _sim_bindings(
    items: list[str], protocol, opts: dict, seed: int | None = None
) -> tuple[dict[str, str], dict]:
    """Command-line bindings, with every policy built once and asked for one action on a real
    observation (a bad URI, checkpoint, API key, dead server or NaN is one line) before any
    campaign is written."""
    from evo0_eval.backends.sim.bindings import probe_policies, resolve_bindings

    bindings = _parse_bindings(items, protocol)
    return bindings, probe_policies(resolve_bindings(protocol, bindings), opts, protocol, seed)


def _parse_bindings(items: list[str], protocol) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        pid, sep, uri = item.partition("=")
        if not sep or not uri:
            raise UserError(
                "expected ID=URI, e.g. evo0=scripted:oracle", location=f"--policy {item}"
            )
        if pid not in protocol.policies.all and pid not in {sw.policy for sw in protocol.sweeps}:
            from evo0_eval.suggest import did_you_mean

            raise UserError(
                f"unknown policy {pid!r}{did_you_mean(pid, protocol.policies.all)}; "
                f"protocol policies: {', '.join(protocol.policies.all)}",
                location=f"--policy {item}",
            )
        out[pid] = uri
    return out


def register(app: typer.Typer) -> None:
    app.command()(run)
