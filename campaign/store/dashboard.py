"""The dashboard's reads: every figure aggregated and every table paged in SQL, in short read-only
transactions.

``campaign dashboard`` polls these while coordinators write, so each function is one short transaction
(``_reading``: on PostgreSQL ``READ ONLY`` with a statement timeout; on SQLite a deferred ``BEGIN``, which
in WAL mode never waits for, nor holds up, a writer), reads only the columns it shows, and returns plain
records, never rows. Nothing here is sized by the campaign: a million-trial campaign costs the same number
of rows handed out as a small one (generation summaries, one page of trials, a bounded sample of
individuals), and the aggregates run where the rows are.

What they compute is what ``campaign.analysis`` defines over whole frames, done in SQL instead (reading every
trial of a million-trial campaign into pandas takes seconds; the aggregates below take a fraction of one):

- ``generation_stats``: per generation the individuals' count, best, mean, worst and population standard
  deviation (ddof 0), and the spread over repeats: the pooled within-individual standard deviation
  ``sqrt(mean_i var_ddof1(ok repeats of i))`` over the individuals with at least two ``ok`` repeats of finite
  fitness (``analysis.generation_stats``'s ``repeat_std``). The variances are one-pass sums of squares,
  clamped at 0: exact to about 1e-12 of the fitness' magnitude, which is far below what a plot shows.
- ``trial_page``: one page of trials under a whitelisted sort (``TRIAL_SORTS``) and parsed filters. A sort
  on a nullable column pages the rows that have a value first, then those without (NULL last in either
  direction, on both backends), each part ordered through an index where one exists (revision 0007:
  ``ix_trials_campaign_fitness``, ``ix_trials_campaign_id``); the page's ids are found first and only its
  rows are read whole, so a deep page skips index entries, not rows.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from sqlalchemy import ColumnElement, Select, and_, case, func, select, text
from sqlalchemy.orm import Session

from campaign.errors import UsageError
from campaign.store.engine import Store
from campaign.store.models import (
    FINAL_TRIAL_STATUSES,
    TRIAL_STATUSES,
    Campaign,
    CampaignTag,
    Generation,
    Individual,
    Trial,
)
from campaign.store.records import as_utc

#: A statement of the dashboard that runs longer than this on PostgreSQL is cancelled (a read that
#: slow is a bug or a store far beyond what the dashboard was sized for; the page says so).
STATEMENT_TIMEOUT_MS = 20_000
#: The largest finite double: ``BETWEEN -FINITE AND FINITE`` keeps a value that is neither NaN nor infinite
#: (PostgreSQL stores NaN and orders it above every number; SQLite stores NaN as NULL).
FINITE = 1.7976931348623157e308
#: What a page of the trial table may hold, and the deepest row it may start at.
PAGE_SIZES = (25, 50, 100, 200)
MAX_OFFSET = 10**12
#: A sort that no index holds (a metric, the score, the times, ...) sorts every trial in scope: refused
#: beyond this many (about 0.2 s on SQLite; a million took 0.8 s), where a filter (a generation) narrows it
#: first. ``id`` and ``fitness`` page through revision 0007's indexes at any size.
UNINDEXED_SORT_LIMIT = 200_000
INDEXED_SORTS = frozenset({"id", "fitness"})
#: A parameter or metric name as the store's JSON keys hold them; anything else is refused before a query.
KEY = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}$")


@contextmanager
def _reading(store: Store) -> Iterator[Session]:
    """A read-only transaction: PostgreSQL refuses any write in it and cancels a runaway statement."""
    with store.read() as session:
        if session.get_bind().dialect.name == "postgresql":
            session.execute(text("SET TRANSACTION READ ONLY"))
            session.execute(text(f"SET LOCAL statement_timeout = {int(STATEMENT_TIMEOUT_MS)}"))
        yield session


def _finite(column: Any) -> ColumnElement[bool]:
    return column.between(-FINITE, FINITE)


def _number(value: Any) -> float | None:
    """A float that JSON can carry: None for NULL, NaN and infinities."""
    if value is None:
        return None
    number = float(value)
    return number if math.isfinite(number) else None


# --- the campaign list --------------------------------------------------------------------------------


@dataclass(frozen=True)
class CampaignRow:
    """One campaign as the list shows it, with the progress of its newest generation."""

    id: int
    name: str
    task: str
    strategy: str
    status: str
    stop_reason: str | None
    description: str
    parent: str | None
    best_fitness: float | None
    calibration: bool
    created_at: datetime
    updated_at: datetime
    finished_at: datetime | None
    #: the campaign file as stored (``[stop]``, ``[strategy]`` and ``[evaluation]`` say what progress is)
    spec_json: dict[str, Any]
    generations_closed: int
    #: the newest generation: its number, status and trials (done: with a final status), None before one
    generation: int | None
    generation_status: str | None
    trials_total: int
    trials_done: int
    trials_failed: int
    #: every trial of the campaign with a final status (closed generations' counts plus the open ones')
    campaign_trials_done: int
    tags: tuple[str, ...] = ()


def campaign_rows(store: Store, name: str | None = None) -> list[CampaignRow]:
    """Every campaign (or the one named ``name``; none if there is no such campaign), in creation order.

    One transaction, a fixed number of statements whatever the store holds: the campaigns, one aggregate
    over their generations, the newest generation of each, trial counts of the open ones (through
    ``ix_trials_generation_status``), the tags."""
    with _reading(store) as session:
        columns = (
            Campaign.id,
            Campaign.name,
            Campaign.task,
            Campaign.strategy,
            Campaign.status,
            Campaign.stop_reason,
            Campaign.description,
            Campaign.parent_id,
            Campaign.best_fitness,
            Campaign.created_at,
            Campaign.updated_at,
            Campaign.finished_at,
            Campaign.spec_json,
        )
        query = select(*columns).order_by(Campaign.id)
        if name is not None:
            query = query.where(Campaign.name == name)
        campaigns = session.execute(query).all()
        if not campaigns:
            return []
        ids = [c.id for c in campaigns]
        names = dict(session.execute(select(Campaign.id, Campaign.name)).all())
        closed = Generation.status == "closed"
        aggregate = {
            row.campaign_id: row
            for row in session.execute(
                select(
                    Generation.campaign_id,
                    func.sum(case((closed, 1), else_=0)).label("closed"),
                    func.sum(case((closed, Generation.trials_done), else_=0)).label("done"),
                )
                .where(Generation.campaign_id.in_(ids))
                .group_by(Generation.campaign_id)
            )
        }
        newest_numbers = (
            select(Generation.campaign_id, func.max(Generation.number).label("number"))
            .where(Generation.campaign_id.in_(ids))
            .group_by(Generation.campaign_id)
            .subquery()
        )
        newest = {
            row.campaign_id: row
            for row in session.execute(
                select(
                    Generation.campaign_id,
                    Generation.id,
                    Generation.number,
                    Generation.status,
                    Generation.trials_total,
                    Generation.trials_done,
                    Generation.failures,
                ).join(
                    newest_numbers,
                    and_(
                        newest_numbers.c.campaign_id == Generation.campaign_id,
                        newest_numbers.c.number == Generation.number,
                    ),
                )
            )
        }
        open_ids = [g.id for g in newest.values() if g.status != "closed"]
        counts: dict[int, tuple[int, int]] = {}
        if open_ids:
            for generation_id, status, n in session.execute(
                select(Trial.generation_id, Trial.status, func.count())
                .where(Trial.generation_id.in_(open_ids))
                .group_by(Trial.generation_id, Trial.status)
            ):
                done, failed = counts.get(generation_id, (0, 0))
                if status in FINAL_TRIAL_STATUSES:
                    done += n
                    failed += n if status != "ok" else 0
                counts[generation_id] = (done, failed)
        tags: dict[int, list[str]] = {}
        for campaign_id, tag in session.execute(
            select(CampaignTag.campaign_id, CampaignTag.tag)
            .where(CampaignTag.campaign_id.in_(ids))
            .order_by(CampaignTag.campaign_id, CampaignTag.tag)
        ):
            tags.setdefault(campaign_id, []).append(tag)
    rows = []
    for c in campaigns:
        spec = c.spec_json if isinstance(c.spec_json, dict) else {}
        agg, last = aggregate.get(c.id), newest.get(c.id)
        if last is not None and last.status != "closed":
            done, failed = counts.get(last.id, (0, 0))
        elif last is not None:
            done, failed = last.trials_done, last.failures
        else:
            done = failed = 0
        closed_done = int(agg.done) if agg is not None else 0
        open_done = done if last is not None and last.status != "closed" else 0
        rows.append(
            CampaignRow(
                id=c.id,
                name=c.name,
                task=c.task,
                strategy=c.strategy,
                status=c.status,
                stop_reason=c.stop_reason,
                description=c.description or "",
                parent=names.get(c.parent_id) if c.parent_id is not None else None,
                best_fitness=_number(c.best_fitness),
                calibration=bool(spec.get("calibrate")),
                created_at=as_utc(c.created_at),  # type: ignore[arg-type]
                updated_at=as_utc(c.updated_at),  # type: ignore[arg-type]
                finished_at=as_utc(c.finished_at),
                spec_json=spec,
                generations_closed=int(agg.closed) if agg is not None else 0,
                generation=last.number if last is not None else None,
                generation_status=last.status if last is not None else None,
                trials_total=last.trials_total if last is not None else 0,
                trials_done=done,
                trials_failed=failed,
                campaign_trials_done=closed_done + open_done,
                tags=tuple(tags.get(c.id, ())),
            )
        )
    return rows


def child_campaigns(store: Store, campaign_id: int) -> list[str]:
    """The names of the campaigns whose parent is this one, in creation order."""
    with _reading(store) as session:
        return list(
            session.scalars(
                select(Campaign.name).where(Campaign.parent_id == campaign_id).order_by(Campaign.id)
            )
        )


# --- generations ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GenerationStats:
    """One generation's summary (``analysis.generation_stats``'s columns, computed in SQL)."""

    id: int
    number: int
    status: str
    population: int
    trials_total: int
    trials_done: int
    failures: int
    closed_at: datetime | None
    #: the stored best and mean of a closed generation
    best_fitness: float | None
    mean_fitness: float | None
    #: over the individuals with a fitness
    n: int
    best: float | None
    mean: float | None
    worst: float | None
    std: float | None
    #: the spread over repeats (None: no individual has two ok repeats, or not computed)
    repeat_std: float | None = None
    #: whether ``n`` .. ``std`` were computed (False: the caller said it kept them: ``known``)
    aggregated: bool = True


def generation_stats(store: Store, campaign_id: int, known: Collection[int] = ()) -> list[GenerationStats]:
    """Every generation of the campaign, oldest first, with its individuals' fitness summarised: one
    aggregate over the individuals of the generations not in ``known`` (closed generations whose summary
    the caller kept: their individuals never change again; those come back with ``aggregated`` False).
    ``repeat_std`` is left None: ``repeat_spread`` computes it, for the generations a caller has not kept it
    for."""
    with _reading(store) as session:
        generations = session.execute(
            select(
                Generation.id,
                Generation.number,
                Generation.status,
                Generation.population,
                Generation.trials_total,
                Generation.trials_done,
                Generation.failures,
                Generation.closed_at,
                Generation.best_fitness,
                Generation.mean_fitness,
            )
            .where(Generation.campaign_id == campaign_id)
            .order_by(Generation.number)
        ).all()
        # NULL where the individual has no finite fitness: the aggregates skip it
        value = case((_finite(Individual.fitness), Individual.fitness))
        columns = (
            Individual.generation_id,
            func.count(value).label("n"),
            func.max(value).label("best"),
            func.min(value).label("worst"),
            func.avg(value).label("mean"),
            func.avg(value * value).label("square"),
        )
        skipped = {g.id for g in generations if g.id in set(known) and g.status == "closed"}
        wanted = [g.id for g in generations if g.id not in skipped]
        stats = {}
        if len(wanted) == len(generations):  # every one: through the campaign's index
            query = select(*columns).where(Individual.campaign_id == campaign_id)
            stats = {
                row.generation_id: row for row in session.execute(query.group_by(Individual.generation_id))
            }
        else:  # a few: through (generation_id, member)
            for start in range(0, len(wanted), 500):
                query = select(*columns).where(Individual.generation_id.in_(wanted[start : start + 500]))
                for row in session.execute(query.group_by(Individual.generation_id)):
                    stats[row.generation_id] = row
        open_ids = [g.id for g in generations if g.status != "closed"]
        done: dict[int, tuple[int, int]] = {}
        if open_ids:
            for generation_id, status, n in session.execute(
                select(Trial.generation_id, Trial.status, func.count())
                .where(Trial.generation_id.in_(open_ids), Trial.status.in_(FINAL_TRIAL_STATUSES))
                .group_by(Trial.generation_id, Trial.status)
            ):
                total, failed = done.get(generation_id, (0, 0))
                done[generation_id] = (total + n, failed + (n if status != "ok" else 0))
    out = []
    for g in generations:
        s = stats.get(g.id)
        n = int(s.n) if s is not None and s.n else 0
        mean = _number(s.mean) if n and s is not None else None
        std = None
        if n and mean is not None and s is not None and s.square is not None:
            std = math.sqrt(max(float(s.square) - mean * mean, 0.0))
        trials_done, failures = (
            (g.trials_done, g.failures) if g.status == "closed" else done.get(g.id, (0, 0))
        )
        out.append(
            GenerationStats(
                id=g.id,
                number=g.number,
                status=g.status,
                population=g.population,
                trials_total=g.trials_total,
                trials_done=trials_done,
                failures=failures,
                closed_at=as_utc(g.closed_at),
                best_fitness=_number(g.best_fitness),
                mean_fitness=_number(g.mean_fitness),
                n=n,
                best=_number(s.best) if n and s is not None else None,
                mean=mean,
                worst=_number(s.worst) if n and s is not None else None,
                std=std,
                aggregated=g.id not in skipped,
            )
        )
    return out


def repeat_spread(store: Store, campaign_id: int, generation_ids: Sequence[int]) -> dict[int, float | None]:
    """generation id -> the spread over repeats (``GenerationStats.repeat_std``) of these generations.

    Reads their ``ok`` trials once, grouped by individual then by generation: the one part of the campaign
    page that touches every trial, which is why a caller keeps the answer of a closed generation (its
    trials never change again) and asks only for the open ones."""
    if not generation_ids:
        return {}
    # The finite test inside the aggregates, not in the WHERE: a range on fitness there would let a planner
    # walk ix_trials_campaign_fitness and fetch every row by it (6.8 s for a million trials on SQLite,
    # against 0.7 s through ix_trials_generation_status, which finds each generation's ok trials).
    fitness = case((_finite(Trial.fitness), Trial.fitness))
    n, total, square = func.count(fitness), func.sum(fitness), func.sum(fitness * fitness)
    spread: dict[int, float | None] = dict.fromkeys(generation_ids)
    with _reading(store) as session:
        mine = set(
            session.scalars(
                select(Generation.id).where(
                    Generation.campaign_id == campaign_id, Generation.id.in_(list(generation_ids))
                )
            )
        )
        for start in range(0, len(generation_ids), 500):
            chunk = [g for g in generation_ids[start : start + 500] if g in mine]
            if not chunk:
                continue
            per = (
                select(
                    Trial.generation_id.label("generation_id"),
                    ((square - total * total / n) / (n - 1)).label("variance"),
                )
                .where(Trial.generation_id.in_(chunk), Trial.status == "ok")
                .group_by(Trial.generation_id, Trial.individual_id)
                .having(n >= 2)
                .subquery()
            )
            for generation_id, variance in session.execute(
                select(per.c.generation_id, func.avg(per.c.variance)).group_by(per.c.generation_id)
            ):
                spread[generation_id] = math.sqrt(max(float(variance), 0.0)) if variance is not None else None
    return spread


# --- individuals ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IndividualPoint:
    id: int
    generation: int
    member: int
    fitness: float
    params: dict[str, Any]


@dataclass(frozen=True)
class IndividualSample:
    """Some of a campaign's scored individuals: every one where at most ``limit``, else the ``best`` best
    and an even stride of the others by id (deterministic: the same store gives the same sample)."""

    points: list[IndividualPoint]
    #: how many scored individuals the campaign has (the sample's share of them)
    total: int
    sampled: bool


def individual_sample(store: Store, campaign_id: int, limit: int = 5000, best: int = 200) -> IndividualSample:
    if limit < 1 or best < 0 or best > limit:
        raise UsageError(f"individual_sample: limit {limit}, best {best}")
    scored = and_(Individual.campaign_id == campaign_id, _finite(Individual.fitness))
    columns = (Individual.id, Generation.number, Individual.member, Individual.fitness, Individual.params)
    with _reading(store) as session:
        total = int(session.scalar(select(func.count()).select_from(Individual).where(scored)) or 0)
        base = select(*columns).join(Generation, Generation.id == Individual.generation_id).where(scored)
        if total <= limit:
            rows = session.execute(base.order_by(Individual.id)).all()
        else:
            top = session.execute(base.order_by(Individual.fitness.desc(), Individual.id).limit(best)).all()
            stride = max(1, math.ceil(total / max(limit - best, 1)))
            # ids of one campaign are near-contiguous, so every stride-th id is an even sample of it
            rest = session.execute(
                base.where((Individual.id % stride) == 0).order_by(Individual.id).limit(limit - best)
            ).all()
            seen = {r.id for r in top}
            rows = [*top, *(r for r in rest if r.id not in seen)]
    points = [
        IndividualPoint(
            r.id, r.number, r.member, float(r.fitness), r.params if isinstance(r.params, dict) else {}
        )
        for r in rows
    ]
    return IndividualSample(points, total, total > limit)


def parameter_names(store: Store, campaign_id: int) -> list[str]:
    """The parameters of the campaign's individuals, in the order the first one stores them."""
    with _reading(store) as session:
        params = session.scalar(
            select(Individual.params)
            .where(Individual.campaign_id == campaign_id)
            .order_by(Individual.id)
            .limit(1)
        )
    return [str(k) for k in params] if isinstance(params, dict) else []


