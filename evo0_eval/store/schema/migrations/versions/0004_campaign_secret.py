"""campaign secret: the per-campaign key of the display codes (structural blinding)

Revision ID: 0004
Revises: 0003

Campaigns created before this revision keep NULL: their trials already carry codes drawn
from the seed, and their replacement codes keep being drawn that way.
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("campaigns", schema=None) as batch_op:
        batch_op.add_column(sa.Column("code_secret", sa.String(length=64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("campaigns", schema=None) as batch_op:
        batch_op.drop_column("code_secret")
