"""Drawing a `Report`: `layout` and `sections` build format-neutral grids, `escape` makes
user text literal for each format, then one module per format (`terminal`, `markdown`,
`latex`, `html`, `data` for JSON and CSV), `plots` (matplotlib) and `output` (files, stdout)."""
