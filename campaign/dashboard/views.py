"""What each page of the dashboard shows, as JSON-ready documents built from the store's dashboard reads.

``Views`` holds the open store and one cache: the spread over repeats of each closed generation (the one
aggregate that reads a generation's every trial; a closed generation's trials never change, so it is
computed once per generation and process, keyed by the generation's id and closing time). Everything else
is read fresh on every request, in the store's short read-only transactions (``repository.campaign_rows``
and its neighbours), so a page polled every few seconds follows a running campaign without holding
anything open between polls.

The analysis of a bounded sample goes through ``campaign.analysis`` (parameter importance, the heatmap or
scatter decision, axis labels, best so far); the per-generation aggregates that must cover every trial are
the store's, computed in SQL to the same definitions (``campaign.store.dashboard``).
"""

from __future__ import annotations

import json
import math
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from campaign import analysis, documents
from campaign.dashboard import figures
from campaign.errors import UsageError
from campaign.store import repository as repo
from campaign.store.engine import Store

#: Individuals the parameter importance is computed from: every one up to this many, else the best
#: ``SAMPLE_BEST`` and an even sample of the rest (``repository.individual_sample``) ...
SAMPLE = 4000
SAMPLE_BEST = 200
#: ... and how many of those the parallel coordinates and the scatters draw (the best ``SAMPLE_BEST`` and an
#: even share of the rest): more lines than this are a blot, and cost the browser seconds to draw.
DRAWN = 1000
#: Closed generations whose spread over repeats is kept (about 100 bytes each), and campaigns whose
#: individual charts are (a few hundred kB each).
SPREAD_CACHE = 200_000
INDIVIDUAL_CACHE = 16
#: Campaigns one comparison may hold.
MAX_COMPARED = 12
#: A setting's value is shown up to this many characters.
SETTING_CHARS = 200


class NotFound(UsageError):
    """No such campaign (or trial) in the store: the page is a 404."""


def iso(value: datetime | None) -> str | None:
    return value.isoformat().replace("+00:00", "Z") if value is not None else None


@dataclass(frozen=True)
class Fitness:
    """The fitness of a campaign as its task declares it (``analysis.task_fitness``)."""

    label: str
    name: str
    unit: str
    thresholds: tuple[float, ...]
    failure_score: float | None
    task: str

    @classmethod
    def of(cls, task: str, calibration: bool) -> Fitness:
        f = analysis.task_fitness(task, calibration)
        return cls(f.label, f.name, f.unit, f.thresholds, f.failure_score, task)


def observable(task: str) -> bool:
    """Whether the task has a simulated rollout to replay (the analytic ones do not)."""
    from workers.tasks import UnknownTaskError, get_task

    try:
        return bool(get_task(task).observable)
    except UnknownTaskError:
        return False


def grid_axes(strategy: Mapping[str, Any]) -> list[str]:
    """The parameters a grid or staged sweep varies, in the file's order (first stage first)."""
    tables: list[Any] = []
    if strategy.get("kind") == "grid":
        tables = [strategy.get("values")]
    elif strategy.get("kind") == "staged" and isinstance(strategy.get("stages"), list):
        tables = [stage.get("values") for stage in strategy["stages"] if isinstance(stage, dict)]
    axes: list[str] = []
    for table in tables:
        if isinstance(table, dict):
            axes += [str(k) for k, v in table.items() if _axis_size(v) is None or (_axis_size(v) or 0) > 1]
    return list(dict.fromkeys(axes))


def _axis_size(axis: Any) -> int | None:
    if isinstance(axis, list):
        return len(axis)
    if isinstance(axis, dict):
        if isinstance(axis.get("points"), list):
            return len(axis["points"])
        count = axis.get("count")
        return count if isinstance(count, int) and not isinstance(count, bool) else None
    return None


def planned_configurations(strategy: Mapping[str, Any]) -> int | None:
    """How many configurations a grid or staged sweep evaluates in all (None: not a sweep, or not known
    from the file alone)."""
    if strategy.get("kind") == "grid":
        sample = strategy.get("sample")
        if isinstance(sample, int) and not isinstance(sample, bool):
            return sample
        return _grid_size(strategy.get("values"))
    if strategy.get("kind") == "staged" and isinstance(strategy.get("stages"), list):
        sizes = [_grid_size(s.get("values")) if isinstance(s, dict) else None for s in strategy["stages"]]
        return sum(s for s in sizes if s is not None) if all(s is not None for s in sizes) else None
    return None


