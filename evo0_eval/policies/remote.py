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
from collections.abc import Callable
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
from evo0_eval.policies.identity import ServerIdentity, identify
from evo0_eval.policies.remote_frames import (
    encode_observation,
    error_line,
    failure_reason,
    fit_image,
    frame_too_big,
)
from evo0_eval.policies.remote_options import DROID_IMAGE_KEYS, RemoteOptions

if TYPE_CHECKING:  # websockets is imported where a connection is made
    from websockets.sync.client import ClientConnection


_pause = time.sleep  # the retry backoff (tests count the pauses instead of timing them)
__all__ = [
    "DROID_IMAGE_KEYS",
    "RemoteOptions",
    "RemotePolicy",
    "encode_observation",
    "error_line",
    "failure_reason",
    "fit_image",
    "frame_too_big",
]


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
        # The server's metadata fingerprint (policies.identity): `identity` the open
        # connection's, `seen` one per connect since reset(), `on_identity` may refuse one.
        self.identity: ServerIdentity | None = None
        self.server_identities: list[ServerIdentity] = []
        self.on_identity: Callable[[ServerIdentity], None] | None = None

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
                self._identified()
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

    def _identified(self) -> None:
        """Fingerprint the metadata just read; a refused identity drops the connection."""
        self.identity = identify(self.metadata)
        self.server_identities.append(self.identity)
        if self.on_identity is not None:
            try:
                self.on_identity(self.identity)
            except BaseException:
                self._drop()
                raise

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
        self.server_identities = []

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
