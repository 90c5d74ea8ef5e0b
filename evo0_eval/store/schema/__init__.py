"""Schema and migrations: the models, the engine and its sessions, write transactions, the
Alembic chain and what a database file holds compared with it."""
