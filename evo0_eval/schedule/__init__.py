"""The schedule: `planner` turns a protocol and a seed into the ordered trials (pure)."""
