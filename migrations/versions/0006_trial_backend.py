"""The physics backend and device a trial's outcome was simulated on.

Revision ID: 0006
Revises: 0005

Frozen, as DEVELOPERS.md asks: the columns are spelled out here, the models are not imported. Both are
nullable text columns of ``trials``:

- ``trials.backend``: the simulator that produced the outcome (``"mujoco"``: C MuJoCo through its Python
  bindings; ``"mujoco_warp"``: MuJoCo Warp, batched, single precision);
- ``trials.device``: where it ran (``"cpu"`` for C MuJoCo; Warp's device name, ``"cpu"`` or ``"cuda:0"``,
  for MuJoCo Warp).

NULL in both means "not recorded": every trial finished before this revision, every trial still pending, and
every trial whose outcome did not come from a simulation this code ran (a real robot's report). Before this
revision only C MuJoCo on the CPU simulated trials, so a NULL ``backend`` on a simulated trial reads as
``"mujoco"`` on ``"cpu"`` (``campaign replay`` reads it so). No row is rewritten: the columns say what was
recorded, not what is inferred.

No view reads them, so the views stay as they are (on SQLite, batch mode adds each with a plain ALTER TABLE
... ADD COLUMN).
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.add_column(sa.Column("backend", sa.String(length=40), nullable=True))
        batch.add_column(sa.Column("device", sa.String(length=80), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.drop_column("device")
        batch.drop_column("backend")
