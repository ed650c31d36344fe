"""The trial contract: a `TrialSpec` goes out to a worker, a `TrialOutcome` comes back.

Both are plain, picklable, JSON-able dataclasses. A trial is a pure function of its spec: the same spec gives
the same outcome, bit for bit, on any machine with the same library versions.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

#: Terminal statuses of a trial (``aborted``: an operator gave up on a real-robot trial). Only ``ok`` carries
#: the task's own fitness.
OUTCOME_STATUSES = ("ok", "failed", "diverged", "timeout", "aborted")


@dataclass(frozen=True)
class TrialSpec:
    """Everything a worker needs to run one trial, and nothing that depends on where it runs."""

    trial_id: int
    task: str
    params: dict[str, float]
    seed: int
    options: dict[str, Any] = field(default_factory=dict)
    world: dict[str, Any] = field(default_factory=dict)
    limits: dict[str, float] = field(default_factory=dict)
    #: Which attempt this is (0 first). Bookkeeping only: it never changes what the trial computes.
    attempt: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrialSpec:
        return cls(**data)


@dataclass(frozen=True)
class TrialOutcome:
    """What one trial produced. ``fitness`` is None unless ``status == "ok"``."""

    trial_id: int
    status: str
    fitness: float | None = None
    success: bool = False
    metrics: dict[str, float] = field(default_factory=dict)
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    error: str | None = None
    #: The attempt of the spec this outcome answers; the store accepts only the current attempt.
    attempt: int = 0
    #: The simulator that produced it and the device it ran on (``trials.backend``/``device``, revision
    #: 0006): ``"mujoco"``/``"cpu"`` from ``workers.tasks.run_trial`` (C MuJoCo; an analytic task records
    #: ``"analytic"``), ``"mujoco_warp"`` with Warp's device from the batched executor. None: nothing was
    #: simulated (a robot's report, a trial that failed before its task loaded), or an outcome made before
    #: the fields existed (``from_dict`` of an older dict leaves them None).
    backend: str | None = None
    device: str | None = None

    def __post_init__(self) -> None:
        if self.status not in OUTCOME_STATUSES:
            raise ValueError(f"unknown outcome status {self.status!r}; expected one of {OUTCOME_STATUSES}")
        if self.status == "ok" and (self.fitness is None or not math.isfinite(self.fitness)):
            raise ValueError("an 'ok' outcome needs a finite fitness")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrialOutcome:
        return cls(**data)
