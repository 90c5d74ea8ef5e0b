"""Train a perception model on recorded demos (frames across each base-condition episode) on CPU.

    python -m evo0_eval.policies.learned.train DEMOS_DIR --kind vision-fused --out ckpt.safetensors
    evo0-eval sim train DEMOS_DIR --kind vision-fused --steps 1000 --save-at 600,800,920 \\
        --out ckpt.safetensors

Writes the weights as safetensors (config and normalisation inside) and a sidecar
`<name>.json`: training config, data seed and directory, held-out error against a trivial
mean predictor (on all sampled frames and on step-0 frames), wall time, size, the exact
command and the sha256 the loader checks. `--save-at` also writes snapshots of the same run
at those optimiser steps, `<name>@<step>.safetensors` (+ sidecar), as a long run's
intermediate checkpoints are (the cosine schedule spans the whole run, not each snapshot).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from evo0_eval.errors import UserError
from evo0_eval.policies.learned.labels import LABELS

LABEL = "small sim-trained model, not Evo-0 or pi0"


@dataclass(frozen=True)
class TrainConfig:
    kind: str = "vision-2d"
    steps: int = 1500
    batch: int = 32
    lr: float = 3e-3
    seed: int = 0
    channels: int = 32
    d: int = 32
    holdout: float = 0.15
    threads: int = 1  # more threads spin-wait on a loaded machine
    frame_stride: int = 5  # train on every 5th step of each episode (0: step 0 only)
    save_at: tuple[int, ...] = ()  # also snapshot the run at these optimiser steps

    def __post_init__(self):
        bad = [s for s in self.save_at if not 0 < s < self.steps]
        if bad:
            raise UserError(
                f"--save-at step {bad[0]} is not between 1 and --steps - 1 ({self.steps - 1})",
                location="--save-at",
            )


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _split(n: int, holdout: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Episode numbers to fit on and to hold out (whole episodes, so no frame of a held-out
    layout is ever seen in training)."""
    order = rng.permutation(n)
    k = round(n * holdout) if n >= 8 else 0
    return order[k:], order[:k]


def snapshot_path(out: Path, step: int) -> Path:
    return out.with_name(f"{out.stem}@{step}{out.suffix}")


