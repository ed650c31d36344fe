"""The executor contract (``campaign.executors.base.Executor``), checked on every registered kind.

Each kind is built through the registry and driven by a ``Driver`` that knows how trials reach it and how a
re-run is forced; the checks are the same for all:

* exactly one outcome per spec, and none for a trial not asked for;
* attempts: an outcome answers the trial's current attempt;
* a Retry before each re-run: every Retry precedes its trial's outcome, Retries count up from the spec's
  attempt, and the outcome carries the last one;
* cancel: ``run`` returns, what it yielded is still one outcome at most per spec, and the executor runs the
  rest afterwards;
* close: idempotent, before any run and after one.

``inline`` runs in this process, so no worker can die under it and it never re-runs a trial: the re-run
check does not apply to it (skipped, with that reason). ``external`` hands trials to robots through the store:
its "re-run" is a claim whose lease ran out handed to another robot, which bumps the attempt in the store
itself, so it yields no Retry (the loop's Retry would bump the attempt once more) and the outcome carries the
attempt of the claim that reported. Its robots here are scripted and report in this thread, one report per
item the run yields, so nothing waits on time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from campaign import spec as spec_module
from campaign.executors import ExecutorSettings, executor_kinds, make_executor
from campaign.executors.base import Executor, Retry
from campaign.loop import prepare_campaign, trial_spec
from campaign.robot import claim_next, report
from campaign.store import repository as repo
from campaign.store.engine import Store, open_store
from workers.contract import TrialOutcome, TrialSpec

Item = TrialOutcome | Retry

EXTERNAL_SPEC = """
[campaign]
name = "contract"
seed = 3

[task]
name = "bench.sphere"
dimensions = 2

[strategy]
kind = "es"
population = 6
parents = 2

[execution]
executor = "external"
"""

RAY_SPEC = """
[campaign]
name = "contract-ray"

[task]
name = "bench.sphere"

[strategy]
kind = "es"
population = 4

