"""The worker-side half of the Ray executor: a long-lived object that runs batches of trials.

A plain class, so this module needs no Ray: the executor wraps it with ``ray.remote`` and keeps one instance
per worker process alive for the whole campaign. Tasks (and the MuJoCo models they load) are cached per
process by ``get_task``, so only the first trial of a task in a worker pays for loading it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import run_trial


class TrialWorker:
    """Runs trials in the process it lives in; every method is safe to call remotely."""

    def pid(self) -> int:
        """This worker's process id: the executor's readiness probe, and a handle for crash tests."""
        return os.getpid()

    def run_batch(self, specs: Sequence[TrialSpec]) -> list[TrialOutcome]:
        """Run the trials one after another, in order; ``run_trial`` never raises, so neither does this."""
        return [run_trial(spec) for spec in specs]
