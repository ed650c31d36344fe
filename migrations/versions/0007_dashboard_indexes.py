"""Two indexes on ``trials`` for the dashboard's trial table: sorted by fitness, and by id, per campaign.

Revision ID: 0007
Revises: 0006

Frozen, as DEVELOPERS.md asks: the indexes are spelled out here, the models are not imported. Indexes only
(no column changes), so the views stay as they are and no batch mode is needed.

``campaign dashboard`` pages a campaign's trials in SQL (``campaign.store.dashboard.trial_page``). On a
campaign of 1,000,000 trials without these, a page sorted by fitness sorted every trial of the campaign
(0.24 s on SQLite, 0.38 s on PostgreSQL), and a deep page by id (offset 900,000) took 1.9 s on SQLite, whose
planner took ``ix_trials_campaign_status`` and sorted its million ids; with them both are index range scans
(a few milliseconds; a deep page skips index entries, never rows):

- ``ix_trials_campaign_fitness`` (campaign_id, fitness, id): the trials of a campaign by fitness, ties by
  id; it also counts a fitness range (the table's filter) without reading rows;
- ``ix_trials_campaign_id`` (campaign_id, id): the trials of a campaign in id order (PostgreSQL's planner
  may take the primary key instead where one campaign holds most trials; SQLite's does not).

Creating them reads every trial once: about a second per million trials on either backend.
"""

from __future__ import annotations

from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_index("ix_trials_campaign_fitness", "trials", ["campaign_id", "fitness", "id"])
    op.create_index("ix_trials_campaign_id", "trials", ["campaign_id", "id"])


def downgrade() -> None:
    op.drop_index("ix_trials_campaign_id", table_name="trials")
    op.drop_index("ix_trials_campaign_fitness", table_name="trials")
