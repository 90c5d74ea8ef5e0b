"""The store's reads: what reports, summaries, exports and the faces ask of a campaign, answered
in SQL as plain rows or frozen counts."""