def _grid_size(values: Any) -> int | None:
    if not isinstance(values, dict) or not values:
        return None
    sizes = [_axis_size(v) for v in values.values()]
    return math.prod(s for s in sizes if s is not None) if all(s is not None for s in sizes) else None


def _repeats(spec: Mapping[str, Any]) -> int:
    evaluation = spec.get("evaluation") if isinstance(spec.get("evaluation"), dict) else {}
    repeats = evaluation.get("repeats", 1) if isinstance(evaluation, dict) else 1
    return repeats if isinstance(repeats, int) and repeats >= 1 else 1


def progress_of(row: repo.CampaignRow) -> tuple[float | None, str]:
    """(share done, in words) of a campaign: of its generation limit, else its trial budget, else its
    sweep's configurations; None where the file sets no end (a target or patience alone)."""
    spec = row.spec_json
    stop = spec.get("stop") if isinstance(spec.get("stop"), dict) else {}
    strategy = spec.get("strategy") if isinstance(spec.get("strategy"), dict) else {}
    assert isinstance(stop, dict) and isinstance(strategy, dict)
    words = f"generation {row.generation}" if row.generation is not None else "no generation yet"
    if row.generation is not None and row.generation_status != "closed":
        words += f": {row.trials_done}/{row.trials_total} trials"
    limit, budget = stop.get("generations"), stop.get("trials")
    share: float | None = None
    if isinstance(limit, int) and limit > 0:
        share = row.generations_closed / limit
        words = f"{row.generations_closed}/{limit} generations" + (
            f", generation {row.generation}: {row.trials_done}/{row.trials_total} trials"
            if row.generation is not None and row.generation_status != "closed"
            else ""
        )
    elif isinstance(budget, int) and budget > 0:
        share = row.campaign_trials_done / budget
        words = f"{row.campaign_trials_done}/{budget} trials"
    else:
        planned = planned_configurations(strategy)
        if planned:
            total = planned * _repeats(spec)
            share = row.campaign_trials_done / total
            words = f"{row.campaign_trials_done}/{total} trials"
    if row.status == "finished":
        share = 1.0
    return (min(max(share, 0.0), 1.0) if share is not None else None), words


def row_json(row: repo.CampaignRow) -> dict[str, Any]:
    fitness = Fitness.of(row.task, row.calibration)
    share, words = progress_of(row)
    return {
        "name": row.name,
        "task": row.task,
        "strategy": row.strategy,
        "status": row.status,
        "stop_reason": row.stop_reason,
        "parent": row.parent,
        "best_fitness": figures.clean(row.best_fitness),
        "fitness_label": fitness.label,
        "tags": list(row.tags),
        "generation": row.generation,
        "generation_status": row.generation_status,
        "generations_closed": row.generations_closed,
        "trials_done": row.trials_done,
        "trials_total": row.trials_total,
        "trials_failed": row.trials_failed,
        "campaign_trials_done": row.campaign_trials_done,
        "progress": share,
        "progress_text": words,
        "created_at": iso(row.created_at),
        "updated_at": iso(row.updated_at),
        "finished_at": iso(row.finished_at),
    }


def token(row: repo.CampaignRow) -> str:
    """What changes whenever the campaign's pages would show something new."""
    parts = (
        row.status,
        row.generations_closed,
        row.generation,
        row.generation_status,
        row.trials_done,
        row.best_fitness,
        iso(row.updated_at),
    )
    return json.dumps(parts)


def flatten(document: Any, prefix: str = "") -> dict[str, str]:
    """A campaign file's settings as ``dotted.key -> value`` (values as JSON text, cut to SETTING_CHARS)."""
    if isinstance(document, dict) and document:
        out: dict[str, str] = {}
        for key, value in document.items():
            out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
        return out
    text = document if isinstance(document, str) else json.dumps(document, sort_keys=True, default=str)
    return {prefix: text if len(text) <= SETTING_CHARS else text[: SETTING_CHARS - 1] + "…"}


