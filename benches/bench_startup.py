"""`evo0-eval --help` cold start as a ratio to a bare typer app with one command, same run.

Goal <= 1.5x. Each command is a fresh interpreter; runs alternate to share the machine's noise.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = 15
BARE = """\
import typer
app = typer.Typer()
@app.command()
def hello(name: str = "x") -> None:
    \"\"\"Say hello.\"\"\"
    print(name)
app()
"""


def timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        bare = Path(d) / "bare.py"
        bare.write_text(BARE)
        ours, base = [], []
        for _ in range(RUNS):
            base.append(timed([sys.executable, str(bare), "--help"]))
            ours.append(timed([sys.executable, "-m", "evo0_eval", "--help"]))
    b, o = statistics.median(base), statistics.median(ours)
    print(f"bare typer app --help: median {b * 1000:.0f} ms over {RUNS} runs")
    print(f"evo0-eval --help:      median {o * 1000:.0f} ms over {RUNS} runs")
    print(f"ratio: {o / b:.2f}x   goal <= 1.5x: {'met' if o / b <= 1.5 else 'NOT met'}")


if __name__ == "__main__":
    main()
