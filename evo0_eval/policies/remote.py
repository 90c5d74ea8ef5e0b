"""Remote policies (`ws://HOST:PORT`, `wss://`) speaking openpi's websocket protocol.

π0 and Evo-0 run on GPU servers; openpi serves them as: connect, read the server's metadata
frame, then one binary msgpack request (the observation dict) and one reply (`actions`
shaped (horizon, dim), optional `server_timing`/`policy_timing`) per query; a text frame is a
server error. Every way the server can let a trial down (unreachable, slow, a text error, a
malformed, NaN or wrongly shaped reply) raises `PolicyError`, so the runner marks that trial
invalid and never counts it as a policy failure. A server that refuses our credentials is a
`UserError` instead: every trial would fail the same way, so `check()` reports it up front.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, Self
from urllib.parse import parse_qsl, urlsplit

import numpy as np

from evo0_eval.errors import UserError
from evo0_eval.policies import wire
from evo0_eval.policies.base import (
    ActionChunks,
    Observation,
    Policy,
    PolicyError,
    check_action,
    latency_summary,
)

if TYPE_CHECKING:  # websockets is imported where a connection is made
    from websockets.sync.client import ClientConnection


_pause = time.sleep  # the retry backoff (tests count the pauses instead of timing them)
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


def fit_image(image: np.ndarray, size: int | None) -> np.ndarray:
    """Resize to size×size keeping the aspect ratio, padding with black (openpi's resize_with_pad)."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"camera image must be HxWx3 uint8, got {image.shape} {image.dtype}")
    h, w = image.shape[:2]
    if size is None or (h, w) == (size, size):
        return np.ascontiguousarray(image)
    from PIL import Image

    scale = min(size / h, size / w)
    nh, nw = max(1, round(h * scale)), max(1, round(w * scale))
    # Image.BILINEAR: the name every Pillow has (the stubs know only Resampling.BILINEAR)
    resized = np.asarray(Image.fromarray(image).resize((nw, nh), Image.BILINEAR))  # type: ignore[attr-defined]
    out = np.zeros((size, size, 3), np.uint8)
    top, left = (size - nh) // 2, (size - nw) // 2
    out[top : top + nh, left : left + nw] = resized
    return out


def encode_observation(obs: Observation, opts: RemoteOptions, where: str) -> dict:
    """The request dict: images under their keys, the state split as arm part + gripper, the prompt."""
    request: dict = {}
    for camera, key in opts.image_keys.items():
        if camera not in obs.images:
            raise UserError(
                f"the remote policy needs camera {camera!r} but the observation has "
                f"{sorted(obs.images) or 'no images'}; set image_keys",
                where,
            )
        request[key] = fit_image(obs.images[camera], opts.image_size)
    state = np.asarray(obs.state, dtype=np.float32).reshape(-1)
    if state.size < 1:
        raise UserError("the observation has an empty state", where)
    if opts.joint_dim is not None and state.size - 1 != opts.joint_dim:
        raise UserError(
            f"state has {state.size - 1} arm values + gripper, the server expects "
            f"joint_dim={opts.joint_dim}",
            where,
        )
    if opts.joint_key:
        request[opts.joint_key] = state[:-1]
    if opts.gripper_key:
        request[opts.gripper_key] = state[-1:]
    request[opts.prompt_key] = obs.instruction
    if opts.test_double:
        request["privileged"] = obs.privileged
    return request


def failure_reason(exc: BaseException) -> str:
    """One short line for a connection failure."""
    import socket

    if isinstance(exc, ConnectionRefusedError):
        return "connection refused"
    if isinstance(exc, TimeoutError):
        return "timed out"
    if isinstance(exc, socket.gaierror):
        return "unknown host"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def frame_too_big(exc: BaseException) -> bool:
    """Did we close the connection because a frame exceeded `max_frame_mb` (close code 1009)?"""
    sent = getattr(exc, "sent", None)
    return getattr(sent, "code", None) == 1009


def error_line(text: str, limit: int = 200) -> str:
    """A server's error text (often a traceback) cut to its most telling line."""
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    line = lines[-1] if lines else "(empty error)"
    return line if len(line) <= limit else line[: limit - 3] + "..."


class RemotePolicy(Policy):
    """A policy served over websockets; one connection kept across trials, reopened if lost."""

    def __init__(self, uri: str, options: RemoteOptions | None = None):
        self.uri = (
            uri  # the binding stored with trials: client options in its #fragment, never a key
        )
        self.endpoint = uri.partition("#")[0]
        self.options = options or RemoteOptions()
        self.needs_images = bool(self.options.image_keys)
        self.is_test_double = self.options.test_double
        self.metadata: dict | None = None
        self.latencies_ms: list[float] = []  # this trial's queries; cleared by reset()
        self.all_latencies_ms: list[float] = []  # every query since construction
        self.server_timings: list[dict] = []  # this trial's server_timing/policy_timing
        self.episodes = 0  # reset() calls so far
        self._recv_left_s = self.options.recv_timeout_s  # this trial's receive budget
        self._chunks = ActionChunks(self.options.replan_steps)
        self._dim = self.options.action_dim
        self._ws: ClientConnection | None = None

    @classmethod
    def from_uri(cls, uri: str, **options: Any) -> Self:
        """`ws://HOST:PORT[/path][#option=value&...]`: options may ride in the fragment (which
        is never sent to the server), so a command-line binding records how it was driven."""
        parts = urlsplit(uri)
        if parts.scheme not in ("ws", "wss") or not parts.hostname:
            raise UserError(
                f"remote policy {uri!r} must look like ws://HOST:PORT or wss://HOST:PORT"
            )
        if parts.username or parts.password:
            raise UserError(
                f"remote policy {uri!r} carries credentials, which would be stored with every "
                "trial; put the key in an env var (option api_key_env) instead"
            )
        try:
            parts.port  # noqa: B018 - raises ValueError on a bad port
        except ValueError:
            raise UserError(f"remote policy {uri!r} has an invalid port") from None
        in_uri = dict(parse_qsl(parts.fragment, keep_blank_values=True))
        items = [item for item in parts.fragment.split("&") if item]
        if (
            not all("=" in item for item in items)
            or not all(in_uri)
            or len(in_uri) != len(items)
            or set(in_uri) & set(options)
        ):
            raise UserError(
                f"remote policy {uri!r}: the fragment must be #option=value&... and may not "
                "repeat an option given elsewhere"
            )
        return cls(uri, RemoteOptions.parse({**in_uri, **options}, uri))

    # -- connection ---------------------------------------------------------------

    def check(self) -> dict:
        """Connect and read the metadata before the campaign: auth problems → UserError now,
        an unreachable server → PolicyError (the caller decides whether to go on)."""
        self._ensure_connected()
        return dict(self.metadata or {})

    def _headers(self) -> dict | None:
        key = os.environ.get(self.options.api_key_env, "")
        return {"Authorization": f"Api-Key {key}"} if key else None

    def _auth_error(self, status: int) -> UserError:
        env = self.options.api_key_env
        if os.environ.get(env):
            return UserError(f"{self.endpoint} rejected the API key in ${env} (HTTP {status})")
        return UserError(
            f"{self.endpoint} demands an API key (HTTP {status}); set ${env} "
            "(or name another variable with the api_key_env option)"
        )

    def _connect_once(self):
        from websockets.sync.client import connect

        opts = self.options
        # A long-lived connection, closed by _drop(); entering it is what websockets >= 17.1
        # asks of connections not used in a `with` block (and a no-op before).
        ws = connect(
            self.endpoint,
            additional_headers=self._headers(),
            open_timeout=opts.connect_timeout_s,
            close_timeout=1.0,
            max_size=opts.max_frame_bytes,
            compression=None,
        ).__enter__()
        try:
            first = ws.recv(timeout=opts.timeout_s)
        except BaseException:
            ws.close()
            raise
        if isinstance(first, str):
            ws.close()
            raise PolicyError(
                f"{self.endpoint} sent an error instead of its metadata: {error_line(first)}"
            )
        metadata = self._decode(first, "metadata")
        if not isinstance(metadata, dict):
            ws.close()
            raise PolicyError(
                f"{self.endpoint} sent metadata of type {type(metadata).__name__}, expected a map"
            )
        return ws, metadata

    def _ensure_connected(self) -> None:
        """Open the connection with bounded retries and exponential backoff."""
        from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus
        from websockets.protocol import State

        if self._ws is not None and self._ws.state is State.OPEN:
            return
        self._drop()
        opts, last = self.options, None
        for attempt in range(opts.retries):
            if attempt:
                _pause(opts.backoff_s * 2 ** (attempt - 1))
            try:
                self._ws, self.metadata = self._connect_once()
                return
            except InvalidStatus as exc:
                status = exc.response.status_code
                if status in (401, 403):
                    raise self._auth_error(status) from None
                last = f"handshake refused with HTTP {status}"
            except (OSError, TimeoutError, InvalidHandshake, ConnectionClosed) as exc:
                if frame_too_big(exc):
                    raise self._oversize("its metadata") from None
                last = failure_reason(exc)
        tries = f"{opts.retries} tr{'y' if opts.retries == 1 else 'ies'}"
        raise PolicyError(f"cannot reach {self.endpoint}: {last} ({tries})")

    def _oversize(self, what: str) -> PolicyError:
        return PolicyError(
            f"{self.endpoint} sent {what} in a frame over max_frame_mb="
            f"{self.options.max_frame_mb:g} (raise it in the URI: #max_frame_mb=...)"
        )

    def _drop(self) -> None:
        """Forget the connection (after an error its next frame cannot be trusted)."""
        ws, self._ws = self._ws, None
        if ws is not None:
            try:
                ws.close()
            except Exception:  # noqa: BLE001 - already broken; closing is best effort
                pass

    def _decode(self, frame: bytes, what: str):
        try:
            return wire.unpackb(frame)
        except wire.WireError as exc:
            self._drop()
            raise PolicyError(f"{self.endpoint} sent malformed {what}: {exc}") from None

    # -- queries ------------------------------------------------------------------

    def _query(self, obs: Observation) -> np.ndarray:
        """One round trip: observation out, validated (horizon, dim) chunk back."""
        from websockets.exceptions import ConnectionClosed

        request = encode_observation(obs, self.options, self.endpoint)
        if self.options.test_double:  # a served double keeps a plan per episode
            request["episode"] = self.episodes
        frame = wire.packb(request)
        if self._recv_left_s <= 0:
            raise self._budget_spent()
        self._ensure_connected()
        assert self._ws is not None  # _ensure_connected connects or raises
        wait_s = min(self.options.timeout_s, self._recv_left_s)
        start = time.perf_counter()
        try:
            self._ws.send(frame)
            reply = self._ws.recv(timeout=wait_s)
        except TimeoutError:
            self._drop()
            if wait_s < self.options.timeout_s:
                raise self._budget_spent() from None
            raise PolicyError(
                f"{self.endpoint} did not answer within {self.options.timeout_s:g} s"
            ) from None
        except (ConnectionClosed, OSError) as exc:
            self._drop()
            if frame_too_big(exc):
                raise self._oversize("a reply") from None
            raise PolicyError(
                f"{self.endpoint} dropped the connection mid-session ({failure_reason(exc)})"
            ) from None
        finally:
            self._recv_left_s -= time.perf_counter() - start
        if isinstance(reply, str):
            self._drop()
            raise PolicyError(f"{self.endpoint} reported an error: {error_line(reply)}")
        message = self._decode(reply, "a reply")
        elapsed = (time.perf_counter() - start) * 1000.0
        self.latencies_ms.append(elapsed)
        self.all_latencies_ms.append(elapsed)
        return self._actions(message)

    def _budget_spent(self) -> PolicyError:
        return PolicyError(
            f"{self.endpoint}: this trial spent its recv_timeout_s="
            f"{self.options.recv_timeout_s:g} s waiting for replies"
        )

    def _actions(self, message) -> np.ndarray:
        if not isinstance(message, dict) or "actions" not in message:
            keys = (
                sorted(map(str, message)) if isinstance(message, dict) else type(message).__name__
            )
            raise PolicyError(f"{self.endpoint} reply has no 'actions' (got {keys})")
        actions = message["actions"]
        if not isinstance(actions, np.ndarray) or actions.dtype.kind not in "fiu":
            raise PolicyError(f"{self.endpoint} reply 'actions' is not a numeric array")
        if actions.ndim != 2 or 0 in actions.shape:
            raise PolicyError(
                f"{self.endpoint} reply 'actions' has shape {actions.shape}, expected (horizon, dim)"
            )
        if self._dim is not None and actions.shape[1] != self._dim:
            raise PolicyError(
                f"{self.endpoint} reply 'actions' has {actions.shape[1]} columns, expected {self._dim}"
            )
        if not np.all(np.isfinite(actions)):
            raise PolicyError(f"{self.endpoint} reply 'actions' contains NaN or inf")
        self._dim = actions.shape[1]
        timing = {
            k: message[k]
            for k in ("server_timing", "policy_timing")
            if isinstance(message.get(k), dict)
        }
        if timing:
            self.server_timings.append(timing)
        return actions.astype(np.float64)

    def reset(self, task: str, instruction: str) -> None:
        self._chunks.clear()
        self.latencies_ms = []
        self.server_timings = []
        self.episodes += 1
        self._recv_left_s = self.options.recv_timeout_s

    def act(self, observation: Observation) -> np.ndarray:
        """Next row of the current chunk; a new query when the open-loop steps are used up."""
        if not self._chunks:
            self._chunks.push(self._query(observation))
        # _dim is set by the first reply (_query ran above), if not by the options
        return check_action(self._chunks.pop(), self._dim)  # type: ignore[arg-type]

    def latency_summary(self) -> dict:
        """This trial's call count and latency p50/p95, for the outcome's `extra`."""
        return latency_summary(self.latencies_ms)

    def close(self) -> None:
        self._drop()
