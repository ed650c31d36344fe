"""The migrations build exactly the models' schema, and a store at any other revision is refused.

Runs on SQLite and, where a server answers, on PostgreSQL (the ``store_url`` fixture).
"""

from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import (
    Column,
    Engine,
    ForeignKeyConstraint,
    Integer,
    MetaData,
    String,
    insert,
    inspect,
    select,
    text,
)

from campaign.errors import SchemaBehindError, StoreError, UsageError
from campaign.store import migrate
from campaign.store.engine import create_store_engine, open_store
from campaign.store.models import Base, Campaign, Trial

VIEWS = {"trials_flat", "generation_summary", "best_individuals"}


def _diff(engine: Engine, metadata: MetaData) -> list:
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        return compare_metadata(context, metadata)


def _copy_of_models() -> MetaData:
    copy = MetaData(naming_convention=Base.metadata.naming_convention)
    for table in Base.metadata.sorted_tables:
        table.to_metadata(copy)
    return copy


@pytest.fixture
def migrated(store_url: str) -> Engine:
    """A store built by migrating an empty database to head."""
    before, after = migrate.upgrade(store_url)
    assert (before, after) == (None, migrate.head_revision())
    engine = create_store_engine(store_url)
    yield engine
    engine.dispose()


def test_migrated_schema_equals_the_models(migrated: Engine) -> None:
    assert _diff(migrated, Base.metadata) == []


def test_the_comparison_sees_a_missing_column_index_and_type_change(migrated: Engine) -> None:
    models = _copy_of_models()
    trials = models.tables["trials"]
    trials.append_column(Column("note", String(50)))
    trials.indexes.discard(next(i for i in trials.indexes if i.name == "ix_trials_generation_status"))
    models.tables["campaigns"].c.task.type = String(300)

    kinds = sorted(entry[0] if isinstance(entry, tuple) else entry[0][0] for entry in _diff(migrated, models))
    assert kinds == ["add_column", "modify_type", "remove_index"]


def test_views_exist_and_the_schema_has_no_extra_tables(migrated: Engine) -> None:
    inspector = inspect(migrated)
    assert set(inspector.get_view_names()) == VIEWS
    assert set(inspector.get_table_names()) == set(Base.metadata.tables) | {"alembic_version"}


def test_downgrade_to_base_removes_everything(migrated: Engine) -> None:
    with migrate.migration_connection(migrated) as connection:
        command.downgrade(migrate.alembic_config(connection), "base")
    inspector = inspect(migrated)
    assert set(inspector.get_table_names()) == {"alembic_version"}
    assert inspector.get_view_names() == []


def test_a_new_store_is_created_at_head_and_reopened(store_url: str) -> None:
    open_store(store_url).dispose()
    assert migrate.current(store_url) == migrate.head_revision()
    open_store(store_url, create=False).dispose()  # already current: no error, nothing to do


def test_an_empty_store_is_not_created_by_a_reader(store_url: str) -> None:
    engine = create_store_engine(store_url)
    try:
        with pytest.raises(UsageError, match="empty"):
            migrate.ensure_current(engine, create=False)
        assert inspect(engine).get_table_names() == []
    finally:
        engine.dispose()


def test_a_missing_sqlite_file_is_not_created_by_a_reader(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'nothing.db'}"
    with pytest.raises(UsageError):
        migrate.current(url)
    assert not (tmp_path / "nothing.db").exists()


def test_a_store_from_newer_code_is_refused(migrated: Engine, store_url: str) -> None:
    with migrated.begin() as connection:
        connection.execute(text("UPDATE alembic_version SET version_num = 'f00dfeed'"))
    with pytest.raises(StoreError, match="code is older than the store") as caught:
        open_store(store_url)
    assert not isinstance(caught.value, SchemaBehindError)
    with pytest.raises(StoreError, match="f00dfeed"):
        migrate.upgrade(store_url)


def test_tables_without_a_revision_are_refused(store_url: str) -> None:
    engine = create_store_engine(store_url)
    try:
        with engine.begin() as connection:
            connection.execute(text("CREATE TABLE campaigns (id INTEGER PRIMARY KEY)"))
        with pytest.raises(StoreError, match="no schema revision"):
            migrate.ensure_current(engine, create=True)
    finally:
        engine.dispose()


