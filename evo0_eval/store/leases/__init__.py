"""Leases and claims: who holds a campaign (the runner's lock) or a cell (a station's claim), and
whether that hold is still live."""
