"""The whole first schema: campaigns, generations, individuals, trials, and the three reading views.

Revision ID: 0001
Revises:

Frozen: the tables are written out here instead of imported from campaign.store.models, so this revision
keeps meaning what it meant when the models move on. ``tests/store/test_migrations.py`` proves that a store
migrated to head equals the models.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

#: Trial statuses that end a trial, as of this revision. ``ok`` is the only successful one.
FINAL_STATUSES = "('ok', 'failed', 'diverged', 'timeout', 'aborted')"
FAILED_STATUSES = "('failed', 'diverged', 'timeout', 'aborted')"

#: References to individuals from campaigns and generations close a cycle of foreign keys, so on a server
#: they are added by ALTER TABLE once individuals exists. SQLite resolves references lazily and cannot add a
#: constraint to an existing table, so there they are written inline.
INDIVIDUAL_REFERENCES = (
    ("campaigns", "seeded_from_individual_id"),
    ("campaigns", "best_individual_id"),
    ("generations", "best_individual_id"),
)

TIMESTAMP = sa.DateTime(timezone=True)


def _individual_refs(table: str, inline: bool) -> list[sa.ForeignKeyConstraint]:
    if not inline:
        return []
    return [
        sa.ForeignKeyConstraint([column], ["individuals.id"], name=f"fk_{table}_{column}_individuals")
        for owner, column in INDIVIDUAL_REFERENCES
        if owner == table
    ]


def upgrade() -> None:
    inline = op.get_context().dialect.name == "sqlite"
    op.create_table(
        "campaigns",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("description", sa.Text(), nullable=False),
        sa.Column("parent_id", sa.Integer(), nullable=True),
        sa.Column("seeded_from_individual_id", sa.Integer(), nullable=True),
        sa.Column("task", sa.String(200), nullable=False),
        sa.Column("strategy", sa.String(50), nullable=False),
        sa.Column("spec_text", sa.Text(), nullable=False),
        sa.Column("spec_json", sa.JSON(), nullable=False),
        sa.Column("spec_hash", sa.String(64), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("stop_reason", sa.Text(), nullable=True),
        sa.Column("versions", sa.JSON(), nullable=False),
        sa.Column("owner", sa.String(200), nullable=True),
        sa.Column("lease_expires_at", TIMESTAMP, nullable=True),
        sa.Column("epoch", sa.Integer(), nullable=False),
        sa.Column("best_fitness", sa.Float(), nullable=True),
        sa.Column("best_individual_id", sa.Integer(), nullable=True),
        sa.Column("created_at", TIMESTAMP, nullable=False),
        sa.Column("updated_at", TIMESTAMP, nullable=False),
        sa.Column("finished_at", TIMESTAMP, nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_campaigns"),
        sa.UniqueConstraint("name", name="uq_campaigns_name"),
        sa.ForeignKeyConstraint(["parent_id"], ["campaigns.id"], name="fk_campaigns_parent_id_campaigns"),
        *_individual_refs("campaigns", inline),
    )
    op.create_table(
        "generations",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("ask_state", sa.JSON(), nullable=False),
        sa.Column("state", sa.JSON(), nullable=True),
        sa.Column("population", sa.Integer(), nullable=False),
        sa.Column("trials_total", sa.Integer(), nullable=False),
        sa.Column("trials_done", sa.Integer(), nullable=False),
        sa.Column("successes", sa.Integer(), nullable=False),
        sa.Column("failures", sa.Integer(), nullable=False),
        sa.Column("best_fitness", sa.Float(), nullable=True),
        sa.Column("mean_fitness", sa.Float(), nullable=True),
        sa.Column("best_individual_id", sa.Integer(), nullable=True),
        sa.Column("created_at", TIMESTAMP, nullable=False),
        sa.Column("closed_at", TIMESTAMP, nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_generations"),
        sa.UniqueConstraint("campaign_id", "number", name="uq_generations_campaign_id"),
        sa.ForeignKeyConstraint(
            ["campaign_id"], ["campaigns.id"], name="fk_generations_campaign_id_campaigns", ondelete="CASCADE"
        ),
        *_individual_refs("generations", inline),
    )
    op.create_table(
        "individuals",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("generation_id", sa.Integer(), nullable=False),
        sa.Column("member", sa.Integer(), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("origin", sa.String(20), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("fitness", sa.Float(), nullable=True),
        sa.Column("successes", sa.Integer(), nullable=False),
        sa.Column("repeats", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_individuals"),
        sa.UniqueConstraint("generation_id", "member", name="uq_individuals_generation_id"),
        sa.ForeignKeyConstraint(
            ["campaign_id"], ["campaigns.id"], name="fk_individuals_campaign_id_campaigns", ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["generation_id"],
            ["generations.id"],
            name="fk_individuals_generation_id_generations",
            ondelete="CASCADE",
        ),
    )
    op.create_index("ix_individuals_campaign_id", "individuals", ["campaign_id"])
    op.create_table(
        "trials",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("generation_id", sa.Integer(), nullable=False),
        sa.Column("individual_id", sa.Integer(), nullable=False),
        sa.Column("repeat", sa.Integer(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("lease_owner", sa.String(200), nullable=True),
        sa.Column("lease_expires_at", TIMESTAMP, nullable=True),
        sa.Column("fitness", sa.Float(), nullable=True),
        sa.Column("score", sa.Float(), nullable=True),
        sa.Column("success", sa.Boolean(), nullable=True),
        sa.Column("falls", sa.Integer(), nullable=True),
        sa.Column("metrics", sa.JSON(), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("sim_seconds", sa.Float(), nullable=True),
        sa.Column("wall_seconds", sa.Float(), nullable=True),
        sa.Column("started_at", TIMESTAMP, nullable=True),
        sa.Column("finished_at", TIMESTAMP, nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_trials"),
        sa.UniqueConstraint("individual_id", "repeat", name="uq_trials_individual_id"),
        sa.ForeignKeyConstraint(
            ["campaign_id"], ["campaigns.id"], name="fk_trials_campaign_id_campaigns", ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["generation_id"],
            ["generations.id"],
            name="fk_trials_generation_id_generations",
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["individual_id"],
            ["individuals.id"],
            name="fk_trials_individual_id_individuals",
            ondelete="CASCADE",
        ),
    )
    op.create_index("ix_trials_campaign_status", "trials", ["campaign_id", "status"])
    op.create_index("ix_trials_generation_status", "trials", ["generation_id", "status", "success"])
    if not inline:
        for table, column in INDIVIDUAL_REFERENCES:
            op.create_foreign_key(f"fk_{table}_{column}_individuals", table, "individuals", [column], ["id"])
    create_views()


def downgrade() -> None:
    drop_views()
    if op.get_context().dialect.name != "sqlite":
        for table, column in INDIVIDUAL_REFERENCES:
            op.drop_constraint(f"fk_{table}_{column}_individuals", table, type_="foreignkey")
    op.drop_table("trials")
    op.drop_table("individuals")
    op.drop_table("generations")
    op.drop_table("campaigns")


# --- views ---------------------------------------------------------------------------------------------
# Plain SQL that SQLite and PostgreSQL both read. JSON columns are handed out as text (CAST ... AS TEXT
# works on both), so a view reads the same from sqlite3, psql and pandas.read_sql.

# Joined through generations rather than on trials.campaign_id, so that a filter on campaign and generation
# reaches the trials through their generation index instead of reading every trial of the campaign.
TRIALS_FLAT = """
CREATE VIEW trials_flat AS
SELECT
    c.name AS campaign,
    g.number AS generation,
    i.member AS member,
    CAST(i.params AS TEXT) AS params,
    t.id AS trial_id,
    t.repeat AS repeat,
    t.seed AS seed,
    t.status AS status,
    t.attempt AS attempt,
    t.fitness AS fitness,
    t.score AS score,
    t.success AS success,
    t.falls AS falls,
    CAST(t.metrics AS TEXT) AS metrics,
    t.error AS error,
    t.sim_seconds AS sim_seconds,
    t.wall_seconds AS wall_seconds,
    t.started_at AS started_at,
    t.finished_at AS finished_at,
    t.lease_owner AS lease_owner,
    t.lease_expires_at AS lease_expires_at,
    t.campaign_id AS campaign_id,
    t.generation_id AS generation_id,
    t.individual_id AS individual_id
