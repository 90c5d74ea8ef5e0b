"""Local torch policies: `torch:CHECKPOINT` plus a module factory named on the command line.

`--policy evo0=torch:ckpt.safetensors --factory pkg.mod:make --device cuda`. The factory is
only ever taken from the command line (or Python), never from a protocol file, so reading a
protocol cannot import code. It builds an `nn.Module`; the checkpoint (`.safetensors`, or a
`.pt`/`.pth`/`.bin` state dict read with `weights_only=True`) must match it exactly, and a
mismatch names the missing, unexpected and mis-shaped tensors.

Module contract: `module(images, state, instructions)` with `images` a float tensor
(1, N, 3, H, W) in [0, 1], cameras in the order of the module's `cameras` attribute (default
`("base", "wrist")`; empty → `images` is None), `state` (1, S) float32 and `instructions` a
list of one str; it returns (1, horizon, dim), (horizon, dim) or (dim,). torch is imported
only when such a policy is built, so it stays an optional extra.
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path
from typing import Any

import numpy as np

from evo0_eval.errors import UserError
from evo0_eval.policies.base import (
    ActionChunks,
    Observation,
    Policy,
    PolicyError,
    check_action,
    latency_summary,
)

DEFAULT_CAMERAS = ("base", "wrist")
STATE_DICT_SUFFIXES = (".pt", ".pth", ".bin")


def resolve_factory(spec: str | None):
    """`pkg.module:function` → the callable; any mistake is a one-line UserError."""
    if not spec:
        raise UserError("torch policies need a module factory: --factory pkg.module:function")
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise UserError(f"factory {spec!r} must look like pkg.module:function")
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise UserError(f"cannot import factory module {module_name!r}: {exc}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise UserError(f"factory module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise UserError(f"factory {spec!r} is not callable")
    return obj


def parse_factory_kwargs(text) -> dict:
    """`"action_dim=8,horizon=10"` (YAML scalars) or a dict → keyword arguments for the factory."""
    if text is None or isinstance(text, dict):
        return dict(text or {})
    import yaml

    kwargs = {}
    for item in filter(None, (p.strip() for p in _split_top_level(str(text)))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise UserError(f"factory arguments must look like name=value,name=value, got {item!r}")
        try:
            kwargs[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise UserError(
                f"factory argument {key.strip()}: cannot read value {value.strip()!r}"
            ) from None
    return kwargs


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets, so `cameras=[base, wrist]` stays one argument."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch in "[{") - (ch in "]}")
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return parts + [text[start:]]


def pick_device(name: str):
    """`cpu`, `cuda` or `cuda:N`; CUDA that is not there is a UserError, not a crash mid-run."""
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise UserError(f"unknown torch device {name!r} (use cpu or cuda)") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise UserError(
                f"--device {name}: CUDA is not available here (torch {torch.__version__}); use --device cpu"
            )
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise UserError(
                f"--device {name}: only {torch.cuda.device_count()} CUDA device(s) here"
            )
    elif device.type != "cpu":
        raise UserError(f"unsupported torch device {name!r} (use cpu or cuda)")
    return device


def read_checkpoint(path: Path) -> dict:
    """A flat name → tensor mapping from a .safetensors file or a torch state dict."""
    import torch

    if not path.is_file():
        raise UserError(f"checkpoint {str(path)!r} does not exist")
    state: Any  # whatever the file holds, checked below
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path), device="cpu")
        elif path.suffix in STATE_DICT_SUFFIXES:
            state = torch.load(path, map_location="cpu", weights_only=True)
        else:
            raise UserError(
                f"checkpoint {path.name!r} must be .safetensors or a state dict "
                f"({', '.join(STATE_DICT_SUFFIXES)})"
            )
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - any unreadable file is one clear line
        raise UserError(
            f"cannot read checkpoint {str(path)!r}: {type(exc).__name__}: {exc}"
        ) from None
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise UserError(f"checkpoint {str(path)!r} is not a state dict of tensors")
    return state


def _listing(names: list[str], limit: int = 8) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", … ({len(names) - limit} more)" if len(names) > limit else "")


def load_into(module, state: dict, where: str) -> None:
    """Load `state` into `module` strictly; a mismatch names every kind of offending tensor."""
    expected = module.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    misshaped = sorted(
        f"{k} {tuple(state[k].shape)} vs {tuple(expected[k].shape)}"
        for k in set(state) & set(expected)
        if state[k].shape != expected[k].shape
    )
    problems = [
        f"{label} {len(names)}: {_listing(names)}"
        for label, names in (
            ("missing", missing),
            ("unexpected", unexpected),
            ("mis-shaped (checkpoint vs module)", misshaped),
        )
        if names
    ]
    if problems:
        raise UserError(
            "checkpoint does not match the factory's module: " + "; ".join(problems), where
        )
    module.load_state_dict(state, strict=True)


def _optional_int(name: str, value) -> int | None:
    """Command-line strings ("5", "none") to an int >= 1 or None."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("", "none")):
        return None
    try:
        number = int(value)
    except (TypeError, ValueError):
        raise UserError(f"option {name} must be an integer, got {value!r}") from None
    if number < 1:
        raise UserError(f"option {name} must be >= 1, got {number}")
    return number


