"""check: checks to run before a session. `--rig PHOTO` compares the camera's current frame
(the running router's newest robot observation, or an image file) with each task's
reference photo, so a moved camera is caught before trial 1 (evo0_eval/router/rig.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from evo0_eval.cli.options import AllowIncludeOutsideOption
from evo0_eval.errors import UserError
from evo0_eval.router.rig import MAX_DIFFERENCE, MIN_EDGES


def check(
    protocol: Annotated[Path, typer.Argument(help="Protocol YAML file.", show_default=False)],
    rig: Annotated[
        str | None,
        typer.Option(
            "--rig",
            "--frame",
            metavar="PHOTO",
            help="The rig's current frame: an image file, or the running router's "
            "ws://HOST:PORT (the newest observation the robot sent it).",
        ),
    ] = None,
    task: Annotated[
        list[str] | None,
        typer.Option("--task", help="Task whose reference photo to compare (default: all)."),
    ] = None,
    camera: Annotated[
        str | None,
        typer.Option(help="Observation key of the camera image (when the robot sends several)."),
    ] = None,
    max_difference: Annotated[
        float, typer.Option(min=0.0, max=1.0, help="Largest mean absolute difference passed.")
    ] = MAX_DIFFERENCE,
    min_edges: Annotated[
        float, typer.Option(min=-1.0, max=1.0, help="Smallest edge correlation passed.")
    ] = MIN_EDGES,
    save_frame: Annotated[
        Path | None,
        typer.Option(help="Also write the current frame (grey) here as a PNG: a new reference."),
    ] = None,
    api_key_env: Annotated[
        str, typer.Option(help="Env var with the router's API key (as the robot's).")
    ] = "EVO0_EVAL_ROUTER_KEY",
    allow_include_outside: AllowIncludeOutsideOption = False,
) -> None:
    """Before a session: compare the rig's current frame with each task's reference photo
    (one verdict line per task; exit 1 when any differs)."""
    from evo0_eval.protocol import load_protocol
    from evo0_eval.router import rig as R

    if rig is None:
        raise UserError(
            "say what to check: --rig PHOTO (an image of the rig now, or the router's "
            "ws://HOST:PORT)",
            location="--rig",
        )
    loaded = load_protocol(protocol, allow_include_outside=allow_include_outside)
    refs = R.references(loaded, task)
    current = R.current_frame(rig, camera, R.api_key_from(api_key_env))
    if save_frame is not None:
        _save(current, save_frame)
    results = []
    for ref in refs:
        try:
            image = R.read_image(ref.path, "reference photo")
        except UserError as exc:
            raise UserError(exc.message, location=ref.where) from None
        results.append(R.compare(ref.task, image, current, max_difference, min_edges))
    for result in results:
        typer.echo(result.line())
    if not all(r.ok for r in results):
        raise typer.Exit(1)


def _save(image, path: Path) -> None:
    try:
        image.save(path, format="PNG")
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot write {path}: {exc}", location="--save-frame") from None


def register(app: typer.Typer) -> None:
    app.command()(check)
