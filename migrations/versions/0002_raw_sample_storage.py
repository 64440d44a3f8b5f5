"""Raw sample columns stored uncompressed on PostgreSQL.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13

Packed float64 samples barely compress, so PostgreSQL's default TOAST strategy (EXTENDED: try
pglz on every value over ~2 kB) spends CPU on each 600-sample batch for nothing; EXTERNAL
stores them out of line without trying. SQLite has no such setting: nothing to do there.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = '0002'
down_revision: str | None = '0001'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS = ("t_s", "command_ma", "position_deg")


def _set_storage(strategy: str) -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    op.execute("ALTER TABLE telemetry_batches "
               + ", ".join(f"ALTER COLUMN {c} SET STORAGE {strategy}" for c in COLUMNS))


def upgrade() -> None:
    _set_storage("EXTERNAL")


def downgrade() -> None:
    _set_storage("EXTENDED")