def metric_names(store: Store, campaign_id: int) -> list[str]:
    """The metrics the campaign's first finished trial recorded, in its order."""
    with _reading(store) as session:
        metrics = session.scalar(
            select(Trial.metrics)
            .where(Trial.campaign_id == campaign_id, Trial.status.in_(FINAL_TRIAL_STATUSES))
            .order_by(Trial.id)
            .limit(1)
        )
    return [str(k) for k in metrics] if isinstance(metrics, dict) else []


@dataclass(frozen=True)
class GridCell:
    x: float
    y: float
    best: float
    mean: float
    n: int


def grid_cells(store: Store, campaign_id: int, x: str, y: str) -> list[GridCell]:
    """Per (x, y) value pair of the campaign's scored individuals: the best and mean fitness over every
    other parameter, and how many individuals fall in the cell (a sweep's heatmap). ``x`` and ``y`` are
    parameter names (``KEY``), bound as JSON paths, never spliced into the SQL."""
    for key in (x, y):
        if not KEY.match(key):
            raise UsageError(f"not a parameter name: {key[:100]!r}")
    values = (
        select(
            Individual.params[x].as_float().label("x"),
            Individual.params[y].as_float().label("y"),
            Individual.fitness.label("fitness"),
        )
        .where(Individual.campaign_id == campaign_id, _finite(Individual.fitness))
        .subquery()
    )
    query = (
        select(values.c.x, values.c.y, func.max(values.c.fitness), func.avg(values.c.fitness), func.count())
        .where(values.c.x.is_not(None), values.c.y.is_not(None))
        .group_by(values.c.x, values.c.y)
        .order_by(values.c.y, values.c.x)
    )
    with _reading(store) as session:
        rows = session.execute(query).all()
    return [GridCell(float(a), float(b), float(best), float(mean), int(n)) for a, b, best, mean, n in rows]


