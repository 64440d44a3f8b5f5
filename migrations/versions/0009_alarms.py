"""Alarms with acknowledgement and their history; per valve, the conditions with an active
alarm and whether its stale-telemetry alarm is raised.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects.postgresql import JSONB

revision: str = '0009'
down_revision: str | None = '0008'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

Json = sa.JSON().with_variant(JSONB(), "postgresql")
BigId = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
ACTIVE = sa.text("state = 'active'")


def upgrade() -> None:
    with op.batch_alter_table("valves") as batch:
        batch.add_column(sa.Column("alarm_conditions", Json))
        batch.add_column(sa.Column("stale_alarmed", sa.Boolean(), nullable=False, server_default=sa.false()))
    op.create_index("ix_valves_ne107_stale_at", "valves", ["ne107_stale_at"])
    op.create_table(
        "alarms",
        sa.Column("id", BigId, primary_key=True, autoincrement=True),
        sa.Column("valve_id", sa.String(64), sa.ForeignKey("valves.valve_id", ondelete="CASCADE",
                                                           name="fk_alarms_valve_id_valves"), nullable=False),
        sa.Column("life", sa.Integer(), nullable=False),
        sa.Column("condition", sa.String(32), nullable=False),
        sa.Column("severity", sa.String(32), nullable=False),
        sa.Column("severity_rank", sa.Integer(), nullable=False),
        sa.Column("message", sa.String(500), nullable=False),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("acknowledged", sa.Boolean(), nullable=False),
        sa.Column("acknowledged_by", sa.String(100)),
        sa.Column("acknowledged_at", sa.DateTime(timezone=True)),
        sa.Column("ack_note", sa.String(500)),
        sa.Column("silenced_until", sa.DateTime(timezone=True)),
        sa.Column("raised_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("cleared_at", sa.DateTime(timezone=True)),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("state IN ('active', 'cleared')", name=op.f('ck_alarms_state')),
        sa.PrimaryKeyConstraint("id", name="pk_alarms"),
    )
    op.create_index("uq_alarms_valve_id_condition_active", "alarms", ["valve_id", "condition"], unique=True,
                    sqlite_where=ACTIVE, postgresql_where=ACTIVE)
    op.create_index("ix_alarms_state_severity_rank_id", "alarms", ["state", "severity_rank", "id"])
    op.create_index("ix_alarms_valve_id_id", "alarms", ["valve_id", "id"])
    op.create_table(
        "alarm_transitions",
        sa.Column("id", BigId, primary_key=True, autoincrement=True),
        sa.Column("alarm_id", BigId, sa.ForeignKey("alarms.id", ondelete="CASCADE",
                                                   name="fk_alarm_transitions_alarm_id_alarms"), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("by", sa.String(100)),
        sa.Column("note", sa.String(500)),
        sa.Column("silenced_until", sa.DateTime(timezone=True)),
        sa.Column("alarm", Json, nullable=False),
        sa.CheckConstraint("kind IN ('raised', 'acknowledged', 'silenced', 'cleared')",
                           name=op.f('ck_alarm_transitions_kind')),
        sa.PrimaryKeyConstraint("id", name="pk_alarm_transitions"),
    )
    op.create_index("ix_alarm_transitions_alarm_id_id", "alarm_transitions", ["alarm_id", "id"])


def downgrade() -> None:
    op.drop_index("ix_alarm_transitions_alarm_id_id", table_name="alarm_transitions")
    op.drop_table("alarm_transitions")
    op.drop_index("ix_alarms_valve_id_id", table_name="alarms")
    op.drop_index("ix_alarms_state_severity_rank_id", table_name="alarms")
    op.drop_index("uq_alarms_valve_id_condition_active", table_name="alarms")
    op.drop_table("alarms")
    op.drop_index("ix_valves_ne107_stale_at", table_name="valves")
    with op.batch_alter_table("valves") as batch:
        batch.drop_column("stale_alarmed")
        batch.drop_column("alarm_conditions")
