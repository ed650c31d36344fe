"""Campaign files: TOML in, a validated `CampaignSpec` with every default filled in out.

Nothing is written anywhere while a file is loaded. Every problem found is reported on a line of its own that
names the file and the dotted key (``demo.toml: strategy.population: must be at least 1``), and the loader
raises SpecError holding all of them, which the CLI turns into exit code 2.

Sections: ``[campaign]`` (name, seed, description), ``[task]`` (``name`` plus the task's own options, and a
``[task.world]`` table), ``[space]`` (per parameter: ``[low, high]`` narrows the bounds, a number fixes it),
``[strategy]`` (``kind`` plus that strategy's settings), ``[evaluation]``, ``[stop]``, ``[execution]``,
``[start]``, and ``[calibrate]`` for a calibration campaign (``campaign.calibration``): its individuals are
world constants, its fitness the agreement of a panel of trials with reference data. ``[task] world_from =
"NAME"`` takes the calibrated constants of calibration campaign NAME's best individual into the world
(``with_world_from``; the store records which individual, ``campaigns.world_from``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from campaign import calibration as calibration_module
from campaign.errors import SpecError, UsageError
from campaign.executors.registry import executor_kinds, unknown_executor_message
from campaign.names import name_problem
from campaign.scoring import AGGREGATORS
from campaign.strategies import UnknownStrategyError, get_strategy
from campaign.strategies.base import Bound, Space, Start, Strategy
from workers.tasks import TaskOptionError, UnknownTaskError, get_task
from workers.tasks.base import Parameter

#: Keys whose change does not alter stored results, so a campaign may resume under a file that changed them.
RESUMABLE_CHANGES = ("campaign.description", "execution")


#: A campaign's description (the file's ``campaign.description``, ``campaign describe``) is at most this long.
MAX_DESCRIPTION_CHARS = 10_000


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class CampaignSection(_Section):
    name: str
    seed: int = Field(default=0, ge=0, lt=2**63)
    description: str = Field(default="", max_length=MAX_DESCRIPTION_CHARS)

    @field_validator("name")
    @classmethod
    def _name_rule(cls, value: str) -> str:
        problem = name_problem(value)  # the one rule for names (campaign.names)
        if problem is not None:
            raise ValueError(problem)
        return value


class EvaluationSection(_Section):
    repeats: int = Field(default=1, ge=1, le=1000)
    aggregate: str = "mean"
    common_random_numbers: bool = False

    @model_validator(mode="after")
    def _known_aggregate(self) -> EvaluationSection:
        if self.aggregate not in AGGREGATORS:
            raise ValueError(
                f"aggregate: unknown aggregate {self.aggregate!r}; known: {', '.join(sorted(AGGREGATORS))}"
            )
        if self.aggregate == "trimmed_mean" and self.repeats < 3:
            raise ValueError(
                "aggregate: trimmed_mean drops the minimum and the maximum, so it needs repeats >= 3"
            )
        return self


#: Upper bounds on what a file may ask for (a bound is checked when the file is read, before anything is
#: written).
MAX_GENERATIONS = 1_000_000
MAX_TRIALS = 10**12
MAX_TIMEOUT_S = 7 * 24 * 3600.0


class StopSection(_Section):
    generations: int | None = Field(default=None, ge=1, le=MAX_GENERATIONS)
    trials: int | None = Field(default=None, ge=1, le=MAX_TRIALS)
    target: float | None = None
    patience: int | None = Field(default=None, ge=1, le=MAX_GENERATIONS)
    #: What counts as an improvement for ``patience``: the best must rise by more than this.
    min_improvement: float = Field(default=0.0, ge=0)


class ExecutionSection(_Section):
    #: A kind of ``campaign.executors.registry`` (an unknown one is refused with the list of kinds).
    executor: str = "ray"
    workers: int | None = Field(default=None, ge=1, le=4096)
    retries: int = Field(default=3, ge=0, le=100)
    timeout_s: float | None = Field(default=None, gt=0, le=MAX_TIMEOUT_S)
    batch_size: int | None = Field(default=None, ge=1, le=10_000)
    ray_address: str | None = None
    #: The warp executor's device: "auto" (the first GPU if there is one, else the CPU), "cpu", "cuda",
    #: "cuda:N". Only the warp executor runs on a device.
    device: str | None = None
    #: Whether this campaign's trials may come from more than one backend or device (C MuJoCo and MuJoCo
    #: Warp, a GPU and the CPU): their numerics differ, so a resume on another one is refused unless this is
    #: true (``campaign.backends``).
    mix_backends: bool = False

    @field_validator("executor")
    @classmethod
    def _known_executor(cls, value: str) -> str:
        if value not in executor_kinds():
            raise ValueError(unknown_executor_message(value))
        return value

    @field_validator("device")
    @classmethod
    def _device_name(cls, value: str | None) -> str | None:
        if value is not None and not re.fullmatch(r"auto|cpu|cuda(:[0-9]{1,3})?", value):
            raise ValueError(f'expected "auto", "cpu", "cuda" or "cuda:N", got {value!r}')
        return value

    @model_validator(mode="after")
    def _device_needs_warp(self) -> ExecutionSection:
        if self.device is not None and self.executor != "warp":
            raise ValueError(f"device: only the warp executor runs on one (executor is {self.executor!r})")
        return self


class StartSection(_Section):
    kind: Literal["uniform", "around", "from"] | None = None
    from_: str | None = Field(default=None, alias="from", min_length=1)
    center: dict[str, float] | None = None
    spread: float = Field(default=0.1, gt=0, le=1)
    include_center: bool = False

    @model_validator(mode="after")
    def _consistent(self) -> StartSection:
        kind = self.resolved_kind
        if kind == "from" and not self.from_:
            raise ValueError('from: kind = "from" needs the parent campaign\'s name in from = "..."')
        if kind != "from" and self.from_:
            raise ValueError(f'from: a parent campaign is given, but kind = "{kind}"')
        if kind == "uniform" and self.center is not None:
            raise ValueError('center: a centre only makes sense with kind = "around"')
        return self

    @property
    def resolved_kind(self) -> str:
        if self.kind is not None:
            return self.kind
        return "from" if self.from_ else ("around" if self.center is not None else "uniform")


class FileSchema(_Section):
    campaign: CampaignSection
    task: dict[str, Any]
    space: dict[str, Any] = Field(default_factory=dict)
    strategy: dict[str, Any]
    evaluation: EvaluationSection = EvaluationSection()
    stop: StopSection = StopSection()
    execution: ExecutionSection = ExecutionSection()
    start: StartSection = StartSection()
    calibrate: dict[str, Any] | None = None


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign. ``document`` is the normalised file content that ``spec_hash`` covers."""

    source: str
    text: str
    document: dict[str, Any]
    name: str
    seed: int
    description: str
    task: str
    options: dict[str, Any]
    world: dict[str, Any]
    space: Space
    #: Every task parameter's value when not searched: the task base, overridden by ``[space]`` numbers.
    defaults: dict[str, float]
    strategy_kind: str
    strategy_settings: dict[str, Any]
    evaluation: EvaluationSection
    stop: StopSection
    execution: ExecutionSection
    start: StartSection
    #: The ``[calibrate]`` section of a calibration campaign, None for any other.
    calibration: calibration_module.Calibration | None = None
    #: ``[task] world_from``: the calibration campaign whose best constants the world takes.
    world_from: str | None = None
    #: The world settings the file itself gives (``[task.world]`` as written, before defaults).
    world_given: dict[str, Any] | None = None
    #: Where the calibrated constants came from (``with_world_from``), None until they are applied.
    world_source: dict[str, Any] | None = None

    @property
    def spec_hash(self) -> str:
        return spec_hash(self.document)

    def make_strategy(self) -> Strategy:
        return get_strategy(self.strategy_kind, self.strategy_settings)

    def start_for(self, parent_best: dict[str, float] | None = None) -> Start:
        """The strategy's Start; a ``from`` start needs the parent's best parameters."""
        kind = self.start.resolved_kind
        if kind == "uniform":
            return Start(kind="uniform")
        if kind == "from":
            if parent_best is None:
                raise ValueError("a 'from' start needs the parent campaign's best individual")
            center, origin = parent_best, "parent-best"
        else:
            center, origin = {**self.defaults, **(self.start.center or {})}, "seeded"
        names = set(self.space.names)
        return Start(
            kind="around",
            center={k: float(v) for k, v in center.items() if k in names},
            spread=self.start.spread,
            include_center=self.start.include_center,
            center_origin=origin,
        )

    def with_world_from(self, source: dict[str, Any] | None) -> CampaignSpec:
        """The spec with a calibration's constants in its world (``source["world"]``; ``source`` is what the
        store records: the calibration campaign, its individual and the constants). UsageError when the
        file's own ``[task.world]`` sets a calibrated key (which of the two would count is not clear)."""
        if source is None:
            return self
        given = self.world_given or {}
        both = sorted(set(given) & set(source["world"]))
        if both:
            raise UsageError(
                f"{self.source}: task.world.{both[0]}: is calibrated by campaign {source['campaign']!r} "
                "(task.world_from); remove it from [task.world] or drop world_from"
            )
        task = get_task(self.task)
        try:
            world = task.resolve_world({**given, **source["world"]})
        except TaskOptionError as exc:
            raise UsageError(f"{self.source}: task.{exc.key}: {exc} (from world_from)") from None
        return _replace(self, world=world, world_source=dict(source))

    def with_name(self, name: str) -> CampaignSpec:
        document = json.loads(json.dumps(self.document))
        document["campaign"]["name"] = name
        return _replace(self, name=name, document=document)


