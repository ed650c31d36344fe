"""Diverged trials inside a campaign, and a fine-tuning campaign started from a parent's best."""

from __future__ import annotations

import math

from sqlalchemy import create_engine, select

from campaign import spec as spec_module
from campaign.executors.inline import InlineExecutor
from campaign.loop import CampaignRunner
from campaign.store import repository as repo
from campaign.store.engine import open_store
from campaign.store.models import Individual, Trial
from workers.tasks import get_task

PARENT = """
[campaign]
name = "parent"
seed = 8

[task]
name = "bench.sphere"
dimensions = 2
{extra}

[strategy]
kind = "es"
population = 6
parents = 2

[evaluation]
repeats = 3
aggregate = "mean"

[stop]
generations = 3

[execution]
executor = "inline"
"""


def run(url: str, text: str, source: str = "c.toml") -> repo.CampaignInfo:
    store = open_store(url)
    try:
        return CampaignRunner(store, spec_module.loads(text, source), InlineExecutor()).run().campaign
    finally:
        store.dispose()


def test_diverged_trials_are_recorded_and_the_campaign_goes_on(store_url: str) -> None:
    info = run(store_url, PARENT.format(extra="diverge_probability = 0.3"))
    assert info.status == "finished"
    engine = create_engine(store_url)
    with engine.connect() as conn:
        rows = conn.execute(
            select(Trial.status, Trial.fitness, Trial.score, Trial.error, Trial.attempt, Trial.metrics)
        ).all()
        fitness = conn.execute(select(Individual.fitness)).scalars().all()
    engine.dispose()
    diverged = [r for r in rows if r.status == "diverged"]
    assert 0 < len(diverged) < len(rows)
    failure = get_task("bench.sphere").failure_score
    assert all(r.fitness is None and r.score == failure and r.error and r.attempt == 0 for r in diverged)
    assert all(r.metrics == {"value": None} for r in diverged)  # NaN is not JSON: stored as null
    assert all(f is not None and math.isfinite(f) for f in fitness)  # aggregated, never NaN


def test_fine_tuning_starts_around_the_parents_best_and_records_lineage(sqlite_url: str) -> None:
    parent = run(sqlite_url, PARENT.format(extra=""))
    child_text = (
        PARENT.format(extra="").replace('name = "parent"', 'name = "child"')
        + '\n[start]\nfrom = "parent"\nspread = 0.05\ninclude_center = true\n'
    )
    child = run(sqlite_url, child_text)
    store = open_store(sqlite_url)
    best = repo.best_individual(store, parent.id)
    assert best is not None
    assert child.parent_id == parent.id and child.seeded_from_individual_id == best.id
    engine = create_engine(sqlite_url)
    with engine.connect() as conn:
        first = conn.execute(
            select(Individual.member, Individual.params, Individual.origin)
            .where(Individual.campaign_id == child.id)
            .order_by(Individual.id)
            .limit(6)
        ).all()
    engine.dispose()
    store.dispose()
    assert first[0].origin == "parent-best" and first[0].params == best.params
    for row in first[1:]:
        for name, value in row.params.items():
            assert abs(value - best.params[name]) <= 0.05 * 10.0 + 1e-12  # spread x bound width
