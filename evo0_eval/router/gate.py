"""Who may talk to the router, and how many at once.

- The API key: the robot's openpi client sends `WebsocketClientPolicy(..., api_key=KEY)` as
  the handshake header `Authorization: Api-Key KEY`; any other handshake is refused with 401
  before a frame is read (compared as bytes, in constant time).
- Connections: websockets' sync server starts a thread per accepted socket before any
  handshake, so an idle client could pile up threads (two per connection). Past
  `max_connections` sockets at once, a new one is answered 503 and closed at accept; a
  handshake must finish within `LIMITS.open_timeout_s`, an open connection answer pings
  within `LIMITS.ping_timeout_s`, and at most `LIMITS.max_queue` frames wait unread per
  connection. The values are in docs/operator.md ("Router limits").
- One robot connection drives a trial (`TrialOwners`): a second connection calling during the
  same trial gets an error frame, and the trial goes on for the first one.
"""

from __future__ import annotations

import hmac
import socket
import threading
from dataclasses import dataclass


@dataclass(frozen=True)
class RouterLimits:
    max_connections: int = 8  # sockets at once, handshakes included
    open_timeout_s: float = 10.0  # the opening handshake
    ping_interval_s: float = 20.0
    ping_timeout_s: float = 20.0  # a connection whose pong is this late is closed
    close_timeout_s: float = 5.0
    max_queue: int = 4  # frames received and not yet handled, per connection


LIMITS = RouterLimits()
_BUSY_TEXT = b"the router has too many connections open\r\n"
_BUSY = (
    b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\n"
    b"Content-Length: %d\r\nConnection: close\r\n\r\n%s" % (len(_BUSY_TEXT), _BUSY_TEXT)
)


def serve_options(limits: RouterLimits = LIMITS) -> dict:
    """Keyword arguments for `websockets.sync.server.serve` (timeouts and the queue)."""
    return {
        "open_timeout": limits.open_timeout_s,
        "ping_interval": limits.ping_interval_s,
        "ping_timeout": limits.ping_timeout_s,
        "close_timeout": limits.close_timeout_s,
        "max_queue": limits.max_queue,
    }


class Gate:
    """The API key check (a `process_request` hook) and the connection cap (`cap(server)`)."""

    def __init__(self, api_key: str | None, max_connections: int = LIMITS.max_connections):
        self._expected = f"Api-Key {api_key}".encode() if api_key else None
        self.max_connections = max_connections
        self._open = 0
        self._lock = threading.Lock()

    @property
    def open_connections(self) -> int:
        """Sockets being served now (handshakes included)."""
        with self._lock:
            return self._open

    def check(self, connection, request):
        """None lets the handshake go on; a 401 response refuses it."""
        if self._expected is None:
            return None
        supplied = request.headers.get("Authorization", "")
        # websockets decodes header values as ISO-8859-1, so this gives back the sent bytes.
        if hmac.compare_digest(self._expected, supplied.encode("latin-1", "replace")):
            return None
        from http import HTTPStatus

        return connection.respond(
            HTTPStatus.UNAUTHORIZED,
            "the router needs its API key: WebsocketClientPolicy(..., "
            "api_key=KEY), as `evo0-eval route` printed\n",
        )

    def cap(self, server) -> None:
        """Wrap the server's per-socket handler so at most `max_connections` run at once."""
        inner = server.handler

        def handler(sock, addr):
            with self._lock:
                full = self._open >= self.max_connections
                if not full:
                    self._open += 1
            if full:
                try:  # read the handshake first: closing on unread bytes resets the socket
                    sock.settimeout(1.0)  # and the client would never see the 503
                    sock.recv(65536)
                    sock.sendall(_BUSY)
                    sock.shutdown(socket.SHUT_WR)
                except OSError:
                    pass
                finally:
                    sock.close()
                    with server.lock:
                        server.handler_threads.discard(threading.current_thread())
                return
            try:
                inner(sock, addr)
            finally:
                with self._lock:
                    self._open -= 1

        server.handler = handler


class TrialOwners:
    """Which robot connection drives each running trial: the first one to call during it,
    until that connection moves on to another trial or closes."""

    def __init__(self) -> None:
        self._owner: dict[int, object] = {}
        self._lock = threading.Lock()

    def claim(self, trial_id: int, conn: object) -> bool:
        with self._lock:
            return self._owner.setdefault(trial_id, conn) is conn

    def release(self, conn: object, trial_id: int | None = None) -> None:
        """Give up `trial_id` (or every trial) `conn` holds."""
        with self._lock:
            for tid in [
                t
                for t, c in self._owner.items()
                if c is conn and (trial_id is None or t == trial_id)
            ]:
                del self._owner[tid]
