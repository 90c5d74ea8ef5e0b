"""Alembic environment: always run against the connection evo0-eval hands in.

db.py hands in a connection already inside a write transaction (BEGIN IMMEDIATE on SQLite,
with pysqlite's own transaction handling off) and upgrades one revision per call, so a
revision's DDL and its version row commit together. The options below give the same
guarantee when a connection outside a transaction is handed in: SQLite's DDL is
transactional, which Alembic's SQLite dialect does not assume by default."""

from alembic import context

from evo0_eval.store.schema.models import Base

connection = context.config.attributes["connection"]
context.configure(
    connection=connection,
    target_metadata=Base.metadata,
    render_as_batch=True,
    transaction_per_migration=True,
    transactional_ddl=True,
)
with context.begin_transaction():
    context.run_migrations()
