"""The ``ray`` executor: trials run in long-lived Ray actors, several per call, a bounded number in flight.

Design, in the order a trial meets it:

* **Ray itself.** Join the cluster named by ``address`` or ``RAY_ADDRESS``; reuse an instance this process
  already initialised (a test session's); else join a Ray kept running on this machine (``ray start
  --head``: the address its ``ray_current_cluster`` file names, if that address answers); otherwise start a
  local one sized to ``workers`` (default: the machine's CPUs). ``address = "local"`` always starts one. Which
  it did is said once it is up (``report``: the campaign's log line) and kept in ``ray_origin``. An instance
  it starts runs only what a campaign uses (``OWN_SYSTEM_CONFIG``: no dashboard, no metrics, no usage
  statistics; workers at the driver's priority, not Ray's nice 15), with Ray's logging kept out of the
  terminal unless ``verbose`` (its own log level, the workers' output, and the raylet messages its driver
  prints, which go to this module's logger instead). ``close`` shuts down only what this executor started,
  and only disconnects from what it joined.
* **Starting early.** ``prepare`` starts Ray and the actors on a thread of their own, so that Ray's start
  (seconds) overlaps the coordinator's own (the campaign's preparation, its lease, writing the first
  generation); ``run`` waits for it, and puts the coordinator's SIGINT/SIGTERM handlers back (``_init_ray``).
  A Ray that runs already (a kept one, a cluster) is joined earlier still, by ``prepare_early``, before the
  coordinator opens its store: joining costs tens of milliseconds, but the actors' processes take most of a
  second to come up, and they do so beside the coordinator's start instead of after it.
* **Priority.** Ray renices its workers to +15 unless its ``worker_niceness`` says otherwise, which leaves
  the trials the CPU that nothing else wants (on a laptop, whatever else runs; on a shared machine, every
  other user). Each actor's readiness probe brings its niceness down to the driver's where the system
  permits (``workers.actor.TrialWorker.ready``: lowering it needs CAP_SYS_NICE, or an RLIMIT_NICE that
  allows it), on a Ray of this machine only; a worker left niced is said once, with the fix.
* **Actors.** One ``workers.actor.TrialWorker`` per worker, one CPU each, spread over the nodes. They live
  for the executor's lifetime, so tasks keep their loaded models between generations. An actor gets work
  only once it has answered a readiness probe, so a replacement that cannot be placed (its node was removed
  and the others are full) simply never receives any, and the rest carry on.
* **Batches.** A call carries several trials to amortise Ray's 1.5-2 ms round trip. The size adapts: one
  trial per call until this run has measured a trial time, then enough trials for ``TARGET_CALL_S`` of work,
  capped so the trials still to send spread over every actor's window (the last calls of a generation get
  small and the workers finish together), and at ``MAX_BATCH``. ``batch_size`` fixes it instead.
* **Window.** At most ``DEPTH`` (2) calls per actor: while one runs the next is already queued, so the
  round trip is hidden and no worker waits; ``max_in_flight`` additionally caps the trials sent and not yet
  answered. Outcomes are yielded as soon as their call returns.
* **Worker death** (a killed process, a lost node, Ray's out-of-memory killer): the actor is replaced and
  every trial of the call it was running gets ``Retry(trial_id, attempt + 1)``, yielded before the trial
  is sent again with that attempt, up to ``max_retries`` deaths per trial, then a ``failed`` outcome. Calls
  queued behind it had not started; they are resent unchanged. Retried trials go one per call, to whichever
  live actor is free first, so a trial that crashes its worker every time takes down only itself, not the
  trials batched with it.
* **Timeout.** The task stops itself at ``spec.limits["timeout_s"]`` (``run_trial``'s cooperative
  deadline) and reports ``timeout``. For a task that cannot, a call running longer than the sum of its
  trials' limits (``limits["timeout_s"]``, else ``trial_timeout_s``) plus ``timeout_slack_s`` has its actor
  killed. A call cannot say which of its trials over-ran, so a call of one trial is recorded ``timeout``
  and a longer call's trials are re-run one per call (same attempt: none of them reported), which isolates
  the culprit at the cost of re-running at most one call's worth. Timed-out and diverged trials are
  outcomes, never retried. ``trial_timeout_s`` is only this hard bound: to have the task stop itself too
  (and the inline executor agree), put the limit in ``spec.limits["timeout_s"]``.
* **Cancel.** ``cancel`` stops dispatching; ``run`` yields the calls that have already returned and
  abandons the rest, killing the actors still busy with them (replacements start at once). Abandoned
  trials stay unfinished in the store and run again on resume, which is faster than draining.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import signal
import socket
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from campaign.errors import ExecutorUnavailableError
from campaign.executors.base import Executor, Retry
from workers.contract import TrialOutcome, TrialSpec

log = logging.getLogger(__name__)

#: Calls in flight per actor: one running, one queued behind it.
DEPTH = 2
#: Work per call the adaptive batch size aims for, in seconds of trial time.
TARGET_CALL_S = 0.1
MAX_BATCH = 256
#: Longest single wait, so that ``cancel`` and timeouts are noticed promptly.
POLL_S = 0.2
#: Say so when work waits this long for a worker (e.g. a cluster without free CPUs).
STARTUP_WARNING_S = 30.0
#: Give up when work has waited this long with no worker running anything: a dead raylet (the out-of-memory
#: killer, a crashed node) or a cluster left without CPUs would otherwise keep the coordinator waiting, and
#: renewing its lease, forever.
START_TIMEOUT_S = 120.0
#: Ray's system settings for an instance this executor starts. ``worker_niceness``: Ray renices every worker
#: by +15 unless told otherwise (0: the driver's priority). ``enable_metrics_collection``: no metrics are
#: recorded or exported to the metrics agent (a campaign never reads them). The dashboard is left out
#: (``include_dashboard=False``) and usage statistics are off (``RAY_USAGE_STATS_ENABLED=0``); what
#: ``ray.init`` cannot leave out in Ray 2.61 (the dashboard head process, which it starts for usage
#: statistics even without a dashboard, the autoscaler monitor and the log monitor) costs about 1.5 CPU-s at
#: the start and next to nothing afterwards (``python -m bench.ray_start_cost``).
OWN_SYSTEM_CONFIG: dict[str, Any] = {"worker_niceness": 0, "enable_metrics_collection": False}
#: Ray's settings for the driver (the coordinator), read from its environment by ``ray.init``.
#: ``task_events_report_interval_ms`` 0: the driver keeps no task events (the actors' calls send none
#: already: ``enable_task_events``), and so its disconnect no longer waits about 0.25 s to flush them at the
#: end of every campaign (``bench/ray_start_cost.py`` prints the disconnect).
DRIVER_ENVIRONMENT: dict[str, str] = {"RAY_task_events_report_interval_ms": "0"}
#: How long the GCS of a kept Ray (``ray start --head``) may take to accept a connection before its address
#: file is taken for the leftover of a Ray that is gone.
PROBE_S = 0.5


@dataclass
class RayExecutorStats:
    """Counters for benchmarks and tests; cumulative over the executor's lifetime."""

    calls: int = 0
    trials_sent: int = 0
    peak_trials_in_flight: int = 0
    peak_calls_per_actor: int = 0
    #: Seconds from the start of Ray's start (``prepare`` or the first ``run``) until it was up, and how many
    #: of them ``run`` spent waiting for it (the rest overlapped the coordinator's own work).
    start_s: float = 0.0
    start_waited_s: float = 0.0
    worker_deaths: int = 0
    timeout_kills: int = 0
    actors_started: int = 0
    #: trials per call -> number of calls
    batch_sizes: Counter[int] = field(default_factory=Counter)


