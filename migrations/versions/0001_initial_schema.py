"""Initial schema of the valve-health service.

Revision ID: 0001
Revises:
Create Date: 2026-12-13

Tables: valve_models, surrogates, refit_jobs, valves, telemetry_batches, prognosis_snapshots.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = '0001'
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_T = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")
BIG_ID = sa.BigInteger().with_variant(sa.Integer(), "sqlite")  # SQLite autoincrements INTEGER only


def upgrade() -> None:
    op.create_table('valve_models',
    sa.Column('model_id', sa.String(length=64), nullable=False),
    sa.Column('version', sa.Integer(), nullable=False),
    sa.Column('params', JSON_T, nullable=False),
    sa.Column('tuning', JSON_T, nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('updated_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('model_id', name=op.f('pk_valve_models'))
    )
    op.create_table('refit_jobs',
    sa.Column('id', BIG_ID, autoincrement=True, nullable=False),
    sa.Column('model_id', sa.String(length=64), nullable=False),
    sa.Column('model_version', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('attempts', sa.Integer(), nullable=False),
    sa.Column('claimed_by', sa.String(length=128), nullable=True),
    sa.Column('claimed_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('finished_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.CheckConstraint("status IN ('queued', 'running', 'done', 'failed', 'superseded')", name=op.f('ck_refit_jobs_status')),
    sa.ForeignKeyConstraint(['model_id'], ['valve_models.model_id'], name=op.f('fk_refit_jobs_model_id_valve_models'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_refit_jobs'))
    )
    op.create_index('ix_refit_jobs_status_id', 'refit_jobs', ['status', 'id'])

    op.create_table('surrogates',
    sa.Column('id', BIG_ID, autoincrement=True, nullable=False),
    sa.Column('model_id', sa.String(length=64), nullable=False),
    sa.Column('model_version', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('fit', JSON_T, nullable=True),
    sa.Column('coefficients', JSON_T, nullable=True),
    sa.Column('domain', JSON_T, nullable=True),
    sa.Column('max_rel_error', sa.Float(), nullable=True),
    sa.Column('rms_rel_error', sa.Float(), nullable=True),
    sa.Column('message', sa.Text(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('updated_at', sa.DateTime(timezone=True), nullable=False),
    sa.CheckConstraint("status IN ('pending', 'fitting', 'ready', 'failed')", name=op.f('ck_surrogates_status')),
    sa.ForeignKeyConstraint(['model_id'], ['valve_models.model_id'], name=op.f('fk_surrogates_model_id_valve_models'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_surrogates')),
    sa.UniqueConstraint('model_id', 'model_version', name=op.f('uq_surrogates_model_id_model_version'))
    )
    op.create_table('valves',
    sa.Column('valve_id', sa.String(length=64), nullable=False),
    sa.Column('model_id', sa.String(length=64), nullable=False),
    sa.Column('label', sa.String(length=200), nullable=True),
    sa.Column('site', sa.String(length=100), nullable=True),
    sa.Column('estimate', JSON_T, nullable=True),
    sa.Column('samples', sa.BigInteger(), nullable=False),
    sa.Column('batches', sa.Integer(), nullable=False),
    sa.Column('usage_time_s', sa.Float(), nullable=False),
    sa.Column('last_t', sa.Float(), nullable=True),
    sa.Column('prognosis', JSON_T, nullable=True),
    sa.Column('model_version', sa.Integer(), nullable=True),
    sa.Column('rul_mean_s', sa.Float(), nullable=True),
    sa.Column('rul_p05_s', sa.Float(), nullable=True),
    sa.Column('rul_p10_s', sa.Float(), nullable=True),
    sa.Column('rul_p50_s', sa.Float(), nullable=True),
    sa.Column('rul_p95_s', sa.Float(), nullable=True),
    sa.Column('status', sa.String(length=32), nullable=True),
    sa.Column('converged', sa.Boolean(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('updated_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['model_id'], ['valve_models.model_id'], name=op.f('fk_valves_model_id_valve_models'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('valve_id', name=op.f('pk_valves'))
    )
    op.create_index(op.f('ix_valves_model_id'), 'valves', ['model_id'])
    op.create_index('ix_valves_rul_p10_s', 'valves', ['rul_p10_s'])
    op.create_index('ix_valves_rul_p50_s', 'valves', ['rul_p50_s'])
    op.create_index('ix_valves_site_rul_p50_s', 'valves', ['site', 'rul_p50_s'])

    op.create_table('prognosis_snapshots',
    sa.Column('id', BIG_ID, autoincrement=True, nullable=False),
    sa.Column('valve_id', sa.String(length=64), nullable=False),
    sa.Column('last_t', sa.Float(), nullable=False),
    sa.Column('usage_time_s', sa.Float(), nullable=False),
    sa.Column('samples', sa.BigInteger(), nullable=False),
    sa.Column('model_version', sa.Integer(), nullable=False),
    sa.Column('rul_p50_s', sa.Float(), nullable=True),
    sa.Column('prognosis', JSON_T, nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['valve_id'], ['valves.valve_id'], name=op.f('fk_prognosis_snapshots_valve_id_valves'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_prognosis_snapshots'))
    )
    op.create_index('ix_prognosis_snapshots_valve_id_last_t', 'prognosis_snapshots', ['valve_id', 'last_t'])

    op.create_table('telemetry_batches',
    sa.Column('id', BIG_ID, autoincrement=True, nullable=False),
    sa.Column('valve_id', sa.String(length=64), nullable=False),
    sa.Column('batch_id', sa.String(length=128), nullable=True),
    sa.Column('t0', sa.Float(), nullable=False),
    sa.Column('t1', sa.Float(), nullable=False),
    sa.Column('n', sa.Integer(), nullable=False),
    sa.Column('t_s', sa.LargeBinary(), nullable=False),
    sa.Column('command_ma', sa.LargeBinary(), nullable=False),
    sa.Column('position_deg', sa.LargeBinary(), nullable=False),
    sa.Column('model_version', sa.Integer(), nullable=False),
    sa.Column('received_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['valve_id'], ['valves.valve_id'], name=op.f('fk_telemetry_batches_valve_id_valves'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_telemetry_batches')),
    sa.UniqueConstraint('valve_id', 'batch_id', name=op.f('uq_telemetry_batches_valve_id_batch_id'))
    )
    op.create_index('ix_telemetry_batches_valve_id_t0', 'telemetry_batches', ['valve_id', 't0'])



def downgrade() -> None:
    op.drop_index('ix_telemetry_batches_valve_id_t0', table_name='telemetry_batches')

    op.drop_table('telemetry_batches')
    op.drop_index('ix_prognosis_snapshots_valve_id_last_t', table_name='prognosis_snapshots')

    op.drop_table('prognosis_snapshots')
    op.drop_index('ix_valves_site_rul_p50_s', table_name='valves')
    op.drop_index('ix_valves_rul_p50_s', table_name='valves')
    op.drop_index('ix_valves_rul_p10_s', table_name='valves')
    op.drop_index(op.f('ix_valves_model_id'), table_name='valves')

    op.drop_table('valves')
    op.drop_table('surrogates')
    op.drop_index('ix_refit_jobs_status_id', table_name='refit_jobs')

    op.drop_table('refit_jobs')
    op.drop_table('valve_models')
