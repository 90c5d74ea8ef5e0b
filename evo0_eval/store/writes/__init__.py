"""The store's writes: campaigns, trials, outcomes and events, one transaction each, and the
one-transaction bulk insert of an import."""
