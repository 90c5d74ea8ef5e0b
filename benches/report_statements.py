"""Every SQL statement one `report --format json` run issues, timed one by one (issue 11
section 4: their sum should stay within 2x a raw GROUP BY over trials alone).

The report command runs in this process with a cursor hook that records each statement and
its parameters; each SELECT is then replayed on a plain driver connection, executed AND
fetched (SQLite computes most of a GROUP BY while rows are fetched, so timing `execute`
alone would undercount), best of 3, as the raw GROUP BY is. Used by bench_report.py."""

from __future__ import annotations

import contextlib
import io
import tempfile
import time


def driver_connection(db: str):
    if db.startswith("postgresql"):
        import psycopg

        return psycopg.connect(db.replace("postgresql+psycopg://", "postgresql://"))
    import sqlite3

    return sqlite3.connect(db)


def best_of(con, statement: str, params=(), runs: int = 3) -> float:
    best = float("inf")
    for _ in range(runs):
        cur = con.cursor()
        t = time.perf_counter()
        cur.execute(statement, params)
        cur.fetchall()
        best = min(best, time.perf_counter() - t)
        cur.close()
    return best


def report_statements(db: str) -> tuple[float, list[tuple[str, object]]]:
    """(wall seconds of the in-process report command, the statements it ran in order).
    Run twice: the first pays the imports; the second is the one timed and recorded."""
    from sqlalchemy import event
    from sqlalchemy.engine import Engine

    from evo0_eval.cli.report_cmds import report

    seen: list[tuple[str, object]] = []

    def record(conn, cursor, statement, params, context, executemany):
        seen.append((statement, params))

    with tempfile.TemporaryDirectory() as out, contextlib.redirect_stdout(io.StringIO()):
        report(db=db, campaign=[1], format="json", out=out)
        event.listen(Engine, "before_cursor_execute", record)
        try:
            t = time.perf_counter()
            report(db=db, campaign=[1], format="json", out=out)
            wall = time.perf_counter() - t
        finally:
            event.remove(Engine, "before_cursor_execute", record)
    return wall, seen


def plan(con, statement: str, params) -> list[str]:
    """The database's plan of `statement`: SQLite's EXPLAIN QUERY PLAN, PostgreSQL's
    EXPLAIN (ANALYZE, BUFFERS) (heap fetches show whether the scan is index-only)."""
    if hasattr(con, "pgconn"):
        return [r[0] for r in con.execute("EXPLAIN (ANALYZE, BUFFERS) " + statement, params)]
    return [r[-1] for r in con.execute("EXPLAIN QUERY PLAN " + statement, params)]


def breakdown(db: str, raw: float, top: int = 12) -> float:
    """Print each statement's replayed time (largest first) and the sum as a ratio to
    `raw`; returns the sum."""
    wall, seen = report_statements(db)
    con = driver_connection(db)
    timed = []
    try:
        for statement, params in seen:
            head = statement.lstrip().split(None, 1)[0].upper()
            if head not in ("SELECT", "WITH"):
                continue  # PRAGMA, BEGIN, SET ...: no data read
            timed.append(
                (best_of(con, statement, params), " ".join(statement.split()), statement, params)
            )
        biggest = max(timed, default=None)
        shown = plan(con, biggest[2], biggest[3]) if biggest else []
    finally:
        con.close()
    total = sum(t[0] for t in timed)
    print(
        f"report statements: {len(seen)} issued, {len(timed)} SELECTs replayed "
        f"(execute + fetch, best of 3):"
    )
    ranked = sorted(timed, key=lambda t: -t[0])
    for seconds, sql, *_ in ranked[:top]:
        print(f"  {seconds:7.3f} s  {sql[:150]}")
    if ranked[top:]:
        print(f"  {sum(t[0] for t in ranked[top:]):7.3f} s  ({len(ranked) - top} more)")
    print("plan of the largest:\n    " + "\n    ".join(shown))
    print(
        f"report SQL summed: {total:.3f} s = {total / raw:.2f}x the raw GROUP BY "
        f"(goal 2x); in-process report command {wall:.2f} s, of which "
        f"{max(wall - total, 0):.2f} s is not SQL"
    )
    return total


if __name__ == "__main__":
    import sys

    from benches.bench_report import RAW

    target = sys.argv[1]
    raw_con = driver_connection(target)
    raw = best_of(raw_con, RAW)
    raw_con.close()
    print(f"raw GROUP BY: {raw:.3f} s")
    breakdown(target, raw)