@dataclass(frozen=True)
class ThresholdCounts:
    """``campaign table``'s line for one campaign (``campaign.table.TableRow``), counted in SQL."""

    tested: int
    pending: int
    max_fitness: float | None
    mean_fitness: float | None
    above: tuple[tuple[float, int], ...]


def threshold_counts(store: Store, campaign_id: int, thresholds: Sequence[float]) -> ThresholdCounts:
    """Configurations tested (individuals with a fitness), pending (without), the max and mean fitness,
    and how many scored strictly above each threshold (at most 20 thresholds)."""
    limits = [float(t) for t in thresholds]
    if len(limits) > 20 or not all(math.isfinite(t) for t in limits):
        raise UsageError("thresholds: at most 20 finite numbers")
    fitness = Individual.fitness
    columns: list[Any] = [
        func.count(fitness),
        func.count(),
        func.max(fitness),
        func.avg(fitness),
        *(func.sum(case((fitness > t, 1), else_=0)) for t in limits),
    ]
    with _reading(store) as session:
        row = session.execute(select(*columns).where(Individual.campaign_id == campaign_id)).one()
    tested, everyone = int(row[0]), int(row[1])
    return ThresholdCounts(
        tested=tested,
        pending=everyone - tested,
        max_fitness=_number(row[2]),
        mean_fitness=_number(row[3]),
        above=tuple((t, int(n or 0)) for t, n in zip(limits, row[4:], strict=True)),
    )


