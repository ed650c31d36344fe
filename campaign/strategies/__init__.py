"""Search strategies behind one ask/tell contract (``base``), and the registry that names them.

``get_strategy(kind, settings)`` turns a campaign file's ``[strategy]`` table into a ready strategy. The
settings are validated by the kind's pydantic ``Settings`` model (unknown keys rejected, strict types), and a
bad table raises that model's ``pydantic.ValidationError`` unchanged: every error's ``loc`` is the dotted
path inside ``[strategy]`` (``population``, ``stages.1.fixed.omega_swing``), so the loader prints
``strategy.<loc>: <msg>`` (``format_problems`` does exactly that). ``Strategy.check_space`` reports problems
against the task's parameters the same way.
"""

from __future__ import annotations

from typing import Any

from campaign.strategies.base import (
    Candidate,
    Space,
    Start,
    Strategy,
    StrategyError,
    format_problems,
    setting_error,
)
from campaign.strategies.cmaes import CMAES
from campaign.strategies.es import EvolutionStrategy
from campaign.strategies.grid import MAX_GRID_POINTS, Grid
from campaign.strategies.staged import Staged

STRATEGIES: dict[str, type[Strategy]] = {cls.kind: cls for cls in (EvolutionStrategy, CMAES, Grid, Staged)}


class UnknownStrategyError(ValueError):
    """A ``strategy.kind`` that no registered strategy has; the message lists the known kinds."""

    def __init__(self, kind: str) -> None:
        super().__init__(f"unknown strategy {kind!r} (known: {', '.join(sorted(STRATEGIES))})")
        self.kind = kind


def get_strategy(kind: str, settings: dict[str, Any] | None = None) -> Strategy:
    """The strategy ``kind`` with validated ``settings`` (the ``[strategy]`` table; a ``kind`` key equal to
    ``kind`` is ignored). Raises UnknownStrategyError, or pydantic's ValidationError for the settings."""
    if kind not in STRATEGIES:
        raise UnknownStrategyError(kind)
    cls = STRATEGIES[kind]
    table = dict(settings or {})
    if table.pop("kind", kind) != kind:
        raise setting_error(["kind"], f"{settings['kind']!r} differs from {kind!r}")  # type: ignore[index]
    return cls(settings=cls.Settings.model_validate(table))


__all__ = [
    "MAX_GRID_POINTS",
    "STRATEGIES",
    "Candidate",
    "Space",
    "Start",
    "Strategy",
    "StrategyError",
    "UnknownStrategyError",
    "format_problems",
    "get_strategy",
]
