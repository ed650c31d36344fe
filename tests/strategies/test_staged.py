"""Staged sweeps (seed 001, section 7.1 and Table 1): each stage a grid fixed on the earlier stages' best."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from pydantic import ValidationError

from campaign.strategies import Space, Start, get_strategy
from campaign.strategies.base import Bound

CHEETAH = Space(
    (
        Bound("omega_swing", 2.0, 30.0),
        Bound("omega_stance", 1.0, 30.0),
        Bound("amplitude", 0.0, 3.5),
        Bound("offset_fore", -0.5, 0.8),
        Bound("offset_hind", -0.5, 0.5),
    )
)
FIXED_OFFSETS = {"offset_fore": 0.244, "offset_hind": -0.175}
#: Table 1's walk column (w1, w2, w3), with ranges of our choosing where the paper gives none.
WALK = {
    "stages": [
        {
            "name": "w1",
            "values": {
                "omega_swing": {"low": 4, "high": 12, "count": 5},
                "omega_stance": {"low": 2, "high": 10, "count": 5},
            },
            "fixed": {"amplitude": 0.73, **FIXED_OFFSETS},
        },
        {
            "name": "w2",
            "values": {"omega_stance": {"low": 2, "high": 10, "count": 5}, "amplitude": [0.5, 0.7, 0.9, 1.1]},
            "fixed": {"omega_swing": "best", **FIXED_OFFSETS},
        },
        {
            "name": "w3",
            "values": {
                "offset_fore": {"low": -0.2, "high": 0.6, "count": 5},
                "offset_hind": [-0.4, -0.2, 0.0],
            },
            "fixed": {"omega_swing": "best", "omega_stance": "best", "amplitude": "best"},
        },
    ]
}


def speed(p: dict[str, float]) -> float:
    """A smooth stand-in for the walk's forward speed, peaking at (8, 3, 0.9, 0.2, -0.2)."""
    peak = {
        "omega_swing": 8.0,
        "omega_stance": 3.0,
        "amplitude": 0.9,
        "offset_fore": 0.2,
        "offset_hind": -0.2,
    }
    scale = {
        "omega_swing": 6.0,
        "omega_stance": 4.0,
        "amplitude": 0.5,
        "offset_fore": 0.4,
        "offset_hind": 0.3,
    }
    return float(np.exp(-sum(((p[k] - peak[k]) / scale[k]) ** 2 for k in peak)))


def product(axes: dict[str, list[float]], fixed: dict[str, float]) -> list[dict[str, float]]:
    return [{**dict(zip(axes, row, strict=True)), **fixed} for row in itertools.product(*axes.values())]


def test_visits_exactly_its_stages_points_each_fixed_on_the_best_so_far():
    strategy = get_strategy("staged", WALK)
    state = strategy.init(CHEETAH, 0, Start())
    assert strategy.planned_generations(state) == 3
    visited = []
    while strategy.stop(state) is None:
        candidates, state = strategy.ask(json.loads(json.dumps(state)))
        visited.append([c.params for c in candidates])
        state = json.loads(json.dumps(strategy.tell(state, [speed(c.params) for c in candidates])))
    assert strategy.stop(state) == "staged sweep finished: all 3 stages evaluated"

    stage1 = product(
        {"omega_swing": [4, 6, 8, 10, 12], "omega_stance": [2, 4, 6, 8, 10]},
        {"amplitude": 0.73, **FIXED_OFFSETS},
    )
    best1 = max(stage1, key=speed)
    stage2 = product(
        {"omega_stance": [2, 4, 6, 8, 10], "amplitude": [0.5, 0.7, 0.9, 1.1]},
        {"omega_swing": best1["omega_swing"], **FIXED_OFFSETS},
    )
    best12 = max(stage1 + stage2, key=speed)
    stage3 = product(
        {"offset_fore": [-0.2, 0.0, 0.2, 0.4, 0.6], "offset_hind": [-0.4, -0.2, 0.0]},
        {k: best12[k] for k in ("omega_swing", "omega_stance", "amplitude")},
    )
    assert len(visited) == 3
    for got, expected in zip(visited, [stage1, stage2, stage3], strict=True):
        assert len(got) == len(expected)
        for g, e in zip(got, expected, strict=True):
            assert g.keys() == e.keys() and all(abs(g[k] - e[k]) < 1e-12 for k in g)
    # The sweep found the analytic peak, one stage at a time (omega_stance 2 and 4 tie around the peak's 3;
    # the tie goes to the earlier member).
    assert state["best"]["params"] == pytest.approx(
        {"omega_swing": 8.0, "omega_stance": 2.0, "amplitude": 0.9, "offset_fore": 0.2, "offset_hind": -0.2}
    )


def test_best_means_best_of_all_earlier_stages_not_just_the_last():
    settings = {
        "stages": [
            {"values": {"a": [0.0, 1.0]}, "fixed": {"b": 0.0}},
            {"values": {"b": [5.0, 6.0]}, "fixed": {"a": "best"}},  # every point worse than stage 0's best
            {"values": {"c": [0.0]}, "fixed": {"a": "best", "b": "best"}},
        ]
    }
    space = Space((Bound("a", 0, 1), Bound("b", 0, 10), Bound("c", 0, 1)))
    strategy = get_strategy("staged", settings)
    state = strategy.init(space, 0, Start())
    for _ in range(3):
        candidates, state = strategy.ask(state)
        state = strategy.tell(state, [p["a"] - p["b"] for p in (c.params for c in candidates)])
    assert state["best"] == {"params": {"a": 1.0, "b": 0.0}, "fitness": 1.0, "stage": 0, "member": 1}


def test_an_axis_centred_on_the_best_shifts_inside_the_bounds():
    settings = {
        "stages": [
            {"values": {"a": [0.1, 0.95]}},
            {"values": {"a": {"around": "best", "width": 0.2, "count": 5}}},
        ]
    }
    space = Space((Bound("a", 0, 1),))
    strategy = get_strategy("staged", settings)
    candidates, state = strategy.ask(strategy.init(space, 0, Start()))
    state = strategy.tell(state, [c.params["a"] for c in candidates])  # best a = 0.95
    assert strategy.population(state) == 5
    candidates, _ = strategy.ask(state)
    assert [c.params["a"] for c in candidates] == pytest.approx([0.8, 0.85, 0.9, 0.95, 1.0])


@pytest.mark.parametrize(
    ("stages", "loc"),
    [
        ([{"values": {"a": [1]}, "fixed": {"b": "best"}}], ("stages", 0, "fixed", "b")),
        (
            [{"values": {"a": [1]}}, {"values": {"c": [1]}, "fixed": {"b": "best"}}],
            ("stages", 1, "fixed", "b"),
        ),
        (
            [{"values": {"a": [1]}}, {"values": {"b": {"around": "best", "width": 1, "count": 2}}}],
            ("stages", 1, "values", "b"),
        ),
        ([{"values": {"a": [1]}, "fixed": {"b": "bset"}}], ("stages", 0, "fixed", "b")),
        ([{"values": {"a": [1]}, "fixed": {"a": 1.0}}], ("stages", 0, "fixed", "a")),
        ([], ("stages",)),
    ],
)
def test_bad_stages_are_refused_with_their_key(stages, loc):
    with pytest.raises(ValidationError) as info:
        get_strategy("staged", {"stages": stages})
    assert info.value.errors()[0]["loc"] == loc
