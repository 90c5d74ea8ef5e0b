"""Reports, and only reports: `stats` (the statistics), `tables` (which table a protocol
becomes, building its statistics, published reference data), `render` (layouts, escaping,
one module per output format, plots, writing files), `collect` (the store's frozen counts ->
a `Report`) and `model` (the report's rows and JSON contract). Nothing here runs SQL or holds
a session: the counts come from `evo0_eval.store.reads.queries`."""
