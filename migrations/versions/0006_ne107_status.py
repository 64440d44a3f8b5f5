"""NAMUR NE 107 status: each valve's stored status, its rank (for sorting and filtering), the
receive time of its last batch and when its telemetry turns stale, the travel deviation under
way; each model's status rules.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects.postgresql import JSONB

revision: str = '0006'
down_revision: str | None = '0005'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

Json = sa.JSON().with_variant(JSONB(), "postgresql")


def upgrade() -> None:
    with op.batch_alter_table("valves") as batch:
        batch.add_column(sa.Column("ne107", Json))
        batch.add_column(sa.Column("ne107_rank", sa.Integer()))
        batch.add_column(sa.Column("received_at", sa.DateTime(timezone=True)))
        batch.add_column(sa.Column("ne107_stale_at", sa.DateTime(timezone=True)))
        batch.add_column(sa.Column("travel", Json))
    op.create_index("ix_valves_ne107_rank_valve_id", "valves", ["ne107_rank", "valve_id"])
    with op.batch_alter_table("valve_models") as batch:
        batch.add_column(sa.Column("status_rules", Json))


def downgrade() -> None:
    with op.batch_alter_table("valve_models") as batch:
        batch.drop_column("status_rules")
    op.drop_index("ix_valves_ne107_rank_valve_id", table_name="valves")
    with op.batch_alter_table("valves") as batch:
        batch.drop_column("travel")
        batch.drop_column("ne107_stale_at")
        batch.drop_column("received_at")
        batch.drop_column("ne107_rank")
        batch.drop_column("ne107")
