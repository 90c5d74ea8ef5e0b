"""`check --rig`: is the rig as its reference photo shows it, before trial 1?

A camera knocked a few degrees, a lamp moved or a cloth left on the table changes what every
policy sees, and nothing in the scores says so. Each task may name a `reference_photo:`;
the check compares the camera's current frame with it:

- the current frame comes from the running router (`ws://HOST:PORT`: the newest observation
  the robot's openpi client sent it, fetched at the router's `/rig` path with the robot's
  API key), or from an image file;
- both are turned to grey, resized (area averaging) to `WIDTH` pixels wide at the
  reference's aspect ratio, and compared by two documented measures (docs/checks.md):
  `difference`, the mean absolute difference of intensities (0 = identical, 1 = inverse),
  which catches a changed scene or lighting, and `edges`, the correlation of the two
  images' gradient magnitudes (1 = the same edges in the same places), which catches a
  moved camera even when the brightness is unchanged; the phase correlation of the edge
  maps estimates the shift, to say which way the camera moved;
- the verdict passes when `difference <= max_difference` and `edges >= min_edges`.

Files come from anyone: a missing, unreadable, non-image, oversized or decompression-bomb
file is one line (UserError), never a traceback. numpy and PIL load inside the functions.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evo0_eval.errors import UserError
from evo0_eval.textsafe import excerpt, visible

WIDTH = 160  # the compared images' width in pixels (height: the reference's aspect)
MAX_DIFFERENCE = 0.10  # the default thresholds (docs/checks.md says how they were chosen)
MIN_EDGES = 0.80
MAX_FILE_BYTES = 64 << 20  # an image file larger than this is refused unread
MAX_PIXELS = 40_000_000  # and so is one that claims more pixels (a decompression bomb)
SPREAD = 5  # edge maps are box-averaged over this many pixels (see _edges)
RIG_PATH = "/rig"  # the router answers here with the robot's newest observation frame


@dataclass(frozen=True)
class RigResult:
    """One task's comparison; `ok` is the verdict under the thresholds it was made with."""

    task: str
    difference: float
    edges: float
    shift_px: tuple[int, int]  # (dx, dy) of the current frame against the reference
    width: int
    max_difference: float
    min_edges: float

    @property
    def ok(self) -> bool:
        return self.difference <= self.max_difference and self.edges >= self.min_edges

    def line(self) -> str:
        """The verdict line the command prints."""
        d, e = self.difference, self.edges
        measures = (
            f"difference {d:.3f} {'<=' if d <= self.max_difference else '>'} "
            f"{self.max_difference:g}, edges {e:.2f} {'>=' if e >= self.min_edges else '<'} "
            f"{self.min_edges:g}"
        )
        if self.ok:
            return f"task {self.task}: OK, the rig matches its reference photo ({measures})"
        dx, dy = self.shift_px
        shift = f"; shifted by about {dx:+d}, {dy:+d} px of {self.width}" if dx or dy else ""
        return (
            f"task {self.task}: CHANGED, the camera or the scene differs from the reference "
            f"photo ({measures}{shift}): fix the rig before trial 1"
        )


