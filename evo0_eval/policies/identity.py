"""Who is serving: a stable fingerprint of a policy server's metadata frame.

openpi's server sends one metadata frame when a client connects (whatever `metadata` dict
its `WebsocketPolicyServer` was given: the train config's name, action horizon, normalisation
statistics, ...). Two processes serving the same checkpoint with the same config send the
same frame; a server restarted on another checkpoint or config almost always sends another.
A campaign whose server was swapped halfway compares two policies under one name, so the
router and the remote client fingerprint every metadata frame they read (at the first
connect and at every reconnect) and `service.identity` compares it with the campaign's
first.

The fingerprint is the sha256 of a canonical form of the decoded frame, not of its bytes:
msgpack writes a dict in the server's insertion order, and an equal map must hash equal.
A server that names its checkpoint's own hash under one of `CHECKPOINT_KEYS` has that
recorded beside it. Both are stored only; while a campaign is blinded no view shows them
(a binding's fingerprint next to its trials would name the policy).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

# Metadata keys a server may use for its checkpoint's own hash (the first present wins).
CHECKPOINT_KEYS = (
    "checkpoint_sha256",
    "checkpoint_hash",
    "checkpoint_id",
    "ckpt_sha256",
    "ckpt_hash",
    "model_sha256",
    "model_hash",
)
CHECKPOINT_MAX = 200  # characters of a server-given checkpoint hash kept
SHORT = 12  # hex digits shown where a fingerprint is named (once revealed)


@dataclass(frozen=True)
class ServerIdentity:
    """One metadata frame's fingerprint (sha256 hex) and its server-given checkpoint hash."""

    fingerprint: str
    checkpoint: str | None = None

    @property
    def short(self) -> str:
        return self.fingerprint[:SHORT]

    def to_dict(self) -> dict[str, Any]:
        return {"fingerprint": self.fingerprint, "checkpoint": self.checkpoint}


def identify(metadata: Any) -> ServerIdentity:
    """The identity of a decoded metadata frame (any msgpack value; openpi sends a map)."""
    text = json.dumps(_canonical(metadata), sort_keys=True, separators=(",", ":"))
    return ServerIdentity(hashlib.sha256(text.encode()).hexdigest(), checkpoint_of(metadata))


def checkpoint_of(metadata: Any) -> str | None:
    """The checkpoint hash the server names, if it names one under CHECKPOINT_KEYS."""
    if not isinstance(metadata, dict):
        return None
    for key in CHECKPOINT_KEYS:
        value = metadata.get(key)
        if isinstance(value, bytes):
            value = value.hex()
        if isinstance(value, str | int) and not isinstance(value, bool) and str(value).strip():
            return str(value).strip()[:CHECKPOINT_MAX]
    return None


def _canonical(value: Any) -> Any:
    """A JSON value that is equal exactly when the decoded values are: map keys as typed
    text (sorted by json.dumps), arrays by dtype, shape and a hash of their bytes, floats
    by their exact hex form (NaN and inf included)."""
    if isinstance(value, dict):
        return {f"{type(k).__name__}:{k!r}": _canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        data = np.ascontiguousarray(value)
        digest = hashlib.sha256(data.tobytes()).hexdigest()
        return {"ndarray": [data.dtype.str, list(data.shape), digest]}
    if isinstance(value, np.generic):
        return _canonical(value.item())
    if isinstance(value, bytes):
        return {"bytes": hashlib.sha256(value).hexdigest()}
    if isinstance(value, float):
        return {"float": value.hex() if math.isfinite(value) else repr(value)}
    if value is None or isinstance(value, bool | int | str):
        return value
    return {type(value).__name__: repr(value)}
