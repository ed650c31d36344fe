"""The ask/tell contract every search strategy implements.

A strategy object holds only its validated settings; everything that changes during a campaign lives in an
explicit, JSON-serialisable ``state`` dict (RNG state included), so resuming a campaign is "load the state"
and determinism holds by construction. Fitness is always maximised.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

#: How an individual came to be; stored in ``individuals.origin``.
ORIGINS = ("sampled", "seeded", "parent-best", "grid", "offspring")


@dataclass(frozen=True)
class Bound:
    name: str
    low: float
    high: float


@dataclass(frozen=True)
class Space:
    """The searched parameters, in a fixed order, with their bounds."""

    bounds: tuple[Bound, ...]

    @property
    def names(self) -> list[str]:
        return [b.name for b in self.bounds]

    @property
    def lows(self) -> np.ndarray:
        return np.array([b.low for b in self.bounds], dtype=float)

    @property
    def highs(self) -> np.ndarray:
        return np.array([b.high for b in self.bounds], dtype=float)

    @property
    def dim(self) -> int:
        return len(self.bounds)

    def to_params(self, x: np.ndarray | list[float]) -> dict[str, float]:
        return {b.name: float(v) for b, v in zip(self.bounds, x, strict=True)}

    def to_vector(self, params: dict[str, float]) -> np.ndarray:
        return np.array([params[b.name] for b in self.bounds], dtype=float)


@dataclass(frozen=True)
class Start:
    """Where the first population comes from.

    ``uniform``: uniformly over the bounds (seed 000's simulation experiment). ``around``: around ``center``
    with a ``spread`` given as a fraction of each bound's width (its real-robot experiment); ``center`` is the
    task's base set or, for a fine-tuning campaign, the parent's best (``center_origin = "parent-best"``), and
    ``include_center`` puts the centre itself in as member 0.
    """

    kind: str = "uniform"
    center: dict[str, float] | None = None
    spread: float = 0.1
    include_center: bool = False
    center_origin: str = "seeded"


@dataclass(frozen=True)
class Candidate:
    """One proposed individual: its searched parameters and how it came to be."""

    params: dict[str, float]
    origin: str = "sampled"


class StrategySettings(BaseModel):
    """Base of every strategy's ``[strategy]`` table; unknown keys are rejected."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


@dataclass
class Strategy(abc.ABC):
    """Ask/tell over explicit state. Subclasses set ``kind`` and ``Settings`` and register themselves."""

    kind: ClassVar[str]
    Settings: ClassVar[type[StrategySettings]]
    settings: Any = field(default=None)

    @abc.abstractmethod
    def init(self, space: Space, seed: int, start: Start) -> dict[str, Any]:
        """The state before the first ``ask``."""

    @abc.abstractmethod
    def ask(self, state: dict[str, Any]) -> tuple[list[Candidate], dict[str, Any]]:
        """The next generation's candidates, and the state that ``tell`` will be applied to."""

    @abc.abstractmethod
    def tell(self, state: dict[str, Any], fitness: list[float]) -> dict[str, Any]:
        """Apply one generation's fitness, given in member order (never completion order)."""

    def stop(self, state: dict[str, Any]) -> str | None:
        """A reason to end the campaign that comes from the strategy itself (grid exhausted, converged)."""
        return None
