"""station claims: one row per cell of a campaign scored at several stations

Revision ID: 0005
Revises: 0004

A station takes a cell by setting `station`/`token`/`expires_at` on the cell's row in the
same transaction that finds it free (`FOR UPDATE SKIP LOCKED` on PostgreSQL, under SQLite's
write lock); its heartbeat pushes `expires_at` forward, so a dead station's cell frees itself
without anyone reading a PID from another host. `outcomes.station` names the station that
wrote a score (NULL for single-station runs, imports and the sim), which the export and a
station-stratified analysis read.
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "cell_claims",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("task", sa.String(length=64), nullable=False),
        sa.Column("condition", sa.String(length=64), nullable=True),
        sa.Column("level", sa.String(length=64), nullable=True),
        sa.Column("first_seq", sa.Integer(), nullable=False),
        sa.Column("station", sa.String(length=64), nullable=True),
        sa.Column("token", sa.String(length=32), nullable=True),
        sa.Column("host", sa.String(length=128), nullable=True),
        sa.Column("pid", sa.Integer(), nullable=True),
        sa.Column("claimed_at", sa.DateTime(), nullable=True),
        sa.Column("expires_at", sa.DateTime(), nullable=True),
        sa.ForeignKeyConstraint(["campaign_id"], ["campaigns.id"]),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("cell_claims", schema=None) as batch_op:
        batch_op.create_index("ix_cell_claims_order", ["campaign_id", "first_seq"], unique=True)
    with op.batch_alter_table("outcomes", schema=None) as batch_op:
        batch_op.add_column(sa.Column("station", sa.String(length=64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("outcomes", schema=None) as batch_op:
        batch_op.drop_column("station")
    with op.batch_alter_table("cell_claims", schema=None) as batch_op:
        batch_op.drop_index("ix_cell_claims_order")
    op.drop_table("cell_claims")
