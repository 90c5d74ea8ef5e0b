"""Real openpi peers for the router's tests and bench: a policy server speaking openpi's
websocket protocol through `openpi_client.msgpack_numpy` (the packer openpi's own
`WebsocketPolicyServer` uses), and a DROID-style observation as a robot would send it."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

HORIZON, DIM = 10, 8


def droid_observation(seed: int = 0) -> dict:
    """Two 224x224x3 camera images, the arm state and the prompt (openpi's DROID example)."""
    rng = np.random.default_rng(seed)
    return {
        "observation/exterior_image_1_left": rng.integers(0, 255, (224, 224, 3), dtype=np.uint8),
        "observation/wrist_image_left": rng.integers(0, 255, (224, 224, 3), dtype=np.uint8),
        "observation/joint_position": rng.standard_normal(7).astype(np.float32),
        "observation/gripper_position": np.zeros(1, np.float32),
        "prompt": "pick up the can",
    }


class OpenpiPeer:
    """A policy server whose every action is `value` (so a reply names the policy that made
    it), with metadata that names it too (so a leak through the router would show). A
    `reply` callable may replace the normal reply (bytes or str frames) to fake faults."""

    def __init__(self, name: str, value: float, reply: Callable[[dict], object] | None = None):
        from openpi_client import msgpack_numpy
        from websockets.sync.server import serve

        self.name, self.value, self.reply = name, value, reply
        self.metadata = {"policy_name": name, "model": f"{name}-droid"}  # a test may change it
        self.calls = 0
        self._pack = msgpack_numpy.packb
        self._unpack = msgpack_numpy.unpackb
        self._server = serve(self._handle, "127.0.0.1", 0, compression=None, max_size=None)
        self.port = self._server.socket.getsockname()[1]
        self.uri = f"ws://127.0.0.1:{self.port}"
        threading.Thread(target=self._server.serve_forever, daemon=True).start()

    def _handle(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        ws.send(self._pack(self.metadata))
        try:
            for frame in ws:
                obs = self._unpack(frame)
                self.calls += 1
                if self.reply is not None:
                    ws.send(self.reply(obs))
                    continue
                actions = np.full((HORIZON, DIM), self.value, np.float32)
                ws.send(self._pack({"actions": actions, "policy_timing": {"infer_ms": 1.0}}))
        except ConnectionClosed:
            return

    def kill(self) -> None:
        """Stop listening and drop every connection, as a crashed server process would."""
        self._server.shutdown()