# --- a store behind the code ---------------------------------------------------------------------------
# "Behind" is made by giving this code a newer revision than its head: a copy of the shipped migrations
# plus a test revision ``9999`` that changes the campaigns table in batch mode (on SQLite: recreating it,
# which drops the old table while trials still refer to it).

NEXT_REVISION = '''
"""Test only: a revision after the shipped head."""

import sqlalchemy as sa
from alembic import op

revision = "9999"
down_revision = "{head}"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("campaigns") as batch:
        batch.add_column(sa.Column("note", sa.Text(), nullable=True))
        # SQLite cannot change a column's type: this makes batch mode recreate the table there.
        batch.alter_column("stop_reason", existing_type=sa.Text(), type_=sa.String(500))


def downgrade() -> None:
    with op.batch_alter_table("campaigns") as batch:
        batch.alter_column("stop_reason", existing_type=sa.String(500), type_=sa.Text())
        batch.drop_column("note")
'''


@pytest.fixture
def newer_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """Make ``migrate`` see the shipped migrations plus revision 9999; returns the shipped head."""
    shipped_head = migrate.head_revision()
    location = tmp_path / "migrations"
    shutil.copytree(migrate.script_location(), location, ignore=shutil.ignore_patterns("__pycache__"))
    (location / "versions" / "9999_test_note.py").write_text(
        textwrap.dedent(NEXT_REVISION).format(head=shipped_head)
    )
    monkeypatch.setattr(migrate, "script_location", lambda: location)
    return shipped_head


def test_the_head_read_from_the_revision_files_is_alembics(newer_code: str) -> None:
    """Opening a store at head skips Alembic: its revision is compared with the head the files name."""
    assert migrate._plain_head() == migrate.head_revision() == "9999"


def test_the_shipped_head_read_from_the_revision_files_is_alembics() -> None:
    assert migrate._plain_head() == migrate.head_revision()


def test_a_store_behind_is_refused_with_the_upgrade_command(store_url: str, newer_code: str) -> None:
    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.upgrade(migrate.alembic_config(connection), newer_code)
    finally:
        engine.dispose()

    with pytest.raises(SchemaBehindError) as caught:
        open_store(store_url)
    message = str(caught.value)
    assert "campaign db upgrade --store" in message
    assert f"revision {newer_code}" in message and "9999" in message
    assert caught.value.exit_code == 4


def test_the_upgrade_command_hides_the_password() -> None:
    command_line = migrate.upgrade_command("postgresql+psycopg://ann:s3cret@db.example/campaigns")
    assert "s3cret" not in command_line
    assert command_line.startswith("campaign db upgrade --store ")
    assert "ann:***@db.example/campaigns" in command_line


def test_upgrade_brings_a_store_with_rows_to_head_and_keeps_them(store_url: str, newer_code: str) -> None:
    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.upgrade(migrate.alembic_config(connection), newer_code)
            connection.execute(insert(Campaign), [_campaign_values()])
            campaign_id = connection.scalar(select(Campaign.id))
            _insert_children(connection, campaign_id)
    finally:
        engine.dispose()

    assert migrate.upgrade(store_url) == (newer_code, "9999")
    store = open_store(store_url)  # now current: accepted
    try:
        with store.read() as session:
            # Recreating campaigns with foreign keys on would have cascade-deleted these.
            assert session.scalar(select(Trial.id).where(Trial.campaign_id == campaign_id)) is not None
            note = session.execute(text("SELECT note FROM campaigns")).scalar_one()
            assert note is None
            assert session.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
    finally:
        store.dispose()