def _replace(spec: CampaignSpec, **changes: Any) -> CampaignSpec:
    import dataclasses

    return dataclasses.replace(spec, **changes)


def spec_hash(document: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(document, sort_keys=True).encode()).hexdigest()


def changed_keys(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two documents (added and removed keys included)."""
    keys: list[str] = []
    for key in sorted(set(old) | set(new)):
        path = f"{prefix}{key}"
        a, b = old.get(key, _MISSING), new.get(key, _MISSING)
        if isinstance(a, dict) and isinstance(b, dict):
            keys.extend(changed_keys(a, b, path + "."))
        elif a != b:
            keys.append(path)
    return keys


def blocking_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """The changed keys that would alter stored results (everything but RESUMABLE_CHANGES)."""
    return [
        k
        for k in changed_keys(old, new)
        if not any(k == allowed or k.startswith(allowed + ".") for allowed in RESUMABLE_CHANGES)
    ]


_MISSING = object()


#: A campaign file is a few kilobytes; anything past these is not one.
MAX_FILE_BYTES = 1 << 20
MAX_NESTING = 32


def load(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign file: a regular file of at most 1 MiB of UTF-8 text."""
    path = Path(path)
    try:
        if not path.is_file():
            what = "no such file" if not path.exists() else "not a regular file"
            raise SpecError([f"{path}: cannot read: {what}"])
        if path.stat().st_size > MAX_FILE_BYTES:
            raise SpecError(
                [f"{path}: cannot read: larger than {MAX_FILE_BYTES >> 20} MiB, not a campaign file"]
            )
        data = path.read_bytes()[: MAX_FILE_BYTES + 1]
    except OSError as exc:
        raise SpecError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError([f"{path}: not UTF-8 text (invalid byte at offset {exc.start})"]) from None
    return loads(text, source=str(path))


def _nesting(value: Any) -> int:
    """How deeply tables and arrays nest in a parsed document (iteratively: no recursion to exhaust)."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        deepest = max(deepest, depth)
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)
    return deepest


def loads(text: str, source: str = "<campaign>") -> CampaignSpec:
    if len(text) > MAX_FILE_BYTES:
        raise SpecError([f"{source}: larger than {MAX_FILE_BYTES >> 20} MiB, not a campaign file"])
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError([f"{source}: TOML syntax error: {exc}"]) from None
    except RecursionError:
        raise SpecError(
            [f"{source}: nested too deeply (at most {MAX_NESTING} levels of tables and arrays)"]
        ) from None
    if _nesting(raw) > MAX_NESTING:
        raise SpecError([f"{source}: nested too deeply (at most {MAX_NESTING} levels of tables and arrays)"])
    problems = [f"{source}: {key}: not a finite number ({value})" for key, value in _non_finite(raw)]
    if problems:
        raise SpecError(problems)
    try:
        schema = FileSchema.model_validate(raw)
    except ValidationError as exc:
        raise SpecError([f"{source}: {line}" for line in _format_validation(exc)]) from None
    problems = []
    spec = _build(schema, text, source, problems)
    if problems or spec is None:
        raise SpecError([f"{source}: {p}" for p in problems])
    return spec


def _build(schema: FileSchema, text: str, source: str, problems: list[str]) -> CampaignSpec | None:
    task_table = dict(schema.task)
    task_name = task_table.pop("name", None)
    world_given = task_table.pop("world", {})
    world_from = task_table.pop("world_from", None)
    if world_from is not None and (not isinstance(world_from, str) or name_problem(world_from)):
        problem = name_problem(world_from) if isinstance(world_from, str) else "expected a campaign name"
        problems.append(f"task.world_from: {problem}")
        return None
    if not isinstance(task_name, str):
        problems.append("task.name: required: the name of a registered task")
        return None
    try:
        task = get_task(task_name)
    except UnknownTaskError as exc:
        problems.append(f"task.name: {exc}")
        return None
    if schema.execution.executor == "warp":
        from workers.warp_backend import BACKEND, BATCHED

        if task_name not in BATCHED:
            problems.append(
                f"execution.executor: task {task_name} has no batched rollout on {BACKEND} (batched tasks: "
                f"{', '.join(BATCHED)}); use ray or inline"
            )
    if not isinstance(world_given, dict):
        problems.append("task.world: expected a table")
        return None
    try:
        options = task.resolve_options(task_table)
        world = task.resolve_world(world_given)
    except TaskOptionError as exc:
        problems.append(f"task.{exc.key}: {exc}")
        return None

    calibration = None
    if schema.calibrate is not None:
        calibration = _calibration(schema, task, options, world_given, problems)
        if calibration is None:
            return None
        parameters = tuple(
            Parameter(k, low, high, (low + high) / 2) for k, (low, high) in calibration.constants.items()
        )
    else:
        parameters = task.parameters(options)
    by_name = {p.name: p for p in parameters}
    defaults = {p.name: float(p.base) for p in parameters}
    bounds: list[Bound] = []
    overrides = schema.space
    for key in overrides:
        if key not in by_name:
            problems.append(f"space.{key}: unknown parameter of {task_name}; known: {', '.join(by_name)}")
    for p in parameters:
        value = overrides.get(p.name)
        if value is None:
            bounds.append(Bound(p.name, float(p.low), float(p.high)))
        elif _is_number(value):
            defaults[p.name] = float(value)
        elif isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value):
            low, high = float(value[0]), float(value[1])
            if not low < high:
                problems.append(f"space.{p.name}: low must be below high, got [{value[0]}, {value[1]}]")
            else:
                bounds.append(Bound(p.name, low, high))
        else:
            problems.append(f"space.{p.name}: expected [low, high] or a number that fixes it, got {value!r}")
    if not bounds and not problems:
        problems.append("space: every parameter is fixed; nothing is left to search")

    settings = dict(schema.strategy)
    kind = settings.pop("kind", None)
    if not isinstance(kind, str):
        problems.append("strategy.kind: required: the name of a strategy")
    else:
        try:
            get_strategy(kind, settings).check_space(Space(tuple(bounds)))
        except UnknownStrategyError as exc:
            problems.append(f"strategy.kind: {exc}")
        except ValidationError as exc:
            problems.extend(f"strategy.{line}" for line in _format_validation(exc))
        except ValueError as exc:
            problems.append(f"strategy: {exc}")

    start = schema.start
    if start.center is not None:
        for key, _value in start.center.items():
            if key not in by_name:
                problems.append(f"start.center.{key}: unknown parameter of {task_name}")
    if problems:
        return None

    document = schema.model_dump(mode="json", by_alias=True, exclude_none=False)
    document["task"] = {"name": task_name, **options, "world": world}
    if world_from is not None:
        document["task"]["world_from"] = world_from
    if schema.calibrate is None:
        del document["calibrate"]  # the documents of campaigns stored before calibrations stay as they were
    document["space"] = {k: overrides[k] for k in sorted(overrides)}
    return CampaignSpec(
        source=source,
        text=text,
        document=document,
        name=schema.campaign.name,
        seed=schema.campaign.seed,
        description=schema.campaign.description,
        task=task_name,
        options=options,
        world=world,
        space=Space(tuple(bounds)),
        defaults=defaults,
        strategy_kind=str(kind),
        strategy_settings=settings,
        evaluation=schema.evaluation,
        stop=schema.stop,
        execution=schema.execution,
        start=start,
        calibration=calibration,
        world_from=world_from,
        world_given=dict(world_given),
    )


def _calibration(
    schema: FileSchema, task: Any, options: dict[str, Any], world_given: dict[str, Any], problems: list[str]
) -> calibration_module.Calibration | None:
    """The ``[calibrate]`` section checked, and the rest of the file checked against it."""
    if schema.space:
        problems.append(
            "space: a calibration campaign searches the world constants of [calibrate.world]; its panels "
            "give the task's parameters"
        )
    if schema.execution.executor == "external":
        problems.append("execution.executor: a calibration runs simulated trials; external runs none")
    if schema.evaluation.repeats != 1:
        problems.append("evaluation.repeats: a calibration's trials are its panel (give a panel repeats)")
    return calibration_module.parse(schema.calibrate, task, options, world_given, problems)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _non_finite(node: Any, prefix: str = "") -> list[tuple[str, float]]:
    found: list[tuple[str, float]] = []
    if isinstance(node, dict):
        for key, value in node.items():
            found.extend(_non_finite(value, f"{prefix}{key}."))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            found.extend(_non_finite(value, f"{prefix}{i}."))
    elif isinstance(node, float) and not math.isfinite(node):
        found.append((prefix.rstrip("."), node))
    return found


def _format_validation(exc: ValidationError) -> list[str]:
    lines = []
    for error in exc.errors():
        loc = ".".join(str(part) for part in error["loc"] if not str(part).startswith("function-"))
        message = error["msg"]
        if message.startswith("Value error, "):
            message = message[len("Value error, ") :]
            # Validators name the key they check at the start of their message: "aggregate: ..."
            head, sep, rest = message.partition(": ")
            if sep and " " not in head:
                loc, message = f"{loc}.{head}" if loc else head, rest
        if error["type"] == "extra_forbidden":
            message = "unknown key"
        elif error["type"] == "missing":
            message = "required"
        lines.append(f"{loc}: {message}" if loc else message)
    return lines
