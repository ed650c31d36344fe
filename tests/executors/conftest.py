"""Helpers shared by the executor tests: run an executor to the end, and compare with the inline executor.

They reach the tests through the ``helpers`` fixture, because test modules here are not importable packages.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from types import SimpleNamespace

import pytest

from campaign.executors.base import Executor, Retry
from campaign.executors.inline import InlineExecutor
from workers.contract import TrialOutcome, TrialSpec

Collected = tuple[dict[int, TrialOutcome], list[Retry]]


def collect(executor: Executor, specs: Iterable[TrialSpec]) -> Collected:
    """Every outcome by trial id (a duplicate fails the test) and every Retry, in the order yielded."""
    outcomes: dict[int, TrialOutcome] = {}
    retries: list[Retry] = []
    for item in executor.run(specs):
        if isinstance(item, Retry):
            assert item.trial_id not in outcomes, "a Retry after the trial's outcome"
            retries.append(item)
        else:
            assert item.trial_id not in outcomes, f"trial {item.trial_id} reported twice"
            outcomes[item.trial_id] = item
    return outcomes, retries


def comparable(outcome: TrialOutcome) -> str:
    """The outcome, bit for bit (NaN metrics included), less wall time and attempt, which may differ."""
    return json.dumps(dataclasses.replace(outcome, wall_seconds=0.0, attempt=0).to_dict(), sort_keys=True)


def inline_outcomes(specs: Iterable[TrialSpec]) -> dict[int, str]:
    return {o.trial_id: comparable(o) for o in InlineExecutor().run(specs)}  # type: ignore[union-attr]


def sphere(trial_id: int, seed: int | None = None, **options: float) -> TrialSpec:
    """A two-dimensional bench.sphere trial with the given task options."""
    return TrialSpec(
        trial_id=trial_id,
        task="bench.sphere",
        params={"x0": 0.1 * trial_id, "x1": -0.2},
        seed=seed if seed is not None else 1000 + trial_id,
        options=dict(options),
    )


@pytest.fixture
def helpers() -> SimpleNamespace:
    return SimpleNamespace(
        collect=collect, comparable=comparable, inline_outcomes=inline_outcomes, sphere=sphere
    )
