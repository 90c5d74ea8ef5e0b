"""A minimal policy server that `evo0-eval run --backend sim --policy ID=ws://HOST:PORT` can drive.

It speaks openpi's websocket protocol with the project's own wire code
(`evo0_eval.policies.wire`: msgpack, numpy arrays as tagged maps):

1. on connect it sends one binary *metadata* frame (a map; the client stores it, any keys);
2. then, per query, it reads one binary frame (the observation map) and answers one binary
   frame `{"actions": float32 array (horizon, action_dim)}`; a *text* frame instead is a
   server error, which the client turns into an invalid trial (never a policy failure).

The policy is deliberately trivial: **hold still**. In both embodiments the action has the
same layout as the state (gripper: `[x, y, z, yaw, opening]`, Panda: `[q1..q7, gripper]`), and
actions are *absolute*, so "repeat the current state" keeps the robot where it is. (Zeros would
not: for the gripper they mean "go to the world origin, closed".) Replace `act()` with your
model; the README's "Plugging in your own policy" section lists every key, dtype and unit.

    python examples/policy_server.py --port 8000            # --port 0: pick a free port
    evo0-eval run protocols/sim/smoke.yaml --backend sim --policy pi0=ws://127.0.0.1:8000

The first line on stdout is `listening on ws://HOST:PORT` (flushed), so scripts can wait
for it and read the port.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from evo0_eval.policies import wire

IMAGE_KEYS = ("observation/exterior_image_1_left", "observation/wrist_image_left")
STATE_KEYS = ("observation/joint_position", "observation/gripper_position")
EMBODIMENTS = {5: "gripper", 8: "panda"}  # state (= action) width -> embodiment


def state_of(request: dict) -> np.ndarray:
    """The full state: the client splits it into the arm part and the last (gripper) value."""
    arm, grip = (np.asarray(request[k], dtype=np.float32).reshape(-1) for k in STATE_KEYS)
    return np.concatenate([arm, grip])


def act(request: dict, horizon: int) -> np.ndarray:
    """Hold still: `horizon` rows, each the current state (actions are absolute targets)."""
    state = state_of(request)
    if state.size not in EMBODIMENTS:
        raise ValueError(f"state of width {state.size}: expected 5 (gripper) or 8 (panda)")
    for key in IMAGE_KEYS:  # present unless the client was told image_keys= (none)
        if key in request:
            image = request[key]
            if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
                raise ValueError(f"{key}: expected HxWx3 uint8, got {image.shape} {image.dtype}")
    return np.repeat(state[None], horizon, axis=0).astype(np.float32)


def describe(request: dict) -> str:
    """One line per observation key: its dtype and shape (what this server was sent)."""
    lines = []
    for key, value in sorted(request.items()):
        if isinstance(value, np.ndarray):
            lines.append(f"  {key}: {value.dtype} {list(value.shape)}")
        else:
            lines.append(f"  {key}: {type(value).__name__}")
    return "\n".join(lines)


def handler(horizon: int, show: bool):
    from websockets.exceptions import ConnectionClosed

    shown = [not show]

    def handle(ws) -> None:
        ws.send(
            wire.packb(
                {"policy": "hold", "horizon": horizon, "embodiments": sorted(EMBODIMENTS.values())}
            )
        )
        while True:
            try:
                request = wire.unpackb(ws.recv())
            except ConnectionClosed:
                return
            if not shown[0]:
                print(f"first observation:\n{describe(request)}", flush=True)
                shown[0] = True
            try:
                reply = wire.packb({"actions": act(request, horizon)})
            except (KeyError, ValueError) as exc:  # a text frame: the client logs it as invalid
                reply = f"policy_server: bad observation: {exc}"
            try:
                ws.send(reply)
            except ConnectionClosed:
                return

    return handle


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000, help="0 picks a free port")
    parser.add_argument("--horizon", type=int, default=10, help="rows per action chunk")
    parser.add_argument(
        "--show",
        action="store_true",
        help="print the keys, dtypes and shapes of the first observation",
    )
    args = parser.parse_args(argv)
    from websockets.sync.server import serve

    with serve(
        handler(args.horizon, args.show), args.host, args.port, compression=None, max_size=None
    ) as server:
        host, port = server.socket.getsockname()[:2]
        print(f"listening on ws://{host}:{port}", flush=True)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    sys.exit(main())