# --- the trial table ---------------------------------------------------------------------------------------

#: The columns a trial table may be sorted by; ``metric.<name>`` sorts by a metric besides.
TRIAL_SORTS: dict[str, Any] = {
    "id": Trial.id,
    "fitness": Trial.fitness,
    "score": Trial.score,
    "status": Trial.status,
    "repeat": Trial.repeat,
    "seed": Trial.seed,
    "attempt": Trial.attempt,
    "sim_seconds": Trial.sim_seconds,
    "wall_seconds": Trial.wall_seconds,
    "finished_at": Trial.finished_at,
}
#: Sort columns that never hold NULL (one ordered part; the others page their NULLs last).
_NOT_NULL = {"id", "status", "repeat", "seed", "attempt"}


@dataclass(frozen=True)
class TrialQuery:
    """One page of a campaign's trials: sort, direction, page and filters, each checked (``check``)."""

    sort: str = "id"
    descending: bool = False
    page: int = 0
    size: int = 50
    statuses: tuple[str, ...] = ()
    generation: int | None = None
    member: int | None = None
    fitness_min: float | None = None
    fitness_max: float | None = None

    def check(self, metrics: Sequence[str] = ()) -> None:
        """UsageError naming the first bad field."""
        if self.sort not in TRIAL_SORTS and not (
            self.sort.startswith("metric.") and self.sort[len("metric.") :] in metrics
        ):
            known = ", ".join([*TRIAL_SORTS, *(f"metric.{m}" for m in metrics)])
            raise UsageError(f"sort: one of {known}; got {self.sort[:100]!r}")
        if self.size not in PAGE_SIZES:
            raise UsageError(f"size: one of {', '.join(map(str, PAGE_SIZES))}; got {self.size}")
        if not 0 <= self.page * self.size <= MAX_OFFSET:
            raise UsageError(f"page: 0 to {MAX_OFFSET // self.size}; got {self.page}")
        bad = [s for s in self.statuses if s not in TRIAL_STATUSES]
        if bad:
            raise UsageError(f"status: one of {', '.join(TRIAL_STATUSES)}; got {bad[0][:40]!r}")
        for label, value in (("generation", self.generation), ("member", self.member)):
            if value is not None and not 0 <= value < 2**31:
                raise UsageError(f"{label}: 0 to {2**31 - 1}; got {value}")
        for label, number in (("fitness_min", self.fitness_min), ("fitness_max", self.fitness_max)):
            if number is not None and not math.isfinite(number):
                raise UsageError(f"{label}: a finite number; got {number}")


