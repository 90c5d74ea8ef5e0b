"""Kept only for `importer.py` / `exporter.py`, which move to `transfer/` in a parallel change
and still import from here: the escaping lives in `report.render.escape`. Delete this module
once they import `evo0_eval.report.render.escape` directly."""

from evo0_eval.report.render.escape import csv_cell, csv_uncell

__all__ = ["csv_cell", "csv_uncell"]
