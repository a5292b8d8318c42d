"""remote acquisition agents: devices.agent, agent_seen_at, agent_status; tokens.agent, expires_at; runs.analysis_options; run_segments

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-24 06:00:00
"""
from __future__ import annotations

import sqlalchemy as sa
from alembic import op


revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    # nullable: devices and tokens from before belong to no agent
    with op.batch_alter_table('devices', schema=None) as batch_op:
        batch_op.add_column(sa.Column('agent', sa.String(length=100), nullable=True))
        batch_op.add_column(sa.Column('agent_seen_at', sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column('agent_status', sa.JSON(), nullable=True))
        batch_op.create_index(batch_op.f('ix_devices_agent'), ['agent'], unique=False)
    with op.batch_alter_table('tokens', schema=None) as batch_op:
        batch_op.add_column(sa.Column('agent', sa.String(length=100), nullable=True))
        batch_op.add_column(sa.Column('expires_at', sa.DateTime(timezone=True), nullable=True))
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('analysis_options', sa.JSON(), nullable=True))
    op.create_table(
        'run_segments',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('run_id', sa.Integer(), nullable=False),
        sa.Column('seq', sa.Integer(), nullable=False),
        sa.Column('name', sa.String(length=100), nullable=False),
        sa.Column('sha256', sa.String(length=64), nullable=False),
        sa.Column('size_bytes', sa.BigInteger(), nullable=False),
        sa.Column('received_at', sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(['run_id'], ['runs.id'], ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id'),
        sa.UniqueConstraint('run_id', 'seq'),
    )
    with op.batch_alter_table('run_segments', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_run_segments_run_id'), ['run_id'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('run_segments', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_run_segments_run_id'))
    op.drop_table('run_segments')
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.drop_column('analysis_options')
    with op.batch_alter_table('tokens', schema=None) as batch_op:
        batch_op.drop_column('expires_at')
        batch_op.drop_column('agent')
    with op.batch_alter_table('devices', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_devices_agent'))
        batch_op.drop_column('agent_status')
        batch_op.drop_column('agent_seen_at')
        batch_op.drop_column('agent')