def train(demos: Path, out: Path, config: TrainConfig = TrainConfig()) -> dict:
    """Fit, save and describe one model (and its `save_at` snapshots); returns the final
    sidecar's contents."""
    import torch

    from evo0_eval.policies.learned.data import load_frames
    from evo0_eval.policies.learned.model import PoseNet, to_tensors

    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    data = load_frames(demos, config.frame_stride)
    fit_ep, held_ep = _split(data["episodes"], config.holdout, rng)
    fit = np.flatnonzero(np.isin(data["episode"], fit_ep))
    held = np.flatnonzero(np.isin(data["episode"], held_ep))
    rgb, depth = to_tensors(data["rgb"], data["depth"])
    y = torch.as_tensor(data["labels"])
    model = PoseNet(config.kind, config.channels, config.d, data["fovy_deg"])
    model.label_mean[:] = y[fit].mean(0)
    model.label_std[:] = y[fit].std(0).clamp(min=1e-3)
    target = (y - model.label_mean) / model.label_std
    depth = depth if config.kind == "vision-fused" else None
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, config.steps)
    gen = torch.Generator().manual_seed(config.seed)
    fit_t, t0, out, info = torch.as_tensor(fit), time.perf_counter(), Path(out), {}
    ctx = {
        "demos": demos,
        "data": data,
        "fit": fit,
        "held": held,
        "y": y,
        "rgb": rgb,
        "depth": depth,
        "config": config,
        "t0": t0,
    }
    for step in range(1, config.steps + 1):
        idx = fit_t[torch.randint(len(fit_t), (min(config.batch, len(fit_t)),), generator=gen)]
        pred = model(rgb[idx], None if depth is None else depth[idx])
        loss = torch.nn.functional.mse_loss(pred, target[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step in config.save_at or step == config.steps:
            path = out if step == config.steps else snapshot_path(out, step)
            info = _write(model, path, step, loss.item(), ctx)
            model.train()
    return info


def _write(model, path: Path, step: int, loss: float, ctx: dict) -> dict:
    """Evaluate, save the weights and their sidecar; the sidecar's contents."""
    config, data, y = ctx["config"], ctx["data"], ctx["y"]
    wall = time.perf_counter() - ctx["t0"]
    model.eval()
    evaluation = _evaluate(
        model, ctx["rgb"], ctx["depth"], y, ctx["fit"], ctx["held"], data["step"]
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    _save(model, path, config)
    meta_file = Path(ctx["demos"]) / "meta.json"
    meta = json.loads(meta_file.read_text()) if meta_file.exists() else {}
    info = {
        "name": path.stem,
        "kind": config.kind,
        "label": LABEL,
        "labels": list(LABELS),
        "config": {**asdict(config), "save_at": list(config.save_at)},
        "checkpoint": {
            "step": step,
            "of_steps": config.steps,
            "fraction": round(step / config.steps, 3),
        },
        "fovy_deg": data["fovy_deg"],
        "image_size": list(data["rgb"].shape[1:3]),
        "data": {
            "directory": str(ctx["demos"]),
            "episodes": int(data["episodes"]),
            "frames": len(y),
            "seed": meta.get("seed"),
            "protocol": meta.get("protocol"),
            "task": meta.get("task"),
            "condition": meta.get("condition"),
            "policy": meta.get("policy"),
        },
        "train": {
            "wall_s": round(wall, 2),
            "final_loss": round(loss, 5),
            "parameters": sum(p.numel() for p in model.parameters()),
            **evaluation,
        },
        "size_bytes": path.stat().st_size,
        "sha256": sha256(path),
        "trained_with": command(ctx["demos"], path, config),
    }
    path.with_suffix(".json").write_text(json.dumps(info, indent=2) + "\n")
    return info


def command(demos, out: Path, config: TrainConfig) -> str:
    """The `evo0-eval sim train` line that reproduces this run (snapshots included)."""
    final = Path(out).with_name(
        Path(out).name.split("@")[0].removesuffix(".safetensors") + ".safetensors"
    )
    save = f" --save-at {','.join(map(str, config.save_at))}" if config.save_at else ""
    return (
        f"evo0-eval sim train {demos} --kind {config.kind} --steps {config.steps} "
        f"--seed {config.seed} --frame-stride {config.frame_stride}{save} --out {final}"
    )


def _evaluate(model, rgb, depth, y, fit, held, steps) -> dict:
    """Mean per-label absolute error in mm on held-out episodes' frames (all sampled, and
    step 0 only), and that of predicting the training mean (the baseline to beat)."""
    import torch

    rows = held if len(held) else fit
    with torch.no_grad():
        pred = model.predict(rgb[rows], None if depth is None else depth[rows])
    err = (pred - y[rows]).abs() * 1000
    base = (y[rows] - y[fit].mean(0)).abs() * 1000
    first = torch.as_tensor(steps[rows] == 0)

    def mm(t):
        return [round(float(e), 2) for e in t.mean(0)]

    return {
        "eval_on": "holdout" if len(held) else "train",
        "eval_frames": len(rows),
        "error_mm": mm(err),
        "mean_predictor_error_mm": mm(base),
        "step0_error_mm": mm(err[first]),
        "step0_mean_predictor_error_mm": mm(base[first]),
    }


def _save(model, out: Path, config: TrainConfig) -> None:
    from safetensors.torch import save_file

    tensors = {k: v.detach().contiguous() for k, v in model.state_dict().items()}
    save_file(
        tensors,
        str(out),
        metadata=file_metadata(config.kind, config.channels, config.d, model.fovy_deg),
    )


def file_metadata(kind: str, channels: int, d: int, fovy_deg: float) -> dict[str, str]:
    """One metadata key holding sorted JSON: safetensors writes several keys in hash-map
    order, which changes the file's bytes (and sha256) from run to run for equal weights."""
    return {
        "evo0_eval": json.dumps(
            {
                "kind": kind,
                "channels": channels,
                "d": d,
                "fovy_deg": float(fovy_deg),
                "label": LABEL,
            },
            sort_keys=True,
        )
    }


def parse_steps(text: str | None) -> tuple[int, ...]:
    """`600,800,920` -> (600, 800, 920); one clear line for anything else."""
    if not text:
        return ()
    try:
        return tuple(sorted({int(s) for s in text.split(",") if s.strip()}))
    except ValueError:
        raise UserError(
            f"--save-at takes optimiser steps like 600,800,920, not {text!r}", location="--save-at"
        ) from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m evo0_eval.policies.learned.train", description=__doc__.splitlines()[0]
    )
    p.add_argument("demos", type=Path)
    p.add_argument("--kind", default="vision-2d", choices=("vision-2d", "vision-fused"))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--steps", type=int, default=TrainConfig.steps)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frame-stride", type=int, default=TrainConfig.frame_stride)
    p.add_argument("--save-at", default="")
    a = p.parse_args(argv)
    try:
        info = train(
            a.demos,
            a.out,
            TrainConfig(
                kind=a.kind,
                steps=a.steps,
                seed=a.seed,
                frame_stride=a.frame_stride,
                save_at=parse_steps(a.save_at),
            ),
        )
    except UserError as exc:
        print(f"error: {exc}")
        return 1
    print(json.dumps(info["train"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
