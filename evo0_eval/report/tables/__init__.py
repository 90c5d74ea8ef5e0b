"""From a protocol (or a published reference) to a report's tables: `spec` lays out the
columns, `build` computes every cell's statistics from counts, `reference` loads published
results and `reference_report` sets them beside a campaign or shows them on their own."""
