"""How evo0-eval talks to one openpi websocket server (`RemoteOptions`): timeouts, retries,
frame limits, the observation's keys; given in Python or as command-line strings (a URI's
fragment), converted and checked here with one located line per mistake."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

from evo0_eval.errors import UserError

DROID_IMAGE_KEYS = {
    "base": "observation/exterior_image_1_left",
    "wrist": "observation/wrist_image_left",
}


@dataclass(frozen=True)
class RemoteOptions:
    """How to talk to one server. Defaults follow openpi's DROID example client."""

    replan_steps: int | None = 5  # rows executed open-loop per chunk (None: the whole chunk)
    action_dim: int | None = None  # the env's action width; replies must match it
    timeout_s: float = 30.0  # per reply (metadata frame included)
    connect_timeout_s: float = 10.0  # per handshake
    # Largest frame accepted: a reply carries an action chunk (kB) and a request two 224x224x3
    # images (~300 kB), so 16 MB is ample; websockets refuses a bigger frame from its header,
    # before buffering it, which is what keeps a hostile server from exhausting memory.
    max_frame_mb: float = 16.0
    recv_timeout_s: float = 600.0  # total time one trial may spend waiting for replies
    retries: int = 3  # connection attempts before the trial is given up as invalid
    backoff_s: float = 0.5  # pause before the 2nd attempt, doubled for each later one
    api_key_env: str = "EVO0_EVAL_API_KEY"  # env var holding the key; the key is never stored
    image_keys: Mapping[str, str] = field(default_factory=lambda: dict(DROID_IMAGE_KEYS))
    joint_key: str = "observation/joint_position"  # state[:-1]; "" leaves it out
    gripper_key: str = "observation/gripper_position"  # state[-1:]; "" leaves it out
    prompt_key: str = "prompt"
    image_size: int | None = 224  # square side images are resized (with padding) to
    joint_dim: int | None = None  # if set, the state's arm part must have this length
    test_double: bool = False  # the server is a scripted double: send true poses + episode no.

    @classmethod
    def parse(cls, options: Mapping, where: str) -> RemoteOptions:
        """Options from Python or the command line (strings are converted); unknown → UserError."""
        from evo0_eval.suggest import did_you_mean

        known = {f.name: f for f in fields(cls)}
        values = {}
        for name, value in options.items():
            if name not in known:
                raise UserError(
                    f"unknown option {name!r} for a remote policy{did_you_mean(name, known)}; "
                    f"known: {', '.join(known)}",
                    where,
                )
            values[name] = _convert(name, value, cls.__dataclass_fields__[name].default, where)
        opts = cls(**values)
        opts._validate(where)
        return opts

    def _validate(self, where: str) -> None:
        for name in sorted(_NULLABLE):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise UserError(f"option {name} must be >= 1, got {value}", where)
        if self.retries < 1:
            raise UserError(f"option retries must be >= 1, got {self.retries}", where)
        if (
            min(self.timeout_s, self.connect_timeout_s, self.recv_timeout_s) <= 0
            or self.backoff_s < 0
        ):
            raise UserError("timeouts must be > 0 and backoff_s >= 0", where)
        if not 0.001 <= self.max_frame_mb <= 4096:
            raise UserError(
                f"option max_frame_mb must be between 0.001 and 4096, got {self.max_frame_mb:g}",
                where,
            )

    @property
    def max_frame_bytes(self) -> int:
        return int(self.max_frame_mb * 2**20)


_BOOLS = {"1": True, "true": True, "yes": True, "0": False, "false": False, "no": False}
_NULLABLE = {"replan_steps", "action_dim", "image_size", "joint_dim"}


def _convert(name: str, value, default, where: str):
    """Command-line strings to the option's type; `image_keys` also takes "base=KEY,wrist=KEY"."""
    if name == "image_keys":
        if isinstance(value, str):
            pairs = [p.partition("=") for p in value.split(",") if p.strip()]
            if any(not sep or not cam.strip() or not key.strip() for cam, sep, key in pairs):
                raise UserError(
                    f"image_keys must look like base=KEY,wrist=KEY, got {value!r}", where
                )
            return {cam.strip(): key.strip() for cam, _, key in pairs}
        return dict(value)
    if not isinstance(value, str) or isinstance(default, str):
        return value
    if isinstance(default, bool):
        if value.strip().lower() not in _BOOLS:
            raise UserError(f"option {name} must be true or false, got {value!r}", where)
        return _BOOLS[value.strip().lower()]
    if value.lower() in ("none", "") and name in _NULLABLE:
        return None
    kind = float if isinstance(default, float) else int
    try:
        return kind(value)
    except ValueError:
        raise UserError(
            f"option {name} must be {'a number' if kind is float else 'an integer'}, got {value!r}",
            where,
        ) from None
