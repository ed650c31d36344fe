"""Revision 0007: the two trial indexes of the dashboard's table go down and up again with rows kept, and the
table's sorted pages read through them (SQLite's plan names the index)."""

from __future__ import annotations

from alembic import command
from sqlalchemy import inspect, text

from campaign.store import migrate
from campaign.store import repository as repo
from campaign.store.engine import create_store_engine, open_store

from .conftest import ES, build

INDEXES = {"ix_trials_campaign_fitness", "ix_trials_campaign_id"}


def _indexes(url: str) -> set[str]:
    engine = create_store_engine(url)
    try:
        return {i["name"] for i in inspect(engine).get_indexes("trials")} & INDEXES
    finally:
        engine.dispose()


def _page(url: str) -> list[int]:
    store = open_store(url, create=False)
    try:
        info = repo.require_campaign(store, "es_noisy")
        return [
            r.id
            for r in repo.trial_page(store, info.id, repo.TrialQuery(sort="fitness", descending=True)).rows
        ]
    finally:
        store.dispose()


def test_0007_indexes_down_and_up_with_rows_kept(store_url: str) -> None:
    build(store_url, ES)
    before = _page(store_url)
    assert _indexes(store_url) == INDEXES and len(before) == 50
    engine = create_store_engine(store_url)
    try:
        with migrate.migration_connection(engine) as connection:
            command.downgrade(migrate.alembic_config(connection), "0006")
    finally:
        engine.dispose()
    assert _indexes(store_url) == set()
    assert migrate.upgrade(store_url) == ("0006", "0007")
    assert _indexes(store_url) == INDEXES
    assert _page(store_url) == before


def test_a_page_by_fitness_reads_the_index_on_sqlite(sqlite_url: str) -> None:
    build(sqlite_url, ES)
    engine = create_store_engine(sqlite_url)
    try:
        with engine.connect() as connection:
            plan = connection.execute(
                text(
                    "EXPLAIN QUERY PLAN SELECT id FROM trials WHERE campaign_id = 1 AND fitness IS NOT NULL "
                    "ORDER BY fitness DESC, id DESC LIMIT 50 OFFSET 10"
                )
            ).all()
    finally:
        engine.dispose()
    steps = " ".join(str(row[-1]) for row in plan)
    assert "ix_trials_campaign_fitness" in steps and "TEMP B-TREE" not in steps, steps
