"""Fixtures of the results tests: one SQLite store per test module and the campaigns most tests read."""

from __future__ import annotations

from pathlib import Path

import pytest

from campaign.store import repository as repo

from .campaigns import ES_SPHERE, GRID_SPHERE, build


@pytest.fixture(scope="module")
def results_url(tmp_path_factory: pytest.TempPathFactory) -> str:
    path: Path = tmp_path_factory.mktemp("results") / "campaigns.db"
    return f"sqlite:///{path}"


@pytest.fixture(scope="module")
def es_campaign(results_url: str) -> repo.CampaignInfo:
    return build(results_url, ES_SPHERE)


@pytest.fixture(scope="module")
def grid_campaign(results_url: str) -> repo.CampaignInfo:
    return build(results_url, GRID_SPHERE)
