"""A tiny openpi-style policy server for tests and benches (127.0.0.1, an OS-chosen port).

Same protocol as openpi's `WebsocketPolicyServer`: metadata frame on connect, then one
msgpack reply per msgpack request. The responder decides each reply: a dict is packed, a str
is sent as a text frame (a server error; a str metadata is one too), raw bytes go out as they are, and `DIE` makes the
server drop the connection and stop listening, as a crashed process would.
"""

from __future__ import annotations

import http
import socket
import threading
import time
from collections.abc import Callable

from websockets.exceptions import ConnectionClosed
from websockets.sync.server import serve

from evo0_eval.policies import wire

DIE = object()


class PolicyServer:
    def __init__(
        self,
        responder: Callable[[dict, int], object],
        metadata: dict | str | None = None,
        api_key: str | None = None,
    ):
        self.responder = responder
        self.metadata = metadata if metadata is not None else {"policy": "test"}
        self.api_key = api_key
        self.requests: list[dict] = []
        self.auth_headers: list[str | None] = []
        self._server = serve(
            self._handle,
            "127.0.0.1",
            0,
            process_request=self._check_auth,
            compression=None,
            max_size=None,
        )
        self.port = self._server.socket.getsockname()[1]
        self.uri = f"ws://127.0.0.1:{self.port}"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)
        self._thread.start()

    def _check_auth(self, connection, request):
        header = request.headers.get("Authorization")
        self.auth_headers.append(header)
        if self.api_key is not None and header != f"Api-Key {self.api_key}":
            status = http.HTTPStatus.UNAUTHORIZED if header is None else http.HTTPStatus.FORBIDDEN
            return connection.respond(status, "api key required\n")
        return None

    def _handle(self, ws) -> None:
        ws.send(self.metadata if isinstance(self.metadata, str) else wire.packb(self.metadata))
        while True:
            try:
                request = wire.unpackb(ws.recv())
            except ConnectionClosed:
                return
            self.requests.append(request)
            reply = self.responder(request, len(self.requests) - 1)
            if reply is DIE:
                self._die(ws)
                return
            try:
                ws.send(reply if isinstance(reply, str | bytes) else wire.packb(reply))
            except ConnectionClosed:
                return  # the client gave up on us (e.g. its timeout), as a real server would see

    def _die(self, ws) -> None:
        """Stop listening, then cut this connection without a close frame."""
        # shutdown() waits for the handlers, this one included, so it runs beside us.
        threading.Thread(target=self._server.shutdown, daemon=True).start()
        while self._server.socket.fileno() != -1:
            time.sleep(0.001)
        ws.socket.shutdown(socket.SHUT_RDWR)
        ws.socket.close()

    def stop(self) -> None:
        self._server.shutdown()
        self._thread.join(timeout=5)

    def __enter__(self) -> PolicyServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
