"""Aggregators of repeated trials and the failure policy (seed 000, section 3.1)."""

from __future__ import annotations

import math

import pytest

from campaign.scoring import AGGREGATORS, UnknownAggregatorError, aggregate, trial_score, trimmed_mean


def test_trimmed_mean_is_the_mean_of_the_middle_three_of_five():
    assert trimmed_mean([1.0, 100.0, 2.0, 3.0, -50.0], [True] * 5) == 2.0
    # Only one minimum and one maximum go, even when they repeat.
    assert trimmed_mean([0.0, 0.0, 1.0, 5.0, 5.0], [True] * 5) == pytest.approx(2.0)


def test_trimmed_mean_of_fewer_than_three_is_the_mean():
    assert trimmed_mean([1.0, 4.0], [True, True]) == 2.5
    assert trimmed_mean([7.0], [True]) == 7.0


@pytest.mark.parametrize(
    ("name", "expected"),
    [("mean", 1.5), ("median", 1.5), ("trimmed_mean", 1.5), ("min", -3.0), ("success_rate", 0.5)],
)
def test_every_aggregator(name, expected):
    assert aggregate(name, [-3.0, 1.0, 2.0, 6.0], [True, False, True, False]) == expected


def test_registry_names_the_documented_aggregators():
    assert set(AGGREGATORS) == {"mean", "median", "trimmed_mean", "min", "success_rate"}
    with pytest.raises(UnknownAggregatorError, match="known: mean, median, min, success_rate, trimmed_mean"):
        aggregate("average", [1.0], [True])


@pytest.mark.parametrize("name", sorted(AGGREGATORS))
def test_aggregators_refuse_what_the_loop_should_have_substituted(name):
    with pytest.raises(ValueError, match="failure score"):
        aggregate(name, [1.0, math.nan], [True, False])
    with pytest.raises(ValueError, match="at least one"):
        aggregate(name, [], [])
    with pytest.raises(ValueError, match="success flags"):
        aggregate(name, [1.0, 2.0], [True])


@pytest.mark.parametrize(
    ("status", "fitness", "expected"),
    [
        ("ok", 1.25, 1.25),
        ("ok", math.nan, -1.0e6),
        ("ok", math.inf, -1.0e6),
        ("ok", None, -1.0e6),
        ("failed", 3.0, -1.0e6),
        ("diverged", None, -1.0e6),
        ("timeout", 2.0, -1.0e6),
        ("aborted", None, -1.0e6),
    ],
)
def test_failed_trials_score_the_failure_score(status, fitness, expected):
    assert trial_score(status, fitness, failure_score=-1.0e6) == expected


def test_the_failure_score_itself_must_be_finite():
    with pytest.raises(ValueError):
        trial_score("failed", None, failure_score=-math.inf)
