"""What the issue 24 section 5 checks cost, each against a baseline measured in the same run.

- prompt: the router setting openpi's `prompt` on a DROID observation (two 224×224×3 images,
  ~300 kB; `router.prompt.with_prompt`) against decoding the same frame (`wire.unpackb`).
- rig: one `check --rig` comparison of two 640×480 frames (`router.rig.compare`) against
  reading one 640×480 PNG (`router.rig.read_image`).
- sanity (needs the sim extra): the scoring sanity check of each scene of
  protocols/sim/smoke.yaml's base cells (`backends.sim.sanity.scene_problem`) against one
  scripted-oracle trial of the same cell on the same warm env.

CPU seconds (time.process_time), so the figures hold on a loaded machine. BENCH_REPS sets
the repetitions of the first two (default 500).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REPS = int(os.environ.get("BENCH_REPS", "500"))


def _cpu(fn, reps: int) -> float:
    t = time.process_time()
    for _ in range(reps):
        fn()
    return (time.process_time() - t) / reps


def prompt() -> None:
    from evo0_eval.policies import wire
    from evo0_eval.router.prompt import with_prompt
    from tests.router.peers import droid_observation

    frame = wire.packb(droid_observation(0))
    ours = _cpu(lambda: with_prompt(frame, "grab the tin"), REPS)
    base = _cpu(lambda: wire.unpackb(frame), REPS)
    print(
        f"prompt: with_prompt {ours * 1e3:.3f} ms CPU per {len(frame)} B frame; "
        f"decoding it {base * 1e3:.3f} ms; ratio {ours / base:.2f}"
    )


def rig() -> None:
    import numpy as np
    from PIL import Image

    from evo0_eval.router.rig import compare, read_image

    rng = np.random.default_rng(0)
    a, b = (Image.fromarray(rng.integers(0, 255, (480, 640), dtype=np.uint8)) for _ in "ab")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "frame.png"
        a.save(path)
        reps = max(1, REPS // 10)
        ours = _cpu(lambda: compare("t", a, b), reps)
        base = _cpu(lambda: read_image(path, "frame"), reps)
    print(
        f"rig: compare {ours * 1e3:.1f} ms CPU per 640x480 pair; reading one 640x480 PNG "
        f"{base * 1e3:.1f} ms; ratio {ours / base:.2f}"
    )


def sanity() -> None:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("sanity: skipped (no sim extra)")
        return
    from evo0_eval.backends.sim.episode import SimWorker, TrialSpec
    from evo0_eval.backends.sim.sanity import scene_problem
    from evo0_eval.protocol.loader import load_protocol

    p = load_protocol(ROOT / "protocols" / "sim" / "smoke.yaml").protocol
    worker = SimWorker(p, p.seed, {"x": "scripted:oracle"})
    try:
        for cell in [c for c in p.cells() if c.key.condition == "base"]:
            spec = TrialSpec(1, 1, "c", *cell.key, 0, "x")
            worker.run(spec)  # compiles the env: neither figure pays for it
            ours = _cpu(lambda spec=spec: scene_problem(worker, spec), 3)
            base = _cpu(lambda spec=spec: worker.run(spec), 3)
            print(
                f"sanity: {cell.task.id}: check {ours * 1e3:.0f} ms CPU, one oracle trial "
                f"{base * 1e3:.0f} ms; ratio {ours / base:.2f}"
            )
    finally:
        worker.close()


if __name__ == "__main__":
    print(f"load average {os.getloadavg()[0]:.1f}")
    prompt()
    rig()
    sanity()
