"""`regress`: did a candidate campaign get worse than a known-good one?

A package of its own, beside `report/`, because it answers a different question with a
different outcome: not tables for a paper but a pass/fail gate for a lab's CI (exit 1 on a
significant drop). It reads the same frozen counts (`store.reads.queries`) and reuses the report's
statistics (`report.stats`), cell layout and policy labels; `check` decides, `render` prints.
"""
