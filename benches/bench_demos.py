"""Demo recording frames/s vs raw rendering, in the same run, and learned vs oracle step time.

Records EPISODES oracle demos of the robustness twin's base cell (`record_demos`: physics,
base + wrist RGB and depth, npz compression), then renders the same number of frames with
bare `mujoco.Renderer`s (the same four images per frame, no physics, nothing saved), and
finally times one trial's control steps for `scripted:oracle`, `learned:vision-2d` and
`learned:vision-fused`.

    PYTHONPATH=$PWD MUJOCO_GL=egl python benches/bench_demos.py [EPISODES] [SIZE]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.backends.sim.gl import ensure_gl_backend

ensure_gl_backend()

PROTOCOL = Path(__file__).resolve().parents[1] / "protocols" / "sim" / "robustness-learned.yaml"


def raw_render_fps(model, data, frames: int, size: int) -> float:
    import mujoco

    rgb, depth = mujoco.Renderer(model, size, size), mujoco.Renderer(model, size, size)
    depth.enable_depth_rendering()
    t0 = time.perf_counter()
    for _ in range(frames):
        for r in (rgb, depth):
            for cam in ("base", "wrist"):
                r.update_scene(data, camera=cam)
                r.render()
    wall = time.perf_counter() - t0
    rgb.close()
    depth.close()
    return frames / wall


def step_ms(protocol, uri: str) -> tuple[float, int]:
    """Mean wall ms per control step of one base-cell trial, and the number of steps."""
    from evo0_eval.backends.sim.episode import SimWorker, TrialSpec

    worker = SimWorker(protocol, 99, {p: uri for p in protocol.policies.all})
    try:
        spec = TrialSpec(1, 1, "x", "can_frontal", "base", "base", 0, protocol.policies.all[0])
        worker.run(spec)  # warm up: renderers, model, torch
        result = worker.run(spec)
        extra = result.outcome.extra
        return 1000 * extra["wall_s"] / extra["steps"], extra["steps"]
    finally:
        worker.close()


def main() -> None:
    from evo0_eval.backends.sim.demos import record_demos
    from evo0_eval.backends.sim.env import SimEnv
    from evo0_eval.backends.sim.validate import resolve_sim
    from evo0_eval.protocol import load_protocol

    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    size = int(sys.argv[2]) if len(sys.argv) > 2 else 96
    protocol = load_protocol(PROTOCOL).protocol
    with tempfile.TemporaryDirectory() as tmp:
        s = record_demos(protocol, Path(tmp), episodes=episodes, seed=1, image_size=(size, size))
        mb = sum(f.stat().st_size for f in Path(tmp).glob("*.npz")) / 1e6
    sim = resolve_sim(protocol)
    env = SimEnv(sim.tasks["can_frontal"], sim.protocol)
    raw = raw_render_fps(env.model, env.data, s.frames, size)
    print(
        f"demos: {s.episodes} episodes, {s.frames} frames in {s.wall_s:.1f} s = "
        f"{s.fps:.0f} frames/s ({mb:.2f} MB npz); raw rendering of the same 4 images "
        f"per frame: {raw:.0f} frames/s ({size}x{size})"
    )
    for uri in ("scripted:oracle", "learned:vision-2d", "learned:vision-fused"):
        ms, steps = step_ms(protocol, uri)
        print(f"{uri}: {ms:.2f} ms per control step ({steps} steps)")


if __name__ == "__main__":
    main()
