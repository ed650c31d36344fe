"""The coordinator loop: one campaign from its spec to its stop rule, resumable at any moment.

The store is the only source of truth. Each turn of the loop either continues the open generation it finds
in the store or asks the strategy for a new one, writes that generation with all its trials in one
transaction, runs what has no outcome yet, records outcomes in batches, aggregates every individual's
repeats, tells the strategy the fitness in member order and saves its new state in the transaction that
closes the generation. Killed at any point, the next run finds the same store and continues from it.
"""

from __future__ import annotations

import contextlib
import functools
import threading
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol, Self, cast

from campaign import backends, calibration, seeding
from campaign.errors import UsageError
from campaign.executors.base import Executor, Retry
from campaign.prepare import extends, prepare_campaign, stop_rules
from campaign.scoring import aggregate, trial_score
from campaign.spec import CampaignSpec
from campaign.stopping import check_stop
from campaign.store import repository as repo
from campaign.store.engine import Store, StoreConnectionError
from campaign.store.repository import CampaignInfo, GenerationResult, Lease, NewIndividual
from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import get_task

#: Outcomes are written when this many have arrived, or when FLUSH_SECONDS passed since the last write.
FLUSH_OUTCOMES = 256
FLUSH_SECONDS = 0.5
#: A lost store connection is retried this many times in a row, with backoff, before the run gives up.
RECONNECT_ATTEMPTS = 8


class Progress(Protocol):
    """What the loop reports while it runs; the CLI draws it, tests may record it."""

    def generation_started(self, number: int, total: int, done: int) -> None: ...
    def trials_recorded(self, outcomes: list[TrialOutcome], running: int = 0) -> None: ...
    def generation_closed(self, number: int, best: float | None, mean: float | None) -> None: ...
    def message(self, text: str) -> None: ...


class SilentProgress:
    def generation_started(self, number: int, total: int, done: int) -> None:
        pass

    def trials_recorded(self, outcomes: list[TrialOutcome], running: int = 0) -> None:
        pass

    def generation_closed(self, number: int, best: float | None, mean: float | None) -> None:
        pass

    def message(self, text: str) -> None:
        pass


class Interrupted(Exception):
    """The run was asked to stop (SIGINT / SIGTERM); what finished is recorded and the lease released."""

    def __init__(self, signal_name: str = "SIGINT") -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name


@dataclass
class RunResult:
    campaign: CampaignInfo
    generations_run: int
    stop_reason: str | None
    resumed: bool


@dataclass
class StopFlag:
    """Set from a signal handler; checked between outcomes."""

    signal_name: str | None = None
    _event: threading.Event = field(default_factory=threading.Event)
    on_set: list[Callable[[], None]] = field(default_factory=list)

    def set(self, signal_name: str) -> None:
        self.signal_name = signal_name
        self._event.set()
        for callback in self.on_set:
            callback()

    def is_set(self) -> bool:
        return self._event.is_set()


def trial_spec(
    spec: CampaignSpec,
    trial_id: int,
    params: dict[str, float],
    seed: int,
    *,
    attempt: int = 0,
    timeout: bool = True,
    point: dict[str, Any] | None = None,
) -> TrialSpec:
    """The one way a trial's spec is built from its campaign file and its stored row: what the loop sends
    and what ``campaign.replay`` runs again (so a replay is bit-exact only if this is the only builder).
    ``timeout=False`` leaves the wall-clock limit out (a shown replay).

    A calibration trial (``spec.calibration``) runs its panel ``point`` (the generation's recorded panel,
    point ``repeat``): the point's parameters and seed, its panel's options, in the world the individual's
    constants (``params``) give (``campaign.calibration.trial_world``)."""
    limits = {"timeout_s": spec.execution.timeout_s} if timeout and spec.execution.timeout_s else {}
    options, world = spec.options, spec.world
    if spec.calibration is not None:
        if point is None:
            raise ValueError(f"trial {trial_id} of a calibration campaign needs its panel point")
        panel = point["panel"]
        options = spec.calibration.options[panel]
        world = calibration.trial_world(spec.calibration, get_task(spec.task), spec.world, panel, params)
        params, seed = dict(point["params"]), int(point["seed"])
    return TrialSpec(
        trial_id=trial_id,
        task=spec.task,
        params=params,
        seed=seed,
        options=options,
        world=world,
        limits=limits,
        attempt=attempt,
    )


#: How often the lease keeper looks for a stop request made through the store (``campaign stop``).
STOP_POLL_S = 1.0
#: ``Interrupted.signal_name`` of a run stopped by ``campaign stop``: the CLI exits as on Ctrl-C (130).
STOP_REQUEST = "campaign stop"


