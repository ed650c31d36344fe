"""Shared fixtures: a fresh store per test on SQLite and, where a server answers, on PostgreSQL.

The PostgreSQL server is named by ``CAMPAIGN_TEST_PG`` (default: the local one, trust auth, database
``test``). Each test gets a database of its own, dropped afterwards. When no server answers, the PostgreSQL
variants are skipped and the run says so in its summary.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator

import pytest

PG_ADMIN_URL = os.environ.get("CAMPAIGN_TEST_PG", "postgresql://postgres@127.0.0.1:5432/test")

_pg_available: bool | None = None


def pg_available() -> bool:
    global _pg_available
    if _pg_available is None:
        try:
            import psycopg

            with psycopg.connect(PG_ADMIN_URL, connect_timeout=3):
                _pg_available = True
        except Exception:  # noqa: BLE001 - any failure means "no server to test against"
            _pg_available = False
    return _pg_available


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    return f"sqlite:///{tmp_path / 'campaigns.db'}"


@pytest.fixture
def pg_url() -> Iterator[str]:
    if not pg_available():
        pytest.skip(f"PostgreSQL tests skipped: no server answers at {PG_ADMIN_URL}")
    import psycopg

    name = f"campaign_test_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    base = PG_ADMIN_URL.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://", 1)
    try:
        yield f"{base}/{name}"
    finally:
        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def store_url(request) -> str:
    """The same test against both backends."""
    return request.getfixturevalue("sqlite_url" if request.param == "sqlite" else "pg_url")
