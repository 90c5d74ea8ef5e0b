"""What goes over the wire to a remote policy and what comes back as one line: the request
dict built from an observation (images fitted as openpi's client does) and the short
descriptions of a failed connection, an oversized frame and a server's error text."""

from __future__ import annotations

import numpy as np

from evo0_eval.errors import UserError
from evo0_eval.policies.base import Observation
from evo0_eval.policies.remote_options import RemoteOptions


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