@dataclass
class _Slot:
    """One worker position: its current actor, and the calls sent to it in submission order."""

    actor: Any
    ready_ref: Any = None
    pid: int | None = None
    #: The worker's niceness, as its readiness probe found it after lowering it (None before that).
    niceness: int | None = None
    calls: deque[_Call] = field(default_factory=deque)

    @property
    def ready(self) -> bool:
        return self.ready_ref is None


@dataclass
class _Call:
    specs: list[TrialSpec]
    ref: Any
    slot: _Slot
    #: When it (about) began running: actor calls run in order, so when the one before it returned.
    started: float | None
    #: Seconds it may run before its actor is killed; None when some trial has no limit.
    budget: float | None

    def overdue(self, now: float) -> bool:
        return self.started is not None and self.budget is not None and now - self.started > self.budget


class RayExecutor(Executor):
    """Runs trials on Ray actors; see the module docstring for the batching, window, retry and timeout
    rules."""

    name = "ray"

    def __init__(
        self,
        workers: int | None = None,
        address: str | None = None,
        max_retries: int = 3,
        trial_timeout_s: float | None = None,
        batch_size: int | None = None,
        max_in_flight: int | None = None,
        verbose: bool = False,
        timeout_slack_s: float = 1.0,
        start_timeout_s: float = START_TIMEOUT_S,
        report: Callable[[str], None] | None = None,
    ) -> None:
        if workers is not None and workers < 1:
            raise ValueError("workers must be at least 1")
        if batch_size is not None and batch_size < 1:
            raise ValueError("batch_size must be at least 1")
        if max_in_flight is not None and max_in_flight < 1:
            raise ValueError("max_in_flight must be at least 1")
        if max_retries < 0:
            raise ValueError("max_retries must not be negative")
        if not (math.isfinite(start_timeout_s) and start_timeout_s > 0):
            raise ValueError("start_timeout_s must be a positive number of seconds")
        self.start_timeout_s = start_timeout_s
        self.workers = workers
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self.max_retries = max_retries
        self.trial_timeout_s = trial_timeout_s
        self.batch_size = batch_size
        self.max_in_flight = max_in_flight
        self.verbose = verbose
        self.timeout_slack_s = timeout_slack_s
        self.stats = RayExecutorStats()
        #: Told, once, which Ray the executor uses (the campaign's log); ``log`` always hears it too.
        self.report = report
        #: Which Ray it uses, once up: "started" (its own), "kept" (a ``ray start --head`` of this machine),
        #: "cluster" (``address``/``RAY_ADDRESS``) or "process" (one this process had initialised already).
        self.ray_origin: str | None = None
        self._owns_ray = False
        self._starter: threading.Thread | None = None
        self._started = threading.Event()
        self._release = threading.Event()
        self._start_error: BaseException | None = None
        #: The kept Ray ``prepare_early`` found (its address answered), for the start it began.
        self._kept_address: str | None = None
        self._start_began: float | None = None
        self._handlers: dict[signal.Signals, Any] = {}
        self._said: str | None = None
        self._target_niceness: int | None = None
        self._niced_warned = False
        self._restore_printer: Callable[[], None] | None = None
        self._actor_class: Any = None
        self._slots: list[_Slot] = []
        self._calls: dict[Any, _Call] = {}
        self._starting: dict[Any, _Slot] = {}
        self._in_flight = 0
        self._trial_s: float | None = None
        self._run_id = 0
        self._start_failures = 0
        self._cancelled = False

    # -- public -----------------------------------------------------------------------------------------

    @property
    def in_flight(self) -> int:
        """Trials sent to workers and not yet answered."""
        return self._in_flight

    @property
    def start_begun(self) -> bool:
        """Whether Ray's start (or join) has begun: by ``prepare``, ``prepare_early`` or a first ``run``."""
        return self._starter is not None or self._actor_class is not None

    def worker_pids(self) -> list[int]:
        """Process ids of the actors that are up (for diagnostics and crash tests)."""
        return [slot.pid for slot in self._slots if slot.pid is not None]

    def prepare(self) -> None:
        """Start Ray and the actors on a thread of their own; ``run`` waits for them. Idempotent.

        Called from the main thread, it keeps its SIGINT/SIGTERM handlers, put back by ``run`` once Ray is up
        (on another thread ``ray.init`` leaves the Python handlers alone, but Ray's C++ core installs its own
        for SIGTERM, which print a stack dump before they pass the signal on).
        """
        if self._actor_class is not None or self._starter is not None:
            return
        if threading.current_thread() is threading.main_thread():
            self._handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
        self._start_began = time.monotonic()
        self._started.clear()
        self._release.clear()
        self._starter = threading.Thread(target=self._start_in_background, name="ray-start", daemon=True)
        self._starter.start()

    def prepare_early(self) -> None:
        """``prepare`` if the executor will join a Ray that runs already (``address``, a kept Ray of this
        machine, this process's own), which is cheap to leave again should the campaign have nothing to
        run; a Ray of its own starts only at ``prepare``, once the campaign holds its lease."""
        if self._actor_class is not None or self._starter is not None:
            return
        ray = sys.modules.get("ray")
        if (ray is not None and ray.is_initialized()) or self.address not in (None, "local"):
            self._begin()
        elif self.address is None:
            self._kept_address = kept_ray_address()
            if self._kept_address is not None:
                self._begin()

    def _begin(self) -> None:
        """``prepare``'s start, with Ray imported on this thread first: imported on the starter thread, it
        would share the interpreter with the coordinator's own imports (the store's), and the join would
        begin only after them."""
        import ray  # noqa: F401 - imported here for its cost's sake

        import workers.actor  # noqa: F401

        self.prepare()

    def run(self, specs: Iterable[TrialSpec]) -> Iterator[TrialOutcome | Retry]:
        self._cancelled = False
        if not self._await_start():
            return  # cancelled while Ray was starting: nothing was sent
        self._start()
        self._announce()
        self._abandon()  # a previous run left unfinished (its generator dropped mid-way)
        self._run_id += 1
        run_id = self._run_id
        # The trial time learnt so far is kept: a campaign's runs are its generations, whose trials are
        # alike, and the running average adapts if they are not.
        pending: deque[TrialSpec] = deque(specs)
        isolated: deque[TrialSpec] = deque()
        deaths: dict[int, int] = {}
        idle_since = warned_at = time.monotonic()
        try:
            while pending or isolated or self._calls:
                if self._cancelled:
                    yield from self._harvest()
                    return
                self._dispatch(pending, isolated)
                now = time.monotonic()
                if self._calls:
                    idle_since = warned_at = now
                elif now - idle_since > self.start_timeout_s:
                    raise ExecutorUnavailableError(
                        f"ray executor: no worker has started in {now - idle_since:.0f} s (the cluster "
                        f"offers {_cpus_said()} CPUs; a raylet may have died or every CPU is taken); "
                        "nothing was lost: restart the cluster and resume the campaign"
                    )
                elif now - warned_at > STARTUP_WARNING_S:
                    log.warning(
                        "ray executor: no worker has started in %.0f s; the cluster offers %s CPUs (giving "
                        "up after %.0f s)",
                        now - idle_since,
                        _cpus_said(),
                        self.start_timeout_s,
                    )
                    warned_at = now
                for ref in self._wait():
                    if ref in self._starting:
                        self._on_ready(ref)
                    elif ref in self._calls:
                        yield from self._on_returned(self._calls[ref], pending, isolated, deaths)
                yield from self._check_overdue(pending, isolated)
        finally:
            if run_id == self._run_id:  # a newer run owns the actors now
                self._abandon()

    def cancel(self) -> None:
        self._cancelled = True

    def close(self) -> None:
        self._cancelled = True
        if self._starter is not None:  # Ray's start cannot be interrupted: let it finish, then undo it
            self._started.wait()
            self._put_handlers_back()
        try:
            self._shut_down()
        finally:
            if self._starter is not None:
                self._release.set()
                self._starter.join()
                self._starter = None

    def _shut_down(self) -> None:
        if self._actor_class is None:
            return
        import ray

        for slot in self._slots:
            _kill(slot.actor)
        self._slots.clear()
        self._calls.clear()
        self._starting.clear()
        self._in_flight = 0
        self._actor_class = None
        if self._owns_ray and ray.is_initialized():
            ray.shutdown()
        self._owns_ray = False
        if self._restore_printer is not None:
            self._restore_printer()
            self._restore_printer = None

    # -- starting ---------------------------------------------------------------------------------------

    def _start_in_background(self) -> None:
        """``_start`` on the starter thread, which then waits for ``close`` before it ends: Ray starts its
        GCS and raylet with a parent-death signal (``PR_SET_PDEATHSIG``), which Linux sends when the *thread*
        that started them ends, so a thread that ended after ``ray.init`` would take the instance with it."""
        try:
            self._start(background=True)
        except BaseException as exc:  # noqa: BLE001 - raised again by run, on the coordinator's thread
            self._start_error = exc
        finally:
            self._started.set()
        self._release.wait()

    def _await_start(self) -> bool:
        """Wait for ``prepare``'s start, if one is under way; False if cancelled meanwhile. Raises what the
        start raised."""
        starter = self._starter
        if starter is not None:
            began = time.monotonic()
            while not self._started.wait(POLL_S):
                if self._cancelled:
                    return False
            if self._said is not None:  # the first run after prepare: what the start was not hidden behind
                self.stats.start_waited_s = time.monotonic() - began
            self._put_handlers_back()
            if self._start_error is not None:
                error, self._start_error = self._start_error, None
                raise error
        return True

    def _announce(self) -> None:
        """Say, once, which Ray the executor uses and what its start cost (the campaign's log line)."""
        if self._said is None:
            return
        beside = max(0.0, self.stats.start_s - self.stats.start_waited_s) if self._start_began else 0.0
        said = f"{self._said}, up in {self.stats.start_s:.1f} s"
        if self._start_began is not None:
            said += f" ({beside:.1f} s of it beside the campaign's own start)"
        if self.ray_origin == "started":
            said += "; `ray start --head` keeps a Ray running for the next campaigns to join"
        self._said = None
        log.info("ray executor: %s", said)
        if self.report is not None:
            self.report(said)

    def _put_handlers_back(self) -> None:
        for sig, handler in self._handlers.items():
            if handler is not None:
                signal.signal(sig, handler)  # unconditionally: Ray's C++ handler is invisible to getsignal
        self._handlers = {}

    def _start(self, background: bool = False) -> None:
        """Connect to or start Ray once, and create the actors (they come up in the background)."""
        if self._actor_class is not None:
            return
        import ray

        from workers.actor import TrialWorker

        began = self._start_began if background and self._start_began is not None else time.monotonic()
        if ray.is_initialized():
            self.ray_origin = "process"
            where = "the Ray this process had started already"
        else:
            where = self._init_ray(ray, background)
            self._owns_ray = True
            if not self.verbose:
                self._restore_printer = _route_ray_messages_to_log()
        if self.ray_origin != "cluster":  # a Ray of this machine: its workers get the coordinator's priority
            self._target_niceness = os.getpriority(os.PRIO_PROCESS, os.getpid())  # the main thread's
        count = self.workers or max(1, int(_cluster_cpus()))
        # enable_task_events=False: no task event per call for the state API and dashboard, which nobody
        # reads here (Ray's stubs do not list the option, hence the dict)
        options: dict[str, Any] = {"num_cpus": 1, "max_restarts": 0, "max_task_retries": 0}
        options["enable_task_events"] = False
        self._actor_class = ray.remote(**options)(TrialWorker).options(scheduling_strategy="SPREAD")
        for _ in range(count):
            slot = _Slot(actor=None)
            self._slots.append(slot)
            self._replace_actor(slot)
        self.stats.start_s = time.monotonic() - began
        self._said = f"ray: {where}, {count} workers"

    def _init_ray(self, ray: Any, background: bool = False) -> str:
        """``ray.init``, keeping this process's own SIGINT/SIGTERM handlers; returns which Ray it used.

        ``ray.init`` installs handlers of its own in the driver; its SIGTERM handler ends the process at once
        (exit 15, or 134 with a C++ stack dump), so a coordinator stopped by SIGTERM (``docker compose stop``)
        lost the outcomes in flight and left its campaign "running". The coordinator's handlers set the stop
        flag instead, as they do without Ray: they are put back once Ray has started (on the start's thread
        when that is the main thread, else by ``run``, which ``prepare`` left them to).
        """
        main = threading.current_thread() is threading.main_thread()
        saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)} if main else {}
        try:
            with _without_thread_warning() if background else contextlib.nullcontext():
                return self._ray_init(ray)
        finally:
            for sig, handler in saved.items():
                if handler is not None and signal.getsignal(sig) is not handler:
                    signal.signal(sig, handler)

    def _ray_init(self, ray: Any) -> str:
        quiet: dict[str, Any] = {
            "log_to_driver": self.verbose,
            "logging_level": logging.INFO if self.verbose else logging.WARNING,
            "configure_logging": True,
        }
        address = self.address
        if address is None:
            address, self._kept_address = self._kept_address or kept_ray_address(), None
            if address is not None:
                with _environ(DRIVER_ENVIRONMENT):
                    ray.init(address=address, **quiet)
                self.ray_origin = "kept"
                return f"joined the Ray kept running on this machine at {address} (`ray stop` ends it)"
        elif address != "local":
            with _environ(DRIVER_ENVIRONMENT):
                ray.init(address=address, **quiet)
            self.ray_origin = "cluster"
            return f"joined the Ray cluster at {address}"
        # Workers of a local instance inherit the raylet's environment: make this checkout's packages
        # importable there even when the project is not installed (a prestarted worker sees it at no cost,
        # unlike a runtime_env, which costs about a second per actor).
        import workers

        root = os.path.dirname(os.path.dirname(os.path.abspath(workers.__file__)))
        changes = {
            **DRIVER_ENVIRONMENT,
            "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p),
            "RAY_USAGE_STATS_ENABLED": "0",
        }
        cpus = self.workers or os.cpu_count() or 1
        with _environ(changes):
            ray.init(
                address="local",
                num_cpus=cpus,
                include_dashboard=False,
                _system_config=OWN_SYSTEM_CONFIG,
                **quiet,
            )
        self.ray_origin = "started"
        return f"started a local Ray for this campaign ({cpus} CPUs)"

    def _replace_actor(self, slot: _Slot) -> None:
        """Give the slot a fresh actor; it receives work once its readiness probe answers."""
        if slot.actor is not None:
            _kill(slot.actor)
        if slot.ready_ref is not None:
            self._starting.pop(slot.ready_ref, None)
        slot.actor = self._actor_class.remote()
        slot.ready_ref = slot.actor.ready.remote(self._target_niceness)
        slot.pid = slot.niceness = None
        self._starting[slot.ready_ref] = slot
        self.stats.actors_started += 1

    def _on_ready(self, ref: Any) -> None:
        import ray

        slot = self._starting.pop(ref)
        try:
            slot.pid, slot.niceness = ray.get(ref)
        except ray.exceptions.RayError as exc:
            self._start_failures += 1
            if self._start_failures >= 3 * len(self._slots) and not any(s.ready for s in self._slots):
                raise RuntimeError(f"Ray workers fail to start: {str(exc)[:2000]}") from exc
            slot.ready_ref = None
            self._replace_actor(slot)
            return
        slot.ready_ref = None
        self._start_failures = 0
        target = self._target_niceness
        if (
            target is not None
            and slot.niceness is not None
            and slot.niceness > target
            and not self._niced_warned
        ):
            self._niced_warned = True
            log.warning(
                "ray executor: trial workers run at nice %d, below the coordinator's %d: this Ray renices "
                "its workers and lowering it back needs CAP_SYS_NICE; start it with `ray start --head "
                "--system-config='{\"worker_niceness\": 0}'`",
                slot.niceness,
                target,
            )

    # -- dispatching ------------------------------------------------------------------------------------

    def _dispatch(self, pending: deque[TrialSpec], isolated: deque[TrialSpec]) -> None:
        """Fill every ready actor's window, shallowest first, so that work spreads evenly."""
        ready = [slot for slot in self._slots if slot.ready]
        for depth in range(1, DEPTH + 1):
            for slot in ready:
                if not (pending or isolated):
                    return
                if len(slot.calls) >= depth:
                    continue
                room = self.max_in_flight - self._in_flight if self.max_in_flight else len(pending) or 1
                if room < 1:
                    return
                if isolated:
                    batch = [isolated.popleft()]
                else:
                    size = min(self._batch_size(len(pending), len(ready)), room, len(pending))
                    batch = [pending.popleft() for _ in range(size)]
                self._send(slot, batch)

    def _batch_size(self, pending: int, ready: int) -> int:
        if self.batch_size is not None:
            return self.batch_size
        if self._trial_s is None:
            return 1
        by_time = round(TARGET_CALL_S / max(self._trial_s, 1e-6))
        by_balance = math.ceil(pending / (ready * DEPTH))
        by_window = self.max_in_flight // (ready * DEPTH) if self.max_in_flight else MAX_BATCH
        return max(1, min(by_time, by_balance, by_window, MAX_BATCH))

    def _send(self, slot: _Slot, batch: list[TrialSpec]) -> None:
        ref = slot.actor.run_batch.remote(batch)
        call = _Call(
            specs=batch,
            ref=ref,
            slot=slot,
            started=None if slot.calls else time.monotonic(),
            budget=self._budget(batch),
        )
        slot.calls.append(call)
        self._calls[ref] = call
        self._in_flight += len(batch)
        stats = self.stats
        stats.calls += 1
        stats.trials_sent += len(batch)
        stats.batch_sizes[len(batch)] += 1
        stats.peak_trials_in_flight = max(stats.peak_trials_in_flight, self._in_flight)
        stats.peak_calls_per_actor = max(stats.peak_calls_per_actor, len(slot.calls))

    def _budget(self, batch: list[TrialSpec]) -> float | None:
        total = 0.0
        for spec in batch:
            limit = spec.limits.get("timeout_s") or self.trial_timeout_s
            if not limit:
                return None
            total += limit
        return total + self.timeout_slack_s

    def _wait(self) -> list[Any]:
        """Refs (calls and readiness probes) that are done, waiting at most until the next deadline."""
        import ray

        refs = [*self._starting, *self._calls]
        if not refs:
            time.sleep(POLL_S)
            return []
        now = time.monotonic()
        timeout = POLL_S
        for slot in self._slots:
            head = slot.calls[0] if slot.calls else None
            if head is not None and head.started is not None and head.budget is not None:
                timeout = min(timeout, max(0.0, head.started + head.budget - now) + 0.01)
        done, rest = ray.wait(refs, num_returns=1, timeout=timeout, fetch_local=False)
        if done and rest:
            more, _ = ray.wait(rest, num_returns=len(rest), timeout=0, fetch_local=False)
            done += more
        return done

    # -- results ----------------------------------------------------------------------------------------

    def _on_returned(
        self, call: _Call, pending: deque[TrialSpec], isolated: deque[TrialSpec], deaths: dict[int, int]
    ) -> Iterator[TrialOutcome | Retry]:
        import ray

        try:
            outcomes = ray.get(call.ref)
        except ray.exceptions.RayTaskError as exc:
            outcomes = [_outcome(spec, "failed", f"worker error: {_describe(exc)}") for spec in call.specs]
        except ray.exceptions.RayError as exc:
            yield from self._on_worker_lost(call.slot, exc, pending, isolated, deaths)
            return
        self._forget(call)
        if call.slot.calls and call.slot.calls[0].started is None:
            call.slot.calls[0].started = time.monotonic()
        self._learn(outcomes)
        yield from outcomes

    def _learn(self, outcomes: list[TrialOutcome]) -> None:
        """Track the mean trial time (exponentially weighted) that sizes the next calls."""
        if not outcomes:
            return
        mean = sum(o.wall_seconds for o in outcomes) / len(outcomes)
        self._trial_s = mean if self._trial_s is None else 0.7 * self._trial_s + 0.3 * mean

    def _on_worker_lost(
        self,
        slot: _Slot,
        exc: Exception,
        pending: deque[TrialSpec],
        isolated: deque[TrialSpec],
        deaths: dict[int, int],
    ) -> Iterator[TrialOutcome | Retry]:
        """The actor died: keep what it finished, retry what it was running, resend what it had not begun."""
        import ray

        reason = _describe(exc)
        self.stats.worker_deaths += 1
        log.info("ray executor: worker %s lost: %s", slot.pid, reason)
        calls = list(slot.calls)
        for call in calls:
            self._forget(call)
        self._replace_actor(slot)
        running_seen = False
        for call in calls:
            if running_seen:
                pending.extendleft(reversed(call.specs))
                continue
            try:
                outcomes = ray.get(call.ref, timeout=2.0)
            except ray.exceptions.RayTaskError as err:
                yield from (_outcome(s, "failed", f"worker error: {_describe(err)}") for s in call.specs)
            except ray.exceptions.RayError:
                running_seen = True
                for spec in call.specs:
                    count = deaths[spec.trial_id] = deaths.get(spec.trial_id, 0) + 1
                    if count > self.max_retries:
                        times = "time" if count == 1 else "times"
                        yield _outcome(spec, "failed", f"worker died {count} {times}: {reason}")
                    else:
                        yield Retry(spec.trial_id, spec.attempt + 1, reason)
                        isolated.append(dataclasses.replace(spec, attempt=spec.attempt + 1))
            else:
                yield from outcomes

    def _check_overdue(self, pending: deque[TrialSpec], isolated: deque[TrialSpec]) -> Iterator[TrialOutcome]:
        import ray

        now = time.monotonic()
        for slot in self._slots:
            head = slot.calls[0] if slot.calls else None
            if head is None or not head.overdue(now):
                continue
            done, _ = ray.wait([head.ref], timeout=0, fetch_local=False)
            if done:
                continue  # it made it after all; collected on the next wait
            yield from self._on_overdue(slot, head, now - (head.started or now), pending, isolated)

    def _on_overdue(
        self,
        slot: _Slot,
        head: _Call,
        elapsed: float,
        pending: deque[TrialSpec],
        isolated: deque[TrialSpec],
    ) -> Iterator[TrialOutcome]:
        """Kill the actor of a call past its budget; a lone trial is a timeout, a batch is re-run one by
        one."""
        self.stats.timeout_kills += 1
        calls = list(slot.calls)
        for call in calls:
            self._forget(call)
        self._replace_actor(slot)
        for call in reversed(calls[1:]):
            pending.extendleft(reversed(call.specs))
        if len(head.specs) > 1:
            isolated.extend(head.specs)
            return
        spec = head.specs[0]
        limit = spec.limits.get("timeout_s") or self.trial_timeout_s
        error = f"killed after {elapsed:.1f} s, over its {limit:g} s limit (the task did not stop itself)"
        yield _outcome(spec, "timeout", error, wall_seconds=elapsed)

    def _forget(self, call: _Call) -> None:
        if self._calls.pop(call.ref, None) is None:
            return
        self._in_flight -= len(call.specs)
        with contextlib.suppress(ValueError):
            call.slot.calls.remove(call)

    def _harvest(self) -> Iterator[TrialOutcome]:
        """After cancel: the outcomes of calls that have already returned, without waiting for any other."""
        import ray

        if not self._calls:
            return
        done, _ = ray.wait(list(self._calls), num_returns=len(self._calls), timeout=0, fetch_local=True)
        for ref in done:
            call = self._calls[ref]
            try:
                outcomes = ray.get(ref)
            except ray.exceptions.RayError:
                continue
            self._forget(call)
            yield from outcomes

    def _abandon(self) -> None:
        """Drop calls still in flight (cancel, or the caller stopped iterating) and free their actors."""
        for slot in self._slots:
            if not slot.calls:
                continue
            for call in list(slot.calls):
                self._forget(call)
            try:
                self._replace_actor(slot)
            except Exception:  # Ray may already be gone; close() cleans up the rest
                log.debug("ray executor: could not replace an actor", exc_info=True)


