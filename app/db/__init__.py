"""Persistence plumbing: engine and sessions (``engine``), migrations at start (``migrate``),
the SQLite WAL checkpointer (``checkpointer``) and driver-cursor statements (``driver_statement``)."""