class TorchPolicy(Policy):
    """A checkpointed torch module run in-process; chunks buffered like a remote policy's."""

    def __init__(
        self, uri: str, module, device, replan_steps: int | None = 5, action_dim: int | None = None
    ):
        self.uri = uri
        self.module = module.to(device).eval()
        self.device = device
        self.cameras = tuple(getattr(module, "cameras", DEFAULT_CAMERAS))
        self.needs_images = bool(self.cameras)
        self.latencies_ms: list[float] = []
        self._chunks = ActionChunks(replan_steps)
        self._dim = action_dim

    @classmethod
    def from_uri(
        cls,
        uri: str,
        factory: str | None = None,
        device: str = "cpu",
        replan_steps: int | None = 5,
        action_dim: int | None = None,
        factory_kwargs=None,
    ) -> TorchPolicy:
        scheme, _, path = uri.partition(":")
        if scheme != "torch" or not path:
            raise UserError(f"torch policy {uri!r} must look like torch:CHECKPOINT")
        make = resolve_factory(factory)
        dev = pick_device(device)
        state = read_checkpoint(Path(path))
        try:
            module = make(**parse_factory_kwargs(factory_kwargs))
        except TypeError as exc:
            raise UserError(f"factory {factory!r} rejected its arguments: {exc}") from None
        import torch

        if not isinstance(module, torch.nn.Module):
            raise UserError(
                f"factory {factory!r} returned {type(module).__name__}, not a torch.nn.Module"
            )
        load_into(module, state, path)
        return cls(
            uri,
            module,
            dev,
            replan_steps=_optional_int("replan_steps", replan_steps),
            action_dim=_optional_int("action_dim", action_dim),
        )

    def _inputs(self, obs: Observation):
        import torch

        images = None
        if self.cameras:
            missing = [c for c in self.cameras if c not in obs.images]
            if missing:
                raise UserError(
                    f"{self.uri} needs camera(s) {missing}; the observation has {sorted(obs.images)}"
                )
            views = [
                torch.from_numpy(np.ascontiguousarray(obs.images[c])).permute(2, 0, 1)
                for c in self.cameras
            ]
            size = views[0].shape[-2:]
            views = [
                v
                if v.shape[-2:] == size
                else torch.nn.functional.interpolate(
                    v[None].float(), size=tuple(size), mode="bilinear", align_corners=False
                )[0]
                for v in views
            ]
            images = (torch.stack([v.float() for v in views])[None] / 255.0).to(self.device)
        state = torch.as_tensor(
            np.asarray(obs.state, np.float32).reshape(1, -1), device=self.device
        )
        return images, state, [obs.instruction]

    def _chunk(self, obs: Observation) -> np.ndarray:
        import torch

        start = time.perf_counter()
        try:
            with torch.inference_mode():
                out = self.module(*self._inputs(obs))
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 - a model crash invalidates the trial
            line = (str(exc).strip().splitlines() or [""])[0][:200]
            raise PolicyError(f"{self.uri} module raised {type(exc).__name__}: {line}") from None
        self.latencies_ms.append((time.perf_counter() - start) * 1000.0)
        if not isinstance(out, torch.Tensor):
            raise PolicyError(f"{self.uri} module returned {type(out).__name__}, not a tensor")
        chunk = out.detach().float().cpu().numpy()
        chunk = chunk[0] if chunk.ndim == 3 and chunk.shape[0] == 1 else chunk
        chunk = chunk[None] if chunk.ndim == 1 else chunk
        if chunk.ndim != 2 or 0 in chunk.shape:
            raise PolicyError(
                f"{self.uri} module returned shape {tuple(out.shape)}, expected (1, horizon, dim)"
            )
        if not np.all(np.isfinite(chunk)):
            raise PolicyError(f"{self.uri} module returned NaN or inf actions")
        return chunk

    def reset(self, task: str, instruction: str) -> None:
        self._chunks.clear()
        self.latencies_ms = []

    def latency_summary(self) -> dict:
        """This trial's call count and latency p50/p95, for the outcome's `extra`."""
        return latency_summary(self.latencies_ms)

    def act(self, observation: Observation) -> np.ndarray:
        if not self._chunks:
            self._chunks.push(self._chunk(observation))
        row = self._chunks.pop()
        return check_action(row, self._dim if self._dim is not None else row.shape[0])
