"""lock lease: a token for compare-and-set takeover and an expiry refreshed by the holder

Revision ID: 0003
Revises: 0002
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # A lock row of the old shape has no token to compare against; locks are transient
    # (one per running `run`), so they are dropped rather than guessed at.
    op.execute("DELETE FROM locks")
    with op.batch_alter_table("locks", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("token", sa.String(length=32), nullable=False, server_default="")
        )
        batch_op.add_column(
            sa.Column(
                "expires_at", sa.DateTime(), nullable=False, server_default="1970-01-01 00:00:00"
            )
        )


def downgrade() -> None:
    with op.batch_alter_table("locks", schema=None) as batch_op:
        batch_op.drop_column("expires_at")
        batch_op.drop_column("token")
