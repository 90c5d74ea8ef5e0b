"""`export`: one row per trial (CSV or JSON Lines), formatted from `store.reads.trial_table`.

The columns are exactly what `import` reads back, so export -> import reproduces a campaign.
CSV cells that could run as spreadsheet formulas get a leading apostrophe (undone by import).

Control characters never reach a terminal raw: JSON Lines always write DEL, the C1 controls
and U+2028/9 as `\\u00NN` escapes (json.dumps already escapes C0; the parsed data is
unchanged), and CSV written to a terminal shows each control character other than tab and
newline as `\\xNN` (`textsafe.visible`). CSV written to a file or a pipe is the stored text,
byte for byte, so export -> import round-trips it.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from datetime import datetime
from typing import IO, Any

from evo0_eval.report.render.escape import csv_cell, json_text
from evo0_eval.store.reads.execution import METRIC_COLUMNS, with_metrics
from evo0_eval.store.reads.trial_table import COLUMNS
from evo0_eval.store.reads.trial_table import trial_rows as table_rows

__all__ = [
    "COLUMNS",
    "EXPORT_COLUMNS",
    "csv_values",
    "is_terminal",
    "trial_rows",
    "write_csv",
    "write_jsonl",
]
# What `import` reads back, then each trial's execution metrics (store.reads.execution):
# measurements of the run, which `import` accepts and leaves out (an import records scores).
EXPORT_COLUMNS = (*COLUMNS, *METRIC_COLUMNS)


def trial_rows(session, campaign_ids: list[int]) -> Iterator[dict]:
    """The rows to export: the trial table's, each with its execution metrics."""
    return with_metrics(session, table_rows(session, campaign_ids))


def is_terminal(out: IO[str]) -> bool:
    isatty = getattr(out, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (OSError, ValueError):
        return False


def _iso(t: datetime | None) -> str | None:
    return t.isoformat() if t else None


def write_jsonl(rows: Iterator[dict], out: IO[str]) -> int:
    count = 0
    for d in rows:
        for key in ("started_at", "ended_at", "recorded_at"):
            d[key] = _iso(d[key])
        if d["success"] is not None:
            d["success"] = bool(d["success"])
        out.write(json_text(json.dumps(d, ensure_ascii=False)) + "\n")
        count += 1
    return count


def csv_values(d: dict) -> list[Any]:
    """Spreadsheet-friendly: y/n for booleans, stage=y|n lists, comma-separated tags."""
    out = []
    for key in EXPORT_COLUMNS:
        v: Any = d.get(key)  # the metrics are absent from a bare trial-table row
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
    shown = is_terminal(out)
    if shown:
        from evo0_eval.textsafe import visible
    w = csv.writer(out)
    w.writerow(EXPORT_COLUMNS)
    count = 0
    for d in rows:
        values = csv_values(d)
        w.writerow([visible(v) for v in values] if shown else values)
        count += 1
    return count