def _outcome(spec: TrialSpec, status: str, error: str, wall_seconds: float = 0.0) -> TrialOutcome:
    return TrialOutcome(
        trial_id=spec.trial_id, status=status, error=error, wall_seconds=wall_seconds, attempt=spec.attempt
    )


def _describe(exc: BaseException) -> str:
    """A one-line reason: the exception's type and the first line of its message."""
    lines = str(exc).strip().splitlines()
    first = lines[0] if lines else ""
    return f"{type(exc).__name__}: {first}"[:300]


def _kill(actor: Any) -> None:
    import ray

    with contextlib.suppress(Exception):  # already dead, or Ray already shut down
        ray.kill(actor, no_restart=True)


def _route_ray_messages_to_log() -> Callable[[], None] | None:
    """Send the messages Ray's driver prints by itself (a raylet's "a worker died ...") to this module's log.

    ``log_to_driver=False`` silences the workers' output but not these: a thread of Ray's prints them straight
    to stdout through ``ray._private.worker.print_to_stdstream``. The executor reports each death as a Retry
    already, so outside ``verbose`` they belong in the log, not in the user's terminal. Returns the undo, or
    None where this Ray version has no such hook (then nothing is changed).
    """
    from ray._private import worker as ray_worker

    original = getattr(ray_worker, "print_to_stdstream", None)
    if original is None:
        return None

    def to_log(data: dict[str, Any], ignore_prefix: bool) -> None:
        for line in data.get("lines", ()):
            log.info("ray (%s): %s", data.get("pid", "?"), line)

    ray_worker.print_to_stdstream = to_log

    def restore() -> None:
        ray_worker.print_to_stdstream = original

    return restore


