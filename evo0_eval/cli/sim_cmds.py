"""`sim demos` and `sim train`: record oracle demonstrations in the twins, train the small
sim-trained perception policies (`learned:` URIs) on them. MuJoCo and torch are imported
inside the commands so `evo0-eval --help` stays fast."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from evo0_eval.errors import UserError

sim_app = typer.Typer(
    help="Sim tools: record demonstrations, train small sim-trained policies.",
    no_args_is_help=True,
    add_completion=False,
)


def _size(text: str) -> tuple[int, int]:
    try:
        h, _, w = text.lower().partition("x")
        size = (int(h), int(w or h))
    except ValueError:
        raise UserError(
            f"expected HxW, e.g. 96x96, not {text!r}", location="--image-size"
        ) from None
    if not all(8 <= s <= 512 for s in size):
        raise UserError("image sides must be between 8 and 512", location="--image-size")
    return size


@sim_app.command("demos")
def demos(
    protocol: Annotated[Path, typer.Argument(help="Protocol with sim blocks.")],
    out: Annotated[Path, typer.Option("--out", help="Directory for episode_*.npz and meta.json.")],
    episodes: Annotated[int, typer.Option(min=1, help="Episodes to record.")] = 20,
    seed: Annotated[
        int, typer.Option(help="Layout seed; keep it apart from the evaluation campaign's.")
    ] = 4242,
    task: Annotated[str | None, typer.Option(help="Task id (default: the first).")] = None,
    condition: Annotated[
        str | None, typer.Option(help="Condition id (default: the first, the base).")
    ] = None,
    level: Annotated[
        str | None, typer.Option(help="Level id (default: the condition's first).")
    ] = None,
    image_size: Annotated[str, typer.Option(help="Recorded image size HxW.")] = "96x96",
    policy: Annotated[str, typer.Option(help="Demonstrator URI.")] = "scripted:oracle",
) -> None:
    """Record demonstrations (RGB, depth, state, actions, object poses) of one cell."""
    from evo0_eval.backends.sim.demos import record_demos
    from evo0_eval.cli.protocol_cmds import load_checked

    loaded = load_checked(protocol, for_sim=True)
    s = record_demos(
        loaded.protocol,
        out,
        episodes=episodes,
        seed=seed,
        task=task,
        condition=condition,
        level=level,
        image_size=_size(image_size),
        policy_uri=policy,
    )
    typer.echo(
        f"{s.episodes} episodes ({s.successes} successful), {s.frames} frames in "
        f"{s.wall_s:.1f} s ({s.fps:.0f} frames/s) -> {s.out}"
    )


@sim_app.command("train")
def train(
    demos_dir: Annotated[Path, typer.Argument(help="A directory written by `sim demos`.")],
    out: Annotated[
        Path,
        typer.Option(
            "--out", help="Checkpoint path (.safetensors); a .json sidecar goes beside it."
        ),
    ],
    kind: Annotated[
        str,
        typer.Option(
            help="vision-2d (RGB only) or vision-fused (RGB + depth via the Evo-0 fuser)."
        ),
    ] = "vision-2d",
    steps: Annotated[int, typer.Option(min=1, help="Optimiser steps.")] = 1500,
    seed: Annotated[int, typer.Option(help="Torch and split seed.")] = 0,
    frame_stride: Annotated[
        int, typer.Option(min=0, help="Train on every Nth step of each episode (0: step 0 only).")
    ] = 5,
    save_at: Annotated[
        str,
        typer.Option(
            help="Also save snapshots at these optimiser steps, e.g. 900,1200,1380 (NAME@STEP.safetensors)."
        ),
    ] = "",
) -> None:
    """Train a small sim-trained perception policy on CPU (one torch thread)."""
    from evo0_eval.policies.learned.model import KINDS
    from evo0_eval.policies.learned.train import TrainConfig, parse_steps
    from evo0_eval.policies.learned.train import train as fit

    if kind not in KINDS:
        raise UserError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}", location="--kind")
    if out.suffix != ".safetensors":
        raise UserError("the checkpoint must end in .safetensors", location="--out")
    info = fit(
        demos_dir,
        out,
        TrainConfig(
            kind=kind,
            steps=steps,
            seed=seed,
            frame_stride=frame_stride,
            save_at=parse_steps(save_at),
        ),
    )
    t = info["train"]
    typer.echo(
        f"{kind}: {t['wall_s']:.1f} s, {info['size_bytes'] / 1024:.0f} KiB, held-out "
        f"error mm {t['error_mm']} vs mean predictor {t['mean_predictor_error_mm']} "
        f"-> {out} (use it as learned:{out})"
    )


def register(app: typer.Typer) -> None:
    app.add_typer(sim_app, name="sim")
