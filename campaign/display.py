"""What a person sees: a live progress display while a campaign runs, ``campaign status`` lines, and the
tables and lines the other commands print (``campaign.cli`` only gathers what to show and calls these).

On a terminal the live display is a rich progress bar; when output goes to a file or a pipe it is one plain
log line per generation and every few seconds, so logs of long campaigns stay readable.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.table import Table

from campaign.store import repository as repo
from campaign.store.engine import Store

if TYPE_CHECKING:  # the live display's and the run's types: ``status`` and ``show`` import none of them
    from campaign.replay import ReplayResult
    from campaign.robot import Claim
    from campaign.spec import CampaignSpec
    from workers.contract import TrialOutcome

LOG_EVERY_S = 5.0


def fmt(value: float | None, digits: int = 6) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}g}"


class _Tally:
    """Counts shared by both displays."""

    def __init__(self, spec: CampaignSpec) -> None:
        self.spec = spec
        self.started = time.monotonic()
        self.generation = 0
        self.total = 0
        self.done = 0
        self.failed = 0
        self.running = 0
        self.recorded = 0
        #: The rate is measured from the first batch on, so starting the workers does not count.
        self._first: tuple[float, int] | None = None
        self.best: float | None = None
        self.gen_scores: list[float] = []

    def begin(self, number: int, total: int, done: int) -> None:
        self.generation, self.total, self.done = number, total, done
        self.gen_scores = []

    def add(self, outcomes: list[TrialOutcome]) -> None:
        self.done += len(outcomes)
        self.recorded += len(outcomes)
        if self._first is None:
            self._first = (time.monotonic(), self.recorded)
        for o in outcomes:
            if o.status != "ok":
                self.failed += 1
            elif o.fitness is not None:
                self.gen_scores.append(o.fitness)
                self.best = o.fitness if self.best is None else max(self.best, o.fitness)

    @property
    def rate(self) -> float:
        if self._first is None:
            return 0.0
        since, count = self._first
        elapsed = time.monotonic() - since
        return (self.recorded - count) / elapsed if elapsed > 0 else 0.0

    def eta_s(self) -> float | None:
        rate = self.rate
        if rate <= 0:
            return None
        remaining = self.total - self.done
        limit = self.spec.stop.generations
        if limit is not None and self.total:
            remaining += max(0, limit - self.generation - 1) * self.total
        return remaining / rate

    def line(self) -> str:
        limit = self.spec.stop.generations
        of = f"/{limit}" if limit else ""
        mean = sum(self.gen_scores) / len(self.gen_scores) if self.gen_scores else None
        eta = self.eta_s()
        return (
            f"generation {self.generation}{of}: trials {self.done}/{self.total}, running {self.running}, "
            f"failed {self.failed}, "
            f"best trial {fmt(self.best)}, mean {fmt(mean)}, {self.rate:.1f} trials/s"
            + (f", ETA {_duration(eta)}" if eta is not None else "")
        )


class PlainProgress:
    def __init__(self, console: Console, spec: CampaignSpec) -> None:
        self.console = console
        self.tally = _Tally(spec)
        self._last = 0.0

    def generation_started(self, number: int, total: int, done: int) -> None:
        self.tally.begin(number, total, done)
        self.console.print(
            f"generation {number}: {total} trials, {done} already stored", markup=False, soft_wrap=True
        )

    def trials_recorded(self, outcomes: list[TrialOutcome], running: int = 0) -> None:
        self.tally.add(outcomes)
        self.tally.running = running
        if time.monotonic() - self._last >= LOG_EVERY_S:
            self._last = time.monotonic()
            self.console.print(self.tally.line(), markup=False, soft_wrap=True)

    def generation_closed(self, number: int, best: float | None, mean: float | None) -> None:
        self.console.print(
            f"generation {number} closed: best {fmt(best)}, mean {fmt(mean)}", markup=False, soft_wrap=True
        )

    def message(self, text: str) -> None:
        self.console.print(text, markup=False, soft_wrap=True)


class LiveProgress:
    def __init__(self, console: Console, spec: CampaignSpec) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.console = console
        self.tally = _Tally(spec)
        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.fields[info]}"),
            console=console,
            transient=False,
        )
        self.task_id = self.bar.add_task("starting", total=None, info="")

    def generation_started(self, number: int, total: int, done: int) -> None:
        self.tally.begin(number, total, done)
        limit = self.tally.spec.stop.generations
        self.bar.update(
            self.task_id,
            description=f"generation {number}" + (f"/{limit}" if limit else ""),
            total=total,
            completed=done,
            info="",
        )

    def trials_recorded(self, outcomes: list[TrialOutcome], running: int = 0) -> None:
        self.tally.add(outcomes)
        self.tally.running = running
        t = self.tally
        mean = sum(t.gen_scores) / len(t.gen_scores) if t.gen_scores else None
        eta = t.eta_s()
        self.bar.update(
            self.task_id,
            completed=t.done,
            info=(
                f"running {t.running}  failed {t.failed}  best {fmt(t.best)}  "
                f"mean {fmt(mean)}  {t.rate:.1f}/s"
            )
            + (f"  ETA {_duration(eta)}" if eta is not None else ""),
        )

    def generation_closed(self, number: int, best: float | None, mean: float | None) -> None:
        self.bar.console.print(f"generation {number} closed: best {fmt(best)}, mean {fmt(mean)}")

    def message(self, text: str) -> None:
        self.bar.console.print(text, markup=False)


@contextmanager
def make_progress(console: Console, spec: CampaignSpec) -> Iterator[PlainProgress | LiveProgress]:
    if console.is_terminal:
        live = LiveProgress(console, spec)
        with live.bar:
            yield live
    else:
        yield PlainProgress(console, spec)


def _duration(seconds: float) -> str:
    seconds = round(seconds)
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m{secs:02d}s" if hours else f"{minutes}m{secs:02d}s"


def status_lines(store: Store, info: repo.CampaignInfo) -> list[str]:
    """``campaign status``: read from the store alone, so it works from another shell while a run goes on."""
    from campaign.identity import describe

    lines = [f"{info.name}: {info.status}" + (f" ({info.stop_reason})" if info.stop_reason else "")]
    lines.append(f"  task {info.task}, {describe(info.model_digest, info.task)}")
    if info.world_from:
        lines.append(f"  world from {world_from_text(info.world_from)}")
    if info.owner and info.lease_expires_at:
        lines.append(f"  held by {info.owner} until {info.lease_expires_at:%Y-%m-%d %H:%M:%S} UTC")
    last = repo.last_generation(store, info.id)
    if last is None:
        lines.append("  no generation yet")
        return lines
    counts = repo.trial_counts(store, last.id)
    limit = info.spec_json.get("stop", {}).get("generations")
    of = f"/{limit}" if limit else ""
    lines.append(
        f"  generation {last.number}{of} ({last.status}): trials {counts.done}/{counts.total} done, "
        f"{counts.failed} failed, {counts.claimed} claimed"
    )
    lines.append(f"  best so far: {fmt(info.best_fitness)}")
    end = info.finished_at if info.status == "finished" and info.finished_at else repo.utcnow()
    elapsed = (end - info.created_at).total_seconds()
    lines.append(
        f"  {'took' if info.status == 'finished' else 'elapsed since creation'}: {_duration(elapsed)}"
    )
    if info.status == "finished":
        return lines
    rate = repo.trial_rate(store, info.id)
    if rate and limit:
        remaining = counts.total - counts.done + max(0, limit - last.number - 1) * last.trials_total
        lines.append(f"  ETA: {_duration(remaining / rate)} at {rate:.1f} trials/s")
    return lines


# --- what the commands print ------------------------------------------------------------------------


def print_summary(console: Console, store: Store, info: repo.CampaignInfo) -> None:
    """``campaign show`` and the end of a run: one row per generation, then the best individual."""
    from campaign.identity import describe

    table = Table(
        title=f"{info.name} ({info.task}, {info.strategy}, {describe(info.model_digest, info.task)})"
    )
    for column in ("generation", "best", "mean", "best so far", "trials", "successes", "failed"):
        table.add_column(column, justify="right")
    so_far: float | None = None
    for g in repo.generations(store, info.id):
        if g.best_fitness is not None and (so_far is None or g.best_fitness > so_far):
            so_far = g.best_fitness
        table.add_row(
            str(g.number),
            fmt(g.best_fitness),
            fmt(g.mean_fitness),
            fmt(so_far),
            str(g.trials_done),
            str(g.successes),
            str(g.failures),
        )
    console.print(table)
    best = repo.best_individual(store, info.id)
    if best is not None:
        console.print(
            f"best: fitness {fmt(best.fitness)} (generation {best.generation}, member {best.member})"
        )


def campaigns_table(store: Store, tag: str | None = None) -> Table:
    """``campaign list``: every campaign of the store (``tag``: those carrying it)."""
    rows = repo.list_campaigns(store)
    names = {c.id: c.name for c in rows}
    if tag is not None:
        rows = repo.campaigns_tagged(store, tag)
    table = Table()
    for column in ("name", "task", "strategy", "status", "generations", "best", "parent"):
        table.add_column(column)
    for c in rows:
        gens = repo.generations(store, c.id)
        table.add_row(
            c.name,
            c.task,
            c.strategy,
            c.status,
            str(len(gens)),
            fmt(c.best_fitness),
            names.get(c.parent_id, "-") if c.parent_id else "-",
        )
    return table


def operating_lines(store: Store, info: repo.CampaignInfo, last_notes: int | None = None) -> list[str]:
    """The description, tags, a pending stop request and the notes (the last ``last_notes`` of them, with a
    count of the others) of ``campaign status`` / ``campaign show``; plain text, printed without markup."""
    lines = [f"description: {info.description}"] if info.description and last_notes is None else []
    tags = repo.tags(store, info.id)
    if tags:
        lines.append(f"  tags: {', '.join(tags)}")
    asked = repo.stop_requested(store, info.id)
    if asked is not None:
        lines.append(f"  stop requested by {asked}")
    notes = repo.notes(store, info.id)
    shown = notes if last_notes is None else notes[-last_notes:] if last_notes else []
    if len(shown) < len(notes):
        lines.append(f"  notes: {len(notes)} (campaign show {info.name} lists them)")
    for n in shown:
        when = f"{n.created_at:%Y-%m-%d %H:%M} UTC"
        if n.kind == "renamed":
            lines.append(f"  {when}: renamed from {n.text} by {n.author}")
        else:
            lines.append(f"  note {when} ({n.author}): {n.text}")
    return lines


def lineage_table(store: Store, chain: list[repo.CampaignInfo]) -> Table:
    """``campaign lineage``: the chain of parents (given newest first), the root as stage 0."""
    from campaign.identity import short

    table = Table()
    for column in ("stage", "campaign", "task", "status", "best", "model", "seeded from", "world from"):
        table.add_column(column)
    for stage, info in enumerate(reversed(chain)):
        seeded = "-"
        if info.seeded_from_individual_id is not None:
            ind = repo.get_individual(store, info.seeded_from_individual_id)
            if ind is not None:
                seeded = f"individual {ind.id} (generation {ind.generation}, fitness {fmt(ind.fitness)})"
        table.add_row(
            str(stage),
            info.name,
            info.task,
            info.status,
            fmt(info.best_fitness),
            short(info.model_digest),
            seeded,
            world_from_text(info.world_from),
        )
    return table


def world_from_text(source: dict[str, Any] | None) -> str:
    """Where a campaign's calibrated world constants came from (``[task] world_from``), or ``-``."""
    if not source:
        return "-"
    return (
        f"calibration {source['campaign']} (generation {source['generation']}, member {source['member']}, "
        f"agreement {fmt(source.get('agreement'))})"
    )