def ray_temp_dir() -> str:
    """Ray's default temp folder on this machine, as ``ray start`` resolves it: ``$RAY_TMPDIR``, else
    ``$TMPDIR`` (Linux), else ``/tmp``, then ``ray``."""
    linux = sys.platform.startswith("linux")
    base = os.environ.get("RAY_TMPDIR") or (os.environ.get("TMPDIR") if linux else None) or "/tmp"
    return os.path.join(base, "ray")


def kept_ray_address(probe_s: float = PROBE_S) -> str | None:
    """The address of a Ray kept running on this machine, or None.

    ``ray start`` writes the address of the cluster it started or joined to ``ray_current_cluster`` in Ray's
    temp folder (``ray_temp_dir``) and ``ray stop`` removes it; a Ray that died without ``ray stop`` leaves
    it behind, so the address counts only if its GCS accepts a connection within ``probe_s``.
    """
    try:
        with open(os.path.join(ray_temp_dir(), "ray_current_cluster")) as file:
            address = file.read().strip()
    except OSError:
        return None
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        return None
    try:
        with socket.create_connection((host, int(port)), timeout=probe_s):
            return address
    except OSError:
        log.info("ray executor: %s names %s, which does not answer; starting a Ray", ray_temp_dir(), address)
        return None


@contextlib.contextmanager
def _environ(changes: dict[str, str]) -> Iterator[None]:
    """This process's environment with ``changes``, put back as it was afterwards."""
    saved = {key: os.environ.get(key) for key in changes}
    os.environ.update(changes)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextlib.contextmanager
def _without_thread_warning() -> Iterator[None]:
    """``ray.init`` off the main thread warns that it set no SIGTERM handler: that is the point (the
    coordinator keeps its own), so the warning is dropped."""

    def keep(record: logging.LogRecord) -> bool:
        return "SIGTERM handler is not set" not in record.getMessage()

    logger = logging.getLogger("ray._private.worker")
    logger.addFilter(keep)
    try:
        yield
    finally:
        logger.removeFilter(keep)


def _cluster_cpus() -> float:
    import ray

    return float(ray.cluster_resources().get("CPU", 0.0))


def _cpus_said() -> str:
    """The cluster's CPU count for a message; a cluster that cannot answer is part of what is reported."""
    try:
        return f"{_cluster_cpus():g}"
    except Exception:  # noqa: BLE001
        return "an unknown number of"
