"""Several stations on one campaign, under load and under `kill -9` (issue 11 §4).

Load: BENCH_STATIONS (4) concurrent `evo0-eval run --station` processes score one binary
campaign of BENCH_TRIALS (2000) scripted trials, on SQLite and on PostgreSQL (a throw-away
server started as tests/pg.py does). Each station is driven through its pipes (the
scripted-input contract): when it shows a trial the driver answers at once and times
answer -> "Saved." (the durable commit included): p50/p99 per backend. Then: trials lost 0,
duplicated 0, `PRAGMA integrity_check` / the consistency queries below clean.

Kill: the same stations on a BENCH_KILL_TRIALS (1000) campaign while a killer sends
`kill -9` to a random station BENCH_KILLS (100) times, some 0-50 ms after a trial's answers
were written (mid-commit), the others between trials, and restarts it under the same name.
Every trial a killed station printed as "Saved." must be stored exactly once (a trial stored
whose "Saved." was never read is counted too), and the campaign completes after restarts.
A dead station's claim is freed at once on its own host (dead pid); the bench also sets
$EVO0_EVAL_CLAIM_LEASE_S=5 (a bench-only knob, see store/leases/claims.py) so nothing waits 60 s.

    python benches/bench_stations.py            # both backends, full size
    BENCH_BACKENDS=sqlite BENCH_TRIALS=400 BENCH_KILLS=10 python benches/bench_stations.py
"""

from __future__ import annotations

import json
import os
import random
import re
import selectors
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STATIONS = int(os.environ.get("BENCH_STATIONS", "4"))
TRIALS = int(os.environ.get("BENCH_TRIALS", "2000"))
KILL_TRIALS = int(os.environ.get("BENCH_KILL_TRIALS", "1000"))
KILLS = int(os.environ.get("BENCH_KILLS", "100"))
BACKENDS = os.environ.get("BENCH_BACKENDS", "sqlite,postgresql").split(",")
CELL_TRIALS = 50  # per policy: 100 trials per cell
SAVED = re.compile(r"^Saved\. Trial (\d+):")
SHOWN = re.compile(r"^--- Trial (\d+) ")
CONSISTENCY = {
    "current outcome of another trial": "SELECT COUNT(*) FROM trials t JOIN outcomes o ON o.id = t.outcome_id "
    "WHERE o.trial_id <> t.id",
    "trials with >1 outcome (no amends here)": "SELECT COUNT(*) FROM (SELECT trial_id FROM outcomes GROUP BY trial_id "
    "HAVING COUNT(*) > 1) x",
    "non-contiguous outcome versions": "SELECT COUNT(*) FROM (SELECT trial_id FROM outcomes GROUP BY trial_id "
    "HAVING MIN(version) <> 1 OR MAX(version) <> COUNT(*)) x",
    "orphan outcomes": "SELECT COUNT(*) FROM outcomes o LEFT JOIN trials t ON t.id = o.trial_id "
    "WHERE t.id IS NULL",
    "done trials without an outcome": "SELECT COUNT(*) FROM trials WHERE status = 'done' AND outcome_id IS NULL",
    "score events != outcomes": "SELECT ABS((SELECT COUNT(*) FROM events WHERE kind = 'score') - "
    "(SELECT COUNT(*) FROM outcomes))",
    "outcomes without a station": "SELECT COUNT(*) FROM outcomes WHERE station IS NULL",
}


