"""Staged sweeps: seed 001's "naive experiments" (section 7.1, Table 1), a sequence of small grids.

Each stage is one generation: a full grid over a few parameters (axes as in ``grid``), with chosen other
parameters fixed either to a number or to ``"best"``. The Cheetah report's walk sweep is three stages:
omega_swing x omega_stance with amplitude and offsets fixed; then omega_stance x amplitude with the best
omega_swing; then both offsets with the best omegas and amplitude.

``"best"`` means that parameter's value in the best individual of *all* earlier stages (the highest fitness
so far; a tie goes to the earlier stage and member, non-finite fitness ranks last as everywhere). An axis may
also be centred on that best value: ``{around = "best", width = 0.4, count = 5}`` spans ``width`` around it,
shifted inside the bounds where it would cross one. Because the best individual may come from any earlier
stage, every earlier stage must set a parameter that a later stage takes as ``"best"``; validation says so.
Fixed axes are materialised at creation; "best" and centred axes are resolved when their stage is asked and
kept in the ask state, so ``tell`` and a resumed campaign see exactly the points that ran.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, PlainValidator, model_validator

from campaign.strategies.base import (
    Candidate,
    Space,
    Start,
    Strategy,
    StrategyError,
    StrategySettings,
    best_first,
    check_fitness,
    expect_state,
    is_usable,
    setting_error,
    setting_errors,
)
from campaign.strategies.grid import (
    Axis,
    axes_problems,
    check_size,
    even_values,
    fixed_problems,
    grid_points,
)


def _fixed_value(value: Any) -> float | str:
    if value == "best":
        return "best"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise setting_error([], f'expected a finite number or "best", got {value!r}')
    return float(value)


FixedValue = Annotated[float | str, PlainValidator(_fixed_value)]


class Stage(BaseModel):
    """One ``[[strategy.stages]]`` table: a grid over ``values``, with ``fixed`` parameters."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)

    name: str | None = None
    values: dict[str, Axis] = Field(min_length=1)
    fixed: dict[str, FixedValue] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _disjoint(self) -> Stage:
        check_size(math.prod(axis.size for axis in self.values.values()), ["values"])
        for name in self.fixed:
            if name in self.values:
                raise setting_error(["fixed", name], "is also in this stage's values")
        return self

    @property
    def size(self) -> int:
        return math.prod(axis.size for axis in self.values.values())

    def names(self) -> set[str]:
        return set(self.values) | set(self.fixed)


class StagedSettings(StrategySettings):
    """``[strategy]`` for ``kind = "staged"``: ``[[strategy.stages]]`` tables, run in order."""

    stages: list[Stage] = Field(min_length=1)

    @model_validator(mode="after")
    def _best_is_known(self) -> StagedSettings:
        check_size(sum(stage.size for stage in self.stages), ["stages"])
        for k, stage in enumerate(self.stages):
            wanted = [("fixed", n) for n, v in stage.fixed.items() if v == "best"]
            wanted += [("values", n) for n, a in stage.values.items() if a.around is not None]
            for table, name in wanted:
                if k == 0:
                    raise setting_error(["stages", 0, table, name], 'the first stage has no earlier "best"')
                for j in range(k):
                    if name not in self.stages[j].names():
                        raise setting_error(
                            ["stages", k, table, name],
                            f'takes the "best" {name}, but stage {j} does not set {name}',
                        )
        return self