@dataclass(frozen=True)
class TrialRow:
    id: int
    generation: int
    member: int
    repeat: int
    seed: int
    status: str
    attempt: int
    fitness: float | None
    score: float | None
    success: bool | None
    sim_seconds: float | None
    wall_seconds: float | None
    finished_at: datetime | None
    error: str | None
    metrics: dict[str, Any]
    params: dict[str, Any]
    individual_id: int


@dataclass(frozen=True)
class TrialPage:
    rows: list[TrialRow]
    #: trials matching the filters
    total: int
    query: TrialQuery
    metrics: list[str] = field(default_factory=list)


def trial_page(store: Store, campaign_id: int, query: TrialQuery, metrics: Sequence[str] = ()) -> TrialPage:
    """One page of the campaign's trials (``query`` checked against ``metrics``, the sortable metric names).

    The filtered count and the page's ids come from indexes where the sort has one; then only the page's
    rows are read, with their generation number and individual."""
    query.check(metrics)
    where: list[ColumnElement[bool]] = []
    if query.statuses:
        where.append(Trial.status.in_(list(query.statuses)))
    if query.fitness_min is not None:
        where.append(Trial.fitness >= query.fitness_min)
    if query.fitness_max is not None:
        where.append(Trial.fitness <= query.fitness_max)
    with _reading(store) as session:
        generation_id: int | None = None
        if query.generation is not None:
            found = session.scalar(
                select(Generation.id).where(
                    Generation.campaign_id == campaign_id, Generation.number == query.generation
                )
            )
            generation_id = found if found is not None else -1  # no such generation: no trial matches
            # A generation's trials are found through ix_trials_generation_status (a generation belongs to
            # one campaign): naming the campaign too would let a planner walk the campaign's fitness index
            # instead, through every trial of the campaign (1.8 s for a million on SQLite).
            where.append(Trial.generation_id == generation_id)
        else:
            where.append(Trial.campaign_id == campaign_id)
        if query.member is not None:
            members = select(Individual.id).where(
                Individual.campaign_id == campaign_id, Individual.member == query.member
            )
            if generation_id is not None:
                members = members.where(Individual.generation_id == generation_id)
            where.append(Trial.individual_id.in_(members))
        total = int(session.scalar(select(func.count()).select_from(Trial).where(*where)) or 0)
        if query.sort not in INDEXED_SORTS and total > UNINDEXED_SORT_LIMIT:
            raise UsageError(
                f"sort: sorting by {query.sort} reads every trial in scope, and {total:,} trials are (at "
                f"most {UNINDEXED_SORT_LIMIT:,}): filter by generation first, or sort by id or fitness"
            )
        ids = _page_ids(session, where, query, total)
        rows = _rows(session, ids) if ids else []
    return TrialPage(rows, total, query, list(metrics))