def protocol(path: Path, trials: int) -> Path:
    cells = max(1, trials // (2 * CELL_TRIALS))
    per = trials // (2 * cells)
    body = "".join(
        f"  - {{id: t{i}, title: T{i}, instruction: go, trials: {per}}}\n" for i in range(cells)
    )
    path.write_text(
        "name: stations\nversion: 1\nseed: 1\nblinding: true\n"
        "policies: {baseline: a, compare: [b]}\ntasks:\n" + body
    )
    return path


def pct(values: list[float], q: int) -> float:
    if len(values) < 2:
        return values[0] if values else float("nan")
    return statistics.quantiles(values, n=100, method="inclusive")[q - 1]


class Station:
    """One `run --station` process, answered through its pipes as it shows trials."""

    def __init__(self, proto: Path, db: str, name: str, rng: random.Random):
        env = {
            **os.environ,
            "PYTHONUNBUFFERED": "1",
            "PYTHONPATH": str(REPO),
            "EVO0_EVAL_CLAIM_LEASE_S": "5",
        }
        self.name, self.rng = name, rng
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "evo0_eval",
                "run",
                str(proto),
                "--db",
                db,
                "--station",
                name,
                "--operator",
                name,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        self.buf = b""
        self.asked_at: float | None = None
        self.saved: list[int] = []
        self.latencies: list[float] = []
        self.out: list[str] = []

    def feed(self, data: bytes) -> None:
        self.buf += data
        *lines, self.buf = self.buf.split(b"\n")
        for raw in lines:
            line = raw.decode(errors="replace")
            self.out.append(line)
            if SHOWN.match(line):
                ok = self.rng.random() < 0.5
                answer = b"\ny\n\n" if ok else b"\nn\n\n\n"  # rollout, success, (tags,) notes
                try:
                    self.proc.stdin.write(answer)
                    self.proc.stdin.flush()
                except BrokenPipeError:
                    return
                self.asked_at = time.perf_counter()
            elif (m := SAVED.match(line)) is not None:
                self.saved.append(int(m.group(1)))
                if self.asked_at is not None:
                    self.latencies.append((time.perf_counter() - self.asked_at) * 1000)
                    self.asked_at = None


def drive(proto: Path, db: str, kills: int, seed: int = 0) -> dict:
    """Run STATIONS stations to the end, with `kills` kill -9 + restarts on the way."""
    rng = random.Random(seed)
    sel = selectors.DefaultSelector()
    live: dict[str, Station] = {}
    shown_saved: list[int] = []
    latencies: list[float] = []
    killed = restarts = 0
    errors: list[str] = []

    def start(name: str) -> None:
        st = Station(proto, db, name, random.Random(rng.random()))
        live[name] = st
        sel.register(st.proc.stdout, selectors.EVENT_READ, st)

    def stop(st: Station, kill: bool) -> None:
        sel.unregister(st.proc.stdout)
        if kill:
            os.kill(st.proc.pid, signal.SIGKILL)
        rc = st.proc.wait()
        err = st.proc.stderr.read().decode(errors="replace").strip()
        if not kill and rc != 0 and "is finished" not in err:  # a restart that came after
            last = st.out[-1][:120] if st.out else "(no output)"  # the others finished: refused
            errors.append(
                f"{st.name} rc={rc} after {len(st.saved)} saved, last line {last!r}: {err[-300:]}"
            )
        shown_saved.extend(st.saved)
        latencies.extend(st.latencies)
        del live[st.name]

    for i in range(STATIONS):
        start(f"st{i}")
    next_kill = rng.randint(2, 12)
    while live:
        ready = sel.select(timeout=120)
        if not ready:
            raise RuntimeError(f"no station said anything for 120 s: {sorted(live)}")
        for key, _ in ready:
            st: Station = key.data
            data = os.read(st.proc.stdout.fileno(), 65536)
            if not data:
                stop(st, kill=False)
                continue
            st.feed(data)
            if (
                killed < kills
                and len(st.saved) >= next_kill
                and (st.asked_at is not None or rng.random() < 0.5)
            ):
                if st.asked_at is not None:  # answers written: kill somewhere in the commit
                    time.sleep(rng.uniform(0, 0.05))
                stop(st, kill=True)  # half mid-commit (answers written), half between trials
                killed += 1
                restarts += 1
                start(st.name)
                next_kill = rng.randint(2, 12)
    return {
        "shown_saved": shown_saved,
        "latencies": latencies,
        "kills": killed,
        "restarts": restarts,
        "errors": errors,
    }


def check(db: str, shown_saved: list[int], planned: int) -> dict:
    from sqlalchemy import create_engine, text

    from evo0_eval.store.schema.db import resolve_url

    engine = create_engine(resolve_url(db)[0])
    with engine.connect() as c:
        per = dict(
            c.execute(text("SELECT trial_id, COUNT(*) FROM outcomes GROUP BY trial_id")).all()
        )
        done = c.execute(text("SELECT COUNT(*) FROM trials WHERE status = 'done'")).scalar()
        pending = c.execute(text("SELECT COUNT(*) FROM trials WHERE status = 'pending'")).scalar()
        finished = c.execute(
            text("SELECT COUNT(*) FROM campaigns WHERE finished_at IS NOT NULL")
        ).scalar()
        queries = {name: int(c.execute(text(sql)).scalar()) for name, sql in CONSISTENCY.items()}
        if engine.dialect.name == "sqlite":
            queries["PRAGMA integrity_check"] = c.execute(text("PRAGMA integrity_check")).scalar()
    engine.dispose()
    return {
        "planned": planned,
        "done": done,
        "pending": pending,
        "campaign finished": finished == 1,
        "lost (planned - stored once)": planned - sum(1 for n in per.values() if n == 1),
        "duplicated": sum(n - 1 for n in per.values() if n > 1),
        "shown saved": len(shown_saved),
        "shown saved twice": len(shown_saved) - len(set(shown_saved)),
        "shown saved not stored exactly once": sum(1 for t in set(shown_saved) if per.get(t) != 1),
        "stored but Saved. never read (killed mid-commit)": len(set(per) - set(shown_saved)),
        "consistency": queries,
    }


def phase(db: str, workdir: Path, trials: int, kills: int) -> dict:
    proto = protocol(workdir / f"p{trials}-{kills}.yaml", trials)
    t0 = time.perf_counter()
    ran = drive(proto, db, kills)
    wall = time.perf_counter() - t0
    out = check(db, ran["shown_saved"], trials)
    lat = ran["latencies"]
    out.update(
        kills=ran["kills"],
        restarts=ran["restarts"],
        errors=ran["errors"],
        wall_s=round(wall, 1),
        trials_per_min=round(out["done"] / wall * 60),
        commit_ms={"p50": round(pct(lat, 50), 2), "p99": round(pct(lat, 99), 2), "n": len(lat)},
    )
    return out


def databases(kind: str, workdir: Path):
    if kind == "sqlite":
        return str(workdir / "load.db"), str(workdir / "kill.db"), None
    from tests.pg import start_server

    server = start_server()
    return server.fresh_url(), server.fresh_url(), server


def main() -> int:
    results = {}
    bad = False
    for kind in BACKENDS:
        with tempfile.TemporaryDirectory(prefix=f"bench-stations-{kind}-") as tmp:
            load_db, kill_db, server = databases(kind, Path(tmp))
            try:
                load = phase(load_db, Path(tmp), TRIALS, 0)
                kill = phase(kill_db, Path(tmp), KILL_TRIALS, KILLS)
            finally:
                if server is not None:
                    server.stop()
        results[kind] = {"load": load, "kill": kill}
        for name, r in (("load", load), ("kill", kill)):
            clean = (
                r["lost (planned - stored once)"] == 0
                and r["duplicated"] == 0
                and r["shown saved not stored exactly once"] == 0
                and r["pending"] == 0
                and r["campaign finished"]
                and not r["errors"]
                and all(v in (0, "ok") for v in r["consistency"].values())
            )
            bad |= not clean
            print(
                f"{kind:10s} {name}: {r['done']}/{r['planned']} done, lost "
                f"{r['lost (planned - stored once)']}, duplicated {r['duplicated']}, "
                f"kills {r['kills']}, shown-saved {r['shown saved']} (not stored once: "
                f"{r['shown saved not stored exactly once']}), answer->Saved. p50 "
                f"{r['commit_ms']['p50']} ms p99 {r['commit_ms']['p99']} ms, "
                f"{r['trials_per_min']} trials/min, {'clean' if clean else 'NOT CLEAN'}"
            )
    print(
        json.dumps(
            {
                "stations": STATIONS,
                "trials": TRIALS,
                "kill_trials": KILL_TRIALS,
                "kills": KILLS,
                "results": results,
            },
            indent=1,
        )
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
