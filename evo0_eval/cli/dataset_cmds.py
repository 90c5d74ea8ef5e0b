"""`export --dataset lerobot DIR`: the argument checks and the blinding gate in front of
`evo0_eval.transfer.lerobot` (the store's export rows in, a LeRobot dataset out)."""

from __future__ import annotations

from pathlib import Path

import typer

from evo0_eval.errors import UserError

DATASET_FORMATS = ("lerobot",)


def export_dataset(
    db, campaign_ids: list[int] | None, kind: str | None, directory: Path | None,
    episodes_dir: Path, allow_blinded: bool,
) -> None:  # fmt: skip
    """A hidden (blinded, unfinished) campaign is refused unless `--allow-blinded`, and then
    written by code only: the dataset has no policy column, its episodes keep their codes."""
    if kind is None:
        raise UserError("a folder is written only with --dataset lerobot", location="DIR")
    if kind not in DATASET_FORMATS:
        from evo0_eval.suggest import did_you_mean

        raise UserError(
            f"unknown dataset format {kind!r}{did_you_mean(kind, DATASET_FORMATS)}; "
            f"known: {', '.join(DATASET_FORMATS)}",
            location="--dataset",
        )
    if directory is None:
        raise UserError("name the dataset folder: export --dataset lerobot DIR", "--dataset")
    _check_writers()
    from evo0_eval.blinding import blinded_rows
    from evo0_eval.protocol.disclosure import hidden_message
    from evo0_eval.store.reads.queries import campaigns
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.transfer import exporter
    from evo0_eval.transfer.lerobot import write_dataset

    with open_store(db, create=False) as store, store.session() as s:
        records = campaigns(s, campaign_ids)
        ids = [c.id for c in records]
        rows, hidden = blinded_rows(s, ids, exporter.trial_rows(s, ids))
        if hidden and not allow_blinded:
            raise UserError(
                f"{hidden_message(hidden[0])}; --allow-blinded exports it by code only",
                location="--dataset",
            )
        scored = [r for r in rows if r["status"] == "done"]
        robot = _robot_type(s, ids)
    summary = write_dataset(scored, episodes_dir, directory, hidden=hidden, robot_type=robot)
    for cid in summary.hidden:
        typer.echo(f"campaign {cid} is blinded: exported by code only (no policy)", err=True)
    if summary.missing:
        typer.echo(f"{len(summary.missing)} scored trials have no recorded episode", err=True)
    typer.echo(
        f"wrote {summary.episodes} episodes ({summary.frames} frames, {summary.tasks} tasks) "
        f"to {directory}",
        err=True,
    )


def _check_writers() -> None:
    """pyarrow and PyAV are the `dataset` extra's; without them, one line before any read."""
    import importlib.util

    for module, package in (("pyarrow", "pyarrow"), ("av", "av")):
        if importlib.util.find_spec(module) is None:
            raise UserError(
                f"{package} is not installed: pip install 'evo0-eval[dataset]'",
                location="--dataset",
            )


def _robot_type(session, campaign_ids: list[int]) -> str:
    """The sim embodiment of the campaigns (`sim-gripper`, `sim-panda`), or `robot`."""
    from evo0_eval.store.writes import lookups

    kinds = set()
    for cid in campaign_ids:
        camp = lookups.get_campaign(session, cid)
        sim = lookups.campaign_protocol(camp).sim
        kinds.add(f"sim-{(sim or {}).get('embodiment', 'gripper')}" if sim else "robot")
    return kinds.pop() if len(kinds) == 1 else "mixed"
