"""Cold starts of the CLI as ratios to floors measured in the same run, alternating.

- `evo0-eval --help` against a bare typer app with one command (goal <= 1.5x);
- `report --campaign 1 --format json` on a 150-trial real-world campaign against a bare
  `python -c "import sqlalchemy.orm, numpy, scipy.stats"` (goal <= 1.2x);
- `status` on the same database against `python -c "import sqlalchemy.orm"` (goal <= 1.2x).

Each command is a fresh interpreter; runs alternate so that they share the machine's noise.
`--runs N` sets the repetitions (median reported).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BARE = """\
import typer
app = typer.Typer()
@app.command()
def hello(name: str = "x") -> None:
    \"\"\"Say hello.\"\"\"
    print(name)
app()
"""


def timed(cmd: list[str], cwd: Path) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=cwd)
    return time.perf_counter() - t


def paper_campaign(db: Path) -> None:
    """The real-world protocol (150 trials) scored with the paper's counts, then unblinded."""
    sys.path.insert(0, str(REPO))
    from tests.report.conftest import paper_outcome, record_all

    record_all(f"sqlite:///{db}", REPO / "protocols" / "realworld.yaml", paper_outcome)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=9)
    runs = parser.parse_args().runs
    py = sys.executable
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        (folder / "bare.py").write_text(BARE)
        db = folder / "trials.db"
        paper_campaign(db)
        pairs = {
            "--help": ([py, "bare.py", "--help"], [py, "-m", "evo0_eval", "--help"], 1.5),
            "report": (
                [py, "-c", "import sqlalchemy.orm, numpy, scipy.stats"],
                [
                    py,
                    "-m",
                    "evo0_eval",
                    "report",
                    "--db",
                    f"sqlite:///{db}",
                    "--campaign",
                    "1",
                    "--format",
                    "json",
                ],
                1.2,
            ),
            "status": (
                [py, "-c", "import sqlalchemy.orm"],
                [py, "-m", "evo0_eval", "status", "--db", f"sqlite:///{db}"],
                1.2,
            ),
        }
        times: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in pairs}
        for _ in range(runs):
            for name, (floor, ours, _goal) in pairs.items():
                times[name][0].append(timed(floor, folder))
                times[name][1].append(timed(ours, folder))
    load = os.getloadavg()[0]
    print(f"{runs} alternated runs each, load average {load:.1f} on {os.cpu_count()} cores")
    for name, (_floor, _ours, goal) in pairs.items():
        f, o = statistics.median(times[name][0]), statistics.median(times[name][1])
        verdict = "met" if o / f <= goal else "NOT met"
        print(
            f"{name:8s} floor {f * 1000:6.0f} ms  ours {o * 1000:6.0f} ms  "
            f"ratio {o / f:.2f}x  goal <= {goal}x: {verdict}"
        )


if __name__ == "__main__":
    main()
