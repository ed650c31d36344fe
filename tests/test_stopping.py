"""Stop rules: each fires when it should, says why, and the order between them is the documented one."""

from __future__ import annotations

import math

import pytest

from campaign.stopping import StopRules, check_stop, generations_without_improvement


def test_no_rules_never_stop():
    assert check_stop(StopRules(), [1.0] * 50, [20] * 50) is None


def test_generations():
    rules = StopRules(generations=3)
    assert check_stop(rules, [1.0, 2.0], [5, 5]) is None
    assert check_stop(rules, [1.0, 2.0, 3.0], [5, 5, 5]) == "3 generations run (stop.generations = 3)"


def test_trial_budget_after_and_before_a_generation():
    rules = StopRules(trials=100)
    assert check_stop(rules, [0.0] * 3, [30] * 3) is None
    assert check_stop(rules, [0.0] * 4, [30] * 4) == "trial budget used: 120 trials (stop.trials = 100)"
    reason = check_stop(rules, [0.0] * 3, [30] * 3, next_trials=30)
    assert reason is not None and "would exceed" in reason
    assert check_stop(StopRules(trials=120), [0.0] * 3, [30] * 3, next_trials=30) is None


def test_target_uses_the_best_so_far_and_wins_over_other_rules():
    rules = StopRules(target=1.5, generations=2)
    assert check_stop(rules, [1.0], [5]) is None
    assert check_stop(rules, [1.6, 1.2], [5, 5]) == "target fitness 1.5 reached (best 1.6)"


def test_patience_counts_generations_since_the_best_last_rose():
    rules = StopRules(patience=3)
    assert check_stop(rules, [1.0, 2.0, 2.0, 1.5], [1] * 4) is None
    reason = check_stop(rules, [1.0, 2.0, 2.0, 1.5, 2.0], [1] * 5)
    assert reason == "no improvement of the best (2) for 3 generations (stop.patience = 3)"


def test_patience_with_a_minimum_improvement():
    assert generations_without_improvement([1.0, 1.05, 1.08, 1.2], min_improvement=0.1) == 0
    assert generations_without_improvement([1.0, 1.05, 1.08, 1.09], min_improvement=0.1) == 3
    assert generations_without_improvement([1.0, 1.05, 1.08, 1.09], min_improvement=0.0) == 0


@pytest.mark.parametrize("missing", [None, math.nan])
def test_generations_without_a_usable_best_count_as_no_improvement(missing):
    assert generations_without_improvement([missing, missing]) == 2
    assert generations_without_improvement([missing, 1.0, missing]) == 1
    assert check_stop(StopRules(target=0.0), [missing], [5]) is None


def test_mismatched_history_is_refused():
    with pytest.raises(ValueError):
        check_stop(StopRules(), [1.0], [])
