"""The strategy tests' harness: a tiny space, one case per strategy, and a loop that drives one.

``drive`` does what the coordinator does with a strategy (ask, evaluate in member order, tell, check stop),
optionally passing every state through JSON as the store does.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from campaign.strategies import Space, Start, Strategy, get_strategy
from campaign.strategies.base import Bound, Candidate

#: Three parameters with unlike bounds, so a strategy that forgets to scale by the width shows it.
SPACE = Space((Bound("a", -1.0, 2.0), Bound("b", 0.0, 10.0), Bound("c", -5.0, -4.0)))
OPTIMUM = {"a": 0.5, "b": 7.0, "c": -4.2}


def quadratic(params: dict[str, float]) -> float:
    """Fitness (maximised) of a scaled sphere around OPTIMUM; parameters left out count as on target."""
    widths = {b.name: b.high - b.low for b in SPACE.bounds}
    return -sum(((params.get(k, v) - v) / widths[k]) ** 2 for k, v in OPTIMUM.items())


@dataclass(frozen=True)
class Case:
    id: str
    kind: str
    settings: dict[str, Any]
    start: Start = field(default_factory=Start)

    def make(self) -> Strategy:
        return get_strategy(self.kind, self.settings)


CASES = [
    Case("es", "es", {"population": 6, "parents": 2, "sigma0": 0.3}),
    Case(
        "es-plus-discrete-clip",
        "es",
        {
            "population": 5,
            "parents": 3,
            "mixing": 2,
            "selection": "plus",
            "recombination": "discrete",
            "bound_policy": "clip",
            "sigma0": 0.5,
        },
    ),
    Case("cmaes", "cmaes", {"population": 6, "sigma0": 0.3}),
    Case(
        "cmaes-around",
        "cmaes",
        {"population": 5},
        Start(kind="around", center={"a": 1.9, "b": 0.1, "c": -4.5}, spread=0.2, include_center=True),
    ),
    Case(
        "grid",
        "grid",
        {
            "values": {"a": [-1, 0, 2], "b": {"low": 0, "high": 10, "count": 3}},
            "fixed": {"c": -4.5},
            "batch": 4,
        },
    ),
    Case(
        "staged",
        "staged",
        {
            "stages": [
                {"values": {"a": [-1, 0.5, 2], "b": [1, 7]}, "fixed": {"c": -4.5}},
                {
                    "values": {"c": {"around": "best", "width": 0.5, "count": 3}},
                    "fixed": {"a": "best", "b": "best"},
                },
                {"values": {"b": [6, 7, 8]}, "fixed": {"a": "best", "c": "best"}},
            ]
        },
    ),
]


@dataclass
class Run:
    candidates: list[list[Candidate]] = field(default_factory=list)
    states: list[dict[str, Any]] = field(default_factory=list)
    stop: str | None = None


def roundtrip(state: dict[str, Any]) -> dict[str, Any]:
    """What the store gives back: the state through JSON (NaN and infinity refused, as PostgreSQL does)."""
    return json.loads(json.dumps(state, allow_nan=False))


def drive(
    strategy: Strategy,
    state: dict[str, Any],
    generations: int,
    fitness: Callable[[dict[str, float]], float] = quadratic,
    store: bool = True,
    run: Run | None = None,
) -> tuple[dict[str, Any], Run]:
    """Up to ``generations`` generations of ask / evaluate / tell / stop, like the coordinator."""
    run = run if run is not None else Run()
    for _ in range(generations):
        if strategy.stop(state) is not None:
            run.stop = strategy.stop(state)
            break
        candidates, state = strategy.ask(state)
        state = roundtrip(state) if store else state
        run.candidates.append(candidates)
        state = strategy.tell(state, [fitness(c.params) for c in candidates])
        state = roundtrip(state) if store else state
        run.states.append(state)
    else:
        run.stop = strategy.stop(state)
    return state, run


def as_points(candidates: list[Candidate]) -> list[tuple[tuple[str, float], ...]]:
    return [tuple(sorted(c.params.items())) for c in candidates]


def sphere_fitness(params: dict[str, float]) -> float:
    x = np.array(list(params.values()), dtype=float)
    return -float(x @ x)


def cube(dim: int, low: float = -5.0, high: float = 5.0) -> Space:
    return Space(tuple(Bound(f"x{i}", low, high) for i in range(dim)))
