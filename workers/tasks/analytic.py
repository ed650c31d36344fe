"""The ``bench.*`` tasks (``bench.sphere``, ``bench.rosenbrock``, ``bench.rastrigin``): analytic test
functions that test and benchmark the runner without physics.

They are registered here, in ``workers/`` like every task, under the prefix ``bench.`` because that is what
they are for; the top-level ``bench/`` folder holds the benchmark scripts (``python -m bench.NAME``), not
these tasks. The names stay as they are: campaign files and stored campaigns use them.

Each minimises a classic function f over ``dimensions`` parameters ``x0..x{n-1}``; the reported fitness is
``-f(x)`` (plus optional seeded noise) because every task maximises. The world (``shift``, ``scale``)
moves and scales the function. Options add a per-trial sleep (``delay_s``), a per-trial busy loop
(``busy_s``, CPU-bound work for scaling benchmarks) and a seeded probability of a non-finite result
(``diverge_probability``) to exercise the failure paths.

A turnstile (``hold_dir``, ``hold_after``) lets a test stop a run at a known point without racing it: each
trial leaves an ``arrived-*`` file in ``hold_dir`` (a folder that must exist), and a trial that finds more
than ``hold_after`` of them there leaves a ``held-*`` file too and waits until the folder holds ``release``
(or its deadline passes: a timeout). The values a trial returns do not depend on it.
"""

from __future__ import annotations

import math
import os
import time
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from workers.tasks.base import Evaluation, Parameter, Task, TaskOptionError, TrialTimeoutError

if TYPE_CHECKING:
    import numpy as np

# NumPy is imported by the functions that compute: looking a task up (``campaign status`` asks whether a
# campaign's task has a model) needs none of it.


class AnalyticTask(Task):
    """A ``bench.*`` task: ``-f(x)`` of a classic test function (module docstring)."""

    failure_score = -1.0e6
    fitness_name: ClassVar[str] = "-f(x)"
    fitness_unit: ClassVar[str] = ""
    table_thresholds: ClassVar[tuple[float, ...]] = ()
    metric_names: ClassVar[tuple[str, ...]] = ("value",)
    #: The function's world: ``scale * f(x - shift)`` (every coordinate shifted alike). At the defaults the
    #: value is f(x) itself, bit for bit; a calibration campaign's tests recover a hidden shift and scale.
    world_defaults: ClassVar[dict[str, Any]] = {"shift": 0.0, "scale": 1.0}
    option_defaults: ClassVar[dict[str, Any]] = {
        "dimensions": 2,
        "noise": 0.0,
        "delay_s": 0.0,
        "busy_s": 0.0,
        "diverge_probability": 0.0,
        "success_below": 1.0e-3,
        "hold_dir": "",
        "hold_after": 0,
    }

    def __init__(self, name: str, low: float, high: float, base: float) -> None:
        self.name = name
        self._bounds = (low, high, base)

    def resolve_options(self, options: dict[str, Any]) -> dict[str, Any]:
        resolved = super().resolve_options(options)
        if not 1 <= resolved["dimensions"] <= 1000:
            raise TaskOptionError("dimensions", "must be between 1 and 1000")
        for key in ("noise", "delay_s", "busy_s"):
            if resolved[key] < 0:
                raise TaskOptionError(key, "must not be negative")
        if not 0.0 <= resolved["diverge_probability"] <= 1.0:
            raise TaskOptionError("diverge_probability", "must be within [0, 1]")
        if resolved["hold_after"] < 0:
            raise TaskOptionError("hold_after", "must not be negative")
        if resolved["hold_dir"] and not os.path.isdir(resolved["hold_dir"]):
            raise TaskOptionError("hold_dir", f"no folder {resolved['hold_dir']!r}")
        return resolved

    def resolve_world(self, world: dict[str, Any]) -> dict[str, Any]:
        resolved = super().resolve_world(world)
        if not 0.0 < resolved["scale"] <= 1.0e6:
            raise TaskOptionError("world.scale", "must lie in (0, 1e6]: a positive factor on f")
        if not abs(resolved["shift"]) <= 1.0e3:
            raise TaskOptionError("world.shift", "must lie in [-1000, 1000]")
        return resolved

    def parameters(self, options: dict[str, Any]) -> tuple[Parameter, ...]:
        low, high, base = self._bounds
        return tuple(Parameter(f"x{i}", low, high, base) for i in range(int(options.get("dimensions", 2))))

    def value(self, x: np.ndarray) -> float:
        raise NotImplementedError

    report_fields: ClassVar[dict[str, str]] = {
        "value": "the measured value of the function (lower is better)"
    }

    def score_report(
        self, report: dict[str, Any], *, options: dict[str, Any], world: dict[str, Any]
    ) -> Evaluation:
        """A report of the measured function value: lets the external executor be tested without a robot."""
        unknown = sorted(set(report) - set(self.report_fields))
        if unknown:
            raise TaskOptionError(unknown[0], f"not a measurement of {self.name} (known: value)")
        value = report.get("value")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise TaskOptionError("value", f"expected a finite number, got {value!r}")
        return Evaluation(
            fitness=-float(value),
            success=bool(value < options.get("success_below", 1.0e-3)),
            metrics={"value": float(value)},
        )

    def evaluate(
        self,
        params: dict[str, float],
        *,
        seed: int,
        options: dict[str, Any],
        world: dict[str, Any],
        deadline: float | None,
    ) -> Evaluation:
        import numpy as np

        n = int(options.get("dimensions", 2))
        x = np.array([params[f"x{i}"] for i in range(n)], dtype=float)
        rng = np.random.default_rng(seed)
        if options.get("delay_s", 0.0) > 0:
            time.sleep(options["delay_s"])
        if options.get("busy_s", 0.0) > 0:
            _spin(options["busy_s"], deadline)
        if options.get("hold_dir"):
            _turnstile(Path(options["hold_dir"]), int(options.get("hold_after", 0)), deadline)
        shift, scale = float(world.get("shift", 0.0)), float(world.get("scale", 1.0))
        value = self.value(x - shift if shift != 0.0 else x)
        if scale != 1.0:
            value = scale * value
        noise = float(options.get("noise", 0.0)) * float(rng.standard_normal())
        if rng.random() < options.get("diverge_probability", 0.0):
            value = math.nan
        fitness = -value + noise
        return Evaluation(
            fitness=fitness,
            success=bool(value < options.get("success_below", 1.0e-3)),
            metrics={"value": value},
        )


