"""The store: every SQL statement, the sessions, the migrations (SQLite and PostgreSQL)."""
