"""One policy server as the router sees it: request frames forwarded as they came, replies
checked and re-packed before they go to the robot.

The connection handling (handshake and metadata frame, API key, bounded retries, frame-size
limit) is `RemotePolicy`'s; what differs is that the robot's frame is sent untouched (no
decode, no re-encode: two camera images stay one memcpy) and that the reply is cut down to
what openpi's client documents and every policy shares: `actions`, as float32. A server's
other keys (a `model` name, `server_timing` / `policy_timing`, whose `host` or magnitudes
tell one server from another) never reach the robot. Every failure becomes a `RouteFault`
whose `reason` is one of a few fixed texts, the same for every policy: it reaches the
operator's screen, the robot and the trial's invalid reason, so it may carry neither the
server's own words nor its per-policy options (`within 2 s` against `5 s` would unblind the
trial); the full text is the fault's `detail`, shown only after unblinding.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from evo0_eval.errors import UserError
from evo0_eval.policies import wire
from evo0_eval.policies.base import PolicyError
from evo0_eval.policies.remote import RemotePolicy, failure_reason, frame_too_big
from evo0_eval.service.identity import IdentityChanged

SERVER = "the policy server"
# The only fault reasons a blinded reader sees (the same words whichever policy failed).
UNREACHABLE = f"cannot reach {SERVER}"
NO_ANSWER = f"{SERVER} did not answer in time"
DROPPED = f"{SERVER} dropped the connection mid-trial"
REPORTED = f"{SERVER} reported an error"
BAD_REPLY = f"{SERVER} sent an invalid reply"
CHANGED = f"{SERVER} is not the one this campaign started with"  # service.identity
DETAIL_MAX = 4000  # characters of a server's own error text kept in the fault's detail


class RouteFault(Exception):
    """The policy server let this trial down: it is invalid, not a policy failure. `reason`
    is safe to show while blinded; `detail` (the server's own error text) is only stored."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(reason)
        self.reason = reason
        self.detail = detail


class Upstream(RemotePolicy):
    """A connection to one policy server, kept across calls and trials, reopened if lost."""

    def forward(self, frame: bytes) -> bytes:
        """Send one request frame; return the robot's reply frame (`{"actions": float32}`)
        once the server's reply decoded to a valid action chunk. Anything else raises
        RouteFault (a neutral reason, the full text as detail) and drops the connection."""
        actions = self.exchange(frame, self._actions).astype(np.float32)
        if not np.all(np.isfinite(actions)):
            self._drop()
            raise RouteFault(BAD_REPLY, detail="reply 'actions' overflow float32")
        return wire.packb({"actions": actions})

    def exchange(self, frame: bytes, read: Callable[[object], np.ndarray]) -> np.ndarray:
        """One round trip: the request frame out, the reply decoded and read by `read` (the
        strict `_actions`, or the safety limits' own reader, which leaves NaN and shapes to
        the limits); every failure is a RouteFault."""
        from websockets.exceptions import ConnectionClosed

        try:
            self._ensure_connected()
        except IdentityChanged as exc:  # the line names the binding: detail only
            raise RouteFault(CHANGED, detail=str(exc)) from None
        except (PolicyError, UserError) as exc:
            raise RouteFault(UNREACHABLE, detail=str(exc)) from None
        assert self._ws is not None  # _ensure_connected connects or raises
        wait_s = self.options.timeout_s
        try:
            self._ws.send(frame)
            reply = self._ws.recv(timeout=wait_s)
        except TimeoutError:
            self._drop()
            raise RouteFault(NO_ANSWER, detail=f"no reply within timeout_s={wait_s:g} s") from None
        except (ConnectionClosed, OSError) as exc:
            self._drop()
            if frame_too_big(exc):
                raise RouteFault(BAD_REPLY, detail=str(self._oversize("a reply"))) from None
            raise RouteFault(DROPPED, detail=failure_reason(exc)) from None
        if isinstance(reply, str):
            self._drop()
            raise RouteFault(REPORTED, detail=reply.strip()[-DETAIL_MAX:])
        try:
            return read(self._decode(reply, "a reply"))
        except PolicyError as exc:
            self._drop()
            raise RouteFault(BAD_REPLY, detail=str(exc)) from None
        finally:
            self.server_timings.clear()  # kept per trial by RemotePolicy; unused here
