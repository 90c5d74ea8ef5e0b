"""`evo0-eval check --rig PHOTO`: the rig's current frame (an image, or the running router's
newest robot observation) against each task's reference photo; a moved camera fails, the
same rig passes, and every bad file is one line."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image, ImageDraw

from tests.conftest import cli, write

PROTOCOL = """\
name: rigged
version: "1"
policies: {baseline: a, compare: [b]}
tasks:
  - {id: can, title: Can, instruction: shelve it, trials: 1, reference_photo: photos/can.png}
  - {id: cup, title: Cup, instruction: lift it, trials: 1}
"""


def scene(seed: int = 1, w: int = 320, h: int = 240) -> Image.Image:
    rng = np.random.default_rng(seed)
    im = Image.new("RGB", (w, h), (120, 110, 100))
    draw = ImageDraw.Draw(im)
    for _ in range(25):
        x, y, s = int(rng.integers(0, w)), int(rng.integers(0, h)), int(rng.integers(10, 60))
        colour = tuple(int(v) for v in rng.integers(0, 255, 3))
        (draw.rectangle if rng.random() < 0.5 else draw.ellipse)([x, y, x + s, y + s], fill=colour)
    return im


def moved(im: Image.Image, dx: int, dy: int = 0) -> Image.Image:
    return im.transform(im.size, Image.AFFINE, (1, 0, -dx, 0, 1, -dy), fillcolor=(120, 110, 100))


@pytest.fixture
def rig(tmp_path):
    (tmp_path / "photos").mkdir()
    scene().save(tmp_path / "photos" / "can.png")
    return write(tmp_path / "p.yaml", PROTOCOL)


def _noisy(im: Image.Image) -> Image.Image:
    a = np.asarray(im, float) + np.random.default_rng(0).normal(0, 4, (im.height, im.width, 3))
    return Image.fromarray(np.clip(a, 0, 255).astype(np.uint8))


def test_the_same_rig_passes_and_a_moved_camera_fails(rig, tmp_path):
    _noisy(scene()).save(tmp_path / "now.jpg", quality=85)
    ok = cli("check", str(rig), "--rig", str(tmp_path / "now.jpg"))
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.startswith("task can: OK, the rig matches its reference photo (difference ")
    assert ok.stdout.count("\n") == 1  # the task without a photo is not compared
    moved(scene(), 16, 6).save(tmp_path / "moved.png")  # 5 % of the width
    bad = cli("check", str(rig), "--frame", str(tmp_path / "moved.png"), "--task", "can")
    assert bad.returncode == 1
    line = bad.stdout.strip()
    assert line.startswith("task can: CHANGED, the camera or the scene differs")
    assert "edges" in line and "< 0.8" in line and "fix the rig before trial 1" in line
    assert "shifted by about +8, +3 px of 160" in line  # 16, 6 px of 320 at half the width


def test_a_looser_threshold_and_a_saved_frame(rig, tmp_path):
    moved(scene(), 6).save(tmp_path / "nudged.png")  # 2 % of the width
    strict = cli("check", str(rig), "--rig", str(tmp_path / "nudged.png"))
    loose = cli(
        "check", str(rig), "--rig", str(tmp_path / "nudged.png"), "--min-edges", "0.5",
        "--save-frame", str(tmp_path / "new.png"),
    )  # fmt: skip
    assert (strict.returncode, loose.returncode) == (1, 0), (strict.stdout, loose.stdout)
    assert Image.open(tmp_path / "new.png").size == (320, 240)


def test_a_photo_declared_in_an_included_file_sits_beside_that_file(tmp_path):
    write(tmp_path / "base" / "rig.yaml", PROTOCOL.replace("photos/can.png", "can.png"))
    scene().save(tmp_path / "base" / "can.png")
    top = write(tmp_path / "base" / "sub" / "p.yaml", "include: ../rig.yaml\nname: sub\n")
    write(tmp_path / "base" / ".evo0-protocols", "")
    scene().save(tmp_path / "same.png")
    out = cli("check", str(top), "--rig", str(tmp_path / "same.png"))
    assert out.returncode == 0, out.stderr
    assert "difference 0.000 <= 0.1, edges 1.00 >= 0.8" in out.stdout


def _png_claiming(path, w: int, h: int) -> None:
    """A tiny PNG whose header claims w x h pixels (a decompression bomb's shape)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0"))
        + chunk(b"IEND", b"")
    )


