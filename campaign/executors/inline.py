"""The ``inline`` executor: trials run one after another in this process (tests and debugging)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from campaign.executors.base import Executor, Retry
from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import run_trial


class InlineExecutor(Executor):
    name = "inline"

    def __init__(self) -> None:
        self._cancelled = False

    def run(self, specs: Iterable[TrialSpec]) -> Iterator[TrialOutcome | Retry]:
        self._cancelled = False
        for spec in specs:
            if self._cancelled:
                return
            yield run_trial(spec)

    def cancel(self) -> None:
        self._cancelled = True
