"""From trials to an individual's fitness: the failure policy and the aggregators of repeated trials.

Seed 000 (section 3.1) runs every parameter set five times and scores it by the mean of the middle three
(drop the minimum and the maximum); that is ``trimmed_mean``. Every repeat is stored as its own trial, so any
other aggregate can be recomputed from the store later.

Failure policy: a trial that failed, diverged, timed out or was aborted, and an ``ok`` trial whose fitness
is not finite, scores the task's ``failure_score`` (``trial_score``), and counts as no success. The loop
substitutes it before aggregating, so aggregators only ever see finite floats and a strategy is never told
NaN. Why a fixed score rather than dropping the trial: dropping would let a parameter set that falls four
times in five look as good as its one lucky run. A task should set its failure score at or below the worst
fitness a genuine rollout can reach (the analytic tasks use -1e6), so failing never beats trying.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence

Aggregator = Callable[[Sequence[float], Sequence[bool]], float]


class UnknownAggregatorError(ValueError):
    """An aggregator name that is not in AGGREGATORS; the message lists the known ones."""

    def __init__(self, name: str) -> None:
        super().__init__(f"unknown aggregator {name!r} (known: {', '.join(sorted(AGGREGATORS))})")


def trial_score(status: str, fitness: float | None, failure_score: float) -> float:
    """The score a trial contributes: its fitness if it ran to the end (``ok``) with a finite fitness, else
    the task's failure score."""
    if not math.isfinite(failure_score):
        raise ValueError(f"a failure score must be finite, got {failure_score!r}")
    if status == "ok" and fitness is not None and math.isfinite(fitness):
        return float(fitness)
    return float(failure_score)


def mean(scores: Sequence[float], successes: Sequence[bool]) -> float:
    """The arithmetic mean of the repeats."""
    return math.fsum(_checked(scores, successes)) / len(scores)


def median(scores: Sequence[float], successes: Sequence[bool]) -> float:
    """The median of the repeats (the mean of the two middle ones for an even count)."""
    return float(statistics.median(_checked(scores, successes)))


def trimmed_mean(scores: Sequence[float], successes: Sequence[bool]) -> float:
    """Drop one minimum and one maximum, average the rest: 5 runs -> the mean of the middle 3 (seed 000,
    section 3.1). With fewer than three repeats nothing can be dropped, so it is the plain mean."""
    ordered = sorted(_checked(scores, successes))
    kept = ordered[1:-1] if len(ordered) >= 3 else ordered
    return math.fsum(kept) / len(kept)


def worst(scores: Sequence[float], successes: Sequence[bool]) -> float:
    """The worst repeat: a parameter set is only as good as its worst run (``min``)."""
    return float(min(_checked(scores, successes)))


def success_rate(scores: Sequence[float], successes: Sequence[bool]) -> float:
    """The fraction of repeats that succeeded (the task's own success criterion), in [0, 1]."""
    _checked(scores, successes)
    return sum(1 for ok in successes if ok) / len(successes)


AGGREGATORS: dict[str, Aggregator] = {
    "mean": mean,
    "median": median,
    "trimmed_mean": trimmed_mean,
    "min": worst,
    "success_rate": success_rate,
}


def get_aggregator(name: str) -> Aggregator:
    """The aggregator called ``name``; UnknownAggregatorError lists the known ones."""
    if name not in AGGREGATORS:
        raise UnknownAggregatorError(name)
    return AGGREGATORS[name]


def aggregate(name: str, scores: Sequence[float], successes: Sequence[bool]) -> float:
    """One individual's fitness from its repeats' scores (failure score already substituted)."""
    return get_aggregator(name)(scores, successes)


def _checked(scores: Sequence[float], successes: Sequence[bool]) -> list[float]:
    if not scores:
        raise ValueError("an individual needs at least one scored trial")
    if len(successes) != len(scores):
        raise ValueError(f"{len(scores)} scores but {len(successes)} success flags")
    values = [float(s) for s in scores]
    if not all(math.isfinite(v) for v in values):
        raise ValueError(
            "aggregators take finite scores only: substitute the failure score first (trial_score)"
        )
    return values
