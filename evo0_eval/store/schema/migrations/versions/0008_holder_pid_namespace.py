"""lock and claim holders record their PID namespace

Revision ID: 0008
Revises: 0007

A holder's PID says whether it is alive only where that PID means the same process: the same
host and the same PID namespace (containers share hostnames). `pid_ns` names the holder's
namespace and boot (`store.leases.holders.pid_namespace`); a row without it (written before 0008, or
by a host that cannot tell) is judged by its lease time alone.
"""

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    for table in ("locks", "cell_claims"):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.add_column(sa.Column("pid_ns", sa.String(length=64), nullable=True))


def downgrade() -> None:
    for table in ("cell_claims", "locks"):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.drop_column("pid_ns")
