"""A small store with known contents, written through the repository (the coordinator's own write path).

Campaign ``alpha``: 2 closed generations of 3 individuals x 2 repeats, with one failed and one diverged
trial. Campaign ``beta`` (child of ``alpha``): 1 open generation of 2 individuals x 2 repeats, one outcome
recorded. The expected summary numbers are computed here, independently of the views.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from campaign.store import repository as repo
from campaign.store.engine import Store, open_store
from workers.contract import TrialOutcome

FAILURE_SCORE = -100.0


@dataclass
class Filled:
    url: str
    store: Store
    #: (campaign, generation) -> expected view numbers
    summary: dict[tuple[str, int], dict[str, Any]] = field(default_factory=dict)
    #: (campaign, generation, member) -> params
    params: dict[tuple[str, int, int], dict[str, float]] = field(default_factory=dict)
    outcomes: dict[tuple[str, int, int, int], TrialOutcome] = field(default_factory=dict)


def _campaign(store: Store, name: str, parent_id: int | None = None) -> repo.CampaignInfo:
    return repo.create_campaign(
        store,
        name=name,
        description=f"{name} test",
        task="bench.sphere",
        strategy="es",
        spec_text=f'[campaign]\nname = "{name}"\n',
        spec_json={"campaign": {"name": name}},
        spec_hash="0" * 64,
        seed=7,
        versions={"campaign": "0.1.0", "mujoco": "3.x"},
        parent_id=parent_id,
    )


def _outcome(trial_id: int, member: int, repeat: int, generation: int) -> TrialOutcome:
    if (generation, member, repeat) == (0, 1, 1):
        return TrialOutcome(trial_id, "failed", error="boom", sim_seconds=0.1, wall_seconds=0.01)
    if (generation, member, repeat) == (1, 2, 0):
        return TrialOutcome(trial_id, "diverged", error="nan qpos", sim_seconds=0.2, wall_seconds=0.02)
    fitness = 10.0 * generation + member + 0.25 * repeat
    metrics = {"value": fitness, "falls": float(repeat)}
    if member == 0:
        metrics["distance"] = 1.5  # a key only some trials have
    return TrialOutcome(
        trial_id,
        "ok",
        fitness=fitness,
        success=repeat == 0,
        metrics=metrics,
        sim_seconds=0.5,
        wall_seconds=0.05,
    )


def _generation(
    filled: Filled,
    lease: repo.Lease,
    name: str,
    number: int,
    members: int,
    close: bool,
    record: int | None = None,
) -> None:
    individuals = [
        repo.NewIndividual(
            member=m,
            params={"x0": m + 0.5, "x1": -float(number)},
            origin="sampled",
            seeds=[1000 * number + 10 * m + r for r in range(2)],
        )
        for m in range(members)
    ]
    generation_id = repo.create_generation(
        filled.store, lease, number=number, ask_state={"n": number}, individuals=individuals
    )
    for ind in individuals:
        filled.params[(name, number, ind.member)] = ind.params
    pending = repo.pending_trials(filled.store, generation_id)
    outcomes = [_outcome(t.id, t.member, t.repeat, number) for t in pending][:record]
    repo.record_outcomes(filled.store, lease, outcomes, FAILURE_SCORE)
    by_id = {t.id: t for t in pending}
    for o in outcomes:
        filled.outcomes[(name, number, by_id[o.trial_id].member, by_id[o.trial_id].repeat)] = o
    done = [o for o in outcomes if o.status in ("ok", "failed", "diverged", "timeout")]
    expected = {
        "trials_done": len(done),
        "successes": sum(o.success for o in done),
        "failures": sum(o.status != "ok" for o in done),
        "best_fitness": None,
        "mean_fitness": None,
        "status": "open",
    }
    if close:
        fitness = {}
        for m in range(members):
            scores = [
                o.fitness if o.status == "ok" else FAILURE_SCORE
                for (c, g, mm, _), o in filled.outcomes.items()
                if (c, g, mm) == (name, number, m)
            ]
            fitness[m] = sum(scores) / len(scores)
        successes = {
            m: sum(
                o.success for (c, g, mm, _), o in filled.outcomes.items() if (c, g, mm) == (name, number, m)
            )
            for m in range(members)
        }
        repo.close_generation(
            filled.store,
            lease,
            generation_id,
            repo.GenerationResult(
                fitness=fitness,
                successes=successes,
                state={"after": number},
                trials_done=expected["trials_done"],
                failures=expected["failures"],
            ),
        )
        expected.update(
            best_fitness=max(fitness.values()),
            status="closed",
            mean_fitness=sum(fitness.values()) / len(fitness),
        )
    filled.summary[(name, number)] = expected


def fill(url: str) -> Filled:
    store = open_store(url)
    result = Filled(url, store)
    alpha = _campaign(store, "alpha")
    lease = repo.acquire_lease(store, alpha.id, "test:1")
    _generation(result, lease, "alpha", 0, members=3, close=True)
    _generation(result, lease, "alpha", 1, members=3, close=True)
    repo.finish_campaign(store, lease, "generations")
    beta = _campaign(store, "beta", parent_id=alpha.id)
    lease = repo.acquire_lease(store, beta.id, "test:2")
    _generation(result, lease, "beta", 0, members=2, close=False, record=1)
    return result


@pytest.fixture
def filled(store_url: str) -> Iterator[Filled]:
    """The store above, on SQLite and on PostgreSQL."""
    result = fill(store_url)
    yield result
    result.store.dispose()


@pytest.fixture
def filled_sqlite(sqlite_url: str) -> Iterator[Filled]:
    """The store above, as a SQLite file (for what only a file allows, such as the sqlite3 module)."""
    result = fill(sqlite_url)
    yield result
    result.store.dispose()
