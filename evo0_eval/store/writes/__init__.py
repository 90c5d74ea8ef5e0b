"""The store's writes, one transaction each: a campaign's lifecycle (`lifecycle`), outcome
versions (`outcome_versions`), invalidation with its replacement (`invalidation`), rollout
events (`rollouts`), all appending to the audit journal (`journal`), the row lookups they
start from (`lookups`), and the one-transaction bulk insert of an import (`bulk`)."""