def print_best(console: Console, name: str, ind: repo.IndividualInfo) -> None:
    """``campaign best``: the best individual's fitness and parameters."""
    console.print(
        f"campaign {name}: best fitness {fmt(ind.fitness, 10)} "
        f"(generation {ind.generation}, member {ind.member}, individual {ind.id})"
    )
    width = max(len(k) for k in ind.params) if ind.params else 0
    for key, value in ind.params.items():
        console.print(f"  {key:<{width}} = {value!r}")


def figures_table(found: list[Any]) -> Table:
    """A calibration individual's targets (``campaign.calibration.Figure``): each figure on its panel
    against its goal, and what it costs the agreement."""
    table = Table(title="calibration targets", box=None)
    for column in ("target", "goal", "figure", "trials", "loss"):
        table.add_column(column, justify="left" if column == "target" else "right")
    for f in found:
        table.add_row(f.target.label, f.target.goal(), fmt(f.value, 4), str(f.points), fmt(f.loss, 4))
    return table


def start_block(name: str, ind: repo.IndividualInfo, spread: float) -> str:
    """``campaign best --toml``: the best individual as a ``[start]`` block for another campaign file."""
    center = ", ".join(f"{k} = {_toml_float(v)}" for k, v in ind.params.items())
    return "\n".join(
        (
            f"# best of {name}: fitness {ind.fitness!r}, generation {ind.generation}, member {ind.member}",
            "[start]",
            'kind = "around"',
            f"spread = {spread!r}",
            "include_center = true",
            f"center = {{ {center} }}",
        )
    )


