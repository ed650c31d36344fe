"""${message}

Revision ID: ${up_revision}
Revises: ${down_revision | comma,n}
Created: ${create_date}

A migration is frozen: it spells out the tables and columns it touches instead of importing
campaign.store.models, so it still means the same thing after the models have moved on. A change to a table
that the views read drops the views first and creates them again afterwards (PostgreSQL refuses to alter a
column a view depends on). Tables are changed inside ``op.batch_alter_table`` so that SQLite can follow.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op
${imports if imports else ""}

revision = ${repr(up_revision)}
down_revision = ${repr(down_revision)}
branch_labels = ${repr(branch_labels)}
depends_on = ${repr(depends_on)}


def upgrade() -> None:
    ${upgrades if upgrades else "pass"}


def downgrade() -> None:
    ${downgrades if downgrades else "pass"}
