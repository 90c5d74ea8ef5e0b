"""Reports: statistics, the paper's reference data, table layouts and renderers."""