class Views:
    """The documents of the dashboard's pages and API, read from ``store``."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self._lock = threading.Lock()  # the handlers run in a thread pool
        #: (generation id, campaign id) -> a closed generation's summary, spread over repeats included
        #: where its id is in ``_spread_done``
        self._closed: OrderedDict[tuple[int, int], repo.GenerationStats] = OrderedDict()
        self._spread_done: set[int] = set()
        self._individuals: OrderedDict[tuple[int, str], dict[str, Any]] = OrderedDict()

    # --- campaigns -------------------------------------------------------------------------------

    def campaign(self, name: str) -> repo.CampaignInfo:
        if len(name) > 200:
            raise NotFound(f"no campaign named {name[:40]!r}…")
        info = repo.get_campaign(self.store, name)
        if info is None:
            raise NotFound(f"no campaign named {name!r} in this store")
        return info

    def campaigns(self) -> dict[str, Any]:
        rows = repo.campaign_rows(self.store)
        return {"campaigns": [row_json(r) for r in rows]}

    def live(self, name: str) -> dict[str, Any]:
        rows = repo.campaign_rows(self.store, name)
        if not rows:
            raise NotFound(f"no campaign named {name!r} in this store")
        return {"token": token(rows[0]), "campaign": row_json(rows[0])}

    def page(self, info: repo.CampaignInfo) -> dict[str, Any]:
        """The parts of a campaign's page that are drawn once, on the server: settings, lineage, notes."""
        fitness = Fitness.of(info.task, bool(info.spec_json.get("calibrate")))
        chain = documents.lineage_json(self.store, repo.lineage(self.store, info))
        for stage in chain:
            stage["best_text"] = _short(stage.get("best_fitness"))
            seeded = stage.get("seeded_from")
            stage["seeded_text"] = (
                f"seeded from individual {seeded['individual_id']} (generation {seeded['generation']}, "
                f"fitness {_short(seeded.get('fitness'))})"
                if isinstance(seeded, dict)
                else ""
            )
            world = stage.get("world_from")
            stage["world_text"] = (
                f"world from calibration {world.get('campaign')} (generation {world.get('generation')}, "
                f"member {world.get('member')})"
                if isinstance(world, dict)
                else ""
            )
        strategy = info.spec_json.get("strategy") if isinstance(info.spec_json.get("strategy"), dict) else {}
        assert isinstance(strategy, dict)
        notes = [
            {"kind": n.kind, "text": n.text, "author": n.author, "created_at": iso(n.created_at)}
            for n in repo.notes(self.store, info.id)
        ]
        parent = repo.get_campaign_by_id(self.store, info.parent_id).name if info.parent_id else None
        return {
            "name": info.name,
            "task": info.task,
            "strategy": info.strategy,
            "status": info.status,
            "stop_reason": info.stop_reason,
            "description": info.description,
            "created_at": iso(info.created_at),
            "finished_at": iso(info.finished_at),
            "model_digest": (info.model_digest or "")[:12],
            "parent": parent,
            "fitness_label": fitness.label,
            "lineage": chain,
            "children": repo.child_campaigns(self.store, info.id),
            "notes": notes,
            "tags": repo.tags(self.store, info.id),
            "spec_text": info.spec_text,
            "sweep": info.strategy in analysis.GRID_STRATEGIES,
            "grid_axes": grid_axes(strategy),
            "thresholds": list(fitness.thresholds),
            "observable": observable(info.task),
        }

    # --- the campaign's figures ----------------------------------------------------------------------

    def generations(
        self, info: repo.CampaignInfo, complete: bool = True
    ) -> tuple[list[repo.GenerationStats], bool]:
        """The campaign's generation summaries with the spread over repeats: a closed generation's summary
        as kept from an earlier request (its individuals and trials never change again), the rest read now;
        with ``complete`` False a closed generation's spread is not computed now but left None. Returns the
        summaries and whether every closed generation has its spread."""
        with self._lock:
            kept = {key[0]: value for key, value in self._closed.items() if key[1] == info.id}
        stats = repo.generation_stats(self.store, info.id, known=list(kept))
        out: list[repo.GenerationStats] = []
        for g in stats:
            old = kept.get(g.id)
            if not g.aggregated and old is not None and old.closed_at == g.closed_at:
                out.append(old)
            elif not g.aggregated:  # kept under another closing time: a different generation; read again
                return self._forget(info.id).generations(info, complete)
            else:
                out.append(g)
        with self._lock:
            done = set(self._spread_done)
        wanted = [g.id for g in out if g.status != "closed" or (complete and g.id not in done)]
        computed = repo.repeat_spread(self.store, info.id, wanted)
        final = [_with_spread(g, computed[g.id]) if g.id in computed else g for g in out]
        with self._lock:
            for g in final:
                if g.status == "closed":
                    self._closed[(g.id, info.id)] = g
                    self._closed.move_to_end((g.id, info.id))
                    if g.id in computed:
                        self._spread_done.add(g.id)
            while len(self._closed) > SPREAD_CACHE:
                (gone, _), _ = self._closed.popitem(last=False)
                self._spread_done.discard(gone)
            whole = all(g.id in self._spread_done for g in final if g.status == "closed")
        return final, whole

    def _forget(self, campaign_id: int) -> Views:
        with self._lock:
            for key in [k for k in self._closed if k[1] == campaign_id]:
                del self._closed[key]
                self._spread_done.discard(key[0])
        return self

    def figures(
        self, info: repo.CampaignInfo, thresholds: Sequence[float] | None = None, complete: bool = True
    ) -> dict[str, Any]:
        """Every chart of a campaign's page, and the generation table, in one document. ``complete`` False:
        without the spread over repeats of closed generations not computed before (``spread_complete``
        says whether it is all there; the page asks again for the rest, the one read of every trial)."""
        fitness = Fitness.of(info.task, bool(info.spec_json.get("calibrate")))
        stats, whole = self.generations(info, complete)
        closed = [g for g in stats if g.status == "closed" and g.best_fitness is not None]
        frame = _frame(
            {
                "generation": [g.number for g in closed],
                "best_fitness": [g.best_fitness for g in closed],
            }
        )
        so_far = list(analysis.best_so_far(frame)["best_so_far"]) if closed else []
        repeats = _repeats(info.spec_json)
        with_repeats = repeats > 1 and any(g.repeat_std is not None for g in closed)
        spread: list[float | None] = [g.repeat_std if with_repeats else g.std for g in closed]
        label = "spread over repeats" if with_repeats else "std over the individuals (one repeat each)"
        if repeats > 1 and not with_repeats:
            label = "std over the individuals (no individual has two ok repeats)"
        if not whole:  # no band until every generation has its spread: the page asks again for it
            spread, label = [None] * len(closed), "spread over repeats (being computed)"
        progress = figures.progress(
            [g.number for g in closed],
            [g.best_fitness for g in closed],
            so_far,
            [g.mean for g in closed],
            spread,
            label,
            fitness.label,
        )
        table = [
            {
                "generation": g.number,
                "status": g.status,
                "best": g.best_fitness if g.status == "closed" else g.best,
                "mean": g.mean,
                "std": g.std,
                "repeat_std": g.repeat_std,
                "best_so_far": None,
                "trials_done": g.trials_done,
                "trials_total": g.trials_total,
                "failures": g.failures,
                "individuals": g.n,
            }
            for g in stats
        ]
        running = -math.inf
        for row in table:
            if row["status"] == "closed" and row["best"] is not None:
                running = max(running, float(row["best"]))
            row["best_so_far"] = running if math.isfinite(running) else None
        document: dict[str, Any] = {
            "progress": progress,
            "generations": figures.clean(table),
            "fitness_label": fitness.label,
            "spread_label": label,
            "spread_complete": whole,
        }
        document.update(self._individual_figures(info, fitness))
        if info.strategy in analysis.GRID_STRATEGIES:
            limits = tuple(thresholds) if thresholds is not None else fitness.thresholds
            counts = repo.threshold_counts(self.store, info.id, limits)
            document["thresholds"] = figures.clean(
                {
                    "fitness_label": fitness.label,
                    "unit": fitness.unit,
                    "tested": counts.tested,
                    "pending": counts.pending,
                    "max": counts.max_fitness,
                    "mean": counts.mean_fitness,
                    "above": [{"threshold": t, "count": n} for t, n in counts.above],
                    "from_task": thresholds is None,
                }
            )
        return document

    def _individual_figures(self, info: repo.CampaignInfo, fitness: Fitness) -> dict[str, Any]:
        """The parallel coordinates, importance and scatters, kept while the campaign's ``token`` is the same
        (its individuals have not changed): a page polled by several browsers reads its sample once."""
        rows = repo.campaign_rows(self.store, info.name)
        key = (info.id, token(rows[0]) if rows else "")
        with self._lock:
            if key in self._individuals:
                self._individuals.move_to_end(key)
                return self._individuals[key]
        document = self._individual_figures_now(info, fitness)
        with self._lock:
            self._individuals[key] = document
            while len(self._individuals) > INDIVIDUAL_CACHE:
                self._individuals.popitem(last=False)
        return document

    def _individual_figures_now(self, info: repo.CampaignInfo, fitness: Fitness) -> dict[str, Any]:
        sample = repo.individual_sample(self.store, info.id, SAMPLE, SAMPLE_BEST)
        names = repo.parameter_names(self.store, info.id)
        drawn = _thinned(sample.points, DRAWN, SAMPLE_BEST if sample.sampled else 0)
        about = {
            "shown": len(drawn),
            "ranked": len(sample.points),
            "total": sample.total,
            "sampled": len(drawn) < sample.total,
        }
        if len(sample.points) < 2 or not names:
            return {"sample": about, "parcoords": None, "importance": None, "scatter": None, "varied": []}
        columns = {n: [_float(p.params.get(n)) for p in sample.points] for n in names}
        frame = _frame(
            {"fitness": [p.fitness for p in sample.points], **{f"param.{n}": v for n, v in columns.items()}}
        )
        ranked = analysis.parameter_importance(frame, names)
        varied = [n for n in names if len({v for v in columns[n] if v is not None}) > 1]
        shown = {n: [_figure_number(p.params.get(n)) for p in drawn] for n in varied}
        fitness_values = [_figure_number(p.fitness) or 0.0 for p in drawn]
        generation = [p.generation for p in drawn]
        ranked = ranked[ranked["parameter"].isin(varied)]
        importance = (
            figures.importance(
                [str(p) for p in ranked["parameter"]],
                [_float(v) for v in ranked["importance"]],
                [_float(v) for v in ranked["spearman"]],
                [_float(v) for v in ranked["eta2"]],
                len(sample.points),
            )
            if len(ranked)
            else None
        )
        return {
            "sample": about,
            "varied": varied,
            "fixed": [n for n in names if n not in varied],
            "parcoords": figures.parallel_coordinates(generation, shown, fitness_values, fitness.label)
            if varied
            else None,
            "importance": importance,
            "scatter": figures.scatter_grid(shown, fitness_values, generation, fitness.label)
            if varied
            else None,
        }

    def heatmap(self, info: repo.CampaignInfo, x: str, y: str) -> dict[str, Any]:
        """A sweep's heatmap over parameters ``x`` (across) and ``y`` (up)."""
        names = repo.parameter_names(self.store, info.id)
        for label, value in (("x", x), ("y", y)):
            if value not in names:
                raise UsageError(
                    f"{label}: one of the campaign's parameters ({', '.join(names)}); got {value[:100]!r}"
                )
        if x == y:
            raise UsageError("x and y: two different parameters")
        fitness = Fitness.of(info.task, bool(info.spec_json.get("calibrate")))
        cells = repo.grid_cells(self.store, info.id, x, y)
        xs = sorted({c.x for c in cells})
        ys = sorted({c.y for c in cells})
        at_x = {v: i for i, v in enumerate(xs)}
        at_y = {v: j for j, v in enumerate(ys)}
        best: list[list[float | None]] = [[None] * len(xs) for _ in ys]
        mean: list[list[float | None]] = [[None] * len(xs) for _ in ys]
        count = [[0] * len(xs) for _ in ys]
        for c in cells:
            i, j = at_x[c.x], at_y[c.y]
            best[j][i], mean[j][i], count[j][i] = c.best, c.mean, c.n
        sample = _frame({f"param.{x}": [c.x for c in cells], f"param.{y}": [c.y for c in cells]})
        kind = analysis.layout(sample, x, y, info.strategy) if cells else "continuous"
        return {
            "x": x,
            "y": y,
            "layout": kind,
            "cells": len(cells),
            "figure": figures.heatmap(x, y, xs, ys, best, mean, count, fitness.label),
        }

    # --- the trial table ------------------------------------------------------------------------------

    def trials(self, info: repo.CampaignInfo, params: Mapping[str, str]) -> dict[str, Any]:
        query = parse_trial_query(params)
        metrics = repo.metric_names(self.store, info.id)
        page = repo.trial_page(self.store, info.id, query, metrics)
        pages = max(1, math.ceil(page.total / query.size))
        replayable = observable(info.task)
        return {
            "total": page.total,
            "page": query.page,
            "pages": pages,
            "size": query.size,
            "sort": query.sort,
            "descending": query.descending,
            "metrics": metrics,
            "sorts": list(repo.TRIAL_SORTS) + [f"metric.{m}" for m in metrics],
            "sort_limit": repo.UNINDEXED_SORT_LIMIT,
            "indexed_sorts": sorted(repo.INDEXED_SORTS),
            "rows": [
                figures.clean(
                    {
                        "id": r.id,
                        "generation": r.generation,
                        "member": r.member,
                        "repeat": r.repeat,
                        "seed": r.seed,
                        "status": r.status,
                        "attempt": r.attempt,
                        "fitness": r.fitness,
                        "score": r.score,
                        "success": r.success,
                        "sim_seconds": r.sim_seconds,
                        "wall_seconds": r.wall_seconds,
                        "finished_at": iso(r.finished_at),
                        "error": (r.error or "")[:300] or None,
                        "metrics": {m: _json_value(r.metrics.get(m)) for m in metrics},
                        "params": {k: _json_value(v) for k, v in r.params.items()},
                        "replay": replayable and r.status in repo.FINAL_TRIAL_STATUSES,
                    }
                )
                for r in page.rows
            ],
        }

    def trial(self, info: repo.CampaignInfo, trial_id: int) -> repo.StoredTrial:
        found = repo.stored_trials(self.store, info.id, trial_id=trial_id)
        if not found:
            raise NotFound(f"campaign {info.name!r} has no trial {trial_id}")
        return found[0]

    # --- comparing campaigns ---------------------------------------------------------------------------

    def compare(self, names: Sequence[str]) -> dict[str, Any]:
        names = list(dict.fromkeys(names))
        if not names:
            raise UsageError("compare: name at least one campaign (?c=NAME&c=NAME)")
        if len(names) > MAX_COMPARED:
            raise UsageError(f"compare: at most {MAX_COMPARED} campaigns at a time, got {len(names)}")
        infos = [self.campaign(n) for n in names]
        kinds: dict[tuple[str, str, str], int] = {}
        labels: list[str] = []
        series: list[dict[str, Any]] = []
        for info in infos:
            fitness = Fitness.of(info.task, bool(info.spec_json.get("calibrate")))
            kind = (fitness.task, fitness.name, fitness.unit)
            if kind not in kinds:
                kinds[kind] = len(kinds)
                labels.append(f"{fitness.task}: {fitness.label}")
            stats = [
                g
                for g in repo.generation_stats(self.store, info.id)
                if g.status == "closed" and g.best_fitness is not None
            ]
            frame = _frame(
                {"generation": [g.number for g in stats], "best_fitness": [g.best_fitness for g in stats]}
            )
            so_far = list(analysis.best_so_far(frame)["best_so_far"]) if stats else []
            series.append(
                {
                    "name": info.name,
                    "axis": kinds[kind],
                    "generations": [g.number for g in stats],
                    "best_so_far": so_far,
                    "mean": [g.mean for g in stats],
                }
            )
        rows = repo.campaign_rows(self.store)
        by_name = {r.name: r for r in rows}
        summary = [
            ("task", [i.task for i in infos]),
            ("strategy", [i.strategy for i in infos]),
            ("status", [i.status for i in infos]),
            ("fitness", [labels[int(s["axis"])].split(": ", 1)[1] for s in series]),
            ("best fitness", [_short(i.best_fitness) for i in infos]),
            (
                "generations closed",
                [str(by_name[i.name].generations_closed) if i.name in by_name else "-" for i in infos],
            ),
            (
                "trials done",
                [str(by_name[i.name].campaign_trials_done) if i.name in by_name else "-" for i in infos],
            ),
            ("parent", [by_name[i.name].parent or "-" if i.name in by_name else "-" for i in infos]),
            ("model", [(i.model_digest or "-")[:12] for i in infos]),
        ]
        flat = [flatten(i.spec_json) for i in infos]
        keys = list(dict.fromkeys(k for f in flat for k in f if k != "campaign.name"))
        sections = list(dict.fromkeys(k.split(".", 1)[0] for k in keys))
        keys.sort(key=lambda k: sections.index(k.split(".", 1)[0]))  # stable: each section's keys together
        settings = [(k, [f.get(k, "—") for f in flat]) for k in keys]
        return {
            "campaigns": [i.name for i in infos],
            "figure": figures.compare(series, labels),
            "axes": labels,
            "summary": [{"key": k, "values": v, "differs": len(set(v)) > 1} for k, v in summary],
            "settings": [{"key": k, "values": v, "differs": len(set(v)) > 1} for k, v in settings],
        }