def test_0002_adds_a_null_model_digest_to_existing_campaigns_and_downgrades(store_url: str) -> None:
    """A store made at 0001, with a campaign and its trials, upgrades to 0002 and back, rows kept."""
    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.upgrade(migrate.alembic_config(connection), "0001")
            connection.execute(insert(Campaign), [_campaign_values()])
            campaign_id = connection.scalar(select(Campaign.id))
            _insert_children(connection, campaign_id)
        assert "model_digest" not in {c["name"] for c in inspect(engine).get_columns("campaigns")}

        assert migrate.upgrade(store_url, "0002") == ("0001", "0002")
        assert _diff(engine, _models_at_0002()) == []
        with engine.connect() as connection:
            assert connection.execute(select(Campaign.name, Campaign.model_digest)).all() == [("old", None)]
            assert connection.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
            connection.execute(text("SELECT * FROM generation_summary")).all()
            connection.execute(text("SELECT * FROM best_individuals")).all()

        with migrate.migration_connection(engine) as connection:
            command.downgrade(migrate.alembic_config(connection), "0001")
        assert "model_digest" not in {c["name"] for c in inspect(engine).get_columns("campaigns")}
        with engine.connect() as connection:
            assert connection.execute(text("SELECT name FROM campaigns")).scalars().all() == ["old"]
            assert connection.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
    finally:
        engine.dispose()


#: The tables revision 0004 added (stop requests, notes, tags).
TABLES_0004 = ("campaign_requests", "campaign_notes", "campaign_tags")


#: The columns revision 0005 added (a calibration's panel, the calibration a world came from).
COLUMNS_0005 = {"campaigns": ("world_from_individual_id", "world_from"), "generations": ("panel",)}


#: The columns revision 0006 added (the backend and device of a trial's outcome).
COLUMNS_0006 = {"trials": ("backend", "device")}


#: The indexes revision 0007 added (the dashboard's trial table).
INDEXES_0007 = {"trials": ("ix_trials_campaign_fitness", "ix_trials_campaign_id")}


def _models_at_0006() -> MetaData:
    """The models as they were at 0006: without the indexes of 0007."""
    models = _copy_of_models()
    for name, indexes in INDEXES_0007.items():
        table = models.tables[name]
        for index in [i for i in table.indexes if i.name in indexes]:
            table.indexes.discard(index)
    return models


def _models_at_0005() -> MetaData:
    """The models as they were at 0005: without the columns of 0006."""
    return _without_columns(_models_at_0006(), COLUMNS_0006)


def _models_at_0004() -> MetaData:
    """The models as they were at 0004: without the columns of 0005 either."""
    return _without_columns(_models_at_0005(), COLUMNS_0005)


def _without_columns(models: MetaData, removed: dict[str, tuple[str, ...]]) -> MetaData:
    """``models`` less the ``removed`` columns (with their foreign keys; SQLAlchemy has no public way to drop
    a column from a Table)."""
    for name, columns in removed.items():
        table = models.tables[name]
        for column_name in columns:
            column = table.c[column_name]
            for constraint in [c for c in table.constraints if column_name in getattr(c, "columns", {})]:
                if isinstance(constraint, ForeignKeyConstraint):
                    table.constraints.discard(constraint)
                    for key in constraint.elements:
                        table.foreign_keys.discard(key)
            table._columns.remove(column)  # noqa: SLF001 - see the docstring
    return models


def _models_at_0003() -> MetaData:
    """The models as they were at 0003: without the tables of 0004."""
    models = _models_at_0004()
    for name in TABLES_0004:
        models.remove(models.tables[name])
    return models


def _models_at_0002() -> MetaData:
    """The models as they were at 0002: trials still had their ``falls`` column (moved by 0003)."""
    models = _models_at_0003()
    models.tables["trials"].append_column(Column("falls", Integer(), nullable=True))
    return models


def _trial_rows(engine: Engine) -> list[tuple]:
    with engine.connect() as connection:
        return connection.execute(text("SELECT id, CAST(metrics AS TEXT) FROM trials ORDER BY id")).all()


