"""Per-minute telemetry rollups, kept when raw batches are pruned.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16

With a raw retention period set, raw batches older than it are deleted after their minutes are
summarized here (``app/services/retention.py``); the unique (valve_id, minute_t) index serves the
dashboard's per-minute range reads.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0004'
down_revision: str | None = '0003'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

BIG_ID = sa.BigInteger().with_variant(sa.Integer(), "sqlite")  # SQLite autoincrements INTEGER only


def upgrade() -> None:
    op.create_table('telemetry_rollups',
    sa.Column('id', BIG_ID, autoincrement=True, nullable=False),
    sa.Column('valve_id', sa.String(length=64), nullable=False),
    sa.Column('minute_t', sa.Float(), nullable=False),
    sa.Column('n', sa.Integer(), nullable=False),
    sa.Column('position_min_deg', sa.Float(), nullable=False),
    sa.Column('position_max_deg', sa.Float(), nullable=False),
    sa.Column('position_mean_deg', sa.Float(), nullable=False),
    sa.Column('command_changes', sa.Integer(), nullable=False),
    sa.Column('moving_s', sa.Float(), nullable=False),
    sa.Column('model_version', sa.Integer(), nullable=False),
    sa.ForeignKeyConstraint(['valve_id'], ['valves.valve_id'], name=op.f('fk_telemetry_rollups_valve_id_valves'),
                            ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_telemetry_rollups')),
    sa.UniqueConstraint('valve_id', 'minute_t', name=op.f('uq_telemetry_rollups_valve_id_minute_t'))
    )


def downgrade() -> None:
    op.drop_table('telemetry_rollups')