def _with_spread(g: repo.GenerationStats, spread: float | None) -> repo.GenerationStats:
    from dataclasses import replace

    return replace(g, repeat_std=spread)


def _frame(columns: dict[str, list[Any]]) -> Any:
    import pandas as pd

    return pd.DataFrame(columns)


def _thinned(points: list[repo.IndividualPoint], limit: int, keep: int) -> list[repo.IndividualPoint]:
    """At most ``limit`` of ``points``: the first ``keep`` (the best) and an even stride of the rest."""
    if len(points) <= limit:
        return points
    rest = points[keep:]
    stride = math.ceil(len(rest) / max(limit - keep, 1))
    return points[:keep] + rest[::stride]


def _figure_number(value: Any) -> float | None:
    """A value as a chart draws it: 6 significant digits (a figure document of a thousand individuals is
    half the size with them, and no axis shows more)."""
    number = _float(value)
    return float(f"{number:.6g}") if number is not None else None


def _float(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _json_value(value: Any) -> Any:
    """A metric or parameter value as the page may show it: numbers (finite), booleans and short text."""
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, (int, float)):
        return _float(value)
    return str(value)[:100]


def _short(value: Any) -> str:
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return "-"
    return f"{value:.6g}" if math.isfinite(value) else "-"


# --- parsing a trial-table request -----------------------------------------------------------------------


