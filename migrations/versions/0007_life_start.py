"""A valve life's starting friction and wear-rate prior, when a repair leaves the valve short of
new.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16

Existing lives started from the model's nominal state (both null).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0007'
down_revision: str | None = '0006'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("valve_lives") as batch:
        batch.add_column(sa.Column("start_friction", sa.Float()))
        batch.add_column(sa.Column("start_wear_rate", sa.Float()))


def downgrade() -> None:
    with op.batch_alter_table("valve_lives") as batch:
        batch.drop_column("start_wear_rate")
        batch.drop_column("start_friction")
