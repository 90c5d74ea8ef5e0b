"""Cold starts of the CLI as ratios to floors measured in the same run, alternating.

- `evo0-eval --help` against a bare typer app with one command (goal <= 1.5x);
- `report --campaign 1 --format json` on a 150-trial real-world campaign against a bare
  `python -c "import sqlalchemy.orm, numpy, scipy.stats"` (goal <= 1.2x);
- `status` on the same database against `python -c "import sqlalchemy.orm"` (goal <= 1.2x).

Two bounds are measured beside them, so a goal that cannot be met says by how much: a typer
app running one command while importing what the command's floor imports (typer converts
parameters through pydantic, so every typer command pays for importing it), against which
`report` and `status` are shown as well (`bound` rows: informative, no goal).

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
BOUND = "import sqlalchemy.orm{extra}\n" + BARE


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
        (folder / "bound_status.py").write_text(BOUND.format(extra=""))
        (folder / "bound_report.py").write_text(BOUND.format(extra=", numpy, scipy.stats"))
        db = folder / "trials.db"
        paper_campaign(db)
        pairs: dict[str, tuple[list[str], list[str], float | None]] = {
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
        report_cmd, status_cmd = pairs["report"][1], pairs["status"][1]
        pairs["report-bound"] = ([py, "bound_report.py", "--name", "y"], report_cmd, None)
        pairs["status-bound"] = ([py, "bound_status.py", "--name", "y"], status_cmd, None)
        times: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in pairs}
        for _ in range(runs):
            for name, (floor, ours, _goal) in pairs.items():
                times[name][0].append(timed(floor, folder))
                times[name][1].append(timed(ours, folder))
    load = os.getloadavg()[0]
    print(f"{runs} alternated runs each, load average {load:.1f} on {os.cpu_count()} cores")
    for name, (_floor, _ours, goal) in pairs.items():
        f, o = statistics.median(times[name][0]), statistics.median(times[name][1])
        verdict = (
            "(bound: typer app + the floor's imports)"
            if goal is None
            else (f"goal <= {goal}x: {'met' if o / f <= goal else 'NOT met'}")
        )
        print(
            f"{name:12s} floor {f * 1000:6.0f} ms  ours {o * 1000:6.0f} ms  "
            f"ratio {o / f:.2f}x  {verdict}"
        )


if __name__ == "__main__":
    main()
