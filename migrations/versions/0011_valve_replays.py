"""Re-estimation jobs: a valve's current life replayed from its stored telemetry under a new
model version, with its checkpoint.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects.postgresql import JSONB

revision: str = '0011'
down_revision: str | None = '0010'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

BigId = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
Json = sa.JSON().with_variant(JSONB(), "postgresql")


def upgrade() -> None:
    op.create_table(
        "valve_replays",
        sa.Column("id", BigId, primary_key=True, autoincrement=True),
        sa.Column("valve_id", sa.String(64), sa.ForeignKey("valves.valve_id", ondelete="CASCADE",
                                                           name="fk_valve_replays_valve_id_valves"),
                  nullable=False),
        sa.Column("model_id", sa.String(64), nullable=False),
        sa.Column("model_version", sa.Integer(), nullable=False),
        sa.Column("life", sa.Integer(), nullable=False),
        sa.Column("reason", sa.String(16), nullable=False),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("through_t", sa.Float()),
        sa.Column("batches_done", sa.Integer(), nullable=False),
        sa.Column("batches_total", sa.Integer()),
        sa.Column("samples_done", sa.BigInteger(), nullable=False),
        sa.Column("estimate", Json),
        sa.Column("usage_rate", Json),
        sa.Column("travel", Json),
        sa.Column("prognosis", Json),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("claimed_by", sa.String(128)),
        sa.Column("claimed_at", sa.DateTime(timezone=True)),
        sa.Column("message", sa.Text()),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True)),
        sa.Column("finished_at", sa.DateTime(timezone=True)),
        sa.PrimaryKeyConstraint("id", name="pk_valve_replays"),
        sa.CheckConstraint("status IN ('queued', 'running', 'done', 'refused', 'superseded', 'failed')",
                           name=op.f("ck_valve_replays_status")),
    )
    op.create_index("ix_valve_replays_valve_id_id", "valve_replays", ["valve_id", "id"])
    op.create_index("ix_valve_replays_status_id", "valve_replays", ["status", "id"])


def downgrade() -> None:
    op.drop_index("ix_valve_replays_status_id", table_name="valve_replays")
    op.drop_index("ix_valve_replays_valve_id_id", table_name="valve_replays")
    op.drop_table("valve_replays")
