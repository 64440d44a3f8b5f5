"""Maintenance events and valve lives; the valve's current life and each snapshot's life; the
valve's usage-rate statistics for calendar dates.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-16

Existing valves and snapshots are in their first life.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects.postgresql import JSONB

revision: str = '0005'
down_revision: str | None = '0004'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

BigId = sa.BigInteger().with_variant(sa.Integer(), "sqlite")


def upgrade() -> None:
    with op.batch_alter_table("valves") as batch:
        batch.add_column(sa.Column("life", sa.Integer(), nullable=False, server_default="1"))
        batch.add_column(sa.Column("usage_rate", sa.JSON().with_variant(JSONB(), "postgresql")))
        batch.add_column(sa.Column("usage_rate_high", sa.Float()))
    with op.batch_alter_table("prognosis_snapshots") as batch:
        batch.add_column(sa.Column("life", sa.Integer(), nullable=False, server_default="1"))
    op.create_table(
        "maintenance_events",
        sa.Column("id", BigId, primary_key=True, autoincrement=True),
        sa.Column("valve_id", sa.String(64), sa.ForeignKey("valves.valve_id", ondelete="CASCADE",
                                                           name="fk_maintenance_events_valve_id_valves"),
                  nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("t", sa.Float(), nullable=False),
        sa.Column("note", sa.String(1000)),
        sa.Column("life", sa.Integer(), nullable=False),
        sa.Column("usage_time_s", sa.Float(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_maintenance_events"),
    )
    op.create_index("ix_maintenance_events_valve_id_t", "maintenance_events", ["valve_id", "t"])
    op.create_table(
        "valve_lives",
        sa.Column("valve_id", sa.String(64), sa.ForeignKey("valves.valve_id", ondelete="CASCADE",
                                                           name="fk_valve_lives_valve_id_valves"),
                  nullable=False),
        sa.Column("life", sa.Integer(), nullable=False),
        sa.Column("model_id", sa.String(64), nullable=False),
        sa.Column("started_t", sa.Float()),
        sa.Column("ended_t", sa.Float()),
        sa.Column("ended_by", sa.String(16)),
        sa.Column("usage_time_s", sa.Float()),
        sa.Column("eol_usage_s", sa.Float()),
        sa.Column("eol_source", sa.String(16)),
        sa.PrimaryKeyConstraint("valve_id", "life", name="pk_valve_lives"),
    )
    op.execute("INSERT INTO valve_lives (valve_id, life, model_id) SELECT valve_id, 1, model_id FROM valves")


def downgrade() -> None:
    op.drop_table("valve_lives")
    op.drop_index("ix_maintenance_events_valve_id_t", table_name="maintenance_events")
    op.drop_table("maintenance_events")
    with op.batch_alter_table("prognosis_snapshots") as batch:
        batch.drop_column("life")
    with op.batch_alter_table("valves") as batch:
        batch.drop_column("usage_rate_high")
        batch.drop_column("usage_rate")
        batch.drop_column("life")