def _int(params: Mapping[str, str], key: str, default: int | None) -> int | None:
    text = params.get(key)
    if text is None or text.strip() == "":
        return default
    text = text.strip()
    if len(text) > 20 or not text.lstrip("-").isdigit():
        raise UsageError(f"{key}: an integer, got {text[:40]!r}")
    return int(text)


def _number(params: Mapping[str, str], key: str) -> float | None:
    text = params.get(key)
    if text is None or text.strip() == "":
        return None
    try:
        value = float(text.strip()[:40])
    except ValueError:
        raise UsageError(f"{key}: a number, got {text[:40]!r}") from None
    if not math.isfinite(value):
        raise UsageError(f"{key}: a finite number, got {text[:40]!r}")
    return value


def parse_trial_query(params: Mapping[str, str]) -> repo.TrialQuery:
    """The trial table's query string as a ``TrialQuery``; UsageError naming the first bad parameter
    (``TrialQuery.check`` bounds the rest)."""
    statuses = tuple(s.strip() for s in (params.get("status") or "").split(",") if s.strip())
    if len(statuses) > 10:
        raise UsageError("status: at most 10 statuses")
    descending = (params.get("desc") or "0").strip().lower()
    if descending not in ("0", "1", "true", "false"):
        raise UsageError(f"desc: 0 or 1, got {descending[:10]!r}")
    page, size = _int(params, "page", 0), _int(params, "size", 50)
    assert page is not None and size is not None  # their defaults
    return repo.TrialQuery(
        sort=(params.get("sort") or "id").strip()[:110],
        descending=descending in ("1", "true"),
        page=page,
        size=size,
        statuses=statuses,
        generation=_int(params, "generation", None),
        member=_int(params, "member", None),
        fitness_min=_number(params, "fitness_min"),
        fitness_max=_number(params, "fitness_max"),
    )


def parse_thresholds(text: str | None) -> tuple[float, ...] | None:
    """``?thresholds=0.09,0.12`` as numbers (None: the task's own); at most 20."""
    if text is None or not text.strip():
        return None
    from campaign.table import parse_thresholds as parse

    try:
        values = parse(text[:400])
    except ValueError as exc:
        raise UsageError(f"thresholds: {exc}") from None
    if len(values) > 20:
        raise UsageError("thresholds: at most 20")
    return values