def test_0003_moves_falls_into_the_metrics_and_back(store_url: str) -> None:
    """A store at 0002 with falls in the column upgrades to 0003 (falls in the metrics, the views as before)
    and downgrades again, rows kept."""
    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.upgrade(migrate.alembic_config(connection), "0002")
            connection.execute(insert(Campaign), [_campaign_values()])
            _insert_children(connection, connection.scalar(select(Campaign.id)), repeats=4)
            # repeat 0: falls only in the column; 1: in both (the metrics win); 2: NULL metrics; 3: no falls
            for repeat, falls, metrics in [
                (0, 2, '{"v": 1.5}'),
                (1, 3, '{"falls": 1.0}'),
                (2, 4, None),
                (3, None, '{"v": 2}'),
            ]:
                connection.execute(
                    text("UPDATE trials SET falls = :f, metrics = :m WHERE repeat = :r"),
                    {"f": falls, "m": metrics, "r": repeat},
                )

        assert migrate.upgrade(store_url, "0003") == ("0002", "0003")
        assert _diff(engine, _models_at_0003()) == []
        assert "falls" not in {c["name"] for c in inspect(engine).get_columns("trials")}
        metrics = [json.loads(m) if m else None for _, m in _trial_rows(engine)]
        assert metrics == [{"v": 1.5, "falls": 2}, {"falls": 1.0}, {"falls": 4}, {"v": 2}]
        with engine.connect() as connection:
            flat = connection.execute(text("SELECT falls FROM trials_flat ORDER BY repeat")).scalars().all()
            assert flat == [2, 1, 4, None]
            connection.execute(text("SELECT * FROM generation_summary")).all()
            connection.execute(text("SELECT * FROM best_individuals")).all()

        with migrate.migration_connection(engine) as connection:
            command.downgrade(migrate.alembic_config(connection), "0002")
        assert _diff(engine, _models_at_0002()) == []
        with engine.connect() as connection:
            assert connection.execute(text("SELECT falls FROM trials ORDER BY repeat")).scalars().all() == [
                2,
                1,
                4,
                None,
            ]
            flat = connection.execute(text("SELECT falls FROM trials_flat ORDER BY repeat")).scalars().all()
            assert flat == [2, 1, 4, None]
    finally:
        engine.dispose()


def test_0004_adds_requests_notes_and_tags_and_downgrades(store_url: str) -> None:
    """A store at 0003 with a campaign upgrades to 0004 (three new, empty tables; rows kept, views as before)
    and downgrades again; the new tables cascade with their campaign."""
    from datetime import UTC, datetime

    from campaign.store.models import CampaignNote, CampaignRequest, CampaignTag

    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.upgrade(migrate.alembic_config(connection), "0003")
            connection.execute(insert(Campaign), [_campaign_values()])
            _insert_children(connection, connection.scalar(select(Campaign.id)))
        assert set(TABLES_0004).isdisjoint(inspect(engine).get_table_names())

        assert migrate.upgrade(store_url, "0004") == ("0003", "0004")
        assert _diff(engine, _models_at_0004()) == []
        now = datetime.now(UTC)
        with engine.begin() as connection:
            campaign_id = connection.scalar(select(Campaign.id))
            connection.execute(
                insert(CampaignRequest),
                [{"campaign_id": campaign_id, "kind": "stop", "requested_by": "h:1", "requested_at": now}],
            )
            connection.execute(
                insert(CampaignNote),
                [{"campaign_id": campaign_id, "kind": "note", "text": "n", "author": "a", "created_at": now}],
            )
            connection.execute(
                insert(CampaignTag), [{"campaign_id": campaign_id, "tag": "t", "created_at": now}]
            )
            assert connection.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
        with engine.begin() as connection:
            if engine.dialect.name == "sqlite":
                connection.exec_driver_sql("PRAGMA foreign_keys=ON")
            connection.execute(text("DELETE FROM trials"))
            connection.execute(text("DELETE FROM individuals"))
            connection.execute(text("DELETE FROM generations"))
            connection.execute(text("DELETE FROM campaigns"))
            for table in TABLES_0004:
                assert connection.execute(text(f"SELECT count(*) FROM {table}")).scalar_one() == 0

        with migrate.migration_connection(engine) as connection:
            command.downgrade(migrate.alembic_config(connection), "0003")
        assert _diff(engine, _models_at_0003()) == []
    finally:
        engine.dispose()


