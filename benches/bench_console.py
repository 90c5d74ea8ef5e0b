"""Web console: POST outcome -> next trial rendered, p50/p99 over N trials, against a real
`evo0-eval serve` process on loopback, against the CLI's operator step (bench_operator.py's
scripted session) in the same run, the two interleaved step by step so both see the same
machine load. Goal (issue 21): the API step's p50 <= 2x the CLI's, same run; the load
average before and after is printed, since the 2-core VM is shared.

Two console paths are timed per trial:
- api:  POST /api/v1/trials/{id}/outcome, whose answer carries the next trial (`next`), as a
        robot runtime steps (one round trip; it was POST then GET /api/v1/next)
- page: POST the page's form (CSRF token, submission key), follow the 303 to the rendered
        HTML of the next trial (what the phone does)
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

N_TRIALS = int(os.environ.get("BENCH_TRIALS", "500"))
os.environ["BENCH_TRIALS"] = str(N_TRIALS)  # the CLI baseline runs the same count
sys.path.insert(0, str(Path(__file__).parent))
import bench_operator  # noqa: E402

PROTOCOL = bench_operator.PROTOCOL


def start_server(workdir: Path) -> tuple[subprocess.Popen, str]:
    proto = workdir / "web.yaml"
    proto.write_text(PROTOCOL)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "evo0_eval",
            "serve",
            str(proto),
            "--db",
            str(workdir / "web.db"),
            "--port",
            str(port),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    while "Ctrl-C stops" not in (line := p.stdout.readline()):
        if not line:
            raise RuntimeError("serve exited early")
    return p, f"http://127.0.0.1:{port}"


class CliSteps:
    """bench_operator's CLI session, one timed step at a time (interleaved with the console's,
    so both see the same machine load)."""

    def __init__(self, workdir: Path):
        proto = workdir / "cli.yaml"
        proto.write_text(PROTOCOL)
        self.p = subprocess.Popen(
            [sys.executable, "-m", "evo0_eval", "run", str(proto), "--db", str(workdir / "cli.db")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        bench_operator.read_until(self.p, "Policy code")

    def step(self, last: bool) -> float:
        self.p.stdin.write("\ny\n")  # rollout done, success (no tags are asked after a success)
        self.p.stdin.flush()
        t = time.perf_counter()
        self.p.stdin.write("\n")  # notes: the last answer
        self.p.stdin.flush()
        bench_operator.read_until(self.p, "complete" if last else "Policy code")
        return (time.perf_counter() - t) * 1000

    def close(self) -> None:
        self.p.wait(timeout=30)


class ConsoleSteps:
    def __init__(self, client, base: str):
        self.c, self.base = client, base
        self.html = client.get(base + "/").text
        self.nxt = client.get(base + "/api/v1/next").json()
        self.i = 0

    def api(self) -> float:
        """POST /api/v1/trials/{id}/outcome; its `next` is the following trial."""
        self.i += 1
        t = time.perf_counter()
        r = self.c.post(
            f"{self.base}/api/v1/trials/{self.nxt['trial']}/outcome",
            json={"score": True, "tags": [], "notes": "", "key": f"a{self.i}"},
        )
        r.raise_for_status()
        took = (time.perf_counter() - t) * 1000
        self.nxt = r.json()["next"]  # the saved outcome carries the next trial
        self.html = None
        return took

    def page(self) -> float:
        """POST the page's form, follow the 303 to the next trial's HTML (the phone)."""
        if self.html is None:
            self.html = self.c.get(self.base + "/").text
        html = self.html
        trial = re.search(r'action="/trials/(\d+)/outcome"', html).group(1)
        form = {
            "csrf": re.search(r'name="csrf" value="([^"]+)"', html).group(1),
            "key": re.search(r'name="key" value="([^"]+)"', html).group(1),
            "success": "y",
        }
        t = time.perf_counter()
        r = self.c.post(f"{self.base}/trials/{trial}/outcome", data=form, follow_redirects=True)
        r.raise_for_status()
        took = (time.perf_counter() - t) * 1000
        self.html = r.text
        nxt = self.c.get(self.base + "/api/v1/next")
        self.nxt = nxt.json() if nxt.status_code == 200 else None
        return took


def run_interleaved(workdir: Path) -> tuple[list[float], list[float], list[float]]:
    """One CLI step, then one console step (API and page alternating), N times."""
    import httpx

    cli, api, page = [], [], []
    server, base = start_server(workdir)
    steps = CliSteps(workdir)
    try:
        with httpx.Client() as c:
            con = ConsoleSteps(c, base)
            for i in range(N_TRIALS):
                cli.append(steps.step(last=i == N_TRIALS - 1))
                (api if i % 2 == 0 else page).append(con.api() if i % 2 == 0 else con.page())
        steps.close()
    finally:
        server.terminate()
        server.wait(timeout=30)
    return cli, api, page


def line(label: str, v: list[float]) -> tuple[float, float]:
    p50, p99 = bench_operator.pct(v, 50), bench_operator.pct(v, 99)
    print(f"{label:<44} p50 {p50:6.2f} ms  p99 {p99:6.2f} ms  (n={len(v)})")
    return p50, p99


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    before = load()
    with tempfile.TemporaryDirectory() as d:
        cli, api, page = run_interleaved(Path(d))
    print(
        f"trials: {N_TRIALS} per face (console: alternately via the API and the page), "
        f"steps interleaved CLI/console; load average {before} before, {load()} after"
    )
    c50, c99 = line("CLI: score entered -> next trial shown", cli)
    for label, v, goal in (
        ("console API: POST outcome (answer carries next)", api, True),
        ("console page: POST form -> next page HTML", page, False),
    ):
        p50, p99 = line(label, v)
        verdict = f"  goal p50 <= 2x: {'met' if p50 <= 2 * c50 else 'NOT met'}" if goal else ""
        print(f"{'':<44} vs CLI: p50 {p50 / c50:.2f}x  p99 {p99 / c99:.2f}x{verdict}")


if __name__ == "__main__":
    main()