def _sort_column(sort: str) -> Any:
    if sort.startswith("metric."):
        return Trial.metrics[sort[len("metric.") :]].as_float()
    return TRIAL_SORTS[sort]


def _page_ids(session: Session, where: list[ColumnElement[bool]], query: TrialQuery, total: int) -> list[int]:
    """The ids of the page's trials, in page order: rows with a value of the sort column first (by that
    value, then id, both in the query's direction), then the rows without one (by id)."""
    offset, size = query.page * query.size, query.size
    if offset >= total:
        return []
    column = _sort_column(query.sort)

    def ordered(part: list[ColumnElement[bool]], by: list[Any], skip: int, take: int) -> list[int]:
        keys = [c.desc() if query.descending else c.asc() for c in by]
        statement: Select[Any] = (
            select(Trial.id).where(*where, *part).order_by(*keys).offset(skip).limit(take)
        )
        return list(session.scalars(statement))

    if query.sort in _NOT_NULL:
        by = [Trial.id] if query.sort == "id" else [column, Trial.id]
        return ordered([], by, offset, size)
    valued = int(
        session.scalar(select(func.count()).select_from(Trial).where(*where, column.is_not(None))) or 0
    )
    ids: list[int] = []
    if offset < valued:
        ids = ordered([column.is_not(None)], [column, Trial.id], offset, size)
    if len(ids) < size:
        skip = max(offset - valued, 0)
        ids += ordered([column.is_(None)], [Trial.id], skip, size - len(ids))
    return ids