def _spin(seconds: float, deadline: float | None) -> None:
    end = time.perf_counter() + seconds
    acc = 0.0
    while time.perf_counter() < end:
        for i in range(1000):
            acc += math.sqrt(i)
        if deadline is not None and time.monotonic() > deadline:
            raise TrialTimeoutError(f"busy loop ran past the {seconds} s deadline")


def _turnstile(folder: Path, after: int, deadline: float | None) -> None:
    """The ``hold_dir`` turnstile (module docstring): pass the first ``after`` arrivals, hold the rest until
    ``folder / "release"`` exists. Arrivals are counted by the files they leave, so it holds across the
    processes of one run and across a resume (which, once released, passes at once)."""
    token = uuid.uuid4().hex
    (folder / f"arrived-{token}").touch(exist_ok=False)
    if sum(1 for p in folder.iterdir() if p.name.startswith("arrived-")) <= after:
        return
    release = folder / "release"
    if release.exists():
        return
    (folder / f"held-{token}").touch(exist_ok=False)
    while not release.exists():
        if deadline is not None and time.monotonic() > deadline:
            raise TrialTimeoutError(f"held by {folder} past the trial's deadline")
        time.sleep(0.002)


class Sphere(AnalyticTask):
    def value(self, x: np.ndarray) -> float:
        import numpy as np

        return float(np.dot(x, x))


class Rosenbrock(AnalyticTask):
    def value(self, x: np.ndarray) -> float:
        import numpy as np

        if x.size < 2:
            return float((1.0 - x[0]) ** 2)
        return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


class Rastrigin(AnalyticTask):
    def value(self, x: np.ndarray) -> float:
        import numpy as np

        return float(10.0 * x.size + np.sum(x * x - 10.0 * np.cos(2.0 * math.pi * x)))


SPHERE = Sphere("bench.sphere", -5.0, 5.0, 1.0)
ROSENBROCK = Rosenbrock("bench.rosenbrock", -2.048, 2.048, 0.0)
RASTRIGIN = Rastrigin("bench.rastrigin", -5.12, 5.12, 1.0)
