"""The worker-side half of the Ray executor: a long-lived object that runs batches of trials.

A plain class, so this module needs no Ray: the executor wraps it with ``ray.remote`` and keeps one instance
per worker process alive for the whole campaign. Tasks (and the MuJoCo models they load) are cached per
process by ``get_task``, so only the first trial of a task in a worker pays for loading it.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence

from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import run_trial


class TrialWorker:
    """Runs trials in the process it lives in; every method is safe to call remotely."""

    def pid(self) -> int:
        """This worker's process id: a handle for crash tests."""
        return os.getpid()

    def ready(self, niceness: int | None = None) -> tuple[int, int]:
        """The executor's readiness probe: this worker's process id and its niceness, after bringing the
        niceness down to ``niceness`` where it is higher and the system permits.

        Ray renices its workers by +15 unless its ``worker_niceness`` says otherwise; lowering a niceness
        needs CAP_SYS_NICE (or an RLIMIT_NICE that allows it), so a worker of an ordinary user's Ray may stay
        where it is (the executor then says so). On Linux a niceness belongs to a thread: this one runs the
        actor's calls, the trials included.
        """
        now = os.getpriority(os.PRIO_PROCESS, 0)
        if niceness is not None and now > niceness:
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, 0, niceness)
            now = os.getpriority(os.PRIO_PROCESS, 0)
        return os.getpid(), now

    def run_batch(self, specs: Sequence[TrialSpec]) -> list[TrialOutcome]:
        """Run the trials one after another, in order; ``run_trial`` never raises, so neither does this."""
        return [run_trial(spec) for spec in specs]
