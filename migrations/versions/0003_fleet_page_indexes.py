"""Fleet-page indexes that end in the valve id.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-16

``GET /valves?sort=rul`` orders by ``rul_p50_s NULLS LAST, valve_id``. With an index on
``rul_p50_s`` alone both databases still sorted every row to break ties by id (SQLite:
"USE TEMP B-TREE FOR RIGHT PART OF ORDER BY", ~12 ms at 10,000 valves); ending the index in
``valve_id`` lets the first page be read straight off the index (~0.1 ms). Same for the
``rul_p10`` sort and the per-site RUL order.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = '0003'
down_revision: str | None = '0002'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# (old name, old columns) -> (new name, new columns)
CHANGES = (
    (("ix_valves_rul_p50_s", ["rul_p50_s"]), ("ix_valves_rul_p50_s_valve_id", ["rul_p50_s", "valve_id"])),
    (("ix_valves_rul_p10_s", ["rul_p10_s"]), ("ix_valves_rul_p10_s_valve_id", ["rul_p10_s", "valve_id"])),
    (("ix_valves_site_rul_p50_s", ["site", "rul_p50_s"]),
     ("ix_valves_site_rul_p50_s_valve_id", ["site", "rul_p50_s", "valve_id"])),
)


def upgrade() -> None:
    for (old, _), (new, columns) in CHANGES:
        op.create_index(new, "valves", columns)
        op.drop_index(old, table_name="valves")


def downgrade() -> None:
    for (old, old_columns), (new, _) in CHANGES:
        op.create_index(old, "valves", old_columns)
        op.drop_index(new, table_name="valves")
