"""The task registry and the function that runs one trial.

A task is a registered name (``bench.sphere``, ``nao.beacon_walk``, ``cheetah.run``) that knows its parameter
space, its options, its worlds and how to turn a rollout into a fitness and metrics. Tasks are imported lazily
so that listing them, or running an analytic one, never loads MuJoCo models. A robot's task lives in its own
package (``workers/nao/``, ``workers/cheetah/``: constants, model, task, rollout, fitness); the analytic
``bench.*`` tasks live in ``workers/tasks/analytic.py``.
"""

from __future__ import annotations

import importlib
import math
import time
import traceback
from typing import Any

from workers.contract import TrialOutcome, TrialSpec
from workers.tasks.base import (
    DivergedError,
    Evaluation,
    NotObservableError,
    Observer,
    Parameter,
    Task,
    TaskOptionError,
    TrialTimeoutError,
)

__all__ = [
    "DivergedError",
    "Evaluation",
    "NotObservableError",
    "Observer",
    "Parameter",
    "Task",
    "TaskOptionError",
    "TrialTimeoutError",
    "UnknownTaskError",
    "get_task",
    "run_trial",
    "task_names",
]

#: name -> "module:attribute" of a Task instance. Add a robot's tasks here. The ``bench.*`` tasks are analytic
#: test functions (workers/tasks/analytic.py), not the benchmark scripts of the top-level ``bench/`` folder.
_REGISTRY: dict[str, str] = {
    "bench.sphere": "workers.tasks.analytic:SPHERE",
    "bench.rosenbrock": "workers.tasks.analytic:ROSENBROCK",
    "bench.rastrigin": "workers.tasks.analytic:RASTRIGIN",
    "cheetah.run": "workers.cheetah.task:RUN",
    "nao.beacon_walk": "workers.nao.task:BEACON_WALK",
}
_LOADED: dict[str, Task] = {}

#: What ``run_trial`` records as an outcome's backend and device (``TrialOutcome.backend``/``device``): C
#: MuJoCo on the CPU for a physics task, plain Python for an analytic one. The batched executor records
#: ``workers.warp_backend.BACKEND`` and Warp's device instead.
CPU_BACKEND = "mujoco"
ANALYTIC_BACKEND = "analytic"
CPU_DEVICE = "cpu"


class UnknownTaskError(KeyError):
    """A task name that is not registered; the message lists the registered ones."""

    def __str__(self) -> str:
        return str(self.args[0])


def task_names() -> list[str]:
    return sorted(_REGISTRY)


def get_task(name: str) -> Task:
    """The registered task called ``name``; unknown names fail listing what exists."""
    task = _LOADED.get(name)
    if task is not None:
        return task
    target = _REGISTRY.get(name)
    if target is None:
        raise UnknownTaskError(f"unknown task {name!r}; registered tasks: {', '.join(task_names())}")
    module_name, attr = target.split(":")
    task = getattr(importlib.import_module(module_name), attr)
    _LOADED[name] = task
    return task


def run_trial(spec: TrialSpec, observer: Observer | None = None, fps: float = 25.0) -> TrialOutcome:
    """Run one trial and never raise: every failure becomes an outcome with a status and a reason.

    ``observer`` (replays: videos, the viewer) is shown the rollout through ``Task.observe`` at ``fps``
    frames per simulated second; the outcome is the same with or without it.

    A non-finite fitness is reported as ``diverged``: MuJoCo resets a diverged state silently, so a task's
    own checks and this one make sure such a trial can never carry a finite-looking score. Its non-finite
    metrics become None, so that every outcome is plain JSON.
    """
    start = time.perf_counter()
    timeout = spec.limits.get("timeout_s")
    deadline = time.monotonic() + timeout if timeout else None
    where: tuple[str | None, str | None] = (None, None)  # the backend and device, once the task is known
    try:
        task = get_task(spec.task)
        where = (CPU_BACKEND if task.observable else ANALYTIC_BACKEND, CPU_DEVICE)
        if observer is None:
            result = task.evaluate(
                spec.params, seed=spec.seed, options=spec.options, world=spec.world, deadline=deadline
            )
        else:
            result = task.observe(
                spec.params,
                seed=spec.seed,
                options=spec.options,
                world=spec.world,
                deadline=deadline,
                observer=observer,
                fps=fps,
            )
    except DivergedError as exc:
        return _failed(spec, "diverged", str(exc), start, *where)
    except TrialTimeoutError as exc:
        return _failed(spec, "timeout", str(exc), start, *where)
    except Exception as exc:  # noqa: BLE001 - a trial must report, never crash its worker
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        return _failed(spec, "failed", detail, start, *where)
    return evaluated(spec, result, time.perf_counter() - start, *where)


def evaluated(
    spec: TrialSpec, result: Evaluation, wall_s: float, backend: str | None, device: str | None
) -> TrialOutcome:
    """A task's evaluation as the trial's outcome, by the rule of every executor (``run_trial``'s docstring):
    a non-finite fitness or metric makes it ``diverged``, with its non-finite metrics None (NaN and infinity
    are not JSON: they are reported as null, the same on every store)."""
    if not math.isfinite(result.fitness) or any(
        isinstance(v, float) and not math.isfinite(v) for v in result.metrics.values()
    ):
        metrics: dict[str, Any] = {
            k: v if not isinstance(v, float) or math.isfinite(v) else None for k, v in result.metrics.items()
        }
        return TrialOutcome(
            trial_id=spec.trial_id,
            status="diverged",
            metrics=metrics,
            sim_seconds=result.sim_seconds,
            wall_seconds=wall_s,
            error="non-finite fitness or metric",
            attempt=spec.attempt,
            backend=backend,
            device=device,
        )
    return TrialOutcome(
        trial_id=spec.trial_id,
        status="ok",
        fitness=float(result.fitness),
        success=bool(result.success),
        metrics=result.metrics,
        sim_seconds=result.sim_seconds,
        wall_seconds=wall_s,
        attempt=spec.attempt,
        backend=backend,
        device=device,
    )


def _failed(
    spec: TrialSpec,
    status: str,
    error: str,
    start: float,
    backend: str | None = None,
    device: str | None = None,
) -> TrialOutcome:
    return TrialOutcome(
        trial_id=spec.trial_id,
        status=status,
        error=error,
        wall_seconds=time.perf_counter() - start,
        attempt=spec.attempt,
        backend=backend,
        device=device,
    )