def _rows(session: Session, ids: list[int]) -> list[TrialRow]:
    found = session.execute(
        select(
            Trial.id,
            Generation.number,
            Individual.member,
            Trial.repeat,
            Trial.seed,
            Trial.status,
            Trial.attempt,
            Trial.fitness,
            Trial.score,
            Trial.success,
            Trial.sim_seconds,
            Trial.wall_seconds,
            Trial.finished_at,
            Trial.error,
            Trial.metrics,
            Individual.params,
            Trial.individual_id,
        )
        .join(Individual, Individual.id == Trial.individual_id)
        .join(Generation, Generation.id == Trial.generation_id)
        .where(Trial.id.in_(ids))
    ).all()
    by_id = {r.id: r for r in found}
    rows = []
    for trial_id in ids:
        r = by_id.get(trial_id)
        if r is None:  # deleted between the two statements of this transaction cannot happen; be safe
            continue
        rows.append(
            TrialRow(
                id=r.id,
                generation=r.number,
                member=r.member,
                repeat=r.repeat,
                seed=r.seed,
                status=r.status,
                attempt=r.attempt,
                fitness=_number(r.fitness),
                score=_number(r.score),
                success=r.success,
                sim_seconds=_number(r.sim_seconds),
                wall_seconds=_number(r.wall_seconds),
                finished_at=as_utc(r.finished_at),
                error=r.error,
                metrics=r.metrics if isinstance(r.metrics, dict) else {},
                params=r.params if isinstance(r.params, dict) else {},
                individual_id=r.individual_id,
            )
        )
    return rows