class Staged(Strategy):
    """``staged``: see the module docstring. State: materialised stages, the stage number, the best so far."""

    kind = "staged"
    Settings = StagedSettings

    def check_space(self, space: Space) -> None:
        s: StagedSettings = self.settings
        bounds = {b.name: b for b in space.bounds}
        problems = []
        for k, stage in enumerate(s.stages):
            axes = {n: a.values() for n, a in stage.values.items()}
            problems += axes_problems(space, axes, ["stages", k, "values"])
            problems += fixed_problems(space, dict(stage.fixed), ["stages", k, "fixed"])
            for name, axis in stage.values.items():
                too_wide = (
                    name in bounds and axis.width is not None and axis.width > space_width(bounds[name])
                )
                if too_wide:
                    problems.append((["stages", k, "values", name, "width"], "wider than the bounds"))
        if problems:
            raise setting_errors(problems)

    def init(self, space: Space, seed: int, start: Start) -> dict[str, Any]:
        self.check_space(space)
        stages = [
            {
                "name": stage.name if stage.name is not None else f"stage {k}",
                "names": list(stage.values),
                "axes": [axis.values() for axis in stage.values.values()],
                "around": [
                    None if axis.around is None else {"width": axis.width, "count": axis.count}
                    for axis in stage.values.values()
                ],
                "fixed": dict(stage.fixed),
            }
            for k, stage in enumerate(self.settings.stages)
        ]
        return {
            "kind": self.kind,
            "space": space.to_json(),
            "stages": stages,
            "stage": 0,
            "pending": None,
            "best": None,
        }

    def ask(self, state: dict[str, Any]) -> tuple[list[Candidate], dict[str, Any]]:
        _expect(state, pending=False)
        if state["stage"] >= len(state["stages"]):
            raise StrategyError(f"staged sweep finished: all {len(state['stages'])} stages were asked")
        stage = state["stages"][state["stage"]]
        best = state["best"]["params"] if state["best"] is not None else {}
        bounds = {b.name: b for b in Space.from_json(state["space"]).bounds}
        axes = [
            axis
            if around is None
            else centred_axis(best[name], around["width"], around["count"], bounds[name])
            for name, axis, around in zip(stage["names"], stage["axes"], stage["around"], strict=True)
        ]
        fixed = {name: best[name] if value == "best" else value for name, value in stage["fixed"].items()}
        total = math.prod(len(axis) for axis in axes)
        params = grid_points(stage["names"], axes, fixed, 0, total)
        pending = {"names": stage["names"], "axes": axes, "fixed": fixed, "count": total}
        return [Candidate(p, "grid") for p in params], dict(state, pending=pending)

    def tell(self, state: dict[str, Any], fitness: list[float]) -> dict[str, Any]:
        _expect(state, pending=True)
        pending = state["pending"]
        values = check_fitness(fitness, pending["count"])
        top = best_first(values)[0]
        value = values[top] if is_usable(values[top]) else None
        best = state["best"]
        if best is None or (value is not None and (best["fitness"] is None or value > best["fitness"])):
            params = grid_points(pending["names"], pending["axes"], pending["fixed"], top, top + 1)[0]
            best = {"params": params, "fitness": value, "stage": state["stage"], "member": top}
        return dict(state, stage=state["stage"] + 1, pending=None, best=best)

    def stop(self, state: dict[str, Any]) -> str | None:
        if state["pending"] is None and state["stage"] >= len(state["stages"]):
            return f"staged sweep finished: all {len(state['stages'])} stages evaluated"
        return None

    def population(self, state: dict[str, Any]) -> int:
        if state["stage"] >= len(state["stages"]):
            return 0
        stage = state["stages"][state["stage"]]
        return math.prod(
            len(axis) if around is None else around["count"]
            for axis, around in zip(stage["axes"], stage["around"], strict=True)
        )

    def planned_generations(self, state: dict[str, Any]) -> int | None:
        return len(state["stages"])


def space_width(bound: Any) -> float:
    return float(bound.high - bound.low)


def centred_axis(center: float, width: float, count: int, bound: Any) -> list[float]:
    """``count`` even steps over ``width`` centred on ``center``, shifted to stay within ``bound``."""
    low = min(max(center - width / 2.0, bound.low), bound.high - width)
    return [min(max(v, bound.low), bound.high) for v in even_values(low, low + width, count)]


def _expect(state: dict[str, Any], *, pending: bool) -> None:
    expect_state(state, Staged.kind, pending=pending)
