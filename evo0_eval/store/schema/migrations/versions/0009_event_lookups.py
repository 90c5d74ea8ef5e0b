"""indexes for the operator step's event reads

Revision ID: 0009
Revises: 0008

The operator step reads the campaign's latest start/score/undo/invalidate event, a trial's
own latest one, its route faults and the campaign's unblind event. With only the
campaign's index each of those visited every event of the campaign, so a trial cost more
the further a campaign had run; these indexes make each read a lookup.
"""

from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.create_index("ix_events_campaign_kind", ["campaign_id", "kind"], unique=False)
        batch_op.create_index(
            "ix_events_campaign_trial", ["campaign_id", "trial_id", "kind"], unique=False
        )


def downgrade() -> None:
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.drop_index("ix_events_campaign_trial")
        batch_op.drop_index("ix_events_campaign_kind")
