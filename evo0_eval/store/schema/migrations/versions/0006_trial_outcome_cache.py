"""trials cache their current outcome: success, score, operator, started_at, ended_at

Revision ID: 0006
Revises: 0005

The report's per-cell counts and campaign span are one GROUP BY over `trials` alone: at a
million trials, joining every trial to its outcome cost as much again as the scan itself.
The cached columns mirror the outcome `trials.outcome_id` points at (NULL when there is
none); every writer of `outcome_id` sets them in the same statement or flush
(store/writes/outcome_versions.py, store/writes/bulk.py). Existing rows are filled in by one
UPDATE here. `ix_trials_cell` is rebuilt
so that the report's one GROUP BY is answered from the index alone: the grouped columns in
index order (SQLite aggregates during the scan, no sort), then the span's times (a covering
scan: no lookup of the table row per trial, where the cell counts plus a second,
table-visiting query for the span took longer).
"""

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None

CELL_OLD = ["campaign_id", "task", "condition", "level", "policy", "status", "outcome_id"]
CELL_NEW = [
    "campaign_id",
    "task",
    "condition",
    "level",
    "policy",
    "status",
    "success",
    "score",
    "binding",
    "operator",
    "started_at",
    "ended_at",
]
CACHED = ("success", "score", "operator", "started_at", "ended_at")


def upgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_index("ix_trials_cell")
        batch_op.add_column(sa.Column("success", sa.Boolean(), nullable=True))
        batch_op.add_column(sa.Column("score", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("operator", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("started_at", sa.DateTime(), nullable=True))
        batch_op.add_column(sa.Column("ended_at", sa.DateTime(), nullable=True))
    cols = ", ".join(CACHED)
    op.execute(
        f"UPDATE trials SET ({cols}) = (SELECT {cols} FROM outcomes "
        "WHERE outcomes.id = trials.outcome_id) WHERE outcome_id IS NOT NULL"
    )
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.create_index("ix_trials_cell", CELL_NEW, unique=False)


def downgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_index("ix_trials_cell")
        for name in reversed(CACHED):
            batch_op.drop_column(name)
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.create_index("ix_trials_cell", CELL_OLD, unique=False)
