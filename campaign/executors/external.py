"""The ``external`` executor: trials wait in the store for a real robot, which claims and reports them.

The coordinator writes a generation as usual, then only watches: robots claim trials and report their
measured outcomes straight into the store (``campaign.robot``, ``campaign trials next/report``). As reports
arrive the executor hands them to the loop, which aggregates and tells the strategy once the generation is
complete. Stopping the coordinator loses nothing: claims and reports go on without it, and a later
``campaign start`` picks up whatever has been reported meanwhile, days later included.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, Iterator

from campaign.executors.base import Executor, Retry
from campaign.store import repository as repo
from campaign.store.engine import Store
from workers.contract import TrialOutcome, TrialSpec

POLL_S = 1.0


class ExternalExecutor(Executor):
    name = "external"

    def __init__(
        self,
        store: Store,
        *,
        poll_s: float = POLL_S,
        on_wait: Callable[[int, int, int], None] | None = None,
    ) -> None:
        self.store = store
        self.poll_s = poll_s
        #: Called as (done, claimed, total) whenever the picture changes, for the coordinator's display.
        self.on_wait = on_wait
        self._cancelled = threading.Event()

    def run(self, specs: Iterable[TrialSpec]) -> Iterator[TrialOutcome | Retry]:
        self._cancelled.clear()
        waiting = {s.trial_id for s in specs}
        last_seen: tuple[int, int] | None = None
        total = len(waiting)
        while waiting and not self._cancelled.is_set():
            finished, claimed = self._poll(waiting)
            for outcome in finished:
                waiting.discard(outcome.trial_id)
                yield outcome
            picture = (total - len(waiting), claimed)
            if picture != last_seen and self.on_wait is not None:
                self.on_wait(picture[0], claimed, total)
            last_seen = picture
            if waiting:
                self._cancelled.wait(self.poll_s)

    def simulates_on(self, task: str) -> tuple[str, str] | None:
        """A robot's report is no simulation: it records no backend."""
        return None

    def _poll(self, waiting: set[int]) -> tuple[list[TrialOutcome], int]:
        """The reported outcomes among ``waiting``, as stored, and how many of the rest are claimed."""
        return repo.reported_outcomes(self.store, waiting)

    def cancel(self) -> None:
        self._cancelled.set()

    def close(self) -> None:
        self._cancelled.set()
