"""`learned:NAME` policies: a small sim-trained perception model plus a scripted controller.

`learned:vision-2d` and `learned:vision-fused` are the checkpoints shipped under
`evo0_eval/data/checkpoints/`, with the intermediate snapshots of the fused model's training
run as `learned:vision-fused@900` ... (60/80/92 % of its 1500 steps, the paper's 15k/20k/23k
of 25k); `learned:/path/to/model.safetensors` loads one you trained (`evo0-eval sim train`).
The sidecar JSON next to the weights must carry their sha256: a mismatch is refused, so a
report never names a checkpoint it did not run.

Closed loop, re-perceiving every `replan_steps` control steps (URI fragment
`learned:vision-fused#replan_steps=15`, which is how a sweep binds its variants; default
DEFAULT_REPLAN_STEPS): at each look the model regresses, from the base camera (and, for the
fused model, its depth), the pick object's current position, its grasp height and the place
target; the controller (`controller.ReplanningController`) drives the gripper toward the
latest *predicted* poses in between. No true pose is ever read (`is_test_double` is False, so
the env gives it no privileged data). Between looks it asks for no images
(`needs_images` is False), so those steps cost what the oracle's do.
"""

from __future__ import annotations

import json
from pathlib import Path
from urllib.parse import parse_qsl

import numpy as np

from evo0_eval.errors import UserError
from evo0_eval.policies.base import Observation, Policy, PolicyError

CHECKPOINTS = Path(__file__).resolve().parents[2] / "data" / "checkpoints"
DEFAULT_REPLAN_STEPS = 20  # the middle of the paper's executed-horizon sweep (15..25)
OPTIONS = ("replan_steps",)


def builtin_names() -> list[str]:
    """Every shipped checkpoint: the two models and the fused model's snapshots."""
    return sorted(p.stem for p in CHECKPOINTS.glob("*.safetensors"))


def parse_uri(uri: str) -> tuple[str, dict]:
    """`learned:NAME[#replan_steps=N]` -> (NAME, options); one clear line for a bad option."""
    name, _, fragment = uri.partition(":")[2].partition("#")
    options = {}
    for key, value in parse_qsl(fragment, keep_blank_values=True):
        if key not in OPTIONS:
            raise UserError(
                f"learned policies have no option {key!r} (options: {', '.join(OPTIONS)})",
                location=uri,
            )
        try:
            options[key] = int(value)
        except ValueError:
            options[key] = 0
        if options[key] < 1:
            raise UserError(f"{key} must be a whole number >= 1, not {value!r}", location=uri)
    return name, options


def checkpoint_path(uri: str) -> Path:
    name = parse_uri(uri)[0]
    names = builtin_names()
    if name in names:
        return CHECKPOINTS / f"{name}.safetensors"
    if name.endswith(".safetensors"):
        return Path(name).expanduser()
    from evo0_eval.suggest import did_you_mean

    raise UserError(
        f"unknown learned policy {name!r}{did_you_mean(name, names)}; builtin: "
        f"{', '.join(names)}, or learned:PATH.safetensors",
        location=uri,
    )


def load_model(path: Path):
    """(model, sidecar info); refuses a missing file or a sha256 other than the sidecar's."""
    import torch
    from safetensors.torch import load_file

    from evo0_eval.policies.learned.model import PoseNet
    from evo0_eval.policies.learned.train import sha256

    side = path.with_suffix(".json")
    if not path.is_file() or not side.is_file():
        raise UserError(
            f"checkpoint {path} or its sidecar {side.name} is missing", location=str(path)
        )
    info = json.loads(side.read_text())
    if info.get("sha256") != sha256(path):
        raise UserError(
            f"checkpoint {path.name} does not match the sha256 in {side.name}", location=str(path)
        )
    torch.set_num_threads(1)  # one small forward per look
    cfg = info["config"]
    model = PoseNet(cfg["kind"], cfg["channels"], cfg["d"], info["fovy_deg"])
    model.load_state_dict(load_file(str(path)))
    model.eval()
    return model, info


def make_learned(uri: str, **_options) -> Policy:
    return LearnedPolicy(uri)


def resize(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Nearest-pixel resize (what a policy given another `image_size` must do first)."""
    h, w = img.shape[:2]
    if (h, w) == tuple(size):
        return img
    rows = (np.arange(size[0]) * h / size[0] + h / size[0] / 2).astype(int)
    cols = (np.arange(size[1]) * w / size[1] + w / size[1] / 2).astype(int)
    return img[rows][:, cols]


class LearnedPolicy(Policy):
    needs_images = True  # class level: the runner renders for this policy; per step see act()
    is_test_double = False
    label_note = "sim-trained, not Evo-0 or pi0"

    def __init__(self, uri: str):
        from evo0_eval.policies.learned.controller import ReplanningController

        self.uri = uri
        self.replan_steps = parse_uri(uri)[1].get("replan_steps", DEFAULT_REPLAN_STEPS)
        self.model, self.info = load_model(checkpoint_path(uri))
        self.kind = self.info["kind"]
        self.depth_cameras = ("base",) if self.kind == "vision-fused" else ()
        self.size = tuple(self.info["image_size"])
        self._controller = ReplanningController(uri)
        self.reset("", "")

    def reset(self, task: str, instruction: str) -> None:
        self._controller.reset(task, instruction)
        self._poses: dict | None = None
        self._tick, self.looks = 0, 0
        self.needs_images = True  # the first step is a look

    def perceive(self, observation: Observation) -> np.ndarray:
        """The model's 7 numbers (metres) for this observation."""
        import torch

        from evo0_eval.policies.learned.model import to_tensors

        if "base" not in observation.images:
            raise PolicyError(
                "learned policies need the base camera image at each look "
                f"(every {self.replan_steps} steps)"
            )
        rgb = resize(np.asarray(observation.images["base"]), self.size)[None]
        depth = None
        if self.kind == "vision-fused":
            if "base_depth" not in observation.images:
                raise PolicyError("vision-fused needs the base depth image (images['base_depth'])")
            depth = resize(np.asarray(observation.images["base_depth"]), self.size)[None]
        x, d = to_tensors(rgb, depth)
        with torch.no_grad():
            out = self.model.predict(x, d)[0].numpy().astype(float)
        if not np.all(np.isfinite(out)):
            raise PolicyError("the model predicted a non-finite pose")
        return out

    def act(self, observation: Observation) -> np.ndarray:
        """Look at steps 0, k, 2k, ... (k = replan_steps), servo toward the latest poses in
        between; `needs_images` tells the env whether the *next* step is a look."""
        if self._tick % self.replan_steps == 0:
            p = self.perceive(observation)
            self._poses = {
                "episode_seed": 0,
                "camera": {"pos": [0.0, -1.0, 1.0]},
                "pick": {"pos": p[:3].tolist(), "grasp_z": float(p[3])},
                "place": {"pos": p[4:7].tolist()},
            }
            self._controller.replan(self._poses)
            self.looks += 1
        self._tick += 1
        self.needs_images = self._tick % self.replan_steps == 0
        return self._controller.act(
            Observation({}, observation.state, observation.instruction, privileged=self._poses)
        )