def _toml_float(value: float) -> str:
    text = repr(float(value))
    return text if math.isfinite(value) else "nan"


def print_claim(console: Console, claim: Claim) -> None:
    """``campaign trials next``: what the robot runs, and how to report it."""
    console.print(
        f"trial {claim.trial_id} (generation {claim.generation}, member {claim.member}, repeat "
        f"{claim.repeat}, attempt {claim.attempt}) claimed by {claim.robot} until {claim.lease_expires_at}"
    )
    console.print(f"seed = {claim.seed}")
    for key, value in claim.params.items():
        console.print(f"{key} = {value!r}")
    fields = ", ".join(claim.report_fields) or "none"
    console.print(f"report with: campaign trials report {claim.trial_id} (measurements: {fields})")


def print_replay(console: Console, campaign_name: str, result: ReplayResult) -> bool:
    """``campaign replay``: one replayed trial and whether it reproduced its stored outcome (True)."""
    t, o = result.trial, result.outcome
    console.print(
        f"trial {t.id} of {campaign_name} ({t.where}): replayed in {result.wall_s:.2f} s, "
        f"{o.sim_seconds:.2f} s simulated"
    )
    if result.note is not None:
        console.print(f"  {result.note}", markup=False)
    if result.exact:
        metrics = len(t.metrics or {})
        how = "bit for bit" if result.tolerance is None else "within the tolerance"
        console.print(
            f"  reproduces the stored outcome {how}: status {t.status}, fitness {t.fitness!r}, "
            f"{metrics} metrics, sim_seconds"
        )
        return True
    exactly = result.tolerance is None
    console.print("  DIFFERS from the stored outcome:" if exactly else "  DIFFERS beyond the tolerance:")
    for difference in result.differences:
        console.print(f"    {difference.describe()}", markup=False)
    if t.status == "timeout":
        console.print(
            "  (the stored trial timed out: a wall-clock limit is not part of what a trial computes)"
        )
    return False
