"""Thin typer commands over the library API; heavy imports stay inside the commands."""