def read_image(path: Path, what: str) -> Any:
    """The file as a PIL image (loaded), or a UserError naming `what` and the file."""
    from PIL import Image

    shown = visible(str(path)) if len(str(path)) <= 200 else excerpt(str(path), 200)
    try:
        st = path.stat()
    except OSError as exc:
        raise UserError(f"cannot read {what} {shown}: {exc.strerror or exc}") from None
    if not path.is_file():
        raise UserError(f"{what} {shown} is not a regular file")
    if st.st_size > MAX_FILE_BYTES:
        raise UserError(
            f"{what} {shown} is {st.st_size / 2**20:.0f} MiB; an image over "
            f"{MAX_FILE_BYTES >> 20} MiB is refused"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                w, h = img.size
                if w * h > MAX_PIXELS or w < 1 or h < 1:
                    raise UserError(
                        f"{what} {shown} claims {w}x{h} pixels; more than {MAX_PIXELS:,} is refused"
                    )
                img.load()
                return img.convert("L")
    except UserError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise UserError(f"{what} {shown} claims too many pixels (a decompression bomb)") from None
    except Image.UnidentifiedImageError:
        raise UserError(f"{what} {shown} is not an image (PNG, JPEG, ... as PIL reads)") from None
    except (OSError, ValueError, SyntaxError) as exc:  # truncated or corrupt data
        line = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        raise UserError(f"cannot decode {what} {shown}: {visible(line)}") from None


def frame_image(obs: dict, camera: str | None) -> Any:
    """The camera image of an openpi observation (`camera`: its key; None: the only one) as a
    grey PIL image. HxWx3 or 3xHxW, uint8 or float in [0, 1], as openpi clients send them."""
    import numpy as np
    from PIL import Image

    images = {
        k: v
        for k, v in obs.items()
        if isinstance(k, str) and isinstance(v, np.ndarray) and _image_shape(v.shape)
    }
    if not images:
        raise UserError("the robot's observation holds no camera image (HxWx3 array)")
    if camera is None:
        if len(images) > 1:
            raise UserError(
                f"the observation has {len(images)} camera images: choose one with "
                f"--camera ({', '.join(sorted(images))})",
                location="--camera",
            )
        camera = next(iter(images))
    if camera not in images:
        from evo0_eval.suggest import did_you_mean

        raise UserError(
            f"no camera image {excerpt(camera)} in the observation"
            f"{did_you_mean(camera, list(images))}; images: {', '.join(sorted(images))}",
            location="--camera",
        )
    a = images[camera]
    if a.shape[0] == 3 and a.shape[-1] != 3:
        a = np.moveaxis(a, 0, -1)
    if a.dtype != np.uint8:
        a = (np.clip(np.nan_to_num(a.astype(np.float64)), 0.0, 1.0) * 255).round()
    return Image.fromarray(a.astype(np.uint8)).convert("L")


def _image_shape(shape: tuple[int, ...]) -> bool:
    return len(shape) == 3 and 3 in (shape[0], shape[-1]) and min(shape[:2]) >= 8


def compare(
    task: str,
    reference: Any,
    current: Any,
    max_difference: float = MAX_DIFFERENCE,
    min_edges: float = MIN_EDGES,
) -> RigResult:
    """`reference` and `current` (grey PIL images) compared at `WIDTH` pixels wide."""
    import numpy as np
    from PIL import Image

    w, h = reference.size
    size = (WIDTH, max(8, round(WIDTH * h / w)))
    a, b = (
        np.asarray(im.resize(size, Image.Resampling.BOX), dtype=np.float64) / 255.0
        for im in (reference, current)
    )
    ea, eb = _edges(a), _edges(b)
    return RigResult(
        task=task,
        difference=float(np.mean(np.abs(a - b))),
        edges=_correlation(ea, eb),
        shift_px=_shift(ea, eb),
        width=WIDTH,
        max_difference=max_difference,
        min_edges=min_edges,
    )


def _edges(a):
    """Gradient magnitude by central differences, then spread by a 5x5 box: an edge that
    moved a pixel or two (an object set down a little off, sensor noise) still overlaps
    itself, while a camera moved by a few percent of the width does not."""
    import numpy as np

    gx = a[1:-1, 2:] - a[1:-1, :-2]
    gy = a[2:, 1:-1] - a[:-2, 1:-1]
    m = np.hypot(gx, gy)
    c = np.pad(m, SPREAD // 2, mode="edge").cumsum(0).cumsum(1)
    c = np.pad(c, ((1, 0), (1, 0)))
    k = SPREAD
    return (c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]) / (k * k)


def _correlation(x, y) -> float:
    """Pearson correlation of two edge maps; two flat images agree (1), flat and not, not (0)."""
    import numpy as np

    x, y = x - x.mean(), y - y.mean()
    sx, sy = float(np.sqrt((x * x).sum())), float(np.sqrt((y * y).sum()))
    if sx < 1e-12 or sy < 1e-12:
        return 1.0 if sx < 1e-12 and sy < 1e-12 else 0.0
    return float((x * y).sum() / (sx * sy))


def _shift(ea, eb) -> tuple[int, int]:
    """(dx, dy) that moves the reference's edges onto the current frame's, by phase
    correlation of the Hann-windowed edge maps (Kuglin and Hines, 1975)."""
    import numpy as np

    win = np.outer(np.hanning(ea.shape[0]), np.hanning(ea.shape[1]))
    fa, fb = np.fft.fft2(ea * win), np.fft.fft2(eb * win)
    cross = fb * np.conj(fa)
    cross /= np.maximum(np.abs(cross), 1e-12)
    r = np.fft.ifft2(cross).real
    dy, dx = np.unravel_index(int(np.argmax(r)), r.shape)
    h, w = r.shape
    return (int(dx - w if dx > w // 2 else dx), int(dy - h if dy > h // 2 else dy))


def fetch_frame(uri: str, api_key: str | None, timeout_s: float = 10.0) -> dict:
    """The newest observation the router at `uri` received from the robot, decoded."""
    from websockets.exceptions import InvalidHandshake, InvalidURI, WebSocketException
    from websockets.sync.client import connect

    from evo0_eval.policies import wire

    headers = {"Authorization": f"Api-Key {api_key}"} if api_key else None
    target = uri.rstrip("/") + RIG_PATH
    try:
        with connect(
            target, additional_headers=headers, open_timeout=timeout_s, max_size=256 << 20
        ) as ws:
            reply = ws.recv(timeout=timeout_s)
    except InvalidURI:
        raise UserError(f"not a router address: {excerpt(uri)} (ws://HOST:PORT)") from None
    except (OSError, TimeoutError, InvalidHandshake, WebSocketException) as exc:
        line = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        raise UserError(f"cannot reach the router at {excerpt(uri)}: {visible(line)}") from None
    if isinstance(reply, str):
        raise UserError(f"the router at {excerpt(uri)}: {visible(reply.strip()[:300])}")
    try:
        obs = wire.unpackb(reply)
    except wire.WireError as exc:
        raise UserError(f"the router's frame cannot be read: {visible(exc)}") from None
    if not isinstance(obs, dict):
        raise UserError("the router's frame is not an observation (a map)")
    return obs


def current_frame(source: str, camera: str | None, api_key: str | None) -> Any:
    """The rig's current frame from `--rig SOURCE`: a router address or an image file."""
    if source.startswith(("ws://", "wss://")):
        return frame_image(fetch_frame(source, api_key), camera)
    return read_image(Path(source), "frame")


def api_key_from(env_var: str) -> str | None:
    return os.environ.get(env_var) or None


NO_FRAME = (
    "the router has had no observation from the robot yet: start the robot's openpi client "
    "(its calls before trial 1 are answered 'no trial is running', and the frame is kept)"
)


def is_rig_request(ws) -> bool:
    """Whether a connection to the router asked for its `/rig` frame (not a robot)."""
    request = getattr(ws, "request", None)
    return request is not None and request.path == RIG_PATH


@dataclass(frozen=True)
class Reference:
    task: str
    path: Path
    where: str  # FILE:LINE:COL of the `reference_photo:` key, for error lines


def references(loaded, tasks: list[str] | None = None) -> list[Reference]:
    """The reference photo of each task asked for (all that have one when `tasks` is None),
    each resolved against the directory of the file that declares it (an included file's
    photo sits beside that file)."""
    from evo0_eval.suggest import did_you_mean

    protocol = loaded.protocol
    known = [t.id for t in protocol.tasks]
    for tid in tasks or []:
        if tid not in known:
            raise UserError(
                f"no task {excerpt(tid)} in protocol {protocol.name!r}"
                f"{did_you_mean(tid, known)}; tasks: {', '.join(known)}",
                location="--task",
            )
    out = []
    for i, task in enumerate(protocol.tasks):
        if tasks and task.id not in tasks:
            continue
        if task.reference_photo is None:
            if tasks:
                raise UserError(
                    f"task {task.id!r} has no reference_photo: add one to the protocol "
                    "(an image of the rig as it should look)",
                    location="--task",
                )
            continue
        where = loaded.locate(("tasks", i, "reference_photo"))
        declared = Path(where.rsplit(":", 2)[0]) if where.count(":") >= 2 else loaded.path
        out.append(Reference(task.id, declared.parent / task.reference_photo, where))
    if not out:
        raise UserError(
            f"protocol {protocol.name!r} names no reference_photo on any task: add "
            "`reference_photo: FILE` to a task to compare its rig against"
        )
    return out