class LeaseKeeper:
    """Renews the lease in the background so a long trial never lets it expire, and, given a stop flag,
    sets it when ``campaign stop`` asks this coordinator to stop (the run then stops as on SIGINT)."""

    def __init__(
        self, store: Store, lease: Lease, stop_flag: StopFlag | None = None, poll_s: float = STOP_POLL_S
    ) -> None:
        self._store, self._lease, self._flag = store, lease, stop_flag
        self._poll_s = min(poll_s, lease.ttl_s / 3)
        self._stop = threading.Event()
        self.error: Exception | None = None
        self._thread = threading.Thread(target=self._run, name="lease-keeper", daemon=True)

    def __enter__(self) -> Self:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        renew_every = self._lease.ttl_s / 3
        due = time.monotonic() + renew_every
        while not self._stop.wait(self._poll_s if self._flag is not None else renew_every):
            self._look_for_stop()
            if time.monotonic() < due:
                continue
            try:
                repo.renew_lease(self._store, self._lease)
                due = time.monotonic() + renew_every
            except StoreConnectionError:
                continue
            except Exception as exc:  # noqa: BLE001 - surfaced by the loop on its next write
                self.error = exc
                return

    def _look_for_stop(self) -> None:
        if self._flag is None or self._flag.is_set():
            return
        try:
            who = repo.stop_requested(self._store, self._lease.campaign_id)
        except Exception:  # noqa: BLE001 - a failed look is taken again at the next poll
            return
        if who is not None:
            self._flag.set(f"{STOP_REQUEST} (requested by {who})")