def test_0005_adds_the_calibration_columns_and_downgrades(store_url: str) -> None:
    """A store at 0004 with a campaign upgrades to 0005 (three nullable columns, NULL on the rows there,
    views as before) and downgrades again, rows kept."""
    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.upgrade(migrate.alembic_config(connection), "0004")
            connection.execute(insert(Campaign), [_campaign_values()])
            _insert_children(connection, connection.scalar(select(Campaign.id)))
        assert "panel" not in {c["name"] for c in inspect(engine).get_columns("generations")}

        assert migrate.upgrade(store_url, "0005") == ("0004", "0005")
        assert _diff(engine, _models_at_0005()) == []
        with engine.connect() as connection:
            row = connection.execute(text("SELECT world_from, world_from_individual_id FROM campaigns")).one()
            assert tuple(row) == (None, None)
            assert connection.execute(text("SELECT panel FROM generations")).scalars().all() == [None]
            assert connection.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
            connection.execute(text("SELECT * FROM generation_summary")).all()

        with migrate.migration_connection(engine) as connection:
            command.downgrade(migrate.alembic_config(connection), "0004")
        assert _diff(engine, _models_at_0004()) == []
        with engine.connect() as connection:
            assert connection.execute(text("SELECT name FROM campaigns")).scalars().all() == ["old"]
            assert connection.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
    finally:
        engine.dispose()


def test_0006_adds_the_backend_columns_and_downgrades(store_url: str) -> None:
    """A store at 0005 with a finished trial upgrades to 0006 (two nullable columns, NULL on the rows there:
    not recorded, which a simulated trial reads as C MuJoCo on the CPU) and downgrades again, rows kept."""
    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.upgrade(migrate.alembic_config(connection), "0005")
            connection.execute(insert(Campaign), [_campaign_values()])
            _insert_children(connection, connection.scalar(select(Campaign.id)))
        assert "backend" not in {c["name"] for c in inspect(engine).get_columns("trials")}

        assert migrate.upgrade(store_url, "0006") == ("0005", "0006")
        assert _diff(engine, _models_at_0006()) == []
        with engine.begin() as connection:
            assert tuple(connection.execute(text("SELECT backend, device FROM trials")).one()) == (None, None)
            connection.execute(text("UPDATE trials SET backend = 'mujoco_warp', device = 'cuda:0'"))
            assert connection.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
            connection.execute(text("SELECT * FROM generation_summary")).all()

        with migrate.migration_connection(engine) as connection:
            command.downgrade(migrate.alembic_config(connection), "0005")
        assert _diff(engine, _models_at_0005()) == []
        with engine.connect() as connection:
            assert connection.execute(text("SELECT seed FROM trials")).scalars().all() == [5]
            assert connection.execute(text("SELECT count(*) FROM trials_flat")).scalar_one() == 1
    finally:
        engine.dispose()


# Core rows for the upgrade test, written at the shipped head before the newer revision exists.


def _campaign_values() -> dict:
    from datetime import UTC, datetime

    now = datetime.now(UTC)
    return {
        "name": "old",
        "description": "",
        "task": "bench.sphere",
        "strategy": "grid",
        "spec_text": "",
        "spec_json": {},
        "spec_hash": "0" * 64,
        "seed": 1,
        "status": "created",
        "versions": {},
        "epoch": 0,
        "created_at": now,
        "updated_at": now,
    }


def _insert_children(connection, campaign_id: int, repeats: int = 1) -> None:  # type: ignore[no-untyped-def]
    from datetime import UTC, datetime

    from campaign.store.models import Generation, Individual

    generation_id = connection.execute(
        insert(Generation).returning(Generation.id),
        {
            "campaign_id": campaign_id,
            "number": 0,
            "status": "open",
            "ask_state": {},
            "population": 1,
            "trials_total": 1,
            "trials_done": 0,
            "successes": 0,
            "failures": 0,
            "created_at": datetime.now(UTC),
        },
    ).scalar_one()
    individual_id = connection.execute(
        insert(Individual).returning(Individual.id),
        {
            "campaign_id": campaign_id,
            "generation_id": generation_id,
            "member": 0,
            "params": {"x": 1.0},
            "origin": "sampled",
            "status": "pending",
            "successes": 0,
            "repeats": 1,
        },
    ).scalar_one()
    connection.execute(
        insert(Trial),
        [
            {
                "campaign_id": campaign_id,
                "generation_id": generation_id,
                "individual_id": individual_id,
                "repeat": repeat,
                "seed": 5 + repeat,
                "status": "pending",
                "attempt": 0,
            }
            for repeat in range(repeats)
        ],
    )