[execution]
executor = "ray"
workers = 2
retries = 3
batch_size = 1
"""


class Driver:
    """How one kind is fed trials and made to re-run one. ``serve`` runs ``executor.run(specs)``, calling
    ``on_item`` (the test's reaction, e.g. a cancel) after each item the driver itself has reacted to."""

    kind: str

    def make(self) -> Executor:
        raise NotImplementedError

    def specs(self) -> list[TrialSpec]:
        raise NotImplementedError

    def serve(
        self, executor: Executor, specs: list[TrialSpec], on_item: Callable[[Item], None] = lambda _: None
    ) -> list[Item]:
        items = []
        for item in executor.run(specs):
            items.append(item)
            on_item(item)
        return items

    def rerun(self, executor: Executor, specs: list[TrialSpec]) -> tuple[list[Item], set[int]]:
        """Run ``specs`` forcing at least one re-run: (what was yielded, the trials re-run)."""
        raise NotImplementedError

    def expected_attempt(self, spec: TrialSpec, retries: int) -> int:
        """The attempt a trial's outcome must carry, given the Retries yielded for it."""
        return spec.attempt + retries

    def dispatched(self, executor: Executor) -> int | None:
        """How many trials the executor has handed to workers so far, where it counts them."""
        return None


class InlineDriver(Driver):
    kind = "inline"

    def make(self) -> Executor:
        return make_executor("inline")

    def specs(self) -> list[TrialSpec]:
        good = [_sphere(i, attempt=i % 3) for i in range(5)]
        return [*good, TrialSpec(99, "bench.nope", {"x0": 0.0}, seed=1, attempt=1)]  # fails inside the task

    def rerun(self, executor: Executor, specs: list[TrialSpec]) -> tuple[list[Item], set[int]]:
        pytest.skip(
            "inline runs trials in this process: no worker can die under it, it never re-runs a trial"
        )


class RayDriver(Driver):
    kind = "ray"

    def __init__(self, request: pytest.FixtureRequest) -> None:
        request.getfixturevalue("ray_local")

    def make(self) -> Executor:
        return make_executor("ray", ExecutorSettings(spec=spec_module.loads(RAY_SPEC, "ray.toml")))

    def specs(self) -> list[TrialSpec]:
        # Long enough that, when the first outcome arrives, each worker has a call running or queued.
        good = [_sphere(i, attempt=i % 2, delay_s=0.25) for i in range(6)]
        return [*good, TrialSpec(99, "bench.nope", {"x0": 0.0}, seed=1)]

    def rerun(self, executor: Executor, specs: list[TrialSpec]) -> tuple[list[Item], set[int]]:
        import os
        import signal

        def kill_a_worker_once(item: Item) -> None:
            if not killed:
                killed.append(executor.worker_pids()[0])  # type: ignore[attr-defined]
                os.kill(killed[0], signal.SIGKILL)

        killed: list[int] = []
        items = self.serve(executor, specs, kill_a_worker_once)
        return items, {i.trial_id for i in items if isinstance(i, Retry)}

    def dispatched(self, executor: Executor) -> int | None:
        return executor.stats.trials_sent  # type: ignore[attr-defined,no-any-return]


class Robot:
    """Scripted robots: claim a trial of the campaign and report a measured value for it (or abort it)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        #: trial id -> the attempt of the claim whose report was recorded; and how often each was claimed.
        self.reported: dict[int, int] = {}
        self.claims: dict[int, int] = {}

    def claim(self, robot: str, lease_s: float = 600.0) -> Any:
        job = claim_next(self.store, "contract", robot, lease_s)
        if job is not None:
            self.claims[job.trial_id] = self.claims.get(job.trial_id, 0) + 1
        return job

    def report_one(self, robot: str = "robot-a") -> bool:
        """Claim the next free trial and report it (the third one reported is aborted); False if none."""
        job = self.claim(robot)
        if job is None:
            return False
        if len(self.reported) == 2:
            report(self.store, job.trial_id, robot=robot, abort="the battery ran out")
        else:
            x0, x1 = job.params["x0"], job.params["x1"]
            report(self.store, job.trial_id, {"value": x0 * x0 + x1 * x1}, robot=robot)
        self.reported[job.trial_id] = job.attempt
        return True


class ExternalDriver(Driver):
    kind = "external"

    def __init__(self, request: pytest.FixtureRequest) -> None:
        self.store = open_store(request.getfixturevalue("sqlite_url"))
        request.addfinalizer(self.store.dispose)
        self.robot = Robot(self.store)

    def make(self) -> Executor:
        executor = make_executor("external", ExecutorSettings(store=self.store))
        executor.poll_s = 0.005  # type: ignore[attr-defined]
        return executor

    def specs(self) -> list[TrialSpec]:
        """The first generation of an external campaign, written as the loop writes it (no coordinator)."""
        spec = spec_module.loads(EXTERNAL_SPEC, "contract.toml")
        info, _ = prepare_campaign(self.store, spec)
        lease = repo.acquire_lease(self.store, info.id, "coordinator:1", ttl_s=-1)
        strategy = spec.make_strategy()
        candidates, ask_state = strategy.ask(strategy.init(spec.space, 1, spec.start_for()))
        generation_id = repo.create_generation(
            self.store,
            lease,
            number=0,
            ask_state=ask_state,
            individuals=[
                repo.NewIndividual(m, c.params, c.origin, seeds=[m]) for m, c in enumerate(candidates)
            ],
        )
        return [
            trial_spec(spec, t.id, t.params, t.seed, attempt=t.attempt)
            for t in repo.pending_trials(self.store, generation_id)
        ]

    def serve(
        self, executor: Executor, specs: list[TrialSpec], on_item: Callable[[Item], None] = lambda _: None
    ) -> list[Item]:
        # One report before the run and one more after each item it yields: the run always has one to find.
        self.robot.report_one()

        def next_report(item: Item) -> None:
            self.robot.report_one()
            on_item(item)

        return super().serve(executor, specs, next_report)

    def rerun(self, executor: Executor, specs: list[TrialSpec]) -> tuple[list[Item], set[int]]:
        lapsed = self.robot.claim("robot-slow", lease_s=-1.0)  # its lease has run out at once
        again = self.robot.claim("robot-b")
        assert again.trial_id == lapsed.trial_id and again.attempt == lapsed.attempt + 1
        report(self.store, again.trial_id, {"value": 1.0}, robot="robot-b")
        self.robot.reported[again.trial_id] = again.attempt
        items = self.serve(executor, specs)
        return items, {t for t, n in self.robot.claims.items() if n > 1}

    def expected_attempt(self, spec: TrialSpec, retries: int) -> int:
        assert retries == 0, "the store counts a robot's re-claim; the external executor yields no Retry"
        return self.robot.reported[spec.trial_id]


class WarpDriver(Driver):
    """Brief ``cheetah.run`` trials (0.06 s) in batches of two on Warp's CPU device (tests/warp shares its
    compiled model: the Table-2 world)."""

    kind = "warp"

    def __init__(self, request: pytest.FixtureRequest) -> None:
        from workers import warp_backend

        why = warp_backend.available()
        if why is not None:
            pytest.skip(f"MuJoCo Warp tests skipped: {why}")

    def make(self) -> Executor:
        from campaign.executors.warp_executor import WarpExecutor

        return WarpExecutor(device="cpu", batch_size=2)

    def specs(self) -> list[TrialSpec]:
        world = {"spring_fore": 2100.0, "spring_hind": 3500.0, "foot_friction": -1.0}
        options = {"gait": "trot", "settle_s": 0.02, "actuate_s": 0.04}
        good = [
            TrialSpec(
                trial_id=i,
                task="cheetah.run",
                params={
                    "omega_swing": 6.0 + i,
                    "omega_stance": 5.0,
                    "amplitude": 0.8,
                    "offset_fore": 0.0,
                    "offset_hind": 0.0,
                },
                seed=0,
                options=options,
                world=world,
                attempt=i % 3,
            )
            for i in range(5)
        ]
        return [*good, TrialSpec(99, "bench.nope", {"x0": 0.0}, seed=1, attempt=1)]  # no batched rollout

    def rerun(self, executor: Executor, specs: list[TrialSpec]) -> tuple[list[Item], set[int]]:
        pytest.skip("warp runs its batches in this process: no worker can die under it, it never re-runs")

    def dispatched(self, executor: Executor) -> int | None:
        return executor.trials  # type: ignore[attr-defined,no-any-return]


DRIVERS: dict[str, Callable[[pytest.FixtureRequest], Driver]] = {
    "inline": lambda request: InlineDriver(),
    "ray": RayDriver,
    "external": ExternalDriver,
    "warp": WarpDriver,
}


@pytest.fixture(
    params=[pytest.param(kind, marks=[pytest.mark.ray] if kind == "ray" else []) for kind in executor_kinds()]
)
def driver(request: pytest.FixtureRequest) -> Driver:
    assert request.param in DRIVERS, f"executor {request.param!r} is registered but has no contract driver"
    return DRIVERS[request.param](request)


def _sphere(trial_id: int, *, attempt: int = 0, **options: float) -> TrialSpec:
    return TrialSpec(
        trial_id=trial_id,
        task="bench.sphere",
        params={"x0": 0.1 * trial_id, "x1": -0.2},
        seed=1000 + trial_id,
        options=dict(options),
        attempt=attempt,
    )


def check_stream(driver: Driver, specs: list[TrialSpec], items: list[Item], *, complete: bool = True) -> None:
    """One outcome per spec (at most one where ``complete`` is false), each Retry before its trial's outcome
    and counting up from the spec's attempt, and every outcome answering the trial's current attempt."""
    by_id = {s.trial_id: s for s in specs}
    outcomes: dict[int, TrialOutcome] = {}
    retries: dict[int, list[int]] = {}
    for item in items:
        assert item.trial_id in by_id, f"trial {item.trial_id} was not asked for"
        assert item.trial_id not in outcomes, (
            f"trial {item.trial_id}: {type(item).__name__} after its outcome"
        )
        if isinstance(item, Retry):
            retries.setdefault(item.trial_id, []).append(item.attempt)
        else:
            outcomes[item.trial_id] = item
    if complete:
        assert sorted(outcomes) == sorted(by_id), "exactly one outcome per spec"
    for trial_id, attempts in retries.items():
        first = by_id[trial_id].attempt + 1
        assert attempts == list(range(first, first + len(attempts))), (trial_id, attempts)
    for trial_id, outcome in outcomes.items():
        expected = driver.expected_attempt(by_id[trial_id], len(retries.get(trial_id, [])))
        assert outcome.attempt == expected, (trial_id, outcome.attempt, expected)


def test_one_outcome_per_spec_answering_its_attempt(driver: Driver) -> None:
    specs = driver.specs()
    with driver.make() as executor:
        items = driver.serve(executor, specs)
    check_stream(driver, specs, items)
    assert not [i for i in items if isinstance(i, Retry)], "no Retry without a re-run"
    statuses = {i.status for i in items if isinstance(i, TrialOutcome)}
    assert "ok" in statuses and statuses & {"failed", "aborted"}, statuses


def test_a_retry_comes_before_each_rerun(driver: Driver) -> None:
    specs = driver.specs()
    with driver.make() as executor:
        items, rerun = driver.rerun(executor, specs)
    assert rerun, "the driver forced no re-run"
    check_stream(driver, specs, items)
    outcomes = {i.trial_id: i for i in items if isinstance(i, TrialOutcome)}
    assert all(outcomes[t].attempt > next(s.attempt for s in specs if s.trial_id == t) for t in rerun)


def test_cancel_stops_the_run_and_the_executor_runs_the_rest_later(driver: Driver) -> None:
    specs = driver.specs()
    sent_at_cancel: list[int | None] = []
    with driver.make() as executor:

        def cancel_once(item: Item) -> None:
            if not sent_at_cancel:
                executor.cancel()
                sent_at_cancel.append(driver.dispatched(executor))

        first = driver.serve(executor, specs, cancel_once)
        assert sent_at_cancel, "the run yielded nothing"
        check_stream(driver, specs, first, complete=False)
        if sent_at_cancel[0] is not None:
            assert driver.dispatched(executor) == sent_at_cancel[0], "trials dispatched after cancel"
        answered = {i.trial_id for i in first if isinstance(i, TrialOutcome)}
        rest = [s for s in specs if s.trial_id not in answered]
        assert rest, "a cancelled run answered every trial"
        second = driver.serve(executor, rest)
    check_stream(driver, rest, second)


def test_close_is_idempotent(driver: Driver) -> None:
    fresh = driver.make()
    fresh.close()
    fresh.close()
    specs = driver.specs()
    with driver.make() as executor:
        check_stream(driver, specs, driver.serve(executor, specs))
        executor.close()
        executor.close()
    # leaving the ``with`` closed it a third time