FROM campaigns c
JOIN generations g ON g.campaign_id = c.id
JOIN trials t ON t.generation_id = g.id
JOIN individuals i ON i.id = t.individual_id
"""

# One row per generation. best/mean are over the individuals' aggregated fitness (mean over those that have
# one); the trial counts are over final trials: done = any final status, failures = final but not ok.
GENERATION_SUMMARY = f"""
CREATE VIEW generation_summary AS
SELECT
    c.name AS campaign,
    g.number AS generation,
    g.status AS status,
    (SELECT MAX(i.fitness) FROM individuals i WHERE i.generation_id = g.id) AS best_fitness,
    (SELECT AVG(i.fitness) FROM individuals i WHERE i.generation_id = g.id) AS mean_fitness,
    (SELECT COUNT(*) FROM trials t
        WHERE t.generation_id = g.id AND t.status IN {FINAL_STATUSES}) AS trials_done,
    (SELECT COUNT(*) FROM trials t
        WHERE t.generation_id = g.id AND t.success = TRUE) AS successes,
    (SELECT COUNT(*) FROM trials t
        WHERE t.generation_id = g.id AND t.status IN {FAILED_STATUSES}) AS failures,
    g.population AS population,
    g.trials_total AS trials_total,
    g.created_at AS created_at,
    g.closed_at AS closed_at,
    g.campaign_id AS campaign_id,
    g.id AS generation_id
FROM generations g
JOIN campaigns c ON c.id = g.campaign_id
"""

# The best individual of each generation: highest fitness, the lowest member number on ties (as
# ``campaign best`` breaks them). A generation where no individual has a fitness yet has no row. Found per
# generation through its index, not by ranking every individual of the store.
BEST_INDIVIDUALS = """
CREATE VIEW best_individuals AS
SELECT
    c.name AS campaign,
    g.number AS generation,
    i.member AS member,
    i.fitness AS fitness,
    CAST(i.params AS TEXT) AS params,
    i.origin AS origin,
    i.successes AS successes,
    i.repeats AS repeats,
    i.id AS individual_id,
    g.id AS generation_id,
    c.id AS campaign_id
FROM campaigns c
JOIN generations g ON g.campaign_id = c.id
JOIN individuals i ON i.id = (
    SELECT b.id FROM individuals b
    WHERE b.generation_id = g.id AND b.fitness IS NOT NULL
    ORDER BY b.fitness DESC, b.member
    LIMIT 1
)
"""

VIEWS = {
    "trials_flat": TRIALS_FLAT,
    "generation_summary": GENERATION_SUMMARY,
    "best_individuals": BEST_INDIVIDUALS,
}


def create_views() -> None:
    for ddl in VIEWS.values():
        op.execute(ddl)


def drop_views() -> None:
    for name in reversed(VIEWS):
        op.execute(f"DROP VIEW IF EXISTS {name}")
