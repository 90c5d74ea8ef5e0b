"""Train a perception model on recorded demos (step-0 frames of the base condition) on CPU.

    python -m evo0_eval.policies.learned.train DEMOS_DIR --kind vision-fused --out ckpt.safetensors
    evo0-eval sim train DEMOS_DIR --kind vision-fused --out ckpt.safetensors

Writes the weights as safetensors (config and normalisation inside) and a sidecar
`<name>.json`: training config, data seed and directory, held-out error against a trivial
mean predictor, wall time, size and the sha256 the loader checks.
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
    threads: int = 1  # 2 spin-wait badly on a loaded 2-core machine


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _split(n: int, holdout: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    order = rng.permutation(n)
    k = int(round(n * holdout)) if n >= 8 else 0
    return order[k:], order[:k]


def train(demos: Path, out: Path, config: TrainConfig = TrainConfig()) -> dict:
    """Fit, save and describe one model; returns the sidecar's contents."""
    import torch

    from evo0_eval.backends.sim.demos import LABELS, load_first_frames
    from evo0_eval.policies.learned.model import PoseNet, to_tensors

    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    data = load_first_frames(demos)
    meta = json.loads((Path(demos) / "meta.json").read_text()) if (Path(demos) / "meta.json").exists() else {}
    fit, held = _split(len(data["labels"]), config.holdout, rng)
    rgb, depth = to_tensors(data["rgb"], data["depth"])
    y = torch.as_tensor(data["labels"])
    model = PoseNet(config.kind, config.channels, config.d, data["fovy_deg"])
    model.label_mean[:] = y[fit].mean(0)
    model.label_std[:] = y[fit].std(0).clamp(min=1e-3)
    target = (y - model.label_mean) / model.label_std
    uses_depth = config.kind == "vision-fused"
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, config.steps)
    t0, loss = time.perf_counter(), torch.tensor(float("nan"))
    gen = torch.Generator().manual_seed(config.seed)
    fit_t = torch.as_tensor(fit)
    for _ in range(config.steps):
        idx = fit_t[torch.randint(len(fit_t), (min(config.batch, len(fit_t)),), generator=gen)]
        pred = model(rgb[idx], depth[idx] if uses_depth else None)
        loss = torch.nn.functional.mse_loss(pred, target[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    wall = time.perf_counter() - t0
    model.eval()
    evaluation = _evaluate(model, rgb, depth if uses_depth else None, y, fit, held)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _save(model, out, config)
    info = {"name": out.stem, "kind": config.kind, "label": LABEL, "labels": list(LABELS),
            "config": asdict(config), "fovy_deg": data["fovy_deg"],
            "image_size": list(data["rgb"].shape[1:3]),
            "data": {"directory": str(demos), "episodes": int(len(y)),
                     "seed": meta.get("seed"), "protocol": meta.get("protocol"),
                     "task": meta.get("task"), "condition": meta.get("condition"),
                     "policy": meta.get("policy")},
            "train": {"wall_s": round(wall, 2), "final_loss": round(loss.item(), 5),
                      "parameters": sum(p.numel() for p in model.parameters()), **evaluation},
            "size_bytes": out.stat().st_size, "sha256": sha256(out)}
    out.with_suffix(".json").write_text(json.dumps(info, indent=2) + "\n")
    return info


def _evaluate(model, rgb, depth, y, fit, held) -> dict:
    """Mean per-label absolute error in mm on held-out episodes, and that of predicting the
    training mean (the trivial baseline the model must beat)."""
    import torch

    rows = held if len(held) else fit
    with torch.no_grad():
        pred = model.predict(rgb[rows], None if depth is None else depth[rows])
    err = (pred - y[rows]).abs().mean(0) * 1000
    base = (y[rows] - y[fit].mean(0)).abs().mean(0) * 1000
    return {"eval_on": "holdout" if len(held) else "train", "eval_episodes": int(len(rows)),
            "error_mm": [round(float(e), 2) for e in err],
            "mean_predictor_error_mm": [round(float(e), 2) for e in base]}


def _save(model, out: Path, config: TrainConfig) -> None:
    from safetensors.torch import save_file

    tensors = {k: v.detach().contiguous() for k, v in model.state_dict().items()}
    meta = {"kind": config.kind, "channels": str(config.channels), "d": str(config.d),
            "fovy_deg": repr(model.fovy_deg), "label": LABEL}
    save_file(tensors, str(out), metadata=meta)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evo0_eval.policies.learned.train",
                                description=__doc__.splitlines()[0])
    p.add_argument("demos", type=Path)
    p.add_argument("--kind", default="vision-2d", choices=("vision-2d", "vision-fused"))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--steps", type=int, default=TrainConfig.steps)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    try:
        info = train(a.demos, a.out, TrainConfig(kind=a.kind, steps=a.steps, seed=a.seed))
    except UserError as exc:
        print(f"error: {exc}")
        return 1
    print(json.dumps(info["train"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
