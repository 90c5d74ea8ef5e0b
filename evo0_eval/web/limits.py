"""What one client may cost the console: body, header and connection limits and timeouts.

The console serves a phone and a script or two; anything beyond these bounds is a client
misbehaving (or attacking on the LAN), so it is refused with a 4xx/503 or disconnected,
never buffered without bound and never a 500. The values are documented in docs/operator.md
("Console limits"); `uvicorn_options` is what `serve` hands to uvicorn.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass


@dataclass(frozen=True)
class Limits:
    body_bytes: int = 1 << 20  # a request body (an outcome, a form): 1 MiB
    body_timeout_s: float = 30.0  # the whole body must arrive within this
    header_bytes: int = 16 << 10  # request line + headers (h11's incomplete-event limit)
    header_timeout_s: float = 10.0  # headers within this of connecting / of the last response
    keep_alive_s: float = 5.0  # an idle keep-alive connection is closed after this
    connections: int = 32  # open connections (and requests) at once; beyond: 503
    backlog: int = 64  # pending TCP connections the kernel queues


LIMITS = Limits()


def uvicorn_options(host: str, port: int, limits: Limits = LIMITS) -> dict:
    """Keyword arguments for `uvicorn.run` / `uvicorn.Config`: the h11 protocol (so the
    header limit applies; httptools has its own) with a header deadline, no websockets."""
    return {
        "host": host,
        "port": port,
        "log_level": "warning",
        "server_header": False,
        "date_header": False,
        "http": _protocol(limits.header_timeout_s),
        "ws": "none",
        "lifespan": "off",
        "limit_concurrency": limits.connections,
        "timeout_keep_alive": limits.keep_alive_s,
        "backlog": limits.backlog,
        "h11_max_incomplete_event_size": limits.header_bytes,
    }


def _protocol(header_timeout_s: float):
    """uvicorn's h11 protocol plus a deadline for each request's headers: uvicorn closes an
    idle keep-alive connection but waits forever for the first request line, so a client
    trickling bytes (or sending none) would hold a connection slot for good."""
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class HeaderDeadline(H11Protocol):
        _headers_timer = None

        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            self._arm()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            self._arm()

        def connection_lost(self, exc) -> None:
            self._disarm()
            super().connection_lost(exc)

        def _arm(self) -> None:
            self._disarm()
            self._headers_timer = self.loop.call_later(header_timeout_s, self._late)

        def _disarm(self) -> None:
            if self._headers_timer is not None:
                self._headers_timer.cancel()
                self._headers_timer = None

        def _late(self) -> None:
            self._headers_timer = None
            # IDLE: no complete request line and headers since the timer was armed.
            if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
                self.transport.close()

    return HeaderDeadline


class RequestLimits:
    """ASGI middleware: request headers over `limits.header_bytes` in all are 431 (h11's
    limit only bounds what it buffers before a request is complete, not a request that
    arrives in one read); the body is read (at most `body_bytes`, within `body_timeout_s`)
    before the app runs, then replayed. A declared Content-Length over the limit is 413
    without reading a byte; a chunked body is counted as it streams and cut off at the
    limit; a body too slow is 408. So no handler ever buffers more than the limit."""

    def __init__(self, app, limits: Limits = LIMITS):
        self.app, self.limits = app, limits
        self.limit, self.timeout_s = limits.body_bytes, limits.body_timeout_s

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        size = sum(len(k) + len(v) + 4 for k, v in scope.get("headers", ()))
        if size > self.limits.header_bytes:
            return await _refuse(
                scope,
                send,
                431,
                f"the request headers are over the "
                f"console's limit of {self.limits.header_bytes} bytes",
            )
        declared = _content_length(scope)
        if declared == -1:
            return await _refuse(scope, send, 400, "Content-Length is not a byte count")
        if declared is not None and declared > self.limit:
            return await _refuse(scope, send, 413, self._too_big())
        try:
            body = await asyncio.wait_for(self._read(receive), self.timeout_s)
        except _TooBig:
            return await _refuse(scope, send, 413, self._too_big())
        except TimeoutError:
            return await _refuse(
                scope, send, 408, f"the request body took over {self.timeout_s:g} s to arrive"
            )
        if body is None:
            return None  # the client went away mid-body: nobody to answer
        sent = False

        async def replay():
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    def _too_big(self) -> str:
        return f"the request body is over the console's limit of {self.limit} bytes"

    async def _read(self, receive) -> bytes | None:
        chunks, total = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            total += len(chunk)
            if total > self.limit:
                raise _TooBig
            chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks)


class _TooBig(Exception):
    pass


def _content_length(scope) -> int | None:
    """The declared body size, None without one, -1 when it is not a plain number."""
    for key, value in scope.get("headers", ()):
        if key == b"content-length":
            text = value.strip()
            return int(text) if text.isdigit() and len(text) < 20 else -1
    return None


async def _refuse(scope, send, status: int, message: str) -> None:
    """One line, JSON for the API and text for pages; the connection is closed after it
    (uvicorn does so when a body was left unread)."""
    import json

    if scope.get("path", "").startswith("/api/"):
        body, ctype = json.dumps({"detail": message}).encode(), b"application/json"
    else:
        body, ctype = f"{status}: {message}".encode(), b"text/plain; charset=utf-8"
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", ctype),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
