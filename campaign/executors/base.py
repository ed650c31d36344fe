"""The executor contract: trial specs go in, outcomes (and retry notices) come out as trials finish."""

from __future__ import annotations

import abc
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Self

from workers.contract import TrialOutcome, TrialSpec


@dataclass(frozen=True)
class Retry:
    """A trial is being run again (its worker died): the store bumps its attempt to ``attempt``."""

    trial_id: int
    attempt: int
    reason: str


class Executor(abc.ABC):
    """Runs trials. ``run`` yields a TrialOutcome per spec (in any order) and a Retry per re-run.

    An outcome must answer the spec's current attempt: after a Retry for attempt k, the trial's outcome
    carries ``attempt == k``. ``run`` may be called once per generation; ``close`` releases workers.
    ``cancel`` asks a running ``run`` to stop dispatching (SIGINT/SIGTERM); it then yields what finished.
    """

    name: str

    @abc.abstractmethod
    def run(self, specs: Iterable[TrialSpec]) -> Iterator[TrialOutcome | Retry]: ...

    def simulates_on(self, task: str) -> tuple[str, str] | None:
        """The backend and device this executor's outcomes of ``task`` record (``TrialOutcome.backend`` and
        ``device``), or None if it simulates nothing itself. The default is ``workers.tasks.run_trial``'s
        (C MuJoCo on the CPU, ``analytic`` for a task without a model); ``campaign.backends`` compares it
        with what a campaign's trials recorded before it lets the executor run them."""
        from workers.tasks import ANALYTIC_BACKEND, CPU_BACKEND, CPU_DEVICE, get_task

        return (CPU_BACKEND if get_task(task).observable else ANALYTIC_BACKEND, CPU_DEVICE)

    @property
    def in_flight(self) -> int:
        """Trials handed to workers and not yet answered (for the live display)."""
        return 0

    def prepare(self) -> None:  # noqa: B027 - optional hook, deliberately not abstract
        """Begin, in the background, whatever start-up ``run`` will need (the ray executor starts Ray and
        its actors), so that it overlaps the coordinator's own start; ``run`` waits for it. The default is
        an intentional no-op (an executor that starts nothing need not override it)."""

    def prepare_early(self) -> None:  # noqa: B027 - optional hook, deliberately not abstract
        """``prepare``'s part that is cheap to undo, called before the coordinator opens its store (which may
        yet hold nothing to run: a finished campaign, another coordinator's lease). The ray executor joins a
        Ray that runs already here, so that its actors come up during the coordinator's own start; starting
        a Ray of its own waits for ``prepare``. The default is an intentional no-op."""

    def cancel(self) -> None:  # noqa: B027 - optional hook, deliberately not abstract
        """Stop dispatching new trials; the running ``run`` returns soon after. The default is an intentional
        no-op (an executor with nothing to stop need not override it)."""

    def close(self) -> None:  # noqa: B027 - optional hook, deliberately not abstract
        """Release whatever the executor started. The default is an intentional no-op (an executor that
        starts nothing need not override it)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
