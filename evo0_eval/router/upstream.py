"""One policy server as the router sees it: request frames forwarded as they came, replies
checked before they are relayed.

The connection handling (handshake and metadata frame, API key, bounded retries, frame-size
limit) is `RemotePolicy`'s; what differs is that the robot's frame is sent untouched (no
decode, no re-encode: two camera images stay one memcpy) and that every failure becomes a
`RouteFault` whose reason never names the server: it reaches the operator's screen and the
trial's invalid reason, and an endpoint such as ws://gpu2 would unblind the trial.
"""

from __future__ import annotations

from evo0_eval.errors import UserError
from evo0_eval.policies.base import PolicyError
from evo0_eval.policies.remote import RemotePolicy, _error_line, _reason, _too_big

SERVER = "the policy server"


class RouteFault(Exception):
    """The policy server let this trial down: it is invalid, not a policy failure. `reason`
    is safe to show while blinded; `detail` (the server's own error text) is only stored."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(reason)
        self.reason = reason
        self.detail = detail


class Upstream(RemotePolicy):
    """A connection to one policy server, kept across calls and trials, reopened if lost."""

    def _blind(self, text: str) -> str:
        return text.replace(self.endpoint, SERVER).replace(self.uri, SERVER)

    def forward(self, frame: bytes) -> bytes:
        """Send one request frame, return the reply frame once it decoded to a valid action
        chunk; anything else raises RouteFault and drops the connection."""
        from websockets.exceptions import ConnectionClosed

        try:
            self._ensure_connected()
        except (PolicyError, UserError) as exc:
            raise RouteFault(self._blind(str(exc))) from None
        wait_s = self.options.timeout_s
        try:
            self._ws.send(frame)
            reply = self._ws.recv(timeout=wait_s)
        except TimeoutError:
            self._drop()
            raise RouteFault(f"{SERVER} did not answer within {wait_s:g} s") from None
        except (ConnectionClosed, OSError) as exc:
            self._drop()
            if _too_big(exc):
                raise RouteFault(self._blind(str(self._oversize("a reply")))) from None
            raise RouteFault(f"{SERVER} dropped the connection mid-trial ({_reason(exc)})") from None
        if isinstance(reply, str):
            self._drop()
            raise RouteFault(f"{SERVER} reported an error", detail=_error_line(reply))
        try:
            self._actions(self._decode(reply, "a reply"))
        except PolicyError as exc:
            self._drop()
            raise RouteFault(self._blind(str(exc))) from None
        finally:
            self.server_timings.clear()  # kept per trial by RemotePolicy; unused here
        return reply
