"""trials cache their current outcome's tags; narrower cell index; partial span indexes

Revision ID: 0007
Revises: 0006

The report's failure-tag counts now fold from the same grouped rows as the cell counts (one
scan of `ix_trials_cell`), instead of a second scan of trials plus a join of every failed
trial to its outcome (at a million trials the tag breakdown cost about 1 s beside the main
aggregate's 1.1 s). `trials.tags` holds the current outcome's tags as the JSON text the
outcome holds, NULL when it has none (or no outcome is current), so the common untagged
trial adds nothing to the index; `Trial.set_current` keeps it exact, and existing rows are
filled by one UPDATE here.

`ix_trials_cell` loses the span's times (two timestamps per trial were the widest part of
it) and gains the tags; the campaign's first start and last end come from two partial
indexes instead, (campaign_id, status, started_at / ended_at) over trials that have the time,
so the span is an index seek (min/max) on SQLite and PostgreSQL alike, not a scan.
"""
from alembic import op
import sqlalchemy as sa


revision = '0007'
down_revision = '0006'
branch_labels = None
depends_on = None

CELL_OLD = ['campaign_id', 'task', 'condition', 'level', 'policy', 'status', 'success',
            'score', 'binding', 'operator', 'started_at', 'ended_at']
CELL_NEW = ['campaign_id', 'task', 'condition', 'level', 'policy', 'status', 'success',
            'score', 'binding', 'operator', 'tags']
SPAN = (('ix_trials_started_at', 'started_at'), ('ix_trials_ended_at', 'ended_at'))
NO_TAGS = "('[]', 'null')"  # an outcome's tags as JSON text when there are none


def upgrade() -> None:
    with op.batch_alter_table('trials', schema=None) as batch_op:
        batch_op.drop_index('ix_trials_cell')
        batch_op.add_column(sa.Column('tags', sa.Text(), nullable=True))
    # UPDATE ... FROM (SQLite 3.33+, PostgreSQL): one pass over the tagged outcomes and a
    # hash or index lookup per trial, instead of a correlated subquery per trial
    op.execute("UPDATE trials SET tags = tagged.tags FROM "
               "(SELECT id, CAST(tags AS TEXT) AS tags FROM outcomes "
               f"WHERE CAST(tags AS TEXT) NOT IN {NO_TAGS}) AS tagged "
               "WHERE trials.outcome_id = tagged.id")
    with op.batch_alter_table('trials', schema=None) as batch_op:
        batch_op.create_index('ix_trials_cell', CELL_NEW, unique=False)
        for name, column in SPAN:
            where = sa.text(f"{column} IS NOT NULL")
            batch_op.create_index(name, ['campaign_id', 'status', column], unique=False,
                                  sqlite_where=where, postgresql_where=where)


def downgrade() -> None:
    with op.batch_alter_table('trials', schema=None) as batch_op:
        for name, _column in SPAN:
            batch_op.drop_index(name)
        batch_op.drop_index('ix_trials_cell')
        batch_op.drop_column('tags')
    with op.batch_alter_table('trials', schema=None) as batch_op:
        batch_op.create_index('ix_trials_cell', CELL_OLD, unique=False)
