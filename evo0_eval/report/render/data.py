"""Machine-readable reports: JSON (the contract in `model`) and tidy CSV, one file per row
kind with one value per column; text cells that look like formulas are neutralised."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from evo0_eval.report.durations import DURATION_COLUMNS
from evo0_eval.report.model import Report
from evo0_eval.report.model_descriptive import TAG_KEYS
from evo0_eval.report.model_rows import CELL_KEYS, COMPARISON_KEYS, POOLED_KEYS
from evo0_eval.report.render.escape import csv_text, json_text

CELL_COLUMNS = (
    *CELL_KEYS,
    "label",
    "k",
    "invalid",
    "pending",
    "percent_of_max",
    "max_score",
    "note",
    "ref_source",
    "ref_value",
    "ref_k",
    "ref_n",
    "ref_p_value",
    "ref_test",
)
COMPARISON_COLUMNS = (*COMPARISON_KEYS, "prob_better", "paired_p", "paired_n", "paired_test")
POOLED_COLUMNS = (*POOLED_KEYS, "odds_ratio", "strata")
AVERAGE_COLUMNS = ("table", "policy", "value", "tasks", "trials", "descriptive")
TAG_COLUMNS = (*TAG_KEYS, "label", "share")


def render_json(report: Report) -> str:
    return (
        json_text(json.dumps(report.to_dict(), indent=1, ensure_ascii=False, allow_nan=False))
        + "\n"
    )


def csv_tables(report: Report) -> dict[str, tuple[tuple[str, ...], list[dict]]]:
    d = report.to_dict()
    return {
        "cells": (CELL_COLUMNS, d["cells"]),
        "comparisons": (COMPARISON_COLUMNS, d["comparisons"]),
        "pooled": (POOLED_COLUMNS, d["pooled"]),
        "descriptive": (AVERAGE_COLUMNS, d["descriptive"]),
        "tags": (TAG_COLUMNS, d["tags"]),
        "durations": (DURATION_COLUMNS, d["durations"]),
    }


def write_rows(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for row in rows:
            w.writerow([_value(row.get(c)) for c in columns])


def _value(v: object) -> object:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return csv_text(v)


def write_csv(report: Report, out: Path, stem: str = "report") -> list[Path]:
    """`STEM-cells.csv`, `STEM-comparisons.csv`, `STEM-pooled.csv`, `STEM-descriptive.csv`,
    `STEM-tags.csv`, `STEM-durations.csv`."""
    paths = []
    for name, (columns, rows) in csv_tables(report).items():
        path = out / f"{stem}-{name}.csv"
        write_rows(path, columns, rows)
        paths.append(path)
    return paths
