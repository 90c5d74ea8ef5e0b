"""`export`: one row per trial (CSV or JSON Lines), formatted from `store.export_rows`.

The columns are exactly what `import` reads back, so export -> import reproduces a campaign.
CSV cells that could run as spreadsheet formulas get a leading apostrophe (undone by import).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from datetime import datetime
from typing import IO, Any

from evo0_eval.report.render.escape import csv_cell
from evo0_eval.store.export_rows import COLUMNS, trial_rows

__all__ = ["COLUMNS", "csv_values", "trial_rows", "write_csv", "write_jsonl"]


def _iso(t: datetime | None) -> str | None:
    return t.isoformat() if t else None


def write_jsonl(rows: Iterator[dict], out: IO[str]) -> int:
    count = 0
    for d in rows:
        for key in ("started_at", "ended_at", "recorded_at"):
            d[key] = _iso(d[key])
        if d["success"] is not None:
            d["success"] = bool(d["success"])
        out.write(json.dumps(d, ensure_ascii=False) + "\n")
        count += 1
    return count


def csv_values(d: dict) -> list[Any]:
    """Spreadsheet-friendly: y/n for booleans, stage=y|n lists, comma-separated tags."""
    out = []
    for key in COLUMNS:
        v = d[key]
        if key == "success":
            v = "" if v is None else ("y" if v else "n")
        elif key == "stages":
            v = "" if v is None else ",".join(f"{k}={'y' if p else 'n'}" for k, p in v.items())
        elif key == "tags":
            v = ",".join(v)
        elif isinstance(v, datetime):
            v = v.isoformat()
        out.append("" if v is None else csv_cell(v))
    return out


def write_csv(rows: Iterator[dict], out: IO[str]) -> int:
    w = csv.writer(out)
    w.writerow(COLUMNS)
    count = 0
    for d in rows:
        w.writerow(csv_values(d))
        count += 1
    return count