class CampaignRunner:
    """Runs one campaign against one store with one executor."""

    def __init__(
        self,
        store: Store,
        spec: CampaignSpec,
        executor: Executor,
        *,
        owner: str | None = None,
        progress: Progress | None = None,
        stop_flag: StopFlag | None = None,
        lease_s: float = repo.DEFAULT_LEASE_S,
        hooks: dict[str, Callable[[], None]] | None = None,
        adopt_model: bool = False,
    ) -> None:
        self.store = store
        #: Record this code's model for a campaign that has none recorded (see ``_check_model``).
        self.adopt_model = adopt_model
        self.spec = spec
        self.executor = executor
        self.owner = owner or repo.default_owner()
        self.progress = progress or SilentProgress()
        self.stop_flag = stop_flag or StopFlag()
        self.lease_s = lease_s
        self.task = get_task(spec.task)
        self.strategy = spec.make_strategy()
        self.rules = stop_rules(spec)
        #: Named points where a test may inject a crash (tests/reliability).
        self.hooks = hooks or {}
        #: How often the lease keeper looks for ``campaign stop``'s request.
        self.stop_poll_s = STOP_POLL_S
        #: A calibration's panel points of the generation being run: (generation id, points).
        self._points: tuple[int, list[dict[str, Any]]] | None = None

    def _hook(self, name: str) -> None:
        hook = self.hooks.get(name)
        if hook is not None:
            hook()

    def run(self) -> RunResult:
        info, resumed = prepare_campaign(self.store, self.spec, adopt_model=self.adopt_model)
        # the calibrated constants recorded with the campaign (``[task] world_from``), as at its creation
        self.spec = self.spec.with_world_from(info.world_from)
        extend = resumed and extends(self.spec, info)
        if info.status == "finished" and not extend:
            return RunResult(info, 0, info.stop_reason, resumed)
        backends.check_not_mixed(self.store, self.spec, info.id, self.executor)
        lease = repo.acquire_lease(self.store, info.id, self.owner, self.lease_s)
        self.executor.prepare()  # Ray starts while the first generation is written (once the lease is ours)
        if extend:  # the changed stop rules become the campaign's, under the lease; a finished one reopens
            spec = self.spec
            info = repo.store_campaign_file(
                self.store,
                info.id,
                spec_text=spec.text,
                spec_json=spec.document,
                spec_hash=spec.spec_hash,
                description=spec.description,
                lease=lease,
            )
        self.stop_flag.on_set.append(self.executor.cancel)
        generations_run = 0
        try:
            with LeaseKeeper(self.store, lease, self.stop_flag, self.stop_poll_s) as keeper:
                reason = None
                lost = 0
                while reason is None:
                    if keeper.error is not None:
                        raise keeper.error
                    try:
                        reason, ran = self._turn(info, lease)
                    except StoreConnectionError as exc:
                        # Every turn starts from what the store holds, so a turn cut short by a lost
                        # connection is simply taken again on a new one.
                        lost += 1
                        if lost > RECONNECT_ATTEMPTS:
                            raise
                        self.progress.message(f"store connection lost ({exc}); reconnecting")
                        time.sleep(min(0.2 * 2**lost, 5.0))
                        continue
                    lost = 0
                    generations_run += ran
        except Interrupted:
            repo.release_lease(self.store, lease, status="stopped")
            raise
        except BaseException:
            _quietly(lambda: repo.release_lease(self.store, lease))
            raise
        repo.finish_campaign(self.store, lease, reason)
        return RunResult(repo.get_campaign_by_id(self.store, info.id), generations_run, reason, resumed)

    # One turn: continue the open generation, or check the stop rules and open a new one.
    def _turn(self, info: CampaignInfo, lease: Lease) -> tuple[str | None, int]:
        last = repo.last_generation(self.store, info.id)
        if last is None or last.status == "closed":
            state = (
                self.strategy.init(self.spec.space, seeding.strategy_seed(info.seed), self._start(info))
                if last is None
                else last.state
            )
            assert state is not None
            reason = self._stop_reason(info, state)
            if reason is not None:
                return reason, 0
            number = 0 if last is None else last.number + 1
            panel = self._panel_now(info) if self.spec.calibration is not None else None
            candidates, ask_state = self.strategy.ask(state)
            individuals = [
                NewIndividual(
                    member=m,
                    params={**self.spec.defaults, **c.params},
                    origin=c.origin,
                    seeds=[
                        seeding.trial_seed(
                            info.seed, number, m, r, common=self.spec.evaluation.common_random_numbers
                        )
                        for r in range(self.spec.evaluation.repeats)
                    ]
                    if panel is None
                    else [int(point["seed"]) for point in panel["points"]],
                )
                for m, c in enumerate(candidates)
            ]
            generation_id = repo.create_generation(
                self.store, lease, number=number, ask_state=ask_state, individuals=individuals, panel=panel
            )
            self._hook("generation_written")
        else:
            number, generation_id, ask_state = last.number, last.id, last.ask_state
        self._run_trials(lease, number, generation_id)
        self._close(lease, number, generation_id, ask_state)
        return None, 1

    def _start(self, info: CampaignInfo):
        parent_best = None
        if info.seeded_from_individual_id is not None:
            seeded = repo.get_individual(self.store, info.seeded_from_individual_id)
            parent_best = seeded.params if seeded is not None else None
        return self.spec.start_for(parent_best)

    def _stop_reason(self, info: CampaignInfo, state: dict[str, Any]) -> str | None:
        best, trials = repo.generation_history(self.store, info.id)
        reason = check_stop(self.rules, best=best, trials=trials)
        return reason or self.strategy.stop(state)

    def _agreements(self, generation_id: int) -> dict[int, float]:
        """Each calibration individual's fitness: the agreement of its panel's trials with the targets."""
        points = self._panel_points(generation_id) or []
        outcomes = repo.trial_outcomes(self.store, generation_id)
        cal, failure = self.spec.calibration, self.task.failure_score
        assert cal is not None
        return {
            m: calibration.agreement(
                calibration.figures_of(cal, points, [(r, st, sc, mt) for r, st, sc, _, mt in rows], failure)
            )
            for m, rows in sorted(outcomes.items())
        }

    def _panel_now(self, info: CampaignInfo) -> dict[str, Any]:
        """A calibration generation's panel, resolved now (``campaign.calibration``): the static panels'
        points, and the trials each referenced campaign has reported so far."""
        cal = self.spec.calibration
        assert cal is not None
        points: list[dict[str, Any]] = []
        references: dict[str, Any] = {}
        for i, panel in enumerate(cal.panels):
            if panel.from_ is None:
                points.extend(
                    calibration.static_points(cal, i, functools.partial(seeding.panel_seed, info.seed))
                )
                continue
            reference = repo.get_campaign(self.store, panel.from_)
            where = f"{self.spec.source}: calibrate.panel.{i}.from"
            if reference is None:
                raise UsageError(f"{where}: no campaign named {panel.from_!r} in the store")
            if reference.id == info.id or reference.task != self.spec.task:
                raise UsageError(
                    f"{where}: campaign {panel.from_!r} runs task {reference.task}; a reference must be "
                    f"another campaign of {self.spec.task}"
                )
            _same_options(where, reference, cal.options[panel.name])
            reported = repo.reported_trials(
                self.store, reference.id, calibration.REFERENCE_STATUSES, panel.max_points
            )
            if not reported:
                raise UsageError(f"{where}: campaign {panel.from_!r} has no reported trial yet")
            points.extend(calibration.reference_point(panel, t) for t in reported)
            references[panel.name] = {"campaign": reference.name, "campaign_id": reference.id}
        return {"points": points, "references": references}

    def _panel_points(self, generation_id: int) -> list[dict[str, Any]] | None:
        """A calibration generation's recorded points, read once per generation (its trials and its close
        both need them)."""
        if self.spec.calibration is None:
            return None
        if self._points is None or self._points[0] != generation_id:
            panel = repo.generation_panel(self.store, generation_id)
            if panel is None:
                raise RuntimeError(f"calibration generation {generation_id} has no recorded panel")
            self._points = (generation_id, list(panel["points"]))
        return self._points[1]

    def _trial_spec(self, trial: repo.PendingTrial, points: list[dict[str, Any]] | None = None) -> TrialSpec:
        point = points[trial.repeat] if points is not None else None
        return trial_spec(self.spec, trial.id, trial.params, trial.seed, attempt=trial.attempt, point=point)

    def _run_trials(self, lease: Lease, number: int, generation_id: int) -> None:
        pending = repo.pending_trials(self.store, generation_id)
        counts = repo.trial_counts(self.store, generation_id)
        self.progress.generation_started(number, counts.total, counts.done)
        if not pending:
            return
        if self.stop_flag.is_set():
            raise Interrupted(self.stop_flag.signal_name or "SIGINT")
        remaining = {t.id for t in pending}
        points = self._panel_points(generation_id)
        # every executor's run is a generator: closing it ends its run (the contract test checks close)
        stream = cast(
            Generator[TrialOutcome | Retry, None, None],
            self.executor.run(self._trial_spec(t, points) for t in pending),
        )
        with contextlib.closing(stream):
            self._consume(lease, stream, remaining)
        if self.stop_flag.is_set():
            raise Interrupted(self.stop_flag.signal_name or "SIGINT")
        if remaining:
            raise RuntimeError(
                f"executor {self.executor.name} returned without outcomes for {len(remaining)} trials"
            )

    def _consume(self, lease: Lease, stream: Iterator[TrialOutcome | Retry], remaining: set[int]) -> None:
        buffer: list[TrialOutcome] = []
        last_flush = time.monotonic()
        for item in stream:
            if isinstance(item, Retry):
                self._flush(lease, buffer)
                repo.bump_attempt(self.store, lease, item.trial_id, item.attempt)
                last_flush = time.monotonic()
                continue
            buffer.append(item)
            remaining.discard(item.trial_id)
            if len(buffer) >= FLUSH_OUTCOMES or time.monotonic() - last_flush >= FLUSH_SECONDS:
                self._flush(lease, buffer)
                last_flush = time.monotonic()
            if self.stop_flag.is_set():
                break
        self._flush(lease, buffer)

    def _flush(self, lease: Lease, buffer: list[TrialOutcome]) -> None:
        if not buffer:
            return
        self._hook("before_outcome_commit")
        repo.record_outcomes(
            self.store,
            lease,
            buffer,
            self.task.failure_score,
            during=lambda: self._hook("inside_outcome_commit"),
        )
        self._hook("after_outcome_commit")
        self.progress.trials_recorded(list(buffer), running=self.executor.in_flight)
        buffer.clear()

    def _close(self, lease: Lease, number: int, generation_id: int, ask_state: dict[str, Any]) -> None:
        scores = repo.trial_scores(self.store, generation_id)
        members = sorted(scores)
        fitness: dict[int, float] = {}
        successes: dict[int, int] = {}
        failures = 0
        for m in members:
            rows = scores[m]
            values = [trial_score(status, s, self.task.failure_score) for _, status, s, _ in rows]
            flags = [ok for _, _, _, ok in rows]
            fitness[m] = aggregate(self.spec.evaluation.aggregate, values, flags)
            successes[m] = sum(flags)
            failures += sum(1 for _, status, _, _ in rows if status != "ok")
        if self.spec.calibration is not None:
            fitness = self._agreements(generation_id)
        self._hook("before_tell")
        state = self.strategy.tell(ask_state, [fitness[m] for m in members])
        self._hook("after_tell")
        repo.close_generation(
            self.store,
            lease,
            generation_id,
            GenerationResult(
                fitness=fitness,
                successes=successes,
                state=state,
                trials_done=sum(len(r) for r in scores.values()),
                failures=failures,
            ),
            during=lambda: self._hook("inside_close"),
        )
        self._hook("generation_closed")
        values = list(fitness.values())
        self.progress.generation_closed(
            number, max(values) if values else None, sum(values) / len(values) if values else None
        )


def _same_options(where: str, reference: CampaignInfo, options: dict[str, Any]) -> None:
    """A ``from`` panel simulates the reference's trials as they ran: with its task options (a trial's
    options shape what it measures: its time limit, its noise). UsageError naming the keys that differ."""
    theirs = repo.stored_spec(reference).options
    differ = sorted(k for k in set(theirs) | set(options) if theirs.get(k) != options.get(k))
    if differ:
        pairs = ", ".join(f"{k} (there {theirs.get(k)!r}, here {options.get(k)!r})" for k in differ)
        raise UsageError(
            f"{where}: campaign {reference.name!r} ran other task options: {pairs}; give this file's [task] "
            "(or the panel's options) the reference's"
        )


def _quietly(action: Callable[[], None]) -> None:
    with contextlib.suppress(Exception):  # best effort while another error propagates
        action()
