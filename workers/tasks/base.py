"""The task interface every registered task implements."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any


class DivergedError(RuntimeError):
    """The simulation became invalid (NaN state or a MuJoCo warning): the trial is ``diverged``."""


class TrialTimeoutError(RuntimeError):
    """The trial ran past its wall-clock limit: the trial is ``timeout``."""


class TaskOptionError(ValueError):
    """A task option or world setting that the task does not accept; ``key`` names it."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class Parameter:
    """One searchable parameter: its bounds and the task's base (hand-tuned) value."""

    name: str
    low: float
    high: float
    base: float
    description: str = ""


@dataclass(frozen=True)
class Evaluation:
    """What a task's rollout produced. Higher fitness is better for every task."""

    fitness: float
    success: bool
    metrics: dict[str, float] = field(default_factory=dict)
    sim_seconds: float = 0.0


class Task(abc.ABC):
    """A registered task. Instances are module-level singletons; they may cache loaded models."""

    name: str
    #: Score a failed, diverged or timed-out trial receives when repeats are aggregated.
    failure_score: float = 0.0
    #: Accepted options and their defaults; the campaign file's ``[task]`` table overrides them.
    option_defaults: dict[str, Any] = {}
    #: Accepted world settings and their defaults (``[task.world]``).
    world_defaults: dict[str, Any] = {}

    @abc.abstractmethod
    def parameters(self, options: dict[str, Any]) -> tuple[Parameter, ...]:
        """The parameter space for these (already validated) options."""

    @abc.abstractmethod
    def evaluate(
        self,
        params: dict[str, float],
        *,
        seed: int,
        options: dict[str, Any],
        world: dict[str, Any],
        deadline: float | None,
    ) -> Evaluation:
        """Run one rollout. Raise DivergedError / TrialTimeoutError; ``deadline`` is time.monotonic()."""

    def resolve_options(self, options: dict[str, Any]) -> dict[str, Any]:
        """Defaults filled in, unknown keys and wrong types rejected (TaskOptionError names the key)."""
        return _resolve(self.option_defaults, options, prefix="")

    def resolve_world(self, world: dict[str, Any]) -> dict[str, Any]:
        return _resolve(self.world_defaults, world, prefix="world.")


def _resolve(defaults: dict[str, Any], given: dict[str, Any], prefix: str) -> dict[str, Any]:
    resolved = dict(defaults)
    for key, value in given.items():
        if key not in defaults:
            known = ", ".join(sorted(defaults)) or "none"
            raise TaskOptionError(prefix + key, f"unknown key (accepted: {known})")
        default = defaults[key]
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TaskOptionError(prefix + key, f"expected true or false, got {value!r}")
        elif isinstance(default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TaskOptionError(prefix + key, f"expected a number, got {value!r}")
            if isinstance(default, int) and not isinstance(value, int):
                raise TaskOptionError(prefix + key, f"expected an integer, got {value!r}")
            if value != value or value in (float("inf"), float("-inf")):
                raise TaskOptionError(prefix + key, f"expected a finite number, got {value!r}")
            value = type(default)(value)
        elif isinstance(default, str) and not isinstance(value, str):
            raise TaskOptionError(prefix + key, f"expected a string, got {value!r}")
        resolved[key] = value
    return resolved
