"""A threshold table: per campaign, the configurations tested, the maximum and mean fitness and how many
configurations scored above each of a few thresholds.

Read from the store only. A configuration is one individual with a stored fitness (its repeats already
aggregated). What the fitness is, its unit and the default thresholds come from the campaigns' task
(``Task.fitness_name``, ``fitness_unit``, ``table_thresholds``): for example ``cheetah.run``'s fitness is the
forward speed in m/s and its defaults are its report's Table-3 speeds, so the counts are that table's. A task
without default thresholds gets none unless they are given. Individuals of a generation that has not
finished, and individuals without a fitness, are not counted; ``pending`` says how many there are, so a
running campaign's row reads as partial.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import pandas as pd
from rich.table import Table

from campaign.analysis import fitness_label, task_fitness
from campaign.errors import UsageError
from campaign.results import Results
from campaign.store import repository as repo
from campaign.store.engine import Store


@dataclass(frozen=True)
class TableRow:
    """One campaign's line of the table."""

    campaign: str
    status: str
    tested: int
    pending: int
    max_fitness: float | None
    #: mean over the configurations tested
    mean_fitness: float | None
    #: (threshold, number of configurations with a fitness strictly above it), in threshold order
    above: tuple[tuple[float, int], ...]
    #: the campaign's task, what its fitness measures and its unit (``Task.fitness_name`` / ``fitness_unit``)
    task: str = ""
    fitness_name: str = "fitness"
    fitness_unit: str = ""


@dataclass(frozen=True)
class _TaskInfo:
    fitness_name: str = "fitness"
    fitness_unit: str = ""
    thresholds: tuple[float, ...] = ()


def _task_info(name: str) -> _TaskInfo:
    """What the table needs of a task (``analysis.task_fitness``, what the plots label their axes with); a
    task this code no longer registers has no defaults."""
    fitness = task_fitness(name)
    return _TaskInfo(fitness.name, fitness.unit, fitness.thresholds)


#: What a calibration campaign's fitness is (``campaign.calibration``): its agreement, in no unit, with no
#: default thresholds (the task's would be read in the task's unit).
CALIBRATION_INFO = _TaskInfo("agreement (calibration)", "", ())


def _campaign_info(info: repo.CampaignInfo) -> _TaskInfo:
    """``_task_info`` of the campaign's task, or ``CALIBRATION_INFO`` for a calibration campaign."""
    return CALIBRATION_INFO if info.spec_json.get("calibrate") else _task_info(info.task)


def parse_thresholds(text: str) -> tuple[float, ...]:
    """``"0.09,0.12"`` -> (0.09, 0.12); raises ValueError on an empty or non-numeric entry."""
    values = tuple(float(part) for part in text.split(",") if part.strip())
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"expected comma-separated numbers, got {text!r}")
    return values


def default_thresholds(tasks: Sequence[str]) -> tuple[float, ...]:
    """The tasks' common default thresholds (``Task.table_thresholds``); UsageError when they differ."""
    found: dict[tuple[float, ...], list[str]] = {}
    for name in dict.fromkeys(tasks):
        found.setdefault(_task_info(name).thresholds, []).append(name)
    if len(found) > 1:
        described = "; ".join(
            f"{', '.join(names)}: {', '.join(f'{t:g}' for t in values) or 'none'}"
            for values, names in found.items()
        )
        raise UsageError(
            f"the campaigns' tasks have different default thresholds ({described}): give --thresholds"
        )
    return next(iter(found), ())


def table_rows(
    store: Store, names: Sequence[str], thresholds: Sequence[float] | None = None
) -> list[TableRow]:
    """One ``TableRow`` per campaign name, in the order given (an unknown name raises UsageError).

    ``thresholds`` None: the default thresholds of the campaigns' task (``default_thresholds``)."""
    infos = [repo.require_campaign(store, name) for name in names]
    if thresholds is not None:
        limits = tuple(thresholds)
    elif all(not i.spec_json.get("calibrate") for i in infos):
        limits = default_thresholds([i.task for i in infos])
    elif len({bool(i.spec_json.get("calibrate")) for i in infos}) == 1:
        limits = ()  # calibrations: an agreement has no default thresholds
    else:
        raise UsageError("calibration and other campaigns measure different fitness: give --thresholds")
    results = Results(store)
    rows = []
    for info in infos:
        task = _campaign_info(info)
        frame = results.individuals(info.name)
        fitness = frame["fitness"].astype(float) if len(frame) else pd.Series(dtype=float)
        finite = fitness[fitness.notna()]
        tested = len(finite)
        rows.append(
            TableRow(
                campaign=info.name,
                status=str(info.status),
                tested=tested,
                pending=len(frame) - tested,
                max_fitness=float(finite.max()) if tested else None,
                mean_fitness=float(finite.mean()) if tested else None,
                above=tuple((float(t), int((finite > t).sum()) if tested else 0) for t in limits),
                task=str(info.task),
                fitness_name=task.fitness_name,
                fitness_unit=task.fitness_unit,
            )
        )
    return rows


def render_table(rows: Sequence[TableRow], unit: str | None = None) -> Table:
    """The rows as a rich table, one line per campaign; ``configs`` reads ``N+P?`` while P are pending.

    The title names the fitness and its unit (``unit`` None: the rows' task's) where the rows share them;
    rows of tasks that measure different things get a ``fitness`` column naming each row's (``forward speed
    (m/s)``, ``-f(x)``), so no number is read in another task's unit. Every column is as wide as its
    widest cell, so the table is never squeezed into ellipses (a console of a pipe or file is 80 columns wide;
    the CLI prints it at the width it needs)."""
    thresholds = [t for t, _ in rows[0].above] if rows else []
    mixed = unit is None and len({(r.task, r.fitness_name, r.fitness_unit) for r in rows}) > 1
    header = ["campaign", *(["fitness"] if mixed else []), "configs", "max", "mean"]
    header += [f"> {t:g}" for t in thresholds]
    cells = [
        [
            row.campaign,
            *([fitness_label(row.fitness_name, row.fitness_unit)] if mixed else []),
            f"{row.tested}" + (f"+{row.pending}?" if row.pending else ""),
            f"{row.max_fitness:.3f}" if row.max_fitness is not None else "-",
            f"{row.mean_fitness:.3f}" if row.mean_fitness is not None else "-",
            *(str(n) for _, n in row.above),
        ]
        for row in rows
    ]
    table = Table(title=_title(rows, unit))
    for k, name in enumerate(header):
        width = max(len(name), *(len(line[k]) for line in cells)) if cells else len(name)
        left = k == 0 or (mixed and k == 1)
        table.add_column(name, justify="left" if left else "right", no_wrap=True, min_width=width)
    for line in cells:
        table.add_row(*line)
    return table


def _title(rows: Sequence[TableRow], unit: str | None) -> str:
    """``fitness (forward speed, m/s) of cheetah.run per configuration``; one task's words only if shared."""
    tasks = sorted({row.task for row in rows if row.task})
    names = {row.fitness_name for row in rows}
    units = {row.fitness_unit for row in rows}
    name = names.pop() if len(names) == 1 else ""
    unit = unit if unit is not None else (units.pop() if len(units) == 1 else "")
    words = ", ".join(part for part in (name if name != "fitness" else "", unit) if part)
    of = f" of {', '.join(tasks)}" if tasks else ""
    return f"fitness{f' ({words})' if words else ''}{of} per configuration"
