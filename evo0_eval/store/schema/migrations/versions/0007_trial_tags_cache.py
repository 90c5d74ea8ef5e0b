"""trials cache their current outcome's tags and stages; narrower cell index; span indexes

Revision ID: 0007
Revises: 0006

The report's failure-tag counts now fold from the same grouped rows as the cell counts (one
scan of `ix_trials_cell`), instead of a second scan of trials plus a join of every failed
trial to its outcome (which cost about as much as the main aggregate itself), and so do the
stage passes (a GROUP BY driven from outcome_stages, joined to outcomes and trials). `trials.tags`
holds the current outcome's tags as the JSON text the outcome holds, `trials.stages` its
stage results as compact JSON, `[["picked",true],["placed",false]]` in position order (see
`models.stages_text`); both are NULL when there are none (or no outcome is current), so the
common untagged, unstaged trial adds nothing to the index. `Trial.set_current` keeps them
exact; existing rows are filled by one UPDATE each here.

`ix_trials_cell` loses the span's times (two timestamps per trial were the widest part of
it) and gains the tags; the campaign's first start and last end come from two partial
indexes instead, (campaign_id, status, started_at / ended_at) over trials that have the time,
so the span is an index seek (min/max) on SQLite and PostgreSQL alike, not a scan.
"""

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None

CELL_OLD = [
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
    "tags",
    "stages",
]
SPAN = (("ix_trials_started_at", "started_at"), ("ix_trials_ended_at", "ended_at"))
NO_TAGS = "('[]', 'null')"  # an outcome's tags as JSON text when there are none
# One stage result as `stages_text` writes it; stage names are identifiers (no quoting).
STAGE_ITEM = (
    "SELECT outcome_id, position, '[\"' || stage || '\",' || "
    "CASE WHEN passed THEN 'true' ELSE 'false' END || ']' AS item FROM outcome_stages"
)
# Per outcome, its stage items joined in position order: PostgreSQL orders the aggregate
# itself; SQLite (before 3.44) only a window's frame, so every row of an outcome carries
# the whole list and the first is kept.
STAGED = {
    "postgresql": (
        "SELECT outcome_id, '[' || string_agg(item, ',' ORDER BY position) || ']' "
        f"AS stages FROM ({STAGE_ITEM}) AS item GROUP BY outcome_id"
    ),
    "sqlite": (
        "SELECT outcome_id, stages FROM (SELECT outcome_id, '[' || group_concat(item, ',') "
        "OVER (PARTITION BY outcome_id ORDER BY position ROWS BETWEEN UNBOUNDED "
        "PRECEDING AND UNBOUNDED FOLLOWING) || ']' AS stages, row_number() OVER "
        f"(PARTITION BY outcome_id ORDER BY position) AS nth FROM ({STAGE_ITEM})) "
        "WHERE nth = 1"
    ),
}


def upgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_index("ix_trials_cell")
        batch_op.add_column(sa.Column("tags", sa.Text(), nullable=True))
        batch_op.add_column(sa.Column("stages", sa.Text(), nullable=True))
    # UPDATE ... FROM (SQLite 3.33+, PostgreSQL): one pass over the tagged outcomes and a
    # hash or index lookup per trial, instead of a correlated subquery per trial
    op.execute(
        "UPDATE trials SET tags = tagged.tags FROM "
        "(SELECT id, CAST(tags AS TEXT) AS tags FROM outcomes "
        f"WHERE CAST(tags AS TEXT) NOT IN {NO_TAGS}) AS tagged "
        "WHERE trials.outcome_id = tagged.id"
    )
    op.execute(
        f"UPDATE trials SET stages = staged.stages FROM "
        f"({STAGED[op.get_bind().dialect.name]}) AS staged "
        "WHERE trials.outcome_id = staged.outcome_id"
    )
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.create_index("ix_trials_cell", CELL_NEW, unique=False)
        for name, column in SPAN:
            where = sa.text(f"{column} IS NOT NULL")
            batch_op.create_index(
                name,
                ["campaign_id", "status", column],
                unique=False,
                sqlite_where=where,
                postgresql_where=where,
            )


def downgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        for name, _column in SPAN:
            batch_op.drop_index(name)
        batch_op.drop_index("ix_trials_cell")
        batch_op.drop_column("stages")
        batch_op.drop_column("tags")
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.create_index("ix_trials_cell", CELL_OLD, unique=False)
