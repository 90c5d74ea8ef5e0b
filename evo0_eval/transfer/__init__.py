"""Data in and out of the store: `export` (trials as CSV/JSONL rows) and `import`
(rows checked against a protocol, then one bulk write). No SQL here: the row query is
`store.reads.trial_table`, the write `store.writes.bulk`."""