def _bad(kind: str, tmp_path):
    path = tmp_path / "bad.png"
    if kind == "missing":
        return path, "cannot read frame", "No such file"
    if kind == "directory":
        path.mkdir()
        return path, "is not a regular file", ""
    if kind == "text":
        path.write_text("not an image at all\n")
        return path, "is not an image", ""
    if kind == "truncated":
        scene().save(path)
        path.write_bytes(path.read_bytes()[:300])
        return path, "cannot decode frame", ""
    if kind == "huge":
        with open(path, "wb") as f:
            f.truncate(65 << 20)  # sparse: costs no disk
        return path, "an image over 64 MiB is refused", ""
    if kind == "bomb":
        _png_claiming(path, 7000, 7000)
        return path, "claims 7000x7000 pixels", ""
    if kind == "giant-bomb":
        _png_claiming(path, 100_000, 100_000)
        return path, "decompression bomb", ""
    hostile = tmp_path / "evil\x1b]0;owned\x07.png"
    hostile.write_text("x")
    return hostile, "evil\\x1b]0;owned\\x07.png is not an image", ""


@pytest.mark.parametrize(
    "kind", ["missing", "directory", "text", "truncated", "huge", "bomb", "giant-bomb", "hostile"]
)
def test_a_bad_frame_file_is_one_line(rig, tmp_path, kind):
    path, needle, more = _bad(kind, tmp_path)
    out = cli("check", str(rig), "--rig", str(path), "--save-frame", str(tmp_path / "s.png"))
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    assert (
        out.stderr.startswith("evo0-eval: error: ") and needle in out.stderr and more in out.stderr
    )
    assert "\x1b" not in out.stderr
    assert not (tmp_path / "s.png").exists()


def test_a_bad_reference_photo_points_at_its_key(rig, tmp_path):
    (tmp_path / "photos" / "can.png").write_text("oops")
    scene().save(tmp_path / "now.png")
    out = cli("check", str(rig), "--rig", str(tmp_path / "now.png"))
    assert out.returncode == 1
    assert out.stderr.startswith(f"evo0-eval: error: {rig}:5:")
    assert "reference photo" in out.stderr and "is not an image" in out.stderr


@pytest.mark.parametrize(
    "args,needle",
    [
        ((), "say what to check: --rig PHOTO"),
        (("--task", "cup"), "task 'cup' has no reference_photo"),
        (("--task", "cn"), "no task 'cn' in protocol 'rigged' (did you mean 'can'?)"),
    ],
)
def test_what_to_check_is_asked_in_one_line(rig, tmp_path, args, needle):
    scene().save(tmp_path / "now.png")
    rig_args = () if not args else ("--rig", str(tmp_path / "now.png"))
    out = cli("check", str(rig), *rig_args, *args)
    assert out.returncode == 1 and needle in out.stderr and out.stderr.count("\n") == 1


def test_through_the_router_the_robots_newest_frame_is_compared(campaign, router, tmp_path, rig):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from tests.router.peers import droid_observation

    uri = f"ws://127.0.0.1:{router.port}"
    early = cli("check", str(rig), "--rig", uri)
    assert early.returncode == 1 and "no observation from the robot yet" in early.stderr
    robot = WebsocketClientPolicy(host="127.0.0.1", port=router.port)
    obs = droid_observation(4)
    obs["observation/exterior_image_1_left"] = np.asarray(scene(1, 224, 224))
    with pytest.raises(RuntimeError, match="no trial is running"):
        robot.infer(obs)  # before trial 1: answered with an error, and the frame is kept
    robot._ws.close()
    scene(1, 224, 224).save(tmp_path / "photos" / "can.png")
    both = cli("check", str(rig), "--rig", uri)
    assert both.returncode == 1 and "choose one with --camera" in both.stderr
    cam = ("--camera", "observation/exterior_image_1_left")
    same = cli("check", str(rig), "--rig", uri, *cam)
    assert same.returncode == 0 and "task can: OK" in same.stdout, same.stderr
    scene(2, 224, 224).save(tmp_path / "photos" / "can.png")
    other = cli("check", str(rig), "--rig", uri, *cam)
    assert other.returncode == 1 and "task can: CHANGED" in other.stdout
    wrist = cli("check", str(rig), "--rig", uri, "--camera", "observation/wrist_imag_left")
    assert "did you mean 'observation/wrist_image_left'" in wrist.stderr


def test_a_router_with_a_key_refuses_a_check_without_it(campaign, peers, tmp_path, rig):
    from evo0_eval.router.server import Router

    store, camp = campaign
    r = Router(store, camp.id, {p: peer.uri for p, peer in peers.items()}, api_key="s3cret")
    port = r.start()
    try:
        out = cli("check", str(rig), "--rig", f"ws://127.0.0.1:{port}")
        assert out.returncode == 1 and "cannot reach the router" in out.stderr
        assert "401" in out.stderr and out.stderr.count("\n") == 1
        keyed = cli(
            "check",
            str(rig),
            "--rig",
            f"ws://127.0.0.1:{port}",
            env={"EVO0_EVAL_ROUTER_KEY": "s3cret"},
        )
        assert "no observation from the robot yet" in keyed.stderr
    finally:
        r.shutdown()
