"""Initial populations: uniform over the bounds, or a box around a centre (seed 000, section 4.1)."""

from __future__ import annotations

import numpy as np
import pytest

from campaign.strategies import Start, StrategyError
from campaign.strategies.starts import initial_population

from .harness import SPACE


def test_uniform_covers_the_box_and_stays_inside():
    points, origins = initial_population(SPACE, Start(), 500, np.random.default_rng(0))
    assert points.shape == (500, 3) and set(origins) == {"sampled"}
    assert np.all(points >= SPACE.lows) and np.all(points <= SPACE.highs)
    # Spread over the whole width, not a corner of it.
    assert np.all(points.min(axis=0) < SPACE.lows + 0.05 * SPACE.widths)
    assert np.all(points.max(axis=0) > SPACE.highs - 0.05 * SPACE.widths)


def test_around_is_a_box_of_spread_times_width_cut_to_the_bounds():
    center = {"a": 1.9, "b": 5.0, "c": -4.5}
    start = Start(kind="around", center=center, spread=0.1, include_center=True, center_origin="parent-best")
    points, origins = initial_population(SPACE, start, 400, np.random.default_rng(1))
    assert points[0].tolist() == [1.9, 5.0, -4.5] and origins[0] == "parent-best"
    assert set(origins[1:]) == {"sampled"}
    rest = points[1:]
    assert np.all(rest[:, 0] >= 1.9 - 0.3) and np.all(rest[:, 0] <= 2.0)  # cut at a's upper bound
    assert np.all(np.abs(rest[:, 1] - 5.0) <= 1.0) and rest[:, 1].max() > 4.9 + 0.05


@pytest.mark.parametrize(
    ("start", "message"),
    [
        (Start(kind="around"), "needs a center"),
        (Start(kind="around", center={"a": 0.0, "b": 1.0}), "lacks c"),
        (Start(kind="around", center={"a": 5.0, "b": 1.0, "c": -4.5}), "outside its bounds"),
        (Start(kind="around", center={"a": 0.0, "b": 1.0, "c": -4.5}, spread=0.0), "spread"),
        (Start(kind="latin-hypercube"), "unknown start kind"),
    ],
)
def test_unusable_starts_are_refused(start, message):
    with pytest.raises(StrategyError, match=message):
        initial_population(SPACE, start, 4, np.random.default_rng(0))
